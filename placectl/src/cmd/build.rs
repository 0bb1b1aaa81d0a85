//! `placectl bank build` and `bank merge`: one model per map frame of a lap, fitted by hard
//! negative mining to the frame's place (its N nearest frames of the lap), warm-started from the
//! generic model, which is also stored as the bank's fallback.
//!
//! Work is resumable and shardable: every finished model is written atomically to the work
//! folder (`<out>.work/frame-<n>.model`) and skipped when the build is run again; `--shard i/k`
//! builds only the map frames whose position in the lap is `i` modulo `k`, so k machines can
//! share a lap; `bank merge` (or a build that finds every model present) writes the bank.
//!
//! Speed: the positives are cropped once per build and shared by every model; each lap frame's
//! mining pyramid is computed once and shared by all the places that contain it (models are
//! built in chunks of consecutive map frames, the chunk's pyramids in memory, at most
//! `PLACED_BANK_CACHE_MB`, default 2048 MiB); mining rounds score those pyramids, never
//! recompute them. Memory: the lap's images, the positives, and the pyramid cache.

use crate::cmd::train::{NegImageList, positive_features_jittered};
use anyhow::{Context, Result, bail};
use clap::Args;
use placed_dataset::{LapSpec, Route, RouteFrame};
use placed_detector::image::RgbImage;
use placed_detector::params::PyramidParams;
use placed_detector::pyramid::Pyramid;
use placed_model_bank::ModelFile;
use placed_model_bank::bank::{BankMeta, PlaceEntry, Pose, TrainingSummary, write_bank};
use placed_trainer::hnm::{
    HnmParams, HnmResult, MiningFrame, NegImage, random_negatives, train_hnm_frames_seeded,
    train_hnm_seeded,
};
use placed_trainer::places::{
    DescriptorParams, MapFrame, PlaceKind, PlaceSize, map_frames_from_paths, try_nearest_frames,
};
use rayon::prelude::*;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// Arguments of `placectl bank build`.
#[derive(Args, Debug)]
pub struct BuildArgs {
    /// The route recording.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv, e.g. `1-397,398-795`.
    #[arg(long)]
    pub laps: Option<LapSpec>,
    /// The mapping lap whose frames get models.
    #[arg(long, value_name = "L", default_value_t = 1)]
    pub lap: u32,
    /// Place size: frames per place, or `lap`.
    #[arg(long, default_value = "10")]
    pub n: String,
    /// Place definition: time, gist or mi.
    #[arg(long, default_value = "time")]
    pub place: String,
    /// The generic model: every place model's warm start, the fallback.
    #[arg(long, value_name = "MODEL")]
    pub generic: PathBuf,
    /// Most mining rounds per place model.
    #[arg(long, value_name = "R", default_value_t = 20)]
    pub rounds: usize,
    /// No negative overlaps a person by more IoU than this.
    #[arg(long, value_name = "IOU", default_value_t = 0.1)]
    pub avoid_iou: f32,
    /// INRIA-style positive crops (default: the map lap's people).
    #[arg(long, value_name = "DIR")]
    pub positives: Option<PathBuf>,
    /// Build only the map frames at positions `i` modulo `k` (`i/k`).
    #[arg(long, value_name = "I/K")]
    pub shard: Option<String>,
    /// Output bank (written once every model of the lap is built).
    #[arg(long, value_name = "BANK")]
    pub out: PathBuf,
    /// Build only the first K map frames of the lap (benchmarks; no bank is written).
    #[arg(long, hide = true)]
    pub limit: Option<usize>,
    /// Start each place model cold instead of from the generic model (benchmarks).
    #[arg(long, hide = true)]
    pub cold: bool,
    /// The shard is all the caller wants (the experiment's `--stride`): no bank merge is due.
    #[arg(long, hide = true)]
    pub shard_only: bool,
}

