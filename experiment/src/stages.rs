//! The stages of a run besides the banks ([`crate::banks`]): the route, the generic model,
//! localisation, detection, evaluation and the figures.

use crate::Event;
use crate::banks::Banks;
use crate::files::{eval_files, write_curve, write_dets, write_gt_subset};
use crate::plan::{ExperimentPlan, Localise};
use crate::report::{Evaluated, Kind};
use anyhow::{Context, Result};
use placed_dataset::{LapSpec, Route, RouteFrame};
use placed_detector::detect::{DetectorConfig, detection_pyramid, score_pyramid};
use placed_detector::image::RgbImage;
use placed_detector::nms::Detection;
use placed_detector::pyramid::Pyramid;
use placed_eval::plot::{Figure, PlotCurve};
use placed_eval::{FrameRange, GtBox, Object};
use placed_model_bank::ModelFile;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The route of a run: its two laps, which are mapped, its ground truth and decoys.
pub struct RouteSet {
    /// The recording.
    pub route: Route,
    /// Its two laps.
    pub laps: Vec<u32>,
    /// The laps models are built on.
    pub map_laps: Vec<u32>,
    /// The ground truth file.
    pub gt_path: PathBuf,
    /// Its boxes.
    pub gt: Vec<GtBox>,
    /// The route's decoys (`decoys.csv`), if any.
    pub decoys: Vec<Object>,
}

impl RouteSet {
    /// Opens `plan`'s route: exactly two laps, the mapping laps among them.
    pub fn open(plan: &ExperimentPlan) -> Result<RouteSet> {
        let lapspec = plan.laps.as_deref().map(LapSpec::parse).transpose()?;
        let route = Route::open(&plan.data, lapspec.as_ref())
            .with_context(|| format!("opening {}", plan.data.display()))?;
        let laps = route.laps();
        anyhow::ensure!(
            laps.len() == 2,
            "the experiment needs a route with exactly two laps (found {:?})",
            laps
        );
        let map_laps = match &plan.map_laps {
            None => laps.clone(),
            Some(v) => {
                for l in v {
                    anyhow::ensure!(laps.contains(l), "--map-laps: no lap {l}");
                }
                v.clone()
            }
        };
        let gt_path = plan.data.join("gt.csv");
        let gt = placed_eval::read_gt(&gt_path).context("reading the ground truth")?;
        let decoys = crate::files::read_decoys(&plan.data)?;
        Ok(RouteSet {
            route,
            laps,
            map_laps,
            gt_path,
            gt,
            decoys,
        })
    }

    /// The frames of every lap.
    pub fn lap_frames(&self) -> HashMap<u32, Vec<&RouteFrame>> {
        self.laps
            .iter()
            .map(|&l| (l, self.route.frames_of_lap(l)))
            .collect()
    }

    /// The lap tested with models of map lap `l`: the other one.
    pub fn other(&self, l: u32) -> u32 {
        if l == self.laps[0] {
            self.laps[1]
        } else {
            self.laps[0]
        }
    }
}

/// Stage 1: the generic model: `plan.generic`, or the demo's (trained on a synthetic world,
/// [`crate::world`]) cached in `out/generic/` with the recipe it was trained with (a cache
/// of another recipe, or without one, is trained again). Returns its path.
pub fn generic_model(
    plan: &ExperimentPlan,
    progress: &mut (dyn FnMut(Event) + Send),
) -> Result<PathBuf> {
    if let Some(p) = &plan.generic {
        return Ok(p.clone());
    }
    let dir = plan.out.join("generic");
    let p = dir.join("generic.model");
    let recipe = plan.world.recipe();
    let recipe_path = dir.join("recipe.txt");
    let cached = p.is_file() && std::fs::read_to_string(&recipe_path).is_ok_and(|r| r == recipe);
    if !cached {
        progress(Event::Note(format!(
            "experiment: training the demo's generic model ({}) -> {}",
            recipe.trim_end(),
            p.display()
        )));
        crate::world::train_and_evaluate(&dir, &plan.world, &mut |m| progress(Event::Note(m)))?;
        // Only the model is needed: drop the rendered routes.
        for d in ["route", "training-world"] {
            let _ = std::fs::remove_dir_all(dir.join(d));
        }
        placed_model_bank::atomic::write_atomic(&recipe_path, recipe.as_bytes())
            .with_context(|| format!("writing {}", recipe_path.display()))?;
    }
    Ok(p)
}

