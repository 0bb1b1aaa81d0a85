//! The daemon as a process under a long, realistic load, watched from outside.
//!
//! It starts `placed` (the real binary) on a route's bank, replays a lap of the route in a loop
//! at the camera's rate (open loop, a localisation event per frame, so the model swaps at every
//! place change), keeps one client that never restarts, and restarts others periodically: one
//! is killed with SIGKILL mid-stream each cycle, one reads a fixed number of results and exits
//! cleanly (both `placectl watch` processes). Every sample period it reads the daemon's memory
//! (`/proc/PID/status`), the shared memory in `/dev/shm` and the daemon's stats. At the end it
//! checks, and says which check failed:
//! - every frame sent was published or counted dropped by the daemon, and the client that
//!   never restarts received every published result;
//! - every clean client read its results; killed clients disturbed no one;
//! - the daemon's heap (RssAnon) is flat after warm-up, and its total RSS too;
//! - shared memory is flat (sampled at the same point of every cycle, all clients connected)
//!   and back to its starting level once everyone has left;
//! - the daemon exits 0 on SIGTERM.
//!
//! It counts every `iox2_*` file in `/dev/shm`: run it where no other iceoryx2 application
//! starts or stops meanwhile.

mod checks;
mod procs;
mod report;

pub use procs::Mem;
pub use report::{
    Check, CleanClient, DaemonSummary, Driven, PersistentClient, Sample, ShmSummary, SoakReport,
    Steady,
};

use anyhow::{Context, Result, bail, ensure};
use placed_client::{FrameHeader, Localisation, PixelFormat, ServiceNames, Stats, Transport};
use placed_dataset::Route;
use placed_detector::image::RgbImage;
use procs::{Kid, mapped_shm, proc_mem, shm_usage};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What a soak runs; the defaults are `placectl soak`'s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SoakConfig {
    /// Route directory (the demo's).
    pub data: PathBuf,
    /// The route's bank (the demo's).
    pub bank: PathBuf,
    /// The lap to replay, in a loop.
    pub lap: u32,
    /// The bank's (map) lap.
    pub map_lap: u32,
    /// Frames per second.
    pub rate: f64,
    /// Seconds to run.
    pub duration: f64,
    /// Restart the clients every this many seconds.
    pub client_restart_every: f64,
    /// Sample memory and stats every this many seconds.
    pub sample_every: f64,
    /// Allowed growth of the daemon's heap (RssAnon) after warm-up, KiB.
    pub max_heap_growth_kib: u64,
    /// The daemon binary (default: `placed` next to this process's executable).
    pub placed: Option<PathBuf>,
    /// The `placectl` binary whose `watch` command the restarted clients run (default: this
    /// process's executable).
    pub watch_client: Option<PathBuf>,
    /// Report directory.
    pub out: PathBuf,
}

impl Default for SoakConfig {
    fn default() -> SoakConfig {
        SoakConfig {
            data: PathBuf::from("placed-demo/route"),
            bank: PathBuf::from("placed-demo/route.bank"),
            lap: 2,
            map_lap: 1,
            rate: 30.0,
            duration: 600.0,
            client_restart_every: 20.0,
            sample_every: 1.0,
            max_heap_growth_kib: 1024,
            placed: None,
            watch_client: None,
            out: PathBuf::from("soak-report"),
        }
    }
}

/// The name of the summary file in the report directory.
pub const SUMMARY_FILE: &str = "summary.md";

/// How long past its cycle a clean client may take to read its results and exit.
const CLEAN_CLIENT_GRACE: Duration = Duration::from_secs(10);