/// How place models are trained beyond [`BuildArgs`] (`bank build` flags; the defaults are
/// the builder's historical behaviour: the mapping lap's people as positives, seed negatives
/// from the place's frames only, C = 100).
#[derive(Args, Debug, Clone)]
pub struct PlaceTraining {
    /// Add the map lap's people to `--positives`/`--positives-route`.
    #[arg(long)]
    pub map_positives: bool,
    /// Positives: the people of another route recording (default: none).
    #[arg(long, value_name = "DIR")]
    pub positives_route: Option<PathBuf>,
    /// Shifted, scaled copies per map-lap positive.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub jitter: usize,
    /// People-free images or a route: seed negatives (default: none).
    #[arg(long, value_name = "DIR")]
    pub seed_negatives: Option<PathBuf>,
    /// Take every K-th `--seed-negatives` image or frame.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub seed_frame_step: usize,
    /// With `--seed-negatives`: mine those images too, every round.
    #[arg(long)]
    pub mine_seed_images: bool,
    /// Random seed windows per place frame and seed image.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub seed_windows: usize,
    /// SVM cost of the place models (class-balanced).
    #[arg(long, default_value_t = 100.0)]
    pub c: f64,
    /// Most hard negatives per frame per round.
    #[arg(long, value_name = "N", default_value_t = 25)]
    pub per_image: usize,
    /// Smallest person height mined for, px (default: the model's).
    #[arg(long, value_name = "PX")]
    pub mine_min_height: Option<f64>,
    /// Mine only every K-th frame of each place.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub frame_step: usize,
    /// Most negatives in a mining pool between rounds.
    #[arg(long, value_name = "N", default_value_t = 30_000)]
    pub max_negatives: usize,
    /// Take a window again while it scores above 0 (default: once).
    #[arg(long)]
    pub remine_false_positives: bool,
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
        }
    }
}

/// `bank build`'s command line: [`BuildArgs`] and [`PlaceTraining`].
#[derive(Args, Debug)]
pub struct BuildCli {
    /// The bank and its places.
    #[command(flatten)]
    pub base: BuildArgs,
    /// How each place model is trained.
    #[command(flatten)]
    pub training: PlaceTraining,
}

fn work_dir(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".work");
    PathBuf::from(s)
}

