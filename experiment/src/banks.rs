//! Stage 2: the banks. For each mapping lap, each N and each place definition, one model per
//! built map frame, fitted by the bank builder ([`placed_trainer::build`]), or found in the
//! cache; and how far each bank's places reach ([`place_spreads`]).

use crate::Event;
use crate::plan::{ExperimentPlan, Size};
use crate::report::Spread;
use anyhow::{Context, Result};
use placed_dataset::RouteFrame;
use placed_detector::detect::Model;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use placed_model_bank::bank::TrainingSummary;
use placed_model_bank::{Bank, ModelFile};
use placed_trainer::build::{
    BuildPlan, Shard, descriptors_for, finished_model, model_path, training_frames, write_bank_from,
};
use placed_trainer::places::{MapFrame, PlaceKind, PlaceSize, map_frames_from_paths};
use rayon::prelude::*;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What distinguishes one set of place models of a map lap: size and place definition, with
/// the place-independent cases (N = 1, whole lap) merged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BankKey {
    /// The place definition; `None` (`any`) when it does not matter (N = 1, the whole lap).
    pub place: Option<PlaceKind>,
    /// The place size ([`PlaceSize::Lap`] for every size that is the whole lap).
    pub size: PlaceSize,
    /// The mapping lap.
    pub lap: u32,
}

impl BankKey {
    /// The bank of place definition `place` and size `size` on map lap `lap` of `len` frames.
    pub fn of(place: PlaceKind, size: &Size, lap: u32, len: usize) -> BankKey {
        let size = match size.n {
            Some(n) if !size.is_whole_lap(len) => PlaceSize::N(n),
            _ => PlaceSize::Lap,
        };
        let place = match size {
            PlaceSize::Lap | PlaceSize::N(1) => None,
            _ => Some(place),
        };
        BankKey { place, size, lap }
    }

    /// The place definition's name, or `any`.
    pub fn place_name(&self) -> String {
        self.place.map_or("any".into(), |p| p.to_string())
    }

    /// `<place>-n<N>-lap<L>`.
    pub fn stem(&self) -> String {
        format!("{}-n{}-lap{}", self.place_name(), self.size, self.lap)
    }
}

/// The place models of one bank, loaded: per built map frame, the index of its model in the
/// experiment's model list, and how it was trained.
pub struct LoadedBank {
    /// Which bank.
    pub key: BankKey,
    /// Positions in the map lap of the built frames.
    pub positions: Vec<usize>,
    /// Model ids, one per position (all the same for the whole-lap model).
    pub models: Vec<usize>,
    /// How each model was trained.
    pub summaries: Vec<TrainingSummary>,
    /// The bank file.
    pub path: PathBuf,
    /// Models built in this run.
    pub built: usize,
    /// Seconds spent on this bank in this run.
    pub seconds: f64,
    /// Models built and seconds spent building them, over every run that used this cache.
    pub build_log: (usize, f64),
    /// How far its places reach ([`place_spreads`], set once every bank is loaded).
    pub spread: Option<Spread>,
}

/// Every bank of an experiment and the models they hold (the generic model first).
pub struct Banks {
    /// The models, the generic model at index 0.
    pub models: Vec<Model>,
    /// The banks, in the order they were first needed.
    pub banks: Vec<LoadedBank>,
    /// (place, size label, map lap) -> index in `banks`.
    pub bank_of: HashMap<(PlaceKind, String, u32), usize>,
}

/// The engine's model of weights `w` and bias `bias` for geometry `g`.
pub fn pack(
    g: &ModelGeometry,
    channels: usize,
    lambdas: [f32; 3],
    w: &[f32],
    bias: f32,
) -> Result<Model> {
    let packed = PackedModel::pack(g.cells_w(), g.cells_h(), channels, w, bias)?;
    Ok(Model {
        geometry: g.clone(),
        lambdas,
        packed,
        cascade: None,
    })
}