/// Stage 3: which built map frame each test frame localises to.
pub struct Localisation {
    /// The way used (never [`Localise::Auto`]).
    pub method: Localise,
    /// (map lap, test frame) -> index into the map lap's built positions.
    pub of: HashMap<(u32, u32), usize>,
    /// With poses: each test frame's distance to its map frame, m.
    pub pose_distances: Vec<f64>,
}

/// Localises every test frame to the nearest *built* map frame (positions 0, stride,
/// 2 stride, ... of its map lap) as `plan.localise` says.
pub fn localise(
    plan: &ExperimentPlan,
    rs: &RouteSet,
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    pool: &rayon::ThreadPool,
) -> Result<Localisation> {
    let all_pose = rs.route.frames.iter().all(|f| f.pose.is_some());
    let method = plan.localise.resolve(all_pose)?;
    let gists: HashMap<u32, Vec<f32>> = if method == Localise::Gist {
        let need: Vec<&RouteFrame> = rs.route.frames.iter().collect();
        let times: Vec<f64> = need.iter().map(|f| f.t).collect();
        let paths: Vec<PathBuf> = need.iter().map(|f| f.path.clone()).collect();
        let dp = placed_trainer::places::DescriptorParams {
            mi_size: None,
            ..Default::default()
        };
        let mf =
            pool.install(|| placed_trainer::places::map_frames_from_paths(&times, &paths, &dp))?;
        need.iter()
            .zip(mf)
            .map(|(f, m)| (f.frame, m.gist.unwrap_or_default()))
            .collect()
    } else {
        HashMap::new()
    };
    let mut of = HashMap::new();
    let mut pose_distances = Vec::new();
    for &ml in &rs.map_laps {
        let map = &lap_frames[&ml];
        let built: Vec<usize> = (0..map.len()).step_by(plan.stride).collect();
        let test = &lap_frames[&rs.other(ml)];
        let rel = |v: &[&RouteFrame], i: usize| {
            if v.len() < 2 {
                0.0
            } else {
                (v[i].t - v[0].t) / (v[v.len() - 1].t - v[0].t).max(1e-12)
            }
        };
        for (ti, tf) in test.iter().enumerate() {
            let best = (0..built.len())
                .map(|k| {
                    let mf = map[built[k]];
                    let d = match method {
                        Localise::Pose => match (tf.pose, mf.pose) {
                            (Some(a), Some(b)) => a.dist(&b),
                            _ => f64::INFINITY,
                        },
                        Localise::Gist => l2(&gists[&tf.frame], &gists[&mf.frame]),
                        _ => (rel(test, ti) - rel(map, built[k])).abs(),
                    };
                    (k, d)
                })
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
                .context("no built map frame")?;
            if method == Localise::Pose {
                pose_distances.push(best.1);
            }
            of.insert((ml, tf.frame), best.0);
        }
    }
    Ok(Localisation {
        method,
        of,
        pose_distances,
    })
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = f64::from(*x) - f64::from(*y);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// One detection file the experiment writes.
pub struct Output {
    /// Its name (`time-n10-lap2`).
    pub name: String,
    /// The lap it scores.
    pub lap: u32,
    /// What it is.
    pub kind: Kind,
    /// Its place definition.
    pub place: Option<String>,
    /// Its place size.
    pub size: Option<String>,
    /// Detections by frame.
    pub rows: BTreeMap<u32, Vec<Detection>>,
}

/// Stage 4: the outputs and, per frame, which model scores it for which output.
pub struct Jobs {
    /// The detection files.
    pub outputs: Vec<Output>,
    /// Frame -> (output, model).
    pub per_frame: HashMap<u32, Vec<(usize, usize)>>,
}

/// Every output of `plan`: per mapping lap, the generic model on the test lap and on the
/// capacity frames, and per size and place definition the place models on the test lap and
/// each built map frame with its own model.
pub fn jobs(
    plan: &ExperimentPlan,
    rs: &RouteSet,
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    banks: &Banks,
    loc: &Localisation,
) -> Jobs {
    let mut outputs: Vec<Output> = Vec::new();
    let mut per_frame: HashMap<u32, Vec<(usize, usize)>> = HashMap::new();
    let mut new_out = |name: String, lap: u32, kind: Kind, place: Option<String>, size| {
        outputs.push(Output {
            name,
            lap,
            kind,
            place,
            size,
            rows: BTreeMap::new(),
        });
        outputs.len() - 1
    };
    for &ml in &rs.map_laps {
        let tl = rs.other(ml);
        let o = new_out(format!("generic-lap{tl}"), tl, Kind::Generic, None, None);
        for f in &lap_frames[&tl] {
            per_frame.entry(f.frame).or_default().push((o, 0));
        }
        // The generic model on the frames the capacity runs score: their reference.
        let o = new_out(
            format!("generic-capacity-lap{ml}"),
            ml,
            Kind::GenericCapacity,
            None,
            None,
        );
        for pos in (0..lap_frames[&ml].len()).step_by(plan.stride) {
            let f = lap_frames[&ml][pos];
            per_frame.entry(f.frame).or_default().push((o, 0));
        }
        for size in &plan.sizes {
            for &place in &plan.places {
                let b = &banks.banks[banks.bank_of[&(place, size.label.clone(), ml)]];
                let (p, n) = (Some(place.to_string()), Some(size.label.clone()));
                let o = new_out(
                    format!("{place}-n{}-lap{tl}", size.label),
                    tl,
                    Kind::Place,
                    p.clone(),
                    n.clone(),
                );
                for f in &lap_frames[&tl] {
                    let k = loc.of[&(ml, f.frame)];
                    per_frame.entry(f.frame).or_default().push((o, b.models[k]));
                }
                let o = new_out(
                    format!("capacity-{place}-n{}-lap{ml}", size.label),
                    ml,
                    Kind::Capacity,
                    p,
                    n,
                );
                for (k, &pos) in b.positions.iter().enumerate() {
                    let f = lap_frames[&ml][pos];
                    per_frame.entry(f.frame).or_default().push((o, b.models[k]));
                }
            }
        }
    }
    Jobs { outputs, per_frame }
}

/// What the detection pass did.
pub struct Detected {
    /// Frames read (one pyramid each).
    pub frames: usize,
    /// Models scored on a pyramid.
    pub scorings: usize,
}

/// Stage 5: one pass over the frames in parallel: one pyramid per frame, scored by every
/// model that needs it ([`score_pyramid`]); the boxes go into `jobs`' outputs.
pub fn detect(
    plan: &ExperimentPlan,
    rs: &RouteSet,
    generic: &ModelFile,
    banks: &Banks,
    jobs: &mut Jobs,
    pool: &rayon::ThreadPool,
    progress: &mut (dyn FnMut(Event) + Send),
) -> Result<Detected> {
    let cfg = DetectorConfig {
        min_height: plan.min_height,
        ..DetectorConfig::default()
    };
    let pp = detection_pyramid(&generic.geometry, generic.lambdas, plan.min_height);
    let mut frames: Vec<u32> = jobs.per_frame.keys().copied().collect();
    frames.sort_unstable();
    let scorings: usize = frames
        .iter()
        .map(|f| {
            let mut m: Vec<usize> = jobs.per_frame[f].iter().map(|j| j.1).collect();
            m.sort_unstable();
            m.dedup();
            m.len()
        })
        .sum();
    progress(Event::DetectStarted {
        frames: frames.len(),
    });
    let progress = Mutex::new(progress);
    let per_frame = &jobs.per_frame;
    type FrameResult = (u32, Vec<(usize, Vec<Detection>)>);
    let results: Vec<Result<FrameResult>> = pool.install(|| {
        frames
            .par_iter()
            .map_init(
                || (Pyramid::new(), Vec::new(), Vec::new(), Vec::new()),
                |(pyr, scores, keep, buf), &fr| {
                    let f = rs.route.frame(fr).context("frame vanished")?;
                    let img = RgbImage::open(&f.path)
                        .with_context(|| format!("reading {}", f.path.display()))?;
                    pyr.compute(&img.view(), &pp)
                        .with_context(|| format!("pyramid of {}", f.path.display()))?;
                    let mut by_model: HashMap<usize, Vec<Detection>> = HashMap::new();
                    let mut res = Vec::new();
                    for &(o, m) in &per_frame[&fr] {
                        if let std::collections::hash_map::Entry::Vacant(e) = by_model.entry(m) {
                            score_pyramid(pyr, &pp, &banks.models[m], &cfg, scores, keep, buf)?;
                            e.insert(buf.clone());
                        }
                        res.push((o, by_model[&m].clone()));
                    }
                    (progress.lock().unwrap_or_else(|e| e.into_inner()))(Event::FrameDetected);
                    Ok((fr, res))
                },
            )
            .collect()
    });
    let progress = progress.into_inner().unwrap_or_else(|e| e.into_inner());
    progress(Event::DetectFinished);
    for r in results {
        let (fr, res) = r?;
        for (o, d) in res {
            jobs.outputs[o].rows.insert(fr, d);
        }
    }
    Ok(Detected {
        frames: frames.len(),
        scorings,
    })
}

/// Stage 6: writes every output's detections (`dets/`), evaluates it (test laps over their
/// whole frame range, capacity runs against `gt/` files of their frames only), evaluates the
/// baselines on each test lap, and writes every row's curves (`curves/`).
pub fn evaluate(
    plan: &ExperimentPlan,
    rs: &RouteSet,
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    outputs: &[Output],
) -> Result<Vec<Evaluated>> {
    let out = &plan.out;
    let mut evals: Vec<Evaluated> = Vec::new();
    let lap_range = |l: u32| -> Option<FrameRange> {
        let v = &lap_frames[&l];
        let lo = v.iter().map(|f| f.frame).min()?;
        let hi = v.iter().map(|f| f.frame).max()?;
        (hi - lo + 1 == v.len() as u32).then(|| FrameRange::new(lo.into(), hi.into()))?
    };
    for o in outputs {
        let path = out.join("dets").join(format!("{}.csv", o.name));
        let rows: Vec<(u64, Vec<Detection>)> = o
            .rows
            .iter()
            .map(|(f, d)| (u64::from(*f), d.clone()))
            .collect();
        write_dets(&path, &rows)?;
        let scored: Vec<u32> = o.rows.keys().copied().collect();
        let whole_lap = scored.len() == lap_frames[&o.lap].len();
        let (gt_file, range) = match (whole_lap, lap_range(o.lap)) {
            (true, Some(r)) => (rs.gt_path.clone(), Some(r)),
            _ => {
                let p = out.join("gt").join(format!("{}.csv", o.name));
                write_gt_subset(&p, &rs.gt, &scored)?;
                (p, None)
            }
        };
        let r = eval_files(&gt_file, &path, range)?;
        evals.push(Evaluated {
            name: o.name.clone(),
            lap: o.lap,
            kind: o.kind,
            place: o.place.clone(),
            size: o.size.clone(),
            dets: path,
            gt: gt_file,
            frames: range,
            frames_scored: scored.len(),
            result: r,
        });
    }
    for b in &plan.baselines {
        for &ml in &rs.map_laps {
            let tl = rs.other(ml);
            let range = lap_range(tl).context("the test lap's frame numbers are not contiguous")?;
            let r = eval_files(&rs.gt_path, &b.dets, Some(range))?;
            evals.push(Evaluated {
                name: format!("{}-lap{tl}", b.name),
                lap: tl,
                kind: Kind::Baseline,
                place: None,
                size: None,
                dets: b.dets.clone(),
                gt: rs.gt_path.clone(),
                frames: Some(range),
                frames_scored: lap_frames[&tl].len(),
                result: r,
            });
        }
    }
    for e in &evals {
        let stem = out.join("curves").join(&e.name);
        write_curve(&stem.with_extension("pr.csv"), |w| {
            placed_eval::write_pr_csv(w, &e.result.pr)
        })?;
        write_curve(&stem.with_extension("roc.csv"), |w| {
            placed_eval::write_roc_csv(w, &e.result.roc)
        })?;
    }
    Ok(evals)
}

/// The evaluation of `kind` on `lap` for `place` and place size `n`.
fn find<'a>(
    evals: &'a [Evaluated],
    kind: Kind,
    lap: u32,
    place: &str,
    n: &str,
) -> Option<&'a Evaluated> {
    evals.iter().find(|e| {
        e.kind == kind
            && e.lap == lap
            && e.place.as_deref() == Some(place)
            && e.size.as_deref() == Some(n)
    })
}

