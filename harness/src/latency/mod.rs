//! End-to-end and per-stage latency distributions of `placed`, against a raw iceoryx2 echo of
//! the same payload, rate and wait mode, in the same run.
//!
//! Per configuration (rate x wait mode x clients) it runs, one after the other:
//! - **raw**: a publisher of frames (the same size and header) → an echo thread that takes each
//!   frame and publishes a `Detections`-sized sample → the clients. Two hops, like the daemon,
//!   no compute.
//! - **placed**: the daemon (in this process, its own thread pinned to the last core) on a
//!   bank, the same publisher (open loop: a late frame is sent at once, the schedule is not
//!   shifted, so queueing shows), a localisation event every `swap_every` frames walking the
//!   route, and the clients.
//!
//! Each client records, with HdrHistogram, capture-to-client latency; the first also records the
//! daemon's stages from the result (queueing: capture → taken by the daemon; lookup/swap;
//! pyramid; scoring; NMS; publish) and the overhead `end-to-end − compute`. Then a swap pass
//! (LRU hits against misses with a cold page cache, prefetch off) and a route pass (miss rate
//! with prefetch on and off). Output: JSON, CSV, HdrHistogram percentile files, PNG plots and a
//! markdown summary with the machine's description; no verdict from a run that is too short or
//! too noisy.

mod report;
mod runs;
mod stats;
mod swap;

pub use report::{
    ClientReport, DaemonCounts, LatencyReport, Machine, PlacedRun, RawRun, RunCores, RunReport,
    SwapReport,
};
pub use stats::{LatencyStats, StageStats, Summary, halves_p99, hgrm, spectrum};

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use runs::{Load, Target, client_polls, run_placed, run_raw};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::sys::{cores, cpu_seconds, machine_busy_seconds};

/// How the daemon (or echo) and the clients wait for samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaitMode {
    /// On iceoryx2 events (a WaitSet).
    Event,
    /// Spinning on the subscriber.
    Poll,
}

impl WaitMode {
    /// `event` or `poll`.
    pub fn as_str(self) -> &'static str {
        match self {
            WaitMode::Event => "event",
            WaitMode::Poll => "poll",
        }
    }
}

impl std::fmt::Display for WaitMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for WaitMode {
    type Err = anyhow::Error;
    fn from_str(m: &str) -> Result<WaitMode> {
        match m {
            "event" => Ok(WaitMode::Event),
            "poll" => Ok(WaitMode::Poll),
            _ => anyhow::bail!("--wait {m:?}: event or poll"),
        }
    }
}

/// What `bench latency` runs; the defaults are the command's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LatencyConfig {
    /// Frame rates to run, Hz.
    pub rate: Vec<f64>,
    /// Seconds per run (each configuration runs raw and placed for this long).
    pub duration: f64,
    /// Frame size, `WxH`.
    pub resolution: String,
    /// Wait modes.
    pub wait: Vec<WaitMode>,
    /// Client counts.
    pub clients: Vec<usize>,
    /// A localisation event (next place along the route) every this many frames.
    pub swap_every: u64,
    /// The bank (default: a synthetic bank of 200 random 32x64 models written to `out`).
    pub bank: Option<PathBuf>,
    /// Report directory.
    pub out: PathBuf,
    /// Skip the raw iceoryx2 baseline.
    pub no_baseline: bool,
    /// Skip the swap and route passes.
    pub no_swap: bool,
    /// Measure the daemon running on this namespace (default: start one in this process).
    pub attach: Option<String>,
    /// The attached daemon's camera name.
    pub camera: String,
}

impl Default for LatencyConfig {
    fn default() -> LatencyConfig {
        LatencyConfig {
            rate: vec![30.0, 1000.0],
            duration: 30.0,
            resolution: "640x480".into(),
            wait: vec![WaitMode::Event, WaitMode::Poll],
            clients: vec![1],
            swap_every: 10,
            bank: None,
            out: PathBuf::from("latency-report"),
            no_baseline: false,
            no_swap: false,
            attach: None,
            camera: "cam0".into(),
        }
    }
}

/// What the run is doing, for a progress display.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LatencyProgress<'a> {
    /// A configuration starts: the raw baseline, then the daemon, `duration` s each.
    Config {
        /// `{mode}-{rate}hz-{clients}c`, the prefix of its files.
        tag: &'a str,
        /// Seconds per run.
        duration: f64,
    },
    /// The swap and route passes start.
    SwapPasses,
}

/// The name of the summary file in the report directory.
pub const SUMMARY_FILE: &str = "summary.md";

