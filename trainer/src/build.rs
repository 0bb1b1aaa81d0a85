//! Bank building: one model per map frame of a lap, fitted by hard negative mining to the
//! frame's place (its N nearest frames of the lap), warm-started from the generic model, which
//! is also stored as the bank's fallback.
//!
//! [`build`] runs a [`BuildPlan`] with the place models trained as a [`PlaceTraining`] says;
//! [`merge`] writes the bank from the models of several shards.
//!
//! Work is resumable and shardable: every finished model is written atomically to the work
//! folder ([`BuildPlan::work_dir`], `<out>.work/frame-<n>.model`) and skipped when the build is
//! run again (a model file that does not read back as a model of the generic model's geometry,
//! damaged or cut short, is built again); a [`Shard`] `i/k` builds only the map frames whose
//! position in the lap is `i` modulo `k`, so k machines can share a lap; [`merge`] (or a build
//! that finds every model present) writes the bank.
//!
//! Speed: the positives are cropped once per build and shared by every model; each lap frame's
//! mining pyramid is computed once and shared by all the places that contain it (models are
//! built in chunks of consecutive map frames, the chunk's pyramids in memory, at most
//! [`BuildPlan::cache_bytes`]); mining rounds score those pyramids, never recompute them.
//! Memory: the lap's images, the positives, and the pyramid cache.

use crate::hnm::{
    HnmInputs, HnmParams, HnmResult, MiningFrame, NegImage, Negatives, random_negatives, train_hnm,
};
use crate::places::{
    DescriptorParams, MapFrame, PlaceKind, PlaceSize, map_frames_from_paths, try_nearest_frames,
};
use crate::trainset::{
    crops_of, images_in, inria_scale, neg_image, positive_features, positive_features_jittered,
    route_positives,
};
use anyhow::{Context, Result, bail};
use placed_dataset::{LapSpec, Route, RouteFrame};
use placed_detector::image::RgbImage;
use placed_detector::params::PyramidParams;
use placed_detector::pyramid::Pyramid;
use placed_model_bank::ModelFile;
use placed_model_bank::bank::{BankMeta, PlaceEntry, TrainingSummary, write_bank};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The pyramid cache of a build when none is configured: 2048 MiB.
pub const DEFAULT_CACHE_BYTES: usize = 2 << 30;

/// What a bank build makes: which route, lap and places, from which generic model, where.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildPlan {
    /// The route recording.
    pub data: PathBuf,
    /// Lap spec for recordings without `route.csv`, e.g. `1-397,398-795` ([`LapSpec`]).
    pub laps: Option<String>,
    /// The mapping lap whose frames get models.
    pub lap: u32,
    /// How many frames a place holds.
    pub size: PlaceSize,
    /// How a place's frames are chosen.
    pub place: PlaceKind,
    /// The generic model: every place model's warm start, and the bank's fallback.
    pub generic: PathBuf,
    /// Most mining rounds per place model.
    pub rounds: usize,
    /// No negative overlaps a person by more IoU than this.
    pub avoid_iou: f32,
    /// INRIA-style positive crops (default: the map lap's people).
    pub positives: Option<PathBuf>,
    /// The bank written once every model of the lap is built.
    pub out: PathBuf,
    /// Build only the first K map frames of the lap (benchmarks; no bank is written).
    pub limit: Option<usize>,
    /// Start each place model cold instead of from the generic model (benchmarks).
    pub cold: bool,
    /// Most bytes of mining pyramids held at once.
    pub cache_bytes: usize,
}

impl BuildPlan {
    /// A plan with the builder's defaults: lap 1, places of 10 frames by time, 20 mining
    /// rounds, avoid IoU 0.1, the map lap's people as positives, [`DEFAULT_CACHE_BYTES`].
    pub fn new(data: PathBuf, generic: PathBuf, out: PathBuf) -> BuildPlan {
        BuildPlan {
            data,
            laps: None,
            lap: 1,
            size: PlaceSize::N(10),
            place: PlaceKind::Time,
            generic,
            rounds: 20,
            avoid_iou: 0.1,
            positives: None,
            out,
            limit: None,
            cold: false,
            cache_bytes: DEFAULT_CACHE_BYTES,
        }
    }

