//! The soak's report (`soak.json`), its time series (`soak.csv`), plot and summary.

use super::procs::Mem;
use crate::latency::Machine;
use anyhow::Result;
use serde::Serialize;
use std::path::Path;

/// Everything a soak measured and concluded.
#[derive(Clone, Debug, Serialize)]
pub struct SoakReport {
    /// This process's command line.
    pub command: String,
    /// The 1-, 5- and 15-minute load averages at the end.
    pub loadavg_at_end: String,
    /// The machine.
    pub machine: Machine,
    /// Route directory.
    pub route: String,
    /// The bank, canonical path.
    pub bank: String,
    /// The lap replayed.
    pub lap: u32,
    /// Its frames.
    pub lap_frames: usize,
    /// Frames per second.
    pub rate_hz: f64,
    /// Seconds the load ran.
    pub duration_s: f64,
    /// Seconds until the daemon published its first stats.
    pub daemon_start_s: f64,
    /// Samples before this time (s) are warm-up, left out of the memory checks.
    pub warm_up_s: f64,
    /// Seconds between client restarts.
    pub client_restart_every_s: f64,
    /// What the camera driver sent.
    pub driver: Driven,
    /// The daemon's final counters, latency and exit.
    pub daemon: DaemonSummary,
    /// What the client that never restarts received.
    pub persistent_client: PersistentClient,
    /// One per client cycle: the client that reads a fixed number of results and exits.
    pub clean_clients: Vec<CleanClient>,
    /// Clients killed with SIGKILL mid-stream.
    pub killed_clients: u64,
    /// Shared memory.
    pub shm: ShmSummary,
    /// Samples taken (the rows of [`SoakReport::timeline`]).
    pub samples: usize,
    /// The checks, passed or failed.
    pub checks: Vec<Check>,
    /// Every check passed.
    pub pass: bool,
    /// The samples (written to `soak.csv`, not to the JSON).
    #[serde(skip)]
    pub timeline: Vec<Sample>,
}

/// What the camera driver did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Driven {
    /// Frames sent.
    pub sent: u64,
    /// Frames sent more than half a period late.
    pub late: u64,
    /// Laps started.
    pub laps: u64,
}

/// The daemon's side of the soak.
#[derive(Clone, Debug, Serialize)]
pub struct DaemonSummary {
    /// Frames taken from shared memory.
    pub frames_in: u64,
    /// Results published.
    pub published: u64,
    /// Frames dropped.
    pub dropped: u64,
    /// Malformed frames.
    pub rejected: u64,
    /// Model changes.
    pub model_swaps: u64,
    /// LRU misses.
    pub model_misses: u64,
    /// LRU hits.
    pub model_hits: u64,
    /// Models loaded ahead.
    pub prefetches: u64,
    /// Frames scored with the fallback model.
    pub fallback_frames: u64,
    /// Daemon time per frame, p50, us.
    pub daemon_p50_us: f64,
    /// ... p99.
    pub daemon_p99_us: f64,
    /// ... max.
    pub daemon_max_us: f64,
    /// How it exited on SIGTERM (`None`: not within 20 s).
    pub exit: String,
    /// Its memory at the end, KiB.
    pub memory_at_end_kib: Mem,
}

/// What the client that never restarts received.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PersistentClient {
    /// Results received.
    pub results: u64,
    /// Frames missing between consecutive results' sequence numbers.
    pub gaps: u64,
    /// Results whose status was not OK.
    pub not_ok: u64,
}

/// A client that reads a fixed number of results and exits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct CleanClient {
    /// Its cycle, from 0.
    pub cycle: u64,
    /// Whether it exited 0 (`None`: it did not exit in time).
    pub exited: Option<bool>,
    /// Results its last summary line says it read.
    pub results: Option<u64>,
}

/// Shared memory at the start, the end and in every cycle.
#[derive(Clone, Debug, Serialize)]
pub struct ShmSummary {
    /// iceoryx2 files in /dev/shm before the daemon started.
    pub baseline_files: u64,
    /// Their bytes.
    pub baseline_bytes: u64,
    /// iceoryx2 files in /dev/shm after everyone left.
    pub end_files: u64,
    /// Their bytes.
    pub end_bytes: u64,
    /// What the daemon mapped at the same point of every cycle.
    pub steady: Vec<Steady>,
}

/// What the daemon mapped at one cycle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Steady {
    /// Seconds into the load.
    pub t_s: f64,
    /// iceoryx2 files mapped.
    pub files: u64,
    /// Bytes mapped of them.
    pub bytes: u64,
}

/// One check of the soak.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Check {
    /// What is checked.
    pub name: String,
    /// Whether it held.
    pub pass: bool,
    /// The numbers behind it.
    pub detail: String,
}

/// One sample of the time series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Seconds into the load.
    pub t_s: f64,
    /// The daemon's memory.
    pub mem: Mem,
    /// iceoryx2 files in /dev/shm, all of them (other applications' too).
    pub shm_files: u64,
    /// Their bytes.
    pub shm_bytes: u64,
    /// The files the daemon maps.
    pub daemon_shm_files: u64,
    /// The bytes it maps of them.
    pub daemon_shm_bytes: u64,
    /// Frames sent so far.
    pub sent: u64,
    /// Results the daemon published so far (its latest stats).
    pub published: u64,
    /// Frames it dropped so far.
    pub dropped: u64,
    /// Results the client that never restarts received so far.
    pub persistent_client: u64,
}