fn parse_res(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("--resolution {s:?}: use WxH, e.g. 640x480"))?;
    let (w, h): (u32, u32) = (w.parse()?, h.parse()?);
    anyhow::ensure!(
        (16..=4096).contains(&w) && (16..=4096).contains(&h),
        "--resolution {s:?} out of range"
    );
    Ok((w, h))
}

/// The machine's description (CPU, cores, governor, load, kernel, where the runs pin).
pub fn machine() -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let governor = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "not readable (no cpufreq driver)".into());
    Machine {
        cpu,
        cores: cores(),
        governor,
        loadavg_at_start: crate::sys::load_averages(),
        kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .unwrap_or_default()
            .trim()
            .to_string(),
        pinning: format!(
            "publisher and clients on core 0, daemon or echo on core {}; in poll mode {}",
            cores().saturating_sub(1),
            if client_polls(true) {
                "the clients spin too"
            } else {
                "only the daemon or echo spins, clients wait on events (2 cores)"
            }
        ),
    }
}

/// What a verdict is made of.
#[derive(Clone, Copy, Debug)]
struct VerdictInputs {
    /// Cores other processes kept busy during the runs.
    others_busy: f64,
    duration: f64,
    placed_samples: u64,
    /// p99 of end-to-end minus compute, us.
    overhead_p99_us: f64,
    scored: u64,
    /// Frames sent (at least 1).
    sent: u64,
    /// Of the raw baseline: its samples, the p99 of the halves of its time series and its
    /// p99, us.
    raw: Option<(u64, (f64, f64), f64)>,
}

/// The comparison against the 1.5x target, or why there is none (a run too short, too few
/// samples, a busy or noisy machine, a saturated daemon).
fn verdict(v: &VerdictInputs) -> String {
    let mut why_not = Vec::new();
    if v.others_busy > 0.25 {
        why_not.push(format!(
            "other processes kept {:.2} of the {} cores busy during the runs",
            v.others_busy,
            cores()
        ));
    }
    if v.duration < 10.0 {
        why_not.push(format!("run of {} s is shorter than 10 s", v.duration));
    }
    if v.placed_samples < 1000 {
        why_not.push(format!(
            "{} placed samples (p99 needs >= 1000)",
            v.placed_samples
        ));
    }
    let Some((raw_samples, (h1, h2), raw_p99)) = v.raw else {
        return "no baseline run".to_string();
    };
    if raw_samples < 1000 {
        why_not.push(format!("{raw_samples} raw samples"));
    }
    if h1 > 0.0 && h2 > 0.0 && (h1 / h2).max(h2 / h1) > 2.0 {
        why_not.push(format!(
            "raw baseline p99 moved from {h1:.0} us to {h2:.0} us between halves (noisy machine)"
        ));
    }
    let ratio = v.overhead_p99_us / raw_p99.max(1e-3);
    let (scored, sent) = (v.scored, v.sent);
    if !why_not.is_empty() {
        format!("no verdict: {}", why_not.join("; "))
    } else if (scored as f64) < 0.9 * sent as f64 {
        format!(
            "daemon saturated ({:.0}% of frames scored; the rest dropped, newest first): overhead p99 / raw p99 = {ratio:.1}x includes queueing behind compute",
            100.0 * scored as f64 / sent as f64
        )
    } else if ratio <= 1.5 {
        format!("meets the 1.5x target: overhead p99 / raw p99 = {ratio:.2}x")
    } else {
        format!("misses the 1.5x target: overhead p99 / raw p99 = {ratio:.2}x")
    }
}