    /// The folder the finished models are written to: `<out>.work`.
    pub fn work_dir(&self) -> PathBuf {
        work_dir(&self.out)
    }

    /// The place definition's name stored in the bank, e.g. `time-n10`.
    pub fn place_name(&self) -> String {
        format!("{}-n{}", self.place, self.size)
    }
}

/// How place models are trained beyond a [`BuildPlan`]. `Default` is the builder's historical
/// behaviour: the mapping lap's people as positives, seed negatives from the place's frames
/// only, C = 100.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaceTraining {
    /// Add the map lap's people to the other positives.
    pub map_positives: bool,
    /// Positives: the people of another route recording (default: none).
    pub positives_route: Option<PathBuf>,
    /// Shifted, scaled copies per map-lap positive.
    pub jitter: usize,
    /// People-free images or a route: seed negatives (default: none).
    pub seed_negatives: Option<PathBuf>,
    /// Take every K-th seed negative image or frame.
    pub seed_frame_step: usize,
    /// Mine the seed negative images too, every round.
    pub mine_seed_images: bool,
    /// Random seed windows per place frame and seed image.
    pub seed_windows: usize,
    /// SVM cost of the place models (class-balanced).
    pub c: f64,
    /// Most hard negatives per frame per round.
    pub per_image: usize,
    /// Smallest person height mined for, px (default: the model's).
    pub mine_min_height: Option<f64>,
    /// Mine only every K-th frame of each place.
    pub frame_step: usize,
    /// Most negatives in a mining pool between rounds.
    pub max_negatives: usize,
    /// Take a window again while it scores above 0 (default: once).
    pub remine_false_positives: bool,
    /// Adapt the generic model (biased regularisation toward its weights) instead of
    /// re-solving from scratch with it as a warm start.
    pub adapt: bool,
    /// Hold out every other frame of each place, measure the place model against the generic
    /// model there, and record which one the place uses (`HeldOut` in the bank).
    pub hold_out: bool,
}

impl Default for PlaceTraining {
    fn default() -> Self {
        PlaceTraining {
            map_positives: false,
            positives_route: None,
            jitter: 0,
            seed_negatives: None,
            mine_seed_images: false,
            seed_windows: 10,
            seed_frame_step: 1,
            c: 100.0,
            per_image: 25,
            mine_min_height: None,
            frame_step: 1,
            max_negatives: 30_000,
            remine_false_positives: false,
            adapt: false,
            hold_out: false,
        }
    }
}

/// Part of a lap: the map frames whose position in the lap is `index` modulo `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Shard {
    /// Which positions: `index` modulo `count`.
    pub index: usize,
    /// Into how many shards the lap is cut.
    pub count: usize,
}

impl Shard {
    /// The whole lap.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Shard `index` of `count`; an error unless `index < count`.
    pub fn new(index: usize, count: usize) -> Result<Shard, String> {
        if count == 0 || index >= count {
            return Err(format!("{index}/{count}: need 0 <= i < k"));
        }
        Ok(Shard { index, count })
    }

    /// Whether the map frame at `position` in the lap is in this shard.
    pub fn contains(&self, position: usize) -> bool {
        position % self.count == self.index
    }
}

impl Default for Shard {
    fn default() -> Self {
        Shard::ALL
    }
}

impl std::fmt::Display for Shard {
    /// `i/k`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// Parses `i/k`.
    fn from_str(s: &str) -> Result<Shard, String> {
        let (i, k) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?} is not i/k"))?;
        let num = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| format!("{s:?}: {x:?} is not a number"))
        };
        Shard::new(num(i)?, num(k)?)
    }
}

