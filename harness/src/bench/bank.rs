//! Bank building speed: models per second for place sizes N, warm-started from the generic
//! model and cold, the once-per-build set-up timed alone and taken out of the per-model time.
//!
//! The builds themselves are the caller's ([`BankBuilder`]: `placectl` passes
//! `placed_trainer::build` and the demo's generic model); this module times them and reads the
//! models' summaries.

use crate::sys::cpu_seconds;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `bench bank` runs; the defaults are the command's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BankBenchConfig {
    /// A route recording (default: a built-in synthetic route of 200 frames per lap).
    pub data: Option<PathBuf>,
    /// Generic model to warm-start from (default: [`BankBuilder::generic`] trains one).
    pub generic: Option<PathBuf>,
    /// Place models built per configuration.
    pub models: usize,
    /// Place sizes to time.
    pub n: Vec<usize>,
    /// Mining rounds per model.
    pub rounds: usize,
}

impl Default for BankBenchConfig {
    fn default() -> BankBenchConfig {
        BankBenchConfig {
            data: None,
            generic: None,
            models: 12,
            n: vec![10, 100],
            rounds: 20,
        }
    }
}

/// One bank build the benchmark asks for: the first `limit` place models of lap 1 of `data`,
/// places of `n` frames by time.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BankBuild<'a> {
    /// The route.
    pub data: &'a Path,
    /// The generic model (warm start and fallback).
    pub generic: &'a Path,
    /// Frames per place.
    pub n: usize,
    /// Start every model from zero instead of the generic model.
    pub cold: bool,
    /// Place models to build (0: none, the set-up only).
    pub limit: usize,
    /// Mining rounds per model.
    pub rounds: usize,
    /// The bank to write; its models' files go to `<out>.work/`.
    pub out: PathBuf,
}

/// What builds banks and trains the generic model for the benchmark.
pub trait BankBuilder {
    /// Trains a generic model in the empty directory `dir`; returns its file.
    fn generic(&mut self, dir: &Path) -> Result<PathBuf>;
    /// Builds the bank `b` asks for.
    fn build(&mut self, b: &BankBuild) -> Result<()>;
}

/// What the benchmark is doing, for a display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BankProgress<'a> {
    /// The route and the generic model are ready; timing starts.
    Start,
    /// The set-up of a build (reading the lap, cropping its positives) was timed.
    SetUp {
        /// Frames of the lap.
        lap_frames: usize,
        /// Its time, s.
        setup_s: f64,
    },
    /// One configuration was timed.
    Row(&'a BankRow),
}

/// One configuration's times.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BankRow {
    /// Frames per place.
    pub n: usize,
    /// Started cold (else warm, from the generic model).
    pub cold: bool,
    /// Place models per second (wall time, set-up taken out).
    pub models_per_s: f64,
    /// Seconds per place model.
    pub s_per_model: f64,
    /// CPU seconds per place model, all cores.
    pub cpu_s_per_model: f64,
    /// Mining rounds per model, mean.
    pub mean_rounds: f64,
    /// Models that converged.
    pub converged: usize,
    /// Models built.
    pub models: usize,
    /// Projected time for a 4,000-frame lap, minutes.
    pub projected_lap_min: f64,
}

/// What `bench bank` measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BankReport {
    /// Frames of the lap.
    pub lap_frames: usize,
    /// The set-up of one build, s.
    pub setup_s: f64,
    /// Per configuration.
    pub rows: Vec<BankRow>,
    /// This process's peak resident memory, MiB.
    pub peak_rss_mib: f64,
}

/// The per-model times of a build of `models` models taking `wall_s` and `cpu_s`, once the
/// set-up's `setup_s` and `setup_cpu_s` are taken out: (s per model, CPU s per model).
fn per_model(wall_s: f64, cpu_s: f64, setup_s: f64, setup_cpu_s: f64, models: usize) -> (f64, f64) {
    (
        (wall_s - setup_s).max(1e-9) / models as f64,
        (cpu_s - setup_cpu_s).max(0.0) / models as f64,
    )
}

/// (rounds summed, converged, models) of the model files in `work`.
fn summaries(work: &Path) -> Result<(usize, usize, usize)> {
    let (mut rounds, mut conv, mut k) = (0usize, 0usize, 0usize);
    for e in std::fs::read_dir(work)? {
        let m = placed_model_bank::ModelFile::read(&e?.path())?;
        rounds += m
            .meta
            .get("rounds")
            .and_then(|v| v.parse::<usize>().ok())
            .unwrap_or(0);
        conv += usize::from(m.meta.get("converged").is_some_and(|v| v == "true"));
        k += 1;
    }
    Ok((rounds, conv, k))
}