/// Runs every configuration and writes the report to `cfg.out` (`latency.json`,
/// `latency.csv`, `*.hgrm`, `*-spectrum.png`, `*-timeseries.png`, [`SUMMARY_FILE`]).
pub fn run(
    cfg: &LatencyConfig,
    progress: &mut dyn FnMut(LatencyProgress),
) -> Result<LatencyReport> {
    let (w, h) = parse_res(&cfg.resolution)?;
    anyhow::ensure!(cfg.duration > 0.0, "--duration must be positive");
    for r in &cfg.rate {
        anyhow::ensure!(*r > 0.0 && *r <= 100_000.0, "--rate {r} out of range");
    }
    anyhow::ensure!(
        cfg.clients.iter().all(|&c| (1..=8).contains(&c)),
        "--clients in 1..=8"
    );
    let out = &cfg.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bank = match (&cfg.bank, &cfg.attach) {
        (Some(b), _) => Some(b.clone()),
        (None, Some(_)) => None,
        (None, None) => {
            let p = out.join("synthetic.bank");
            swap::synthetic_bank(&p, 200)?;
            Some(p)
        }
    };
    let target = match (&cfg.attach, &bank) {
        (Some(ns), b) => Target::Attached {
            namespace: ns,
            camera: &cfg.camera,
            bank: b.as_deref(),
        },
        (None, Some(b)) => Target::InProcess(b),
        (None, None) => unreachable!("a bank is made when not attaching"),
    };
    // Before any run pins this thread (which narrows what `cores()` sees).
    let daemon_desc = match &cfg.attach {
        Some(ns) => format!(
            "attached to the daemon running on namespace {ns:?}, camera {:?} (its config sets its wait mode and pinning)",
            cfg.camera
        ),
        None => format!(
            "in this process, its worker pinned to core {}",
            cores().saturating_sub(1)
        ),
    };
    let mach = machine();
    let mut runs = Vec::new();
    let mut csv = String::from(
        "mode,rate_hz,clients,system,metric,count,mean_us,min_us,p50_us,p99_us,p999_us,max_us\n",
    );
    let mut md_rows = Vec::new();
    let mut k = 0;
    for &mode in &cfg.wait {
        let poll = mode == WaitMode::Poll;
        for &rate in &cfg.rate {
            for &clients in &cfg.clients {
                k += 1;
                let tag = format!("{mode}-{rate}hz-{clients}c");
                progress(LatencyProgress::Config {
                    tag: &tag,
                    duration: cfg.duration,
                });
                let ns = format!("placed-lat-{}-{k}", std::process::id());
                let (busy0, own0, t_config) =
                    (machine_busy_seconds(), cpu_seconds(), Instant::now());
                let load = Load {
                    w,
                    h,
                    rate,
                    duration: cfg.duration,
                    poll,
                    clients,
                    swap_every: cfg.swap_every,
                };
                let raw = if cfg.no_baseline {
                    None
                } else {
                    Some(run_raw(&format!("{ns}-raw"), &load)?)
                };
                let pl = run_placed(&ns, &target, &load)?;
                let ov = pl.overhead.clone().context("overhead histogram")?;
                std::fs::write(out.join(format!("{tag}-placed-e2e.hgrm")), hgrm(&pl.e2e))?;
                std::fs::write(out.join(format!("{tag}-placed-overhead.hgrm")), hgrm(&ov))?;
                let mut rows = vec![("placed", "e2e", &pl.e2e), ("placed", "overhead", &ov)];
                if let Some(r) = &raw {
                    std::fs::write(out.join(format!("{tag}-raw-e2e.hgrm")), hgrm(&r.e2e))?;
                    rows.push(("raw", "e2e", &r.e2e));
                }
                for (sys, metric, hh) in &rows {
                    let st = LatencyStats::of(hh);
                    let v = |f: fn(&Summary) -> f64| st.get(f, 0.0);
                    csv.push_str(&format!(
                        "{mode},{rate},{clients},{sys},{metric},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}\n",
                        hh.len(),
                        v(|s| s.mean_us),
                        v(|s| s.min_us),
                        v(|s| s.p50_us),
                        v(|s| s.p99_us),
                        v(|s| s.p999_us),
                        v(|s| s.max_us),
                    ));
                }
                plots(
                    out,
                    &tag,
                    &cfg.resolution,
                    &pl.e2e,
                    &ov,
                    &pl.series,
                    raw.as_ref(),
                )?;
                // Verdict: refuse one from a run too short or too noisy.
                let p99 = |hh: &Histogram<u64>| hh.value_at_quantile(0.99) as f64 / 1e3;
                let daemon = pl.report.daemon;
                let sent = pl.report.sent.max(1);
                // Other work on the machine during both runs: its busy CPU time minus ours.
                let others = ((machine_busy_seconds() - busy0) - (cpu_seconds() - own0))
                    / t_config.elapsed().as_secs_f64();
                let verdict = verdict(&VerdictInputs {
                    others_busy: others,
                    duration: cfg.duration,
                    placed_samples: pl.e2e.len(),
                    overhead_p99_us: p99(&ov),
                    scored: daemon.scored,
                    sent,
                    raw: raw
                        .as_ref()
                        .map(|r| (r.e2e.len(), halves_p99(&r.series), p99(&r.e2e))),
                });
                let quad = |s: &LatencyStats| {
                    let u = |f: fn(&Summary) -> f64| s.get(f, f64::NAN);
                    format!(
                        "{:.1} / {:.1} / {:.1} / {:.1}",
                        u(|s| s.p50_us),
                        u(|s| s.p99_us),
                        u(|s| s.p999_us),
                        u(|s| s.max_us)
                    )
                };
                let rs = raw.as_ref().map(|r| LatencyStats::of(&r.e2e));
                md_rows.push(format!(
                    "| {mode} | {rate} | {clients} | {} | {} | {} | {:.1} | {}/{} | {} |",
                    rs.as_ref()
                        .map_or_else(|| quad(&LatencyStats::default()), quad),
                    quad(&LatencyStats::of(&pl.e2e)),
                    quad(&LatencyStats::of(&ov)),
                    pl.report.stages.compute.get(|s| s.p50_us, f64::NAN),
                    daemon.scored,
                    sent,
                    verdict
                ));
                runs.push(RunReport {
                    mode,
                    rate_hz: rate,
                    clients,
                    cores: RunCores {
                        publisher_and_clients: 0,
                        daemon_and_echo: cores().saturating_sub(1),
                        machine: cores(),
                    },
                    raw: raw.map(|r| r.report),
                    placed: pl.report,
                    verdict,
                });
            }
        }
    }
    let swap = match &bank {
        Some(b) if !cfg.no_swap => {
            progress(LatencyProgress::SwapPasses);
            Some(swap::swap_passes(b, w, h)?)
        }
        _ => None,
    };
    let report = LatencyReport {
        machine: mach,
        resolution: cfg.resolution.clone(),
        duration_s: cfg.duration,
        bank,
        daemon: daemon_desc,
        swap_every: cfg.swap_every,
        runs,
        swap,
    };
    std::fs::write(out.join("latency.json"), crate::sorted_json(&report)?)?;
    std::fs::write(out.join("latency.csv"), &csv)?;
    std::fs::write(out.join(SUMMARY_FILE), summary(&report, &md_rows))?;
    Ok(report)
}