/// What a build reports as it goes.
#[derive(Clone, Debug, PartialEq)]
pub enum BuildEvent {
    /// Training starts: `models` place models to build now (the others are done or not in the
    /// shard).
    Started {
        /// Models to build.
        models: usize,
    },
    /// Something the user should know before hours of training.
    Warning(String),
    /// The model of a map frame is written.
    ModelBuilt {
        /// Its map frame.
        frame: u32,
    },
    /// Every model of this build is written.
    Finished,
}

/// What a build did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildOutcome {
    /// The shard built.
    pub shard: Shard,
    /// Place models trained by this build (the others were found done).
    pub built: usize,
    /// Place models written to the bank, when every map frame of the lap has its model (never
    /// with [`BuildPlan::limit`]).
    pub bank: Option<usize>,
}

impl BuildOutcome {
    /// The line `bank build` ends with; `shard_only`: the shard is all the caller wants, no
    /// merge is due.
    pub fn summary(&self, out: &Path, shard_only: bool) -> String {
        match self.bank {
            Some(k) => format!("bank: {k} place models + fallback -> {}", out.display()),
            None if shard_only => format!("bank: shard {} done", self.shard),
            None => format!(
                "bank: shard {} done; run the other shards, then `placectl bank merge`",
                self.shard
            ),
        }
    }
}

/// `<out>.work`: where the models of the bank `out` are written as they are finished.
pub fn work_dir(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".work");
    PathBuf::from(s)
}

/// The model file of map frame `frame` in the work folder `work`.
pub fn model_path(work: &Path, frame: u32) -> PathBuf {
    work.join(format!("frame-{frame}.model"))
}

/// Whether `path` holds a finished place model for `generic`: it reads back as a model file
/// (checksum and length checked) of the generic model's geometry and size.
pub fn finished_model(path: &Path, generic: &ModelFile) -> bool {
    path.is_file()
        && ModelFile::read(path).is_ok_and(|m| {
            m.geometry == generic.geometry && m.weights.len() == generic.weights.len()
        })
}

/// The descriptors places of these kinds need (GIST for GIST, the MI image for MI; none for
/// time), the default parameters otherwise.
pub fn descriptors_for(kinds: &[PlaceKind]) -> DescriptorParams {
    let all = DescriptorParams::default();
    DescriptorParams {
        gist: if kinds.contains(&PlaceKind::Gist) {
            all.gist
        } else {
            None
        },
        mi_size: if kinds.contains(&PlaceKind::Mi) {
            all.mi_size
        } else {
            None
        },
        ..all
    }
}

/// The frames map frame `i`'s place model is trained on: its place (the `n` nearest frames of
/// `map` by `kind`), every `frame_step`-th of them in frame order when `frame_step` > 1.
pub fn training_frames(
    kind: PlaceKind,
    map: &[MapFrame],
    i: usize,
    n: PlaceSize,
    frame_step: usize,
) -> Result<Vec<usize>> {
    let mut p = try_nearest_frames(kind, map, i, n)?;
    if frame_step > 1 {
        p.sort_unstable();
        p = p.into_iter().step_by(frame_step).collect();
    }
    Ok(p)
}

fn open_route(data: &Path, laps: Option<&str>) -> Result<Route> {
    let spec = laps.map(LapSpec::parse).transpose()?;
    Route::open(data, spec.as_ref()).with_context(|| format!("opening {}", data.display()))
}