/// The camera driver: the lap in a loop at `rate`, a localisation event before every frame.
fn drive(
    names: &ServiceNames,
    route: &Route,
    cfg: &SoakConfig,
    stop: &AtomicBool,
    sent: &AtomicU64,
) -> Result<Driven> {
    let frames = route.frames_of_lap(cfg.lap);
    let maps = crate::route::map_frames(route, &frames, cfg.map_lap);
    let tr = Transport::new("placectl-soak-driver")?;
    let first = RgbImage::open(&frames[0].path)?;
    let publ = tr.frame_publisher(names, first.width * first.height * 3)?;
    let locp = tr.localisation_publisher(names)?;
    publ.update_connections();
    locp.update_connections();
    let period = Duration::from_secs_f64(1.0 / cfg.rate);
    let start = Instant::now();
    let mut d = Driven::default();
    let mut k: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        for (i, f) in frames.iter().enumerate() {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            // Decoded per frame, as a camera delivers them: the soak holds no lap in memory.
            let img = RgbImage::open(&f.path)?;
            let due = start + period.mul_f64(k as f64);
            let now = Instant::now();
            if now < due {
                std::thread::sleep(due - now);
            } else if now > due + period / 2 {
                d.late += 1;
            }
            locp.send(&Localisation::at_frame(
                maps[i],
                k,
                placed_client::monotonic_ns(),
            ))?;
            let mut h = FrameHeader::new(PixelFormat::Rgb8, img.width as u32, img.height as u32, k);
            h.frame_id = f.frame as u64;
            h.timestamp_ns = placed_client::monotonic_ns();
            publ.send(&h, &img.data)?;
            k += 1;
            d.sent = k;
            sent.store(k, Ordering::Relaxed);
        }
        d.laps += 1;
    }
    Ok(d)
}

/// The client that never restarts: counts results, sequence gaps and results not OK.
fn persistent_client(
    names: &ServiceNames,
    stop: &AtomicBool,
    count: &AtomicU64,
    ready: std::sync::mpsc::Sender<()>,
) -> Result<PersistentClient> {
    let tr = Transport::new("placectl-soak-client")?;
    let sub = tr.detections_subscriber(names)?;
    let _ = ready.send(());
    let mut s = PersistentClient::default();
    let mut last: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        if let Some(d) = sub.receive_timeout(Duration::from_millis(20))? {
            s.results += 1;
            if let Some(l) = last
                && d.frame_sequence > l + 1
            {
                s.gaps += d.frame_sequence - l - 1;
            }
            last = Some(d.frame_sequence);
            if d.status != placed_client::status::OK {
                s.not_ok += 1;
            }
            count.store(s.results, Ordering::Relaxed);
        }
    }
    Ok(s)
}

fn placed_binary(cfg: &SoakConfig) -> Result<PathBuf> {
    if let Some(p) = &cfg.placed {
        ensure!(p.is_file(), "--placed {}: no such file", p.display());
        return Ok(p.clone());
    }
    let exe = std::env::current_exe()?;
    let p = exe.with_file_name("placed");
    ensure!(
        p.is_file(),
        "`placed` not found next to placectl (looked for {}): build it with `cargo build --release -p placed-daemon`, or pass --placed PATH",
        p.display()
    );
    Ok(p)
}