/// Times the builds: the set-up alone, then for each N a warm and a cold build of
/// `cfg.models` models. Works in a temporary directory, removed at the end.
pub fn run(
    cfg: &BankBenchConfig,
    builder: &mut dyn BankBuilder,
    progress: &mut dyn FnMut(BankProgress),
) -> Result<BankReport> {
    let tmp = std::env::temp_dir().join(format!("placed-bench-bank-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let data = match &cfg.data {
        Some(d) => d.clone(),
        None => {
            let d = tmp.join("route");
            let synth = placed_dataset::synth::SynthConfig {
                frames_per_lap: 200,
                ..Default::default()
            };
            placed_dataset::synth::generate(&synth, &d)?;
            d
        }
    };
    let generic = match &cfg.generic {
        Some(g) => g.clone(),
        None => builder.generic(&tmp.join("demo"))?,
    };
    progress(BankProgress::Start);
    let build = |n: usize, cold: bool, limit: usize, out: PathBuf| BankBuild {
        data: &data,
        generic: &generic,
        n,
        cold,
        limit,
        rounds: cfg.rounds,
        out,
    };
    // What every build does once whatever its size (read the lap, crop the positives): timed
    // alone (a build of no model) and taken out of the per-model time.
    let lap_frames = placed_dataset::Route::open(&data, None)?
        .frames_of_lap(1)
        .len();
    let (t, c) = (Instant::now(), cpu_seconds());
    builder.build(&build(10, false, 0, tmp.join("setup.bank")))?;
    let setup = t.elapsed().as_secs_f64();
    let setup_cpu = cpu_seconds() - c;
    progress(BankProgress::SetUp {
        lap_frames,
        setup_s: setup,
    });
    let mut rows = Vec::new();
    for &n in &cfg.n {
        for cold in [false, true] {
            let out = tmp.join(format!("n{n}-{}.bank", if cold { "cold" } else { "warm" }));
            let (t, c) = (Instant::now(), cpu_seconds());
            builder.build(&build(n, cold, cfg.models, out.clone()))?;
            let (per, per_cpu) = per_model(
                t.elapsed().as_secs_f64(),
                cpu_seconds() - c,
                setup,
                setup_cpu,
                cfg.models,
            );
            // The models' own summaries (rounds, converged) from the work folder.
            let mut work = out.into_os_string();
            work.push(".work");
            let (rounds, conv, k) = summaries(Path::new(&work))?;
            let lap_setup = setup * 4000.0 / lap_frames.max(1) as f64;
            let row = BankRow {
                n,
                cold,
                models_per_s: 1.0 / per,
                s_per_model: per,
                cpu_s_per_model: per_cpu,
                mean_rounds: rounds as f64 / k.max(1) as f64,
                converged: conv,
                models: k,
                projected_lap_min: (4000.0 * per + lap_setup) / 60.0,
            };
            progress(BankProgress::Row(&row));
            rows.push(row);
        }
    }
    let report = BankReport {
        lap_frames,
        setup_s: setup,
        rows,
        peak_rss_mib: crate::sys::peak_rss_mib(),
    };
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_set_up_is_taken_out_of_the_per_model_time() {
        let (per, cpu) = per_model(14.0, 30.0, 2.0, 6.0, 12);
        assert_eq!((per, cpu), (1.0, 2.0));
        // Noise never makes a time negative.
        let (per, cpu) = per_model(1.0, 1.0, 2.0, 6.0, 12);
        assert!(per > 0.0 && cpu == 0.0);
    }

    #[test]
    fn builds_are_asked_for_and_timed() {
        /// Writes no bank: records the requests, puts two model summaries in the work folder.
        struct Fake(Vec<(usize, bool, usize)>);
        impl BankBuilder for Fake {
            fn generic(&mut self, _: &Path) -> Result<PathBuf> {
                anyhow::bail!("a generic model is given")
            }
            fn build(&mut self, b: &BankBuild) -> Result<()> {
                self.0.push((b.n, b.cold, b.limit));
                let mut work = b.out.clone().into_os_string();
                work.push(".work");
                let work = PathBuf::from(work);
                std::fs::create_dir_all(&work)?;
                let g = placed_detector::params::ModelGeometry::caltech();
                let d = g.cells_w() * g.cells_h() * 10;
                for (i, conv) in [(0, "true"), (1, "false")] {
                    let m = placed_model_bank::ModelFile {
                        geometry: g.clone(),
                        channels: 10,
                        lambdas: [0.0, 0.1, 0.1],
                        weights: vec![0.0; d],
                        bias: 0.0,
                        cascade: Vec::new(),
                        meta: [
                            ("rounds".to_string(), (3 + 2 * i).to_string()),
                            ("converged".to_string(), conv.to_string()),
                        ]
                        .into(),
                    };
                    m.write(&work.join(format!("{i}.model")))?;
                }
                Ok(())
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let route = dir.path().join("route");
        let synth = placed_dataset::synth::SynthConfig {
            frames_per_lap: 20,
            ..Default::default()
        };
        placed_dataset::synth::generate(&synth, &route).unwrap();
        let cfg = BankBenchConfig {
            data: Some(route),
            generic: Some(dir.path().join("generic.model")),
            models: 2,
            n: vec![10],
            rounds: 1,
        };
        let mut fake = Fake(Vec::new());
        let mut seen = Vec::new();
        let r = run(&cfg, &mut fake, &mut |p| {
            seen.push(match p {
                BankProgress::Start => "start".to_string(),
                BankProgress::SetUp { lap_frames, .. } => format!("setup {lap_frames}"),
                BankProgress::Row(r) => format!("row {} {}", r.n, r.cold),
            })
        })
        .unwrap();
        assert_eq!(fake.0, [(10, false, 0), (10, false, 2), (10, true, 2)]);
        assert_eq!(seen, ["start", "setup 20", "row 10 false", "row 10 true"]);
        assert_eq!(r.lap_frames, 20);
        assert_eq!(r.rows.len(), 2);
        let row = r.rows[1];
        assert_eq!((row.models, row.converged, row.mean_rounds), (2, 1, 4.0));
        assert!(row.s_per_model > 0.0 && row.models_per_s.is_finite());
    }
}