/// The spectrum and time-series plots of one configuration.
fn plots(
    out: &Path,
    tag: &str,
    resolution: &str,
    e2e: &Histogram<u64>,
    overhead: &Histogram<u64>,
    e2e_series: &[(f64, f64)],
    raw: Option<&runs::RunOut<RawRun>>,
) -> Result<()> {
    let mut series = vec![
        ("placed end-to-end".to_string(), spectrum(e2e)),
        (
            "placed overhead (end-to-end - compute)".to_string(),
            spectrum(overhead),
        ),
    ];
    if let Some(r) = raw {
        series.push(("raw iceoryx2 echo".to_string(), spectrum(&r.e2e)));
    }
    placed_eval::plot::LineChart {
        title: format!("latency spectrum, {tag}, {resolution}"),
        x_label: "1/(1-percentile)".into(),
        y_label: "latency, us".into(),
        x_log: true,
        series,
        points: false,
    }
    .save_png(out.join(format!("{tag}-spectrum.png")), 900, 600)?;
    let mut ts = vec![("placed end-to-end".to_string(), e2e_series.to_vec())];
    if let Some(r) = raw {
        ts.push(("raw iceoryx2 echo".to_string(), r.series.clone()));
    }
    placed_eval::plot::LineChart {
        title: format!("latency over time, {tag}"),
        x_label: "time, s".into(),
        y_label: "latency, us".into(),
        x_log: false,
        series: ts,
        points: true,
    }
    .save_png(out.join(format!("{tag}-timeseries.png")), 900, 600)?;
    Ok(())
}