/// Colours by place size (one hue per N), shaded by place definition.
fn palette(si: usize, pi: usize, n_places: usize) -> [u8; 3] {
    const HUES: [[u8; 3]; 6] = [
        [214, 39, 40],
        [31, 119, 180],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [23, 190, 207],
    ];
    let c = HUES[si % HUES.len()];
    if n_places <= 1 {
        return c;
    }
    let f = 1.0 - 0.35 * pi as f64 / (n_places - 1).max(1) as f64;
    [
        (c[0] as f64 * f) as u8,
        (c[1] as f64 * f) as u8,
        (c[2] as f64 * f) as u8,
    ]
}

/// Stage 7: per test lap, the precision-recall and miss-rate figures of every model (capacity
/// dotted) and one pair per place definition, PNG and SVG, in `plots/`; returns their paths.
pub fn plots(plan: &ExperimentPlan, rs: &RouteSet, evals: &[Evaluated]) -> Result<Vec<PathBuf>> {
    let places = plan.place_names();
    let mut plots = Vec::new();
    for &ml in &rs.map_laps {
        let tl = rs.other(ml);
        let mut groups: Vec<(String, Vec<String>)> = vec![("all".into(), places.clone())];
        if places.len() > 1 {
            groups.extend(places.iter().map(|p| (p.clone(), vec![p.clone()])));
        }
        for (gname, gplaces) in groups {
            let mut pr = Figure::pr(format!("Precision-recall, lap {tl} ({gname})"));
            let mut roc = Figure::roc(format!("Miss rate vs FPPI, lap {tl} ({gname})"));
            let mut add = |e: &Evaluated, color: [u8; 3], dotted: bool| {
                let label = e.label();
                let (mut c1, mut c2) = (
                    PlotCurve::pr(&label, &e.result).with_color(color),
                    PlotCurve::roc(&label, &e.result).with_color(color),
                );
                if dotted {
                    c1 = c1.dotted();
                    c2 = c2.dotted();
                }
                pr.push(c1);
                roc.push(c2);
            };
            let fixed = [[0, 0, 0], [120, 120, 120], [150, 90, 40], [90, 150, 150]];
            for (k, e) in evals
                .iter()
                .filter(|e| e.lap == tl && matches!(e.kind, Kind::Generic | Kind::Baseline))
                .enumerate()
            {
                add(e, fixed[k % fixed.len()], false);
            }
            for (pi, place) in gplaces.iter().enumerate() {
                for (si, size) in plan.sizes.iter().enumerate() {
                    let color = palette(si, pi, gplaces.len());
                    if let Some(e) = find(evals, Kind::Place, tl, place, &size.label) {
                        add(e, color, false);
                    }
                    if let Some(e) = find(evals, Kind::Capacity, ml, place, &size.label) {
                        add(e, color, true);
                    }
                }
            }
            for (fig, kind) in [(&pr, "pr"), (&roc, "roc")] {
                for ext in ["png", "svg"] {
                    let p = plan
                        .out
                        .join("plots")
                        .join(format!("lap{tl}-{gname}-{kind}.{ext}"));
                    fig.save(&p)
                        .with_context(|| format!("writing {}", p.display()))?;
                    plots.push(p);
                }
            }
        }
    }
    Ok(plots)
}

/// `p`'s parent folder, created.
pub fn ensure_dir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))
}