/// Builds `shard` of the bank `plan` describes, with place models trained as `training` says;
/// writes the bank when every model of the lap is done (and no [`BuildPlan::limit`] is set).
/// `progress` hears what happens (from the build's worker threads too).
pub fn build(
    plan: &BuildPlan,
    training: &PlaceTraining,
    shard: Shard,
    progress: &mut (dyn FnMut(BuildEvent) + Send),
) -> Result<BuildOutcome> {
    let (a, t) = (plan, training);
    let route = open_route(&a.data, a.laps.as_deref())?;
    let lap = route.frames_of_lap(a.lap);
    anyhow::ensure!(!lap.is_empty(), "lap {} has no frames", a.lap);
    let generic = ModelFile::read(&a.generic)
        .with_context(|| format!("reading the generic model {}", a.generic.display()))?;
    let g = generic.geometry.clone();
    let (kind, n) = (a.place, a.size);
    let shard = Shard::new(shard.index, shard.count).map_err(|e| anyhow::anyhow!("--shard {e}"))?;
    let work = a.work_dir();
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    // Descriptors of the lap (GIST on every frame is the expensive part; only when needed).
    let times: Vec<f64> = lap.iter().map(|f| f.t).collect();
    let paths: Vec<PathBuf> = lap.iter().map(|f| f.path.clone()).collect();
    let map = map_frames_from_paths(&times, &paths, &descriptors_for(&[kind]))?;
    // Positives: the people of the mapping lap, cropped with the INRIA framing (and mirrored).
    let mut pp = PyramidParams::for_model(&g);
    pp.lambdas = Some(generic.lambdas);
    let all: Vec<NegImage> = lap
        .par_iter()
        .map(|f| neg_image(&route, f))
        .collect::<Result<_>>()?;
    let crops = crops_of(&all);
    let map_pos = || positive_features_jittered(&all, &crops, &g, &pp, t.jitter, 0);
    // Positives: other crops and another route's people when given, then the mapping lap's
    // own people (alone by default, beside the others with `map_positives`).
    let mut pos = Vec::new();
    if let Some(dir) = &a.positives {
        pos.extend(
            positive_features(&images_in(dir)?, &g, &pp, inria_scale(&g))
                .with_context(|| format!("positives from {}", dir.display()))?,
        );
    }
    if let Some(dir) = &t.positives_route {
        pos.extend(
            route_positives(dir, &g, &pp)
                .with_context(|| format!("positives from the route {}", dir.display()))?,
        );
    }
    if (a.positives.is_none() && t.positives_route.is_none()) || t.map_positives {
        pos.extend(map_pos()?);
    }
    anyhow::ensure!(
        !pos.is_empty(),
        "no positives: the mapping lap has no person tall enough to crop (or --positives is empty)"
    );
    let todo: Vec<usize> = (0..lap.len().min(a.limit.unwrap_or(usize::MAX)))
        .filter(|&i| {
            shard.contains(i) && !finished_model(&model_path(&work, lap[i].frame), &generic)
        })
        .collect();
    progress(BuildEvent::Started { models: todo.len() });
    anyhow::ensure!(
        (0.0..1.0).contains(&a.avoid_iou),
        "--avoid-iou must be in [0, 1), got {}",
        a.avoid_iou
    );
    anyhow::ensure!(t.c > 0.0 && t.c.is_finite(), "--c must be positive");
    let mine_min_height = t.mine_min_height.unwrap_or(g.object_h);
    anyhow::ensure!(
        mine_min_height.is_finite() && mine_min_height > 0.0,
        "--mine-min-height must be positive"
    );
    let params = HnmParams {
        max_rounds: a.rounds,
        min_height: mine_min_height,
        avoid_iou: a.avoid_iou,
        c: t.c,
        per_image: t.per_image,
        seed_windows: t.seed_windows,
        max_negatives: t.max_negatives,
        remine_false_positives: t.remine_false_positives,
        ..HnmParams::default()
    };
    anyhow::ensure!(t.max_negatives >= 1, "--max-negatives must be at least 1");
    anyhow::ensure!(
        t.seed_frame_step >= 1,
        "--seed-frame-step must be at least 1"
    );
    let seed_imgs = seed_images(t)?;
    anyhow::ensure!(
        !t.mine_seed_images || t.seed_negatives.is_some(),
        "--mine-seed-images needs --seed-negatives"
    );
    // The paper's seed negatives: random windows of people-free images (or of a route's
    // frames, its people kept out), shared by every model.
    let seed_negs: Vec<f32> = match &t.seed_negatives {
        Some(dir) if !seed_imgs.is_empty() => {
            random_negatives(&seed_imgs, &g, generic.lambdas, &params)
                .with_context(|| format!("seed negatives from {}", dir.display()))?
        }
        _ => Vec::new(),
    };
    // The people-free images mined beside every place's frames (`mine_seed_images`).
    let extra_imgs: Vec<NegImage> = if t.mine_seed_images {
        seed_imgs
    } else {
        Vec::new()
    };
    let extra_frames: Vec<MiningFrame> = extra_imgs
        .par_iter()
        .map(|img| {
            MiningFrame::new(img, &g, generic.lambdas, params.min_height)
                .context("mining pyramid of a seed image")
        })
        .collect::<Result<_>>()?;
    let warm = (!a.cold).then_some((generic.weights.as_slice(), generic.bias));
    let prior = t
        .adapt
        .then_some((generic.weights.as_slice(), generic.bias));
    anyhow::ensure!(t.frame_step >= 1, "--frame-step must be at least 1");
    let (places, held): (Vec<Vec<usize>>, Vec<Vec<usize>>) = todo
        .iter()
        .map(|&i| {
            if t.hold_out {
                held_out::split(kind, &map, i, n, t.frame_step)
            } else {
                Ok((training_frames(kind, &map, i, n, t.frame_step)?, Vec::new()))
            }
        })
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    let judge = if t.hold_out {
        let union: BTreeSet<usize> = held.iter().flatten().copied().collect();
        let cfg = placed_detector::detect::DetectorConfig {
            min_height: mine_min_height,
            ..Default::default()
        };
        Some(held_out::Judge::new(
            &all,
            &lap,
            &route,
            &generic.to_model()?,
            cfg,
            &union,
        )?)
    } else {
        None
    };
    // A round can mine up to `per_image` negatives per mined image but takes at most half a
    // pool of them (the hardest); past that, HNM needs more rounds to take in a place's hard
    // negatives and may hit the round cap (docs/results/2026-12-synthetic-long-laps.md). Say
    // so before hours of training.
    let largest = places.iter().map(Vec::len).max().unwrap_or(0) + extra_imgs.len();
    if largest * t.per_image > params.round_intake() {
        progress(BuildEvent::Warning(format!(
            "a mining round can add {} negatives ({largest} images x --per-image {}), \
             more than the {} a round takes (half of --max-negatives {}): each round keeps the \
             hardest, so HNM needs more rounds and may hit the round cap; raise --max-negatives \
             or lower --per-image",
            largest * t.per_image,
            t.per_image,
            params.round_intake(),
            t.max_negatives
        )));
    }
    let progress = Mutex::new(progress);
    let write_model = |c: usize, res: HnmResult| -> Result<()> {
        let i = todo[c];
        let mut meta: std::collections::BTreeMap<String, String> =
            std::iter::once(("frame", lap[i].frame.to_string()))
                .chain(res.meta())
                .map(|(k, v)| (k.to_string(), v))
                .collect();
        if let Some(judge) = &judge {
            let model = ModelFile {
                geometry: g.clone(),
                channels: generic.channels,
                lambdas: generic.lambdas,
                weights: res.w.clone(),
                bias: res.bias,
                cascade: Vec::new(),
                meta: Default::default(),
            }
            .to_model()?;
            let h = judge.measure(&model, &held[c])?;
            meta.insert("held_out".into(), h.to_meta());
        }
        let m = ModelFile {
            geometry: g.clone(),
            channels: generic.channels,
            lambdas: generic.lambdas,
            weights: res.w,
            bias: res.bias,
            cascade: Vec::new(),
            meta,
        };
        m.write(&model_path(&work, lap[i].frame))?;
        let mut p = progress.lock().unwrap_or_else(|e| e.into_inner());
        p(BuildEvent::ModelBuilt {
            frame: lap[i].frame,
        });
        Ok(())
    };
    let train = |negatives: Negatives<'_>| {
        let inputs = HnmInputs::new(&pos, negatives, &g, generic.lambdas)
            .seed_negatives(&seed_negs)
            .warm(warm)
            .prior(prior);
        train_hnm(&inputs, &params, &|_| {})
    };
    // Each frame's mining pyramid is computed once and shared by every place model that mines
    // it: models are built in chunks of consecutive map frames (of this shard), with the
    // pyramids of the chunk's places in memory (at most `cache_bytes`; frames the next chunk
    // shares are kept). A place too large for the cache mines with pyramids recomputed as
    // needed. The models do not depend on the chunking (same pyramids either way), so a
    // resumed or sharded build gives the same bytes.
    let cache_bytes = a.cache_bytes;
    let chunk_models = 4 * rayon::current_num_threads();
    let mining_frame = |j: usize| {
        MiningFrame::new(&all[j], &g, generic.lambdas, params.min_height)
            .with_context(|| format!("mining pyramid of frame {}", lap[j].frame))
    };
    let frame_bytes = match places.first() {
        Some(p) => mining_frame(p[0])?.bytes().max(1),
        None => 1,
    };
    let mut cache: HashMap<usize, MiningFrame> = HashMap::new();
    let mut k = 0;
    while k < todo.len() {
        let mut union: BTreeSet<usize> = places[k].iter().copied().collect();
        let mut end = k + 1;
        while end < todo.len() && end - k < chunk_models {
            let grown = union.len() + places[end].iter().filter(|j| !union.contains(j)).count();
            if grown * frame_bytes > cache_bytes {
                break;
            }
            union.extend(places[end].iter().copied());
            end += 1;
        }
        if union.len() * frame_bytes > cache_bytes {
            // One place larger than the cache: let mining recompute its pyramids.
            cache.clear();
            let negs: Vec<NegImage> = places[k]
                .iter()
                .map(|&j| all[j].clone())
                .chain(extra_imgs.iter().cloned())
                .collect();
            write_model(k, train(Negatives::Images(&negs))?)?;
            k = end;
            continue;
        }
        cache.retain(|j, _| union.contains(j));
        let missing: Vec<usize> = union
            .iter()
            .copied()
            .filter(|j| !cache.contains_key(j))
            .collect();
        let fresh: Vec<(usize, MiningFrame)> = missing
            .par_iter()
            .map_init(Pyramid::new, |scratch, &j| {
                let f =
                    MiningFrame::compute(&all[j], &g, generic.lambdas, params.min_height, scratch)
                        .with_context(|| format!("mining pyramid of frame {}", lap[j].frame))?;
                Ok((j, f))
            })
            .collect::<Result<_>>()?;
        cache.extend(fresh);
        (k..end).into_par_iter().try_for_each(|c| -> Result<()> {
            let frames: Vec<&MiningFrame> = places[c]
                .iter()
                .map(|j| &cache[j])
                .chain(extra_frames.iter())
                .collect();
            write_model(c, train(Negatives::Frames(&frames))?)
        })?;
        k = end;
    }
    drop(cache);
    (progress.lock().unwrap_or_else(|e| e.into_inner()))(BuildEvent::Finished);
    let mut outcome = BuildOutcome {
        shard,
        built: todo.len(),
        bank: None,
    };
    if a.limit.is_none() {
        outcome.bank = write_bank_from(&work, &lap, &generic, &a.place_name(), &a.out)?;
    }
    Ok(outcome)
}