/// The descriptors places of these kinds need (GIST for GIST, the MI image for MI; none for
/// time), the default parameters otherwise.
pub(crate) fn descriptors_for(kinds: &[PlaceKind]) -> DescriptorParams {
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
pub(crate) fn training_frames(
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

fn parse_shard(s: Option<&str>) -> Result<(usize, usize)> {
    let Some(s) = s else { return Ok((0, 1)) };
    let (i, k) = s
        .split_once('/')
        .with_context(|| format!("--shard {s:?} is not i/k"))?;
    let (i, k): (usize, usize) = (i.trim().parse()?, k.trim().parse()?);
    anyhow::ensure!(k > 0 && i < k, "--shard {s}: need 0 <= i < k");
    Ok((i, k))
}

/// The people of every frame of the route at `dir` (boxes >= 60 px, not ignore regions), as
/// positive features in the INRIA framing with their mirror images.
fn route_positives(
    dir: &Path,
    g: &placed_detector::params::ModelGeometry,
    pp: &PyramidParams,
) -> Result<Vec<f32>> {
    let route = Route::open(dir, None)?;
    let images: Vec<NegImage> = route
        .frames
        .par_iter()
        .map(|f| neg_image(&route, f))
        .collect::<Result<_>>()?;
    let crops: NegImageList = route
        .frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            (
                k,
                route
                    .boxes(f.frame)
                    .iter()
                    .filter(|b| !b.ignore && b.h >= 60.0)
                    .map(|b| [b.x, b.y, b.w, b.h])
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, b)| !b.is_empty())
        .collect();
    anyhow::ensure!(!crops.is_empty(), "no person of 60 px or more in any frame");
    positive_features_jittered(&images, &crops, g, pp, 0, 0)
}

fn neg_image(route: &Route, f: &RouteFrame) -> Result<NegImage> {
    let image = RgbImage::open(&f.path)?;
    let avoid = route
        .boxes(f.frame)
        .iter()
        .map(|b| [b.x as f32, b.y as f32, b.w as f32, b.h as f32])
        .collect();
    Ok(NegImage { image, avoid })
}

/// Builds (this shard of) a bank; writes the bank when the whole lap is done.
pub fn build(a: &BuildArgs) -> Result<()> {
    build_with(a, &PlaceTraining::default())
}

/// [`build`] with place models trained as `t` says.
pub fn build_with(a: &BuildArgs, t: &PlaceTraining) -> Result<()> {
    let route = Route::open(&a.data, a.laps.as_ref())
        .with_context(|| format!("opening {}", a.data.display()))?;
    let lap = route.frames_of_lap(a.lap);
    anyhow::ensure!(!lap.is_empty(), "lap {} has no frames", a.lap);
    let generic = ModelFile::read(&a.generic)
        .with_context(|| format!("reading the generic model {}", a.generic.display()))?;
    let g = generic.geometry.clone();
    let kind = match a.place.as_str() {
        "time" => PlaceKind::Time,
        "gist" => PlaceKind::Gist,
        "mi" => PlaceKind::Mi,
        other => bail!("unknown --place {other:?} (time, gist, mi)"),
    };
    let n = match a.n.as_str() {
        "lap" => PlaceSize::Lap,
        s => PlaceSize::N(
            s.parse()
                .with_context(|| format!("--n {s:?} is not a number or `lap`"))?,
        ),
    };
    let (shard, shards) = parse_shard(a.shard.as_deref())?;
    let work = work_dir(&a.out);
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
    let crops: NegImageList = all
        .iter()
        .enumerate()
        .map(|(k, n)| {
            (
                k,
                n.avoid
                    .iter()
                    .filter(|b| b[3] >= 60.0)
                    .map(|b| [b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64])
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, b)| !b.is_empty())
        .collect();
    let map_pos = || positive_features_jittered(&all, &crops, &g, &pp, t.jitter, 0);
    // Positives: other crops and another route's people when given, then the mapping lap's
    // own people (alone by default, beside the others with `--map-positives`).
    let mut pos = Vec::new();
    if let Some(dir) = &a.positives {
        pos.extend(
            crate::cmd::train::positive_features(
                &crate::cmd::train::images_in(dir)?,
                &g,
                &pp,
                g.object_h / placed_detector::params::ModelGeometry::inria().object_h,
            )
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
    let d = generic.weights.len();
    anyhow::ensure!(
        !pos.is_empty(),
        "no positives: the mapping lap has no person tall enough to crop (or --positives is empty)"
    );
    let todo: Vec<usize> = (0..lap.len().min(a.limit.unwrap_or(usize::MAX)))
        .filter(|i| {
            i % shards == shard
                && !work
                    .join(format!("frame-{}.model", lap[*i].frame))
                    .is_file()
        })
        .collect();
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} {bar:30} {pos}/{len} models, {per_sec}, eta {eta}",
        )
        .unwrap(),
    );
    bar.set_prefix("bank");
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
    // The paper's seed negatives: random windows of people-free images (or of a route's
    // frames, its people kept out), shared by every model.
    let seed_imgs: Vec<NegImage> = match &t.seed_negatives {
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
        Some(dir) => crate::cmd::train::images_in(dir)?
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
    };
    anyhow::ensure!(
        !t.mine_seed_images || t.seed_negatives.is_some(),
        "--mine-seed-images needs --seed-negatives"
    );
    let seed_negs: Vec<f32> = if seed_imgs.is_empty() {
        Vec::new()
    } else {
        random_negatives(&seed_imgs, &g, generic.lambdas, &params).with_context(|| {
            format!(
                "seed negatives from {}",
                t.seed_negatives.as_ref().unwrap().display()
            )
        })?
    };
    // The people-free images mined beside every place's frames (`--mine-seed-images`).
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
    anyhow::ensure!(t.frame_step >= 1, "--frame-step must be at least 1");
    let places: Vec<Vec<usize>> = todo
        .iter()
        .map(|&i| training_frames(kind, &map, i, n, t.frame_step))
        .collect::<Result<_>>()?;
    // A round can mine up to `per_image` negatives per mined image but takes at most half a
    // pool of them (the hardest); past that, HNM needs more rounds to take in a place's hard
    // negatives and may hit the round cap (docs/results/2026-12-synthetic-long-laps.md). Say
    // so before hours of training.
    let largest = places.iter().map(Vec::len).max().unwrap_or(0) + extra_imgs.len();
    if largest * t.per_image > params.round_intake() {
        eprintln!(
            "bank: warning: a mining round can add {} negatives ({largest} images x --per-image {}), \
             more than the {} a round takes (half of --max-negatives {}): each round keeps the \
             hardest, so HNM needs more rounds and may hit the round cap; raise --max-negatives \
             or lower --per-image",
            largest * t.per_image,
            t.per_image,
            params.round_intake(),
            t.max_negatives
        );
    }
    let write_model = |i: usize, res: HnmResult| -> Result<()> {
        let meta = std::iter::once(("frame", lap[i].frame.to_string()))
            .chain(res.meta())
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        let m = ModelFile {
            geometry: g.clone(),
            channels: generic.channels,
            lambdas: generic.lambdas,
            weights: res.w,
            bias: res.bias,
            cascade: Vec::new(),
            meta,
        };
        m.write(&work.join(format!("frame-{}.model", lap[i].frame)))?;
        bar.inc(1);
        Ok(())
    };
    // Each frame's mining pyramid is computed once and shared by every place model that mines
    // it: models are built in chunks of consecutive map frames (of this shard), with the
    // pyramids of the chunk's places in memory (at most `cache_bytes`; frames the next chunk
    // shares are kept). A place too large for the cache mines with pyramids recomputed as
    // needed. The models do not depend on the chunking (same pyramids either way), so a
    // resumed or sharded build gives the same bytes.
    let cache_bytes = std::env::var("PLACED_BANK_CACHE_MB")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .map_or(2 << 30, |mb| mb << 20);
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
            let i = todo[k];
            let negs: Vec<NegImage> = places[k]
                .iter()
                .map(|&j| all[j].clone())
                .chain(extra_imgs.iter().cloned())
                .collect();
            let res = train_hnm_seeded(
                &pos,
                d,
                &seed_negs,
                &negs,
                &g,
                generic.lambdas,
                &params,
                warm,
                &|_| {},
            )?;
            write_model(i, res)?;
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
            let res = train_hnm_frames_seeded(
                &pos,
                d,
                &seed_negs,
                &frames,
                &g,
                generic.lambdas,
                &params,
                warm,
                &|_| {},
            )?;
            write_model(todo[c], res)
        })?;
        k = end;
    }
    drop(cache);
    bar.finish_and_clear();
    if a.limit.is_some() {
        return Ok(());
    }
    let place_name = format!("{}-n{}", a.place, a.n);
    match merge_lap(&route, a.lap, &work, &generic, &place_name, &a.out)? {
        Some(k) => eprintln!("bank: {k} place models + fallback -> {}", a.out.display()),
        None if a.shard_only => eprintln!("bank: shard {shard}/{shards} done"),
        None => eprintln!(
            "bank: shard {shard}/{shards} done; run the other shards, then `placectl bank merge`"
        ),
    }
    Ok(())
}