/// A number as JSON writes it (`30.0`, not `30`): how the summary has always shown it.
fn json_num(x: f64) -> String {
    serde_json::Value::from(x).to_string()
}

/// Writes `soak.json`, `soak.csv`, `soak-memory.png` and `summary.md` into `out`.
pub(crate) fn write_outputs(out: &Path, report: &SoakReport) -> Result<()> {
    use placed_model_bank::atomic::write_atomic;
    let samples = &report.timeline;
    write_atomic(
        &out.join("soak.json"),
        crate::sorted_json(report)?.as_bytes(),
    )?;
    write_atomic(&out.join("soak.csv"), csv(samples).as_bytes())?;
    let series = |f: fn(&Sample) -> f64| samples.iter().map(|s| (s.t_s, f(s))).collect::<Vec<_>>();
    placed_eval::plot::LineChart {
        title: "placed under soak: daemon memory".into(),
        x_label: "seconds".into(),
        y_label: "MiB".into(),
        x_log: false,
        series: vec![
            ("VmRSS".into(), series(|s| s.mem.rss as f64 / 1024.0)),
            (
                "RssAnon (heap)".into(),
                series(|s| s.mem.anon as f64 / 1024.0),
            ),
            (
                "RssFile (bank, code)".into(),
                series(|s| s.mem.file as f64 / 1024.0),
            ),
            ("RssShmem".into(), series(|s| s.mem.shmem as f64 / 1024.0)),
            (
                "iox2 shm mapped by the daemon".into(),
                series(|s| s.daemon_shm_bytes as f64 / 1048576.0),
            ),
        ],
        points: false,
    }
    .save_png(out.join("soak-memory.png"), 900, 500)?;
    write_atomic(&out.join(super::SUMMARY_FILE), summary(report).as_bytes())?;
    Ok(())
}

/// One row per sample.
fn csv(samples: &[Sample]) -> String {
    let mut csv = String::from(
        "t_s,rss_kib,anon_kib,file_kib,shmem_kib,shm_files_all,shm_bytes_all,daemon_shm_files,daemon_shm_bytes,sent,published,dropped,persistent_client\n",
    );
    for s in samples {
        csv.push_str(&format!(
            "{:.3},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            s.t_s,
            s.mem.rss,
            s.mem.anon,
            s.mem.file,
            s.mem.shmem,
            s.shm_files,
            s.shm_bytes,
            s.daemon_shm_files,
            s.daemon_shm_bytes,
            s.sent,
            s.published,
            s.dropped,
            s.persistent_client
        ));
    }
    csv
}

/// The markdown summary: the run, the checks, the daemon's numbers.
fn summary(r: &SoakReport) -> String {
    let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
    let mut md = String::from("# placed soak\n\n");
    md.push_str(&format!(
        "`{}`\n\nMachine: {}, {} cores, load average at start {}, at end {}. Route {} lap {} ({} frames) at {} Hz for {:.0} s, clients restarted every {} s.\n\n",
        r.command,
        r.machine.cpu,
        r.machine.cores,
        r.machine.loadavg_at_start,
        r.loadavg_at_end,
        r.route,
        r.lap,
        r.lap_frames,
        json_num(r.rate_hz),
        finite(r.duration_s),
        json_num(r.client_restart_every_s),
    ));
    md.push_str("| check | result | detail |\n|---|---|---|\n");
    for c in &r.checks {
        md.push_str(&format!(
            "| {} | {} | {} |\n",
            c.name,
            if c.pass { "pass" } else { "FAIL" },
            c.detail
        ));
    }
    let d = &r.daemon;
    md.push_str(&format!(
        "\nDaemon: {} frames published, {} dropped, {} model swaps ({} misses on the hot path, {} prefetches); time per frame p50 {:.0} us, p99 {:.0} us, max {:.0} us.\n\nFiles: soak.json, soak.csv (one row per sample), soak-memory.png, placed.log, client logs.\n",
        d.published,
        d.dropped,
        d.model_swaps,
        d.model_misses,
        d.prefetches,
        finite(d.daemon_p50_us),
        finite(d.daemon_p99_us),
        finite(d.daemon_max_us),
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_the_summary_are_shown_as_json_has_them() {
        assert_eq!(json_num(30.0), "30.0");
        assert_eq!(json_num(2.5), "2.5");
        assert_eq!(json_num(f64::NAN), "null");
    }

    #[test]
    fn csv_has_one_row_per_sample() {
        let s = Sample {
            t_s: 1.23456,
            sent: 30,
            published: 29,
            dropped: 1,
            ..Sample::default()
        };
        let text = csv(&[s, s]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("t_s,rss_kib,"));
        assert_eq!(lines[1], "1.235,0,0,0,0,0,0,0,0,30,29,1,0");
    }
}