/// The seed negative images of `t`: people-free images (every `seed_frame_step`-th), or the
/// frames of a route (a folder with `gt.csv`) with their people avoided; none without
/// `seed_negatives`.
fn seed_images(t: &PlaceTraining) -> Result<Vec<NegImage>> {
    Ok(match &t.seed_negatives {
        Some(dir) if dir.join("gt.csv").is_file() => {
            let route = Route::open(dir, None)
                .with_context(|| format!("--seed-negatives route {}", dir.display()))?;
            route
                .frames
                .par_iter()
                .step_by(t.seed_frame_step)
                .map(|f| neg_image(&route, f))
                .collect::<Result<_>>()?
        }
        Some(dir) => images_in(dir)?
            .iter()
            .step_by(t.seed_frame_step)
            .map(|p| {
                Ok(NegImage {
                    image: RgbImage::open(p)?,
                    avoid: Vec::new(),
                })
            })
            .collect::<Result<_>>()?,
        None => Vec::new(),
    })
}

/// Writes the bank `out` (place definition `place`, the generic model as the fallback) from
/// the models of `frames` in the work folder `work`, in that order, if every one is there;
/// returns how many, or `None` (nothing written) when some model is missing.
pub fn write_bank_from(
    work: &Path,
    frames: &[&RouteFrame],
    generic: &ModelFile,
    place: &str,
    out: &Path,
) -> Result<Option<usize>> {
    let mut places = Vec::with_capacity(frames.len());
    for f in frames {
        let p = model_path(work, f.frame);
        if !p.is_file() {
            return Ok(None);
        }
        let m = ModelFile::read(&p).with_context(|| format!("reading {}", p.display()))?;
        anyhow::ensure!(
            m.geometry == generic.geometry && m.weights.len() == generic.weights.len(),
            "{} does not match the generic model's geometry",
            p.display()
        );
        let entry = PlaceEntry {
            frame: f.frame,
            lap: f.lap,
            t: f.t,
            pose: f.pose,
            appearance: Vec::new(),
            bias: m.bias,
            summary: TrainingSummary::from_meta(&m.meta),
            crc: 0,
        };
        places.push((entry, m.weights));
    }
    let meta = BankMeta::of_generic(generic, place);
    write_bank(out, meta, &generic.weights, &places)?;
    Ok(Some(places.len()))
}