/// Writes the bank if every map frame of the lap has its model in `work`; returns how many.
fn merge_lap(
    route: &Route,
    lap_no: u32,
    work: &Path,
    generic: &ModelFile,
    place: &str,
    out: &Path,
) -> Result<Option<usize>> {
    let lap = route.frames_of_lap(lap_no);
    let mut places = Vec::with_capacity(lap.len());
    for f in &lap {
        let p = work.join(format!("frame-{}.model", f.frame));
        if !p.is_file() {
            return Ok(None);
        }
        let m = ModelFile::read(&p).with_context(|| format!("reading {}", p.display()))?;
        anyhow::ensure!(
            m.geometry == generic.geometry && m.weights.len() == generic.weights.len(),
            "{} does not match the generic model's geometry",
            p.display()
        );
        let summary = TrainingSummary::from_meta(&m.meta);
        let entry = PlaceEntry {
            frame: f.frame,
            lap: f.lap,
            t: f.t,
            pose: f.pose.map(|p| Pose {
                x: p.x,
                y: p.y,
                yaw: p.yaw,
            }),
            appearance: Vec::new(),
            bias: m.bias,
            summary,
            crc: 0,
        };
        places.push((entry, m.weights));
    }
    let meta = BankMeta::of_generic(generic, place);
    write_bank(out, meta, &generic.weights, &places)?;
    Ok(Some(places.len()))
}

/// Arguments of `placectl bank merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The route recording the shards were built from.
    #[arg(long)]
    pub data: PathBuf,
    /// Lap spec for recordings without route.csv.
    #[arg(long)]
    pub laps: Option<LapSpec>,
    /// The mapping lap.
    #[arg(long, default_value_t = 1)]
    pub lap: u32,
    /// The generic model the shards used.
    #[arg(long)]
    pub generic: PathBuf,
    /// Place definition name stored in the bank, e.g. `time-n10`.
    #[arg(long, default_value = "unknown")]
    pub place: String,
    /// Work folders of the shards (default: the output's `.work` folder).
    #[arg(long = "from")]
    pub from: Vec<PathBuf>,
    /// Output bank.
    #[arg(long)]
    pub out: PathBuf,
}

/// Collects shard work folders into the output's work folder and writes the bank.
pub fn merge(a: &MergeArgs) -> Result<()> {
    let route = Route::open(&a.data, a.laps.as_ref())?;
    let generic = ModelFile::read(&a.generic)?;
    let work = work_dir(&a.out);
    std::fs::create_dir_all(&work)?;
    for dir in &a.from {
        for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
            let p = e?.path();
            if p.extension().is_some_and(|x| x == "model") {
                let dst = work.join(p.file_name().unwrap());
                if dst != p {
                    std::fs::copy(&p, &dst).with_context(|| format!("copying {}", p.display()))?;
                }
            }
        }
    }
    match merge_lap(&route, a.lap, &work, &generic, &a.place, &a.out)? {
        Some(k) => {
            eprintln!("bank: {k} place models + fallback -> {}", a.out.display());
            Ok(())
        }
        None => bail!(
            "some map frames of lap {} have no model yet in {}",
            a.lap,
            work.display()
        ),
    }
}