/// Runs the soak and writes the report (`soak.json`, `soak.csv`, `soak-memory.png`,
/// [`SUMMARY_FILE`], the daemon's and clients' logs) to `cfg.out`; returns it, checks included,
/// pass or fail.
pub fn run(cfg: &SoakConfig) -> Result<SoakReport> {
    ensure!(
        cfg.rate.is_finite() && cfg.rate > 0.0 && cfg.rate <= 1000.0,
        "--rate must be in (0, 1000] Hz"
    );
    ensure!(
        cfg.duration.is_finite() && cfg.duration >= 2.0,
        "--duration must be at least 2 s"
    );
    ensure!(
        cfg.client_restart_every.is_finite() && cfg.client_restart_every >= 1.0,
        "--client-restart-every must be at least 1 s"
    );
    ensure!(
        cfg.sample_every.is_finite() && cfg.sample_every >= 0.05,
        "--sample-every must be at least 0.05 s"
    );
    let route = Route::open(&cfg.data, None).with_context(|| {
        format!(
            "opening route {} (run `placectl demo` first, or pass --data and --bank)",
            cfg.data.display()
        )
    })?;
    let lap: Vec<PathBuf> = route
        .frames_of_lap(cfg.lap)
        .iter()
        .map(|f| f.path.clone())
        .collect();
    ensure!(
        !lap.is_empty(),
        "lap {} has no frames (laps: {:?})",
        cfg.lap,
        route.laps()
    );
    ensure!(
        cfg.bank.is_file(),
        "bank {} not found (run `placectl demo` first, or pass --bank)",
        cfg.bank.display()
    );
    let first = RgbImage::open(&lap[0])?;
    let placed = placed_binary(cfg)?;
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let out = cfg.out.canonicalize()?;
    let bank = cfg.bank.canonicalize()?;
    let placectl = match &cfg.watch_client {
        Some(p) => p.clone(),
        None => std::env::current_exe()?,
    };

    let ns = format!("placed-soak-{}", std::process::id());
    let names = ServiceNames::new(&ns, "cam0")?;
    let daemon_cfg = out.join("placed.toml");
    // A JSON string is a valid TOML basic string.
    let bank_toml = serde_json::to_string(&bank.display().to_string())?;
    placed_model_bank::atomic::write_atomic(
        &daemon_cfg,
        format!(
            "# Written by `placectl soak`.\n[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n\n[bank]\npath = {bank_toml}\nverify_on_start = true\n\n[detector]\nmax_width = {}\nmax_height = {}\n\n[stats]\ninterval_ms = 100\n",
            first.width, first.height
        )
        .as_bytes(),
    )?;
    drop(first);

    let machine = crate::latency::machine();
    let shm_baseline = shm_usage();
    let t0 = Instant::now();
    let mut daemon = Kid::spawn(
        "placed",
        Command::new(&placed).arg("--config").arg(&daemon_cfg),
        &out.join("placed.log"),
    )?;
    let pid = daemon.child.id();
    let tr = Transport::new("placectl-soak")?;
    let stats_sub = tr.stats_subscriber(&names)?;
    // The daemon is up when its first stats arrive.
    let mut stats: Option<Stats> = None;
    while stats.is_none() {
        if let Some(s) = daemon.child.try_wait()? {
            bail!(
                "placed exited ({s}) at start:\n{}",
                std::fs::read_to_string(out.join("placed.log")).unwrap_or_default()
            );
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(60),
            "placed did not start within 60 s"
        );
        stats = stats_sub.try_receive()?.map(|s| *s);
        std::thread::sleep(Duration::from_millis(20));
    }
    let start_s = t0.elapsed().as_secs_f64();

    let stop_client = Arc::new(AtomicBool::new(false));
    let client_count = Arc::new(AtomicU64::new(0));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let client = {
        let (names, stop, count) = (names.clone(), stop_client.clone(), client_count.clone());
        std::thread::spawn(move || persistent_client(&names, &stop, &count, ready_tx))
    };
    ready_rx
        .recv_timeout(Duration::from_secs(10))
        .context("the soak's own client did not start")?;

    let watch = |extra: &[&str]| {
        let mut c = Command::new(&placectl);
        c.args(["watch", "--quiet", "--namespace", &ns])
            .args(extra)
            .env("RUST_LOG", "warn");
        c
    };
    // A tenth of a cycle's frames: enough to prove the client is served, few enough that a
    // daemon dropping frames under load (counted) still publishes them within the cycle.
    let per_cycle = (cfg.rate * cfg.client_restart_every / 10.0)
        .floor()
        .max(1.0) as u64;
    let per_cycle_s = per_cycle.to_string();
    let mut killed = Kid::spawn("watch", &mut watch(&[]), &out.join("client-killed.log"))?;
    let mut clean = Kid::spawn(
        "watch",
        &mut watch(&["--count", &per_cycle_s]),
        &out.join("client-clean-0.log"),
    )?;

    let stop_driver = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let driver = {
        let (names, stop, sent) = (names.clone(), stop_driver.clone(), sent.clone());
        let (route, cfg) = (route, cfg.clone());
        std::thread::spawn(move || drive(&names, &route, &cfg, &stop, &sent))
    };

    let mut samples: Vec<Sample> = Vec::new();
    let mut steady: Vec<Steady> = Vec::new();
    // Every segment this run's processes mapped: none may outlive the run.
    let mut segments: std::collections::BTreeSet<PathBuf> = std::collections::BTreeSet::new();
    let pid_s = pid.to_string();
    let mut cycles = 0u64;
    let mut kills = 0u64;
    let mut clean_runs: Vec<CleanClient> = Vec::new();
    let soak_start = Instant::now();
    let mut next_sample = soak_start;
    let mut next_cycle = soak_start + Duration::from_secs_f64(cfg.client_restart_every);
    let end = soak_start + Duration::from_secs_f64(cfg.duration);
    let mut driver_error = None;
    while Instant::now() < end {
        if driver.is_finished() {
            driver_error = Some("the driver stopped early".to_string());
            break;
        }
        if daemon.child.try_wait()?.is_some() {
            break;
        }
        while let Some(s) = stats_sub.try_receive()? {
            stats = Some(*s);
        }
        let now = Instant::now();
        if now >= next_sample {
            let st = stats.unwrap_or_default().counters;
            let (files, bytes) = shm_usage();
            let dm = mapped_shm(&pid_s);
            segments.extend(dm.keys().cloned());
            for p in [
                "self".to_string(),
                killed.child.id().to_string(),
                clean.child.id().to_string(),
            ] {
                segments.extend(mapped_shm(&p).into_keys());
            }
            samples.push(Sample {
                t_s: soak_start.elapsed().as_secs_f64(),
                mem: proc_mem(pid).unwrap_or_default(),
                shm_files: files,
                shm_bytes: bytes,
                daemon_shm_files: dm.len() as u64,
                daemon_shm_bytes: dm.values().sum(),
                sent: sent.load(Ordering::Relaxed),
                published: st.frames_out,
                dropped: st.frames_dropped,
                persistent_client: client_count.load(Ordering::Relaxed),
            });
            next_sample += Duration::from_secs_f64(cfg.sample_every);
        }
        if now >= next_cycle {
            cycles += 1;
            killed.signal(libc::SIGKILL);
            killed.wait_for(Duration::from_secs(5));
            kills += 1;
            // A clean client normally finished long before the cycle ends; on a starved
            // machine its start (a process, a node, a subscription) can take longer than a
            // cycle, so it gets a grace period to finish rather than being judged on time.
            let status = clean.wait_for(CLEAN_CLIENT_GRACE);
            let log = out.join(format!("client-clean-{}.log", cycles - 1));
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            let results = text
                .lines()
                .rev()
                .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .and_then(|v| v["results"].as_u64());
            clean_runs.push(CleanClient {
                cycle: cycles - 1,
                exited: status.map(|s| s.success()),
                results,
            });
            if status.is_none() {
                clean.signal(libc::SIGTERM);
                clean.wait_for(Duration::from_secs(5));
            }
            // The same state at every cycle: the daemon, the driver, the client that never
            // restarts, and the files of the client just killed (the next node to start
            // cleans them up).
            let dm = mapped_shm(&pid_s);
            segments.extend(dm.keys().cloned());
            steady.push(Steady {
                t_s: soak_start.elapsed().as_secs_f64(),
                files: dm.len() as u64,
                bytes: dm.values().sum(),
            });
            killed = Kid::spawn("watch", &mut watch(&[]), &out.join("client-killed.log"))?;
            clean = Kid::spawn(
                "watch",
                &mut watch(&["--count", &per_cycle_s]),
                &out.join(format!("client-clean-{cycles}.log")),
            )?;
            next_cycle += Duration::from_secs_f64(cfg.client_restart_every);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let soak_s = soak_start.elapsed().as_secs_f64();

    // Stop the driver, let the daemon finish what it has, then everyone leaves.
    stop_driver.store(true, Ordering::Relaxed);
    let driven = match driver.join() {
        Ok(Ok(d)) => d,
        Ok(Err(e)) => return Err(e.context("the camera driver failed")),
        Err(_) => bail!("the camera driver panicked"),
    };
    let settle = Instant::now();
    loop {
        while let Some(s) = stats_sub.try_receive()? {
            stats = Some(*s);
        }
        let st = stats.unwrap_or_default().counters;
        let caught_up = st.frames_out + st.frames_dropped >= driven.sent
            && client_count.load(Ordering::Relaxed) >= st.frames_out;
        if caught_up || settle.elapsed() > Duration::from_secs(10) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // One more stats interval, so the last counters are the final ones.
    std::thread::sleep(Duration::from_millis(250));
    while let Some(s) = stats_sub.try_receive()? {
        stats = Some(*s);
    }
    let final_mem = proc_mem(pid).unwrap_or_default();
    for p in [&pid_s, "self"] {
        segments.extend(mapped_shm(p).into_keys());
    }
    stop_client.store(true, Ordering::Relaxed);
    let seen = match client.join() {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => return Err(e.context("the soak's client failed")),
        Err(_) => bail!("the soak's client panicked"),
    };
    killed.signal(libc::SIGKILL);
    killed.wait_for(Duration::from_secs(5));
    clean.signal(libc::SIGTERM);
    clean.wait_for(Duration::from_secs(5));
    daemon.signal(libc::SIGTERM);
    let exit = daemon.wait_for(Duration::from_secs(20));
    drop(stats_sub);
    drop(tr);
    drop(killed);
    drop(clean);
    // A node that just left may take a moment to remove its files.
    let left = || -> Vec<PathBuf> { segments.iter().filter(|p| p.exists()).cloned().collect() };
    let mut left_over = left();
    let t_end = Instant::now();
    while !left_over.is_empty() && t_end.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(100));
        left_over = left();
    }
    let shm_end = shm_usage();
    let st = stats.unwrap_or_default();

    let observed = checks::Observed {
        driver_error,
        soak_s,
        counters: st.counters,
        driven,
        seen,
        clean_runs: &clean_runs,
        per_cycle,
        kills,
        lap_frames: lap.len(),
        samples: &samples,
        final_mem,
        steady: &steady,
        left_over: &left_over,
        segments: segments.len(),
        shm_baseline,
        shm_end,
        exit,
    };
    let checks = checks::judge(cfg, &observed);
    let warm_s = checks::warm_up_s(cfg, lap.len());
    let pass = checks.iter().all(|c| c.pass);
    let c = &st.counters;
    let report = SoakReport {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        loadavg_at_end: crate::sys::load_averages(),
        machine,
        route: cfg.data.display().to_string(),
        bank: bank.display().to_string(),
        lap: cfg.lap,
        lap_frames: lap.len(),
        rate_hz: cfg.rate,
        duration_s: soak_s,
        daemon_start_s: start_s,
        warm_up_s: warm_s,
        client_restart_every_s: cfg.client_restart_every,
        driver: driven,
        daemon: DaemonSummary {
            frames_in: c.frames_in,
            published: c.frames_out,
            dropped: c.frames_dropped,
            rejected: c.frames_rejected,
            model_swaps: c.model_swaps,
            model_misses: c.model_misses,
            model_hits: c.model_hits,
            prefetches: c.model_prefetches,
            fallback_frames: c.fallback_frames,
            daemon_p50_us: st.daemon_p50_ns as f64 / 1e3,
            daemon_p99_us: st.daemon_p99_ns as f64 / 1e3,
            daemon_max_us: st.daemon_max_ns as f64 / 1e3,
            exit: format!("{exit:?}"),
            memory_at_end_kib: final_mem,
        },
        persistent_client: seen,
        clean_clients: clean_runs,
        killed_clients: kills,
        shm: ShmSummary {
            baseline_files: shm_baseline.0,
            baseline_bytes: shm_baseline.1,
            end_files: shm_end.0,
            end_bytes: shm_end.1,
            steady,
        },
        samples: samples.len(),
        checks,
        pass,
        timeline: samples,
    };
    report::write_outputs(&out, &report)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_are_the_commands() {
        let c = SoakConfig::default();
        assert_eq!((c.lap, c.map_lap), (2, 1));
        assert_eq!((c.rate, c.duration), (30.0, 600.0));
        assert_eq!((c.client_restart_every, c.sample_every), (20.0, 1.0));
        assert_eq!(c.max_heap_growth_kib, 1024);
        assert_eq!(c.out, PathBuf::from("soak-report"));
        let c: SoakConfig = serde_json::from_str(r#"{"duration": 20}"#).unwrap();
        assert_eq!((c.duration, c.rate), (20.0, 30.0));
    }

    #[test]
    fn bad_configs_are_refused_before_anything_starts() {
        let e = run(&SoakConfig {
            rate: 0.0,
            ..SoakConfig::default()
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "--rate must be in (0, 1000] Hz");
        let e = run(&SoakConfig {
            duration: 1.0,
            ..SoakConfig::default()
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "--duration must be at least 2 s");
    }
}