/// What [`merge`] merges: the shards' work folders of one lap, into one bank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MergePlan {
    /// The route recording the shards were built from.
    pub data: PathBuf,
    /// Lap spec for recordings without `route.csv`.
    pub laps: Option<String>,
    /// The mapping lap.
    pub lap: u32,
    /// The generic model the shards used.
    pub generic: PathBuf,
    /// Place definition name stored in the bank, e.g. `time-n10`.
    pub place: String,
    /// Work folders of the shards (besides the output's own `.work` folder).
    pub from: Vec<PathBuf>,
    /// The bank written.
    pub out: PathBuf,
}

/// Collects the shards' models into the output's work folder and writes the bank; returns how
/// many place models it holds. An error when a map frame of the lap has no model.
pub fn merge(plan: &MergePlan) -> Result<usize> {
    let route = open_route(&plan.data, plan.laps.as_deref())?;
    let generic = ModelFile::read(&plan.generic)
        .with_context(|| format!("reading the generic model {}", plan.generic.display()))?;
    let work = work_dir(&plan.out);
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    for dir in &plan.from {
        for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
            let p = e?.path();
            if p.extension().is_some_and(|x| x == "model") {
                let Some(name) = p.file_name() else { continue };
                let dst = work.join(name);
                if dst != p {
                    std::fs::copy(&p, &dst).with_context(|| format!("copying {}", p.display()))?;
                }
            }
        }
    }
    let lap = route.frames_of_lap(plan.lap);
    match write_bank_from(&work, &lap, &generic, &plan.place, &plan.out)? {
        Some(k) => Ok(k),
        None => bail!(
            "some map frames of lap {} have no model yet in {}",
            plan.lap,
            work.display()
        ),
    }
}

mod held_out;
#[cfg(test)]
mod tests;