/// The markdown summary: the machine, one table row per configuration, the swap passes.
fn summary(r: &LatencyReport, md_rows: &[String]) -> String {
    let mach = &r.machine;
    let mut md = format!(
        "# placed latency, {}\n\nMachine: {}, {} cores, governor {}, load average at start {}; {}.\nDaemon: {}. Bank: {}. A localisation event every {} frames. Each run {} s. Values in microseconds, p50 / p99 / p99.9 / max.\n\n",
        r.resolution,
        mach.cpu,
        mach.cores,
        mach.governor,
        mach.loadavg_at_start,
        mach.pinning,
        r.daemon,
        r.bank
            .as_ref()
            .map(|b| b.display().to_string())
            .unwrap_or_else(|| "unknown (attached, no --bank: no localisation events)".into()),
        r.swap_every,
        r.duration_s
    );
    md.push_str("| wait | rate Hz | clients | raw iceoryx2 echo | placed end-to-end | placed overhead (e2e - compute) | compute p50 | scored/sent | verdict |\n|---|---|---|---|---|---|---|---|---|\n");
    for row in md_rows {
        md.push_str(row);
        md.push('\n');
    }
    if let Some(swap) = &r.swap {
        let u = |s: &LatencyStats, f: fn(&Summary) -> f64| s.get(f, f64::NAN);
        let (hit, miss) = (&swap.lookup_hit, &swap.lookup_miss_cold);
        md.push_str(&format!(
            "\nModel swap (lookup + swap inside the daemon): LRU hit p50 {:.2} / p99 {:.2} / max {:.2} us (target p99 <= 2 us); miss with a cold page cache p50 {:.1} / p99 {:.1} / max {:.1} us (target p99 <= 1000 us). Route replay of {} frames, one event per frame at 30 Hz: misses {:.1}% of frames with prefetch, {:.1}% without (target <= 1%).\n",
            u(hit, |s| s.p50_us), u(hit, |s| s.p99_us), u(hit, |s| s.max_us),
            u(miss, |s| s.p50_us), u(miss, |s| s.p99_us), u(miss, |s| s.max_us),
            swap.route_frames,
            100.0 * finite_or_nan(swap.route_miss_rate_prefetch_on),
            100.0 * finite_or_nan(swap.route_miss_rate_prefetch_off),
        ));
    }
    md.push_str("\nFiles: latency.json (every number), latency.csv, *.hgrm (HdrHistogram percentile distributions), *-spectrum.png, *-timeseries.png.\n");
    md
}

/// `x`, or NaN when it is not finite (as JSON holds it: null).
fn finite_or_nan(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::NAN }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> VerdictInputs {
        VerdictInputs {
            others_busy: 0.0,
            duration: 30.0,
            placed_samples: 30_000,
            overhead_p99_us: 60.0,
            scored: 30_000,
            sent: 30_000,
            raw: Some((30_000, (50.0, 55.0), 50.0)),
        }
    }

    #[test]
    fn verdicts() {
        assert_eq!(
            verdict(&inputs()),
            "meets the 1.5x target: overhead p99 / raw p99 = 1.20x"
        );
        let v = verdict(&VerdictInputs {
            overhead_p99_us: 100.0,
            ..inputs()
        });
        assert_eq!(v, "misses the 1.5x target: overhead p99 / raw p99 = 2.00x");
        let v = verdict(&VerdictInputs {
            scored: 10_000,
            ..inputs()
        });
        assert!(
            v.starts_with("daemon saturated (33% of frames scored"),
            "{v}"
        );
        assert_eq!(
            verdict(&VerdictInputs {
                raw: None,
                ..inputs()
            }),
            "no baseline run"
        );
    }

    #[test]
    fn no_verdict_from_a_short_noisy_run_and_it_says_why() {
        let v = verdict(&VerdictInputs {
            duration: 2.0,
            placed_samples: 40,
            raw: Some((40, (10.0, 50.0), 50.0)),
            ..inputs()
        });
        assert!(v.starts_with("no verdict: "), "{v}");
        for why in [
            "run of 2 s is shorter than 10 s",
            "40 placed samples (p99 needs >= 1000)",
            "40 raw samples",
            "raw baseline p99 moved from 10 us to 50 us between halves",
        ] {
            assert!(v.contains(why), "{why:?} not in {v}");
        }
        let v = verdict(&VerdictInputs {
            others_busy: 0.5,
            ..inputs()
        });
        assert!(v.contains("other processes kept 0.50 of the"), "{v}");
    }

    #[test]
    fn config_defaults_are_the_commands() {
        let c = LatencyConfig::default();
        assert_eq!(c.rate, [30.0, 1000.0]);
        assert_eq!(c.wait, [WaitMode::Event, WaitMode::Poll]);
        assert_eq!((c.duration, c.swap_every), (30.0, 10));
        assert_eq!(c.out, Path::new("latency-report"));
        // A partial config takes the defaults for the rest.
        let c: LatencyConfig = serde_json::from_str(r#"{"rate": [20], "wait": ["poll"]}"#).unwrap();
        assert_eq!((c.rate, c.wait), (vec![20.0], vec![WaitMode::Poll]));
        assert_eq!(c.resolution, "640x480");
        assert_eq!("event".parse::<WaitMode>().unwrap(), WaitMode::Event);
        let e = "spin".parse::<WaitMode>().unwrap_err().to_string();
        assert_eq!(e, "--wait \"spin\": event or poll");
    }

    #[test]
    fn resolutions_are_checked() {
        assert_eq!(parse_res("640x480").unwrap(), (640, 480));
        assert!(parse_res("640").is_err());
        assert!(parse_res("8x8").is_err());
    }
}