/// Builds (or finds cached) every bank `plan` needs, in `bank_dir`.
pub fn load_banks(
    plan: &ExperimentPlan,
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    map_laps: &[u32],
    bank_dir: &Path,
    generic_path: &Path,
    generic: &ModelFile,
    progress: &mut (dyn FnMut(Event) + Send),
) -> Result<Banks> {
    let mut models: Vec<Model> = vec![generic.to_model()?];
    let mut banks: Vec<LoadedBank> = Vec::new();
    let mut bank_of = HashMap::new();
    for &ml in map_laps {
        let lap = &lap_frames[&ml];
        for size in &plan.sizes {
            for &place in &plan.places {
                let key = BankKey::of(place, size, ml, lap.len());
                let idx = match banks.iter().position(|b| b.key == key) {
                    Some(i) => i,
                    None => {
                        let b = load_bank(
                            &key,
                            lap,
                            plan,
                            bank_dir,
                            generic_path,
                            generic,
                            &mut models,
                            progress,
                        )?;
                        banks.push(b);
                        banks.len() - 1
                    }
                };
                bank_of.insert((place, size.label.clone(), ml), idx);
            }
        }
    }
    Ok(Banks {
        models,
        banks,
        bank_of,
    })
}

/// Builds (or finds cached) the models of one bank and loads them into `models`.
#[allow(clippy::too_many_arguments)]
fn load_bank(
    key: &BankKey,
    lap: &[&RouteFrame],
    plan: &ExperimentPlan,
    bank_dir: &Path,
    generic_path: &Path,
    generic: &ModelFile,
    models: &mut Vec<Model>,
    progress: &mut (dyn FnMut(Event) + Send),
) -> Result<LoadedBank> {
    let t = Instant::now();
    let len = lap.len();
    let global = key.size == PlaceSize::Lap;
    // The whole-lap model is one model (position 0's place is the whole lap).
    let (positions, shards): (Vec<usize>, usize) = if global {
        (vec![0], len)
    } else {
        ((0..len).step_by(plan.stride).collect(), plan.stride)
    };
    let base = bank_dir.join(key.stem());
    let work = PathBuf::from(format!("{}.bank.work", base.display()));
    let full_bank = PathBuf::from(format!("{}.bank", base.display()));
    let have = |p: usize| finished_model(&model_path(&work, lap[p].frame), generic);
    let missing = positions.iter().filter(|&&p| !have(p)).count();
    // A bank this build cannot open (an older format, from an older placectl) is not reused;
    // its models are, from the work folder.
    let complete_bank = !global && shards == 1 && is_current_bank(&full_bank);
    let mut built = 0;
    if missing > 0 && !complete_bank {
        progress(Event::Note(format!(
            "experiment: bank {} (map lap {}): building {missing} of {} models",
            key.stem(),
            key.lap,
            positions.len()
        )));
        let build_plan = BuildPlan {
            data: plan.data.clone(),
            laps: plan.laps.clone(),
            lap: key.lap,
            size: key.size,
            place: key.place.unwrap_or(PlaceKind::Time),
            generic: generic_path.to_path_buf(),
            rounds: plan.rounds,
            avoid_iou: plan.avoid_iou,
            positives: plan.positives.clone(),
            out: full_bank.clone(),
            limit: None,
            cold: false,
            cache_bytes: plan.bank_cache_bytes,
        };
        let tb = Instant::now();
        let outcome = placed_trainer::build::build(
            &build_plan,
            &plan.training,
            Shard::new(0, shards).map_err(anyhow::Error::msg)?,
            &mut |e| progress(Event::Build(e)),
        )?;
        progress(Event::Note(outcome.summary(&full_bank, true)));
        built = missing;
        let secs = tb.elapsed().as_secs_f64();
        progress(Event::Note(format!(
            "experiment: bank {}: {missing} models in {secs:.1}s",
            key.stem()
        )));
        // The build time of every model in the work folder, over all runs (for cached reruns).
        let log = work.join("experiment-build-seconds.csv");
        let mut text = std::fs::read_to_string(&log).unwrap_or_default();
        let _ = writeln!(text, "{missing},{secs:.3}");
        placed_model_bank::atomic::write_atomic(&log, text.as_bytes())?;
    }
    let (models_timed, seconds_all_runs) =
        std::fs::read_to_string(work.join("experiment-build-seconds.csv"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| {
                let (m, s) = l.split_once(',')?;
                Some((m.parse::<usize>().ok()?, s.parse::<f64>().ok()?))
            })
            .fold((0, 0.0), |(m0, s0), (m, s)| (m0 + m, s0 + s));
    // Load: the full bank when the builder wrote one, else the strided subset, written as a
    // bank of its own.
    let bank_path = if complete_bank || (!global && shards == 1 && is_current_bank(&full_bank)) {
        full_bank
    } else {
        let p = if global {
            full_bank
        } else {
            PathBuf::from(format!("{}-s{}.bank", base.display(), plan.stride))
        };
        if !is_current_bank(&p) || built > 0 {
            let frames: Vec<&RouteFrame> = positions.iter().map(|&pos| lap[pos]).collect();
            let place = format!("{}-n{}", key.place_name(), key.size);
            write_bank_from(&work, &frames, generic, &place, &p)?.with_context(|| {
                format!(
                    "{} lacks a model of the bank {}",
                    work.display(),
                    p.display()
                )
            })?;
        }
        p
    };
    let bank =
        Bank::read(&bank_path).with_context(|| format!("opening {}", bank_path.display()))?;
    let meta = bank.meta().clone();
    let bg = meta.model_geometry();
    anyhow::ensure!(
        bg == generic.geometry && meta.lambdas == generic.lambdas,
        "{}: geometry or lambdas differ from the generic model's",
        bank_path.display()
    );
    let index: HashMap<u32, usize> = bank
        .entries()
        .iter()
        .enumerate()
        .map(|(i, e)| (e.frame, i))
        .collect();
    let mut ids = Vec::new();
    let mut summaries = Vec::new();
    for &pos in &positions {
        let f = lap[pos];
        let i = *index.get(&f.frame).with_context(|| {
            format!("{} has no model for frame {}", bank_path.display(), f.frame)
        })?;
        let (w, b) = bank.model(i)?;
        models.push(pack(&bg, meta.channels as usize, meta.lambdas, &w, b)?);
        ids.push(models.len() - 1);
        summaries.push(bank.entries()[i].summary.clone());
    }
    let (positions, ids) = if global {
        // One model for every built position of the lap.
        let all: Vec<usize> = (0..len).step_by(plan.stride).collect();
        let id = ids[0];
        (all.clone(), vec![id; all.len()])
    } else {
        (positions, ids)
    };
    Ok(LoadedBank {
        key: *key,
        positions,
        models: ids,
        summaries,
        path: bank_path,
        built,
        seconds: t.elapsed().as_secs_f64(),
        build_log: (models_timed, seconds_all_runs),
        spread: None,
    })
}

/// Whether `p` is a bank this build opens (so one of an older format, or damaged, is written
/// again from the work folder instead of failing the run).
fn is_current_bank(p: &Path) -> bool {
    p.is_file() && Bank::read(p).is_ok()
}

/// Every bank's [`Spread`], in `banks`' order: the places are the builder's (the N nearest
/// frames by the bank's definition, from the same descriptors, thinned by `frame_step` as the
/// builder thins them). The whole-lap model's one place is measured from each built map
/// frame, as it is used. `None` for a lap with a frame without a pose. Each is cached beside
/// its bank (`<bank>.spread.json`, with the map frames and frame step it was measured for), so
/// a rerun reads no frame for banks it has measured.
pub fn place_spreads(
    banks: &[LoadedBank],
    lap_frames: &HashMap<u32, Vec<&RouteFrame>>,
    frame_step: usize,
) -> Result<Vec<Option<Spread>>> {
    #[derive(serde::Serialize, serde::Deserialize)]
    struct Cached {
        positions: Vec<usize>,
        frame_step: usize,
        spread: Spread,
    }
    let kind_of = |b: &LoadedBank| b.key.place.unwrap_or(PlaceKind::Time);
    let cache_of = |b: &LoadedBank| PathBuf::from(format!("{}.spread.json", b.path.display()));
    let cached: Vec<Option<Spread>> = banks
        .iter()
        .map(|b| {
            let text = std::fs::read_to_string(cache_of(b)).ok()?;
            let c: Cached = serde_json::from_str(&text).ok()?;
            (c.positions == b.positions && c.frame_step == frame_step).then_some(c.spread)
        })
        .collect();
    // Descriptors once per map lap, only those its unmeasured banks need (none for places by
    // time: no frame is read).
    let mut maps = HashMap::new();
    for (&ml, lap) in lap_frames {
        let kinds: Vec<PlaceKind> = banks
            .iter()
            .zip(&cached)
            .filter(|(b, c)| b.key.lap == ml && c.is_none())
            .map(|(b, _)| kind_of(b))
            .collect();
        if kinds.is_empty() || lap.iter().any(|f| f.pose.is_none()) {
            continue;
        }
        let times: Vec<f64> = lap.iter().map(|f| f.t).collect();
        let map = if kinds.iter().any(|&k| k != PlaceKind::Time) {
            let paths: Vec<PathBuf> = lap.iter().map(|f| f.path.clone()).collect();
            map_frames_from_paths(&times, &paths, &descriptors_for(&kinds))?
        } else {
            times.iter().map(|&t| MapFrame::at(t)).collect()
        };
        maps.insert(ml, map);
    }
    banks
        .iter()
        .zip(cached)
        .map(|(b, cached)| {
            if cached.is_some() {
                return Ok(cached);
            }
            let Some(map) = maps.get(&b.key.lap) else {
                return Ok(None);
            };
            let lap = &lap_frames[&b.key.lap];
            let per_model = b
                .positions
                .par_iter()
                .map(|&p| {
                    let near = training_frames(kind_of(b), map, p, b.key.size, frame_step)?;
                    let pose = |i: usize| {
                        lap[i]
                            .pose
                            .context("a frame without a pose (checked before)")
                    };
                    let home = pose(p)?;
                    let d: Vec<f64> = near
                        .iter()
                        .map(|&j| Ok(pose(j)?.dist(&home)))
                        .collect::<Result<_>>()?;
                    Ok([
                        crate::report::mean(d.iter().copied()),
                        d.iter().copied().fold(0.0, f64::max),
                    ])
                })
                .collect::<Result<Vec<[f64; 2]>>>()?;
            let spread = Spread {
                mean: crate::report::mean(per_model.iter().map(|x| x[0])),
                mean_farthest: crate::report::mean(per_model.iter().map(|x| x[1])),
                max: per_model.iter().map(|x| x[1]).fold(0.0, f64::max),
            };
            let c = Cached {
                positions: b.positions.clone(),
                frame_step,
                spread,
            };
            placed_model_bank::atomic::write_atomic(
                &cache_of(b),
                serde_json::to_string(&c)?.as_bytes(),
            )?;
            Ok(Some(spread))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bank_keys_merge_the_place_independent_sizes() {
        let size = |s: &str| Size::parse_list(s).unwrap().remove(0);
        let k = BankKey::of(PlaceKind::Gist, &size("10"), 1, 60);
        assert_eq!(k.stem(), "gist-n10-lap1");
        assert_eq!(
            BankKey::of(PlaceKind::Gist, &size("1"), 2, 60).stem(),
            "any-n1-lap2"
        );
        // N >= the lap's length is the whole lap, the same bank as `lap`.
        let whole = BankKey::of(PlaceKind::Mi, &size("100"), 1, 60);
        assert_eq!(whole, BankKey::of(PlaceKind::Time, &size("lap"), 1, 60));
        assert_eq!(whole.stem(), "any-nlap-lap1");
        assert_eq!(
            BankKey::of(PlaceKind::Mi, &size("100"), 1, 101).stem(),
            "mi-n100-lap1"
        );
    }
}
