//! `placectl soak`: the daemon as a process under a long, realistic load, watched from outside.
//!
//! It starts `placed` (the real binary) on a route's bank, replays a lap of the route in a loop
//! at the camera's rate (open loop, a localisation event per frame, so the model swaps at every
//! place change), keeps one client that never restarts, and restarts others periodically: one
//! is killed with SIGKILL mid-stream each cycle, one reads a fixed number of results and exits
//! cleanly. Every second it samples the daemon's memory (`/proc/PID/status`), the shared memory
//! in `/dev/shm` and the daemon's stats. At the end it checks, and says which check failed:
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

use anyhow::{Context, Result, bail, ensure};
use clap::Args;
use placed_client::{FrameHeader, Localisation, PixelFormat, ServiceNames, Stats, Transport};
use placed_dataset::Route;
use placed_detector::image::RgbImage;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `placectl soak`.
#[derive(Args, Debug, Clone)]
pub struct SoakArgs {
    /// Route directory (the demo's).
    #[arg(long, value_name = "DIR", default_value = "placed-demo/route")]
    pub data: PathBuf,
    /// The route's bank (the demo's).
    #[arg(long, value_name = "BANK", default_value = "placed-demo/route.bank")]
    pub bank: PathBuf,
    /// The lap to replay, in a loop.
    #[arg(long, default_value_t = 2)]
    pub lap: u32,
    /// The bank's (map) lap.
    #[arg(long, default_value_t = 1)]
    pub map_lap: u32,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Seconds to run.
    #[arg(long, default_value_t = 600.0)]
    pub duration: f64,
    /// Restart the clients every this many seconds.
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub client_restart_every: f64,
    /// Sample memory and stats every this many seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub sample_every: f64,
    /// Allowed growth of the daemon's heap (RssAnon) after warm-up, KiB.
    #[arg(long, value_name = "KIB", default_value_t = 1024)]
    pub max_heap_growth_kib: u64,
    /// The daemon binary (default: `placed` next to this `placectl`).
    #[arg(long, value_name = "PATH")]
    pub placed: Option<PathBuf>,
    /// Report directory.
    #[arg(long, default_value = "soak-report")]
    pub out: PathBuf,
}

/// A child process killed when dropped, so an error leaves nothing behind.
struct Kid {
    child: Child,
}

impl Kid {
    fn spawn(name: &'static str, cmd: &mut Command, log: &Path) -> Result<Kid> {
        let err =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(err))
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        Ok(Kid { child })
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid; no memory is touched.
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    /// Waits up to `d` for the process to exit.
    fn wait_for(&mut self, d: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if t.elapsed() > d {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// How long past its cycle a clean client may take to read its results and exit.
const CLEAN_CLIENT_GRACE: Duration = Duration::from_secs(10);

impl Drop for Kid {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Memory of a process from `/proc/PID/status`, KiB.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
struct Mem {
    rss: u64,
    anon: u64,
    file: u64,
    shmem: u64,
}

fn proc_mem(pid: u32) -> Option<Mem> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some(Mem {
        rss: field("VmRSS:")?,
        anon: field("RssAnon:").unwrap_or(0),
        file: field("RssFile:").unwrap_or(0),
        shmem: field("RssShmem:").unwrap_or(0),
    })
}

/// `iox2_*` files in /dev/shm: (count, bytes allocated).
fn shm_usage() -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let mut n = 0;
    let mut bytes = 0;
    if let Ok(d) = std::fs::read_dir("/dev/shm") {
        for e in d.filter_map(|e| e.ok()) {
            if e.file_name().to_string_lossy().starts_with("iox2_") {
                n += 1;
                bytes += e.metadata().map(|m| m.blocks() * 512).unwrap_or(0);
            }
        }
    }
    (n, bytes)
}

/// The iceoryx2 shared-memory files a process maps (`/proc/PID/maps`), with the bytes mapped
/// of each: this run's own segments, whatever else runs on the machine.
fn mapped_shm(pid: &str) -> std::collections::BTreeMap<PathBuf, u64> {
    let mut m = std::collections::BTreeMap::new();
    let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/maps")) else {
        return m;
    };
    for line in text.lines() {
        let Some(i) = line.find("/dev/shm/iox2_") else {
            continue;
        };
        let path = line[i..].trim_end_matches(" (deleted)");
        let range = line.split_whitespace().next().unwrap_or("");
        let len = range
            .split_once('-')
            .and_then(|(a, b)| {
                Some(u64::from_str_radix(b, 16).ok()? - u64::from_str_radix(a, 16).ok()?)
            })
            .unwrap_or(0);
        *m.entry(PathBuf::from(path)).or_insert(0) += len;
    }
    m
}

/// One sample of the time series.
#[derive(Clone, Copy, Debug, serde::Serialize)]
struct Sample {
    t_s: f64,
    mem: Mem,
    /// iceoryx2 files in /dev/shm, all of them (other applications' too).
    shm_files: u64,
    shm_bytes: u64,
    /// The files the daemon maps, and the bytes it maps of them.
    daemon_shm_files: u64,
    daemon_shm_bytes: u64,
    sent: u64,
    published: u64,
    dropped: u64,
    persistent_client: u64,
}

/// What the driver thread did.
#[derive(Debug, Default)]
struct Driven {
    sent: u64,
    late: u64,
    laps: u64,
}

/// The camera driver: the lap in a loop at `rate`, a localisation event before every frame.
fn drive(
    names: &ServiceNames,
    route: &Route,
    a: &SoakArgs,
    stop: &AtomicBool,
    sent: &AtomicU64,
) -> Result<Driven> {
    let frames = route.frames_of_lap(a.lap);
    let maps = crate::cmd::replay::map_frames(route, &frames, a.map_lap);
    let tr = Transport::new("placectl-soak-driver")?;
    let first = RgbImage::open(&frames[0].path)?;
    let publ = tr.frame_publisher(names, first.width * first.height * 3)?;
    let locp = tr.localisation_publisher(names)?;
    publ.update_connections();
    locp.update_connections();
    let period = Duration::from_secs_f64(1.0 / a.rate);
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

/// What the client that never restarts saw.
#[derive(Debug, Default)]
struct Seen {
    results: u64,
    missed: u64,
    rejected: u64,
}

fn persistent_client(
    names: &ServiceNames,
    stop: &AtomicBool,
    count: &AtomicU64,
    ready: std::sync::mpsc::Sender<()>,
) -> Result<Seen> {
    let tr = Transport::new("placectl-soak-client")?;
    let sub = tr.detections_subscriber(names)?;
    let _ = ready.send(());
    let mut s = Seen::default();
    let mut last: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) {
        if let Some(d) = sub.receive_timeout(Duration::from_millis(20))? {
            s.results += 1;
            if let Some(l) = last
                && d.frame_sequence > l + 1
            {
                s.missed += d.frame_sequence - l - 1;
            }
            last = Some(d.frame_sequence);
            if d.status != placed_client::status::OK {
                s.rejected += 1;
            }
            count.store(s.results, Ordering::Relaxed);
        }
    }
    Ok(s)
}

fn placed_binary(a: &SoakArgs) -> Result<PathBuf> {
    if let Some(p) = &a.placed {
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

/// Runs the command: prints the summary, fails when a check fails.
pub fn run(a: &SoakArgs) -> Result<()> {
    let report = soak(a)?;
    println!("{}", std::fs::read_to_string(a.out.join("summary.md"))?);
    let failed: Vec<String> = report["checks"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|c| c["pass"] == false)
        .map(|c| format!("{}: {}", c["name"], c["detail"]))
        .collect();
    if !failed.is_empty() {
        bail!("soak failed:\n  {}", failed.join("\n  "));
    }
    Ok(())
}

/// Runs the soak and writes the report; returns its JSON (checks included, pass or fail).
pub fn soak(a: &SoakArgs) -> Result<Value> {
    ensure!(
        a.rate.is_finite() && a.rate > 0.0 && a.rate <= 1000.0,
        "--rate must be in (0, 1000] Hz"
    );
    ensure!(
        a.duration.is_finite() && a.duration >= 2.0,
        "--duration must be at least 2 s"
    );
    ensure!(
        a.client_restart_every.is_finite() && a.client_restart_every >= 1.0,
        "--client-restart-every must be at least 1 s"
    );
    ensure!(
        a.sample_every.is_finite() && a.sample_every >= 0.05,
        "--sample-every must be at least 0.05 s"
    );
    let route = Route::open(&a.data, None).with_context(|| {
        format!(
            "opening route {} (run `placectl demo` first, or pass --data and --bank)",
            a.data.display()
        )
    })?;
    let lap: Vec<PathBuf> = route
        .frames_of_lap(a.lap)
        .iter()
        .map(|f| f.path.clone())
        .collect();
    ensure!(
        !lap.is_empty(),
        "lap {} has no frames (laps: {:?})",
        a.lap,
        route.laps()
    );
    ensure!(
        a.bank.is_file(),
        "bank {} not found (run `placectl demo` first, or pass --bank)",
        a.bank.display()
    );
    let first = RgbImage::open(&lap[0])?;
    let placed = placed_binary(a)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let out = a.out.canonicalize()?;
    let bank = a.bank.canonicalize()?;
    let placectl = std::env::current_exe()?;

    let ns = format!("placed-soak-{}", std::process::id());
    let names = ServiceNames::new(&ns, "cam0")?;
    let cfg = out.join("placed.toml");
    // A JSON string is a valid TOML basic string.
    let bank_toml = serde_json::to_string(&bank.display().to_string())?;
    placed_model_bank::atomic::write_atomic(
        &cfg,
        format!(
            "# Written by `placectl soak`.\n[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n\n[bank]\npath = {bank_toml}\nverify_on_start = true\n\n[detector]\nmax_width = {}\nmax_height = {}\n\n[stats]\ninterval_ms = 100\n",
            first.width, first.height
        )
        .as_bytes(),
    )?;
    drop(first);

    let machine = crate::cmd::latency::machine();
    let shm_baseline = shm_usage();
    let t0 = Instant::now();
    let mut daemon = Kid::spawn(
        "placed",
        Command::new(&placed).arg("--config").arg(&cfg),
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
    let per_cycle = (a.rate * a.client_restart_every / 10.0).floor().max(1.0) as u64;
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
        let (route, a) = (route, a.clone());
        std::thread::spawn(move || drive(&names, &route, &a, &stop, &sent))
    };

    let mut samples: Vec<Sample> = Vec::new();
    let mut steady: Vec<(f64, u64, u64)> = Vec::new();
    // Every segment this run's processes mapped: none may outlive the run.
    let mut segments: std::collections::BTreeSet<PathBuf> = std::collections::BTreeSet::new();
    let pid_s = pid.to_string();
    let mut cycles = 0u64;
    let mut kills = 0u64;
    let mut clean_runs: Vec<Value> = Vec::new();
    let soak_start = Instant::now();
    let mut next_sample = soak_start;
    let mut next_cycle = soak_start + Duration::from_secs_f64(a.client_restart_every);
    let end = soak_start + Duration::from_secs_f64(a.duration);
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
            let st = stats.unwrap_or_default();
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
            next_sample += Duration::from_secs_f64(a.sample_every);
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
                .find_map(|l| serde_json::from_str::<Value>(l).ok())
                .and_then(|v| v["results"].as_u64());
            clean_runs.push(json!({
                "cycle": cycles - 1,
                "exited": status.map(|s| s.success()),
                "results": results,
            }));
            if status.is_none() {
                clean.signal(libc::SIGTERM);
                clean.wait_for(Duration::from_secs(5));
            }
            // The same state at every cycle: the daemon, the driver, the client that never
            // restarts, and the files of the client just killed (the next node to start
            // cleans them up).
            let dm = mapped_shm(&pid_s);
            segments.extend(dm.keys().cloned());
            steady.push((
                soak_start.elapsed().as_secs_f64(),
                dm.len() as u64,
                dm.values().sum(),
            ));
            killed = Kid::spawn("watch", &mut watch(&[]), &out.join("client-killed.log"))?;
            clean = Kid::spawn(
                "watch",
                &mut watch(&["--count", &per_cycle_s]),
                &out.join(format!("client-clean-{cycles}.log")),
            )?;
            next_cycle += Duration::from_secs_f64(a.client_restart_every);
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
        let st = stats.unwrap_or_default();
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

    // The checks.
    let mut checks: Vec<Value> = Vec::new();
    let mut check = |name: &str, pass: bool, detail: String| {
        checks.push(json!({"name": name, "pass": pass, "detail": detail}));
    };
    check(
        "ran the whole duration",
        driver_error.is_none() && soak_s + 1.0 >= a.duration,
        match &driver_error {
            Some(e) => e.clone(),
            None => format!("{soak_s:.1} s of {:.1} s", a.duration),
        },
    );
    check(
        "every frame accounted for",
        st.frames_out + st.frames_dropped == driven.sent,
        format!(
            "sent {}, published {} + dropped {} (of which rejected {}) = {}",
            driven.sent,
            st.frames_out,
            st.frames_dropped,
            st.frames_rejected,
            st.frames_out + st.frames_dropped
        ),
    );
    check(
        "the client that never restarts got every result",
        seen.results == st.frames_out && seen.missed == st.frames_dropped,
        format!(
            "received {} of {} published; gaps {} (the daemon dropped {})",
            seen.results, st.frames_out, seen.missed, st.frames_dropped
        ),
    );
    let complete = clean_runs
        .iter()
        .filter(|r| r["exited"] == true && r["results"].as_u64() == Some(per_cycle))
        .count();
    check(
        "every restarted client read its results",
        complete == clean_runs.len() && !clean_runs.is_empty(),
        format!(
            "{complete} of {} clean clients read {per_cycle} results and exited 0; {kills} clients killed with SIGKILL mid-stream",
            clean_runs.len()
        ),
    );
    // Warm-up: one lap of the route and 10% of the run, so the bank's pages and every
    // connection exist.
    let lap_s = lap.len() as f64 / a.rate;
    let warm_s = lap_s.max(a.duration * 0.1).min(a.duration * 0.5);
    let after: Vec<&Sample> = samples.iter().filter(|s| s.t_s >= warm_s).collect();
    match after.first() {
        Some(w) => {
            let max_anon = after
                .iter()
                .map(|s| s.mem.anon)
                .chain([final_mem.anon])
                .max()
                .unwrap_or(0);
            let max_rss = after
                .iter()
                .map(|s| s.mem.rss)
                .chain([final_mem.rss])
                .max()
                .unwrap_or(0);
            let growth = max_anon.saturating_sub(w.mem.anon);
            check(
                "daemon heap flat",
                growth <= a.max_heap_growth_kib,
                format!(
                    "RssAnon {} KiB at {:.0} s (after warm-up), at most {max_anon} KiB after, at the end {} KiB: +{growth} KiB (allowed {}); VmRSS {} -> max {max_rss} KiB",
                    w.mem.anon, w.t_s, final_mem.anon, a.max_heap_growth_kib, w.mem.rss
                ),
            );
        }
        None => check("daemon heap flat", false, "no sample after warm-up".into()),
    }
    // After warm-up, what the daemon maps may not grow from the first half of the run to the
    // second: a segment or connection leaked per client restart raises both the floor and the
    // ceiling of the samples. (A connection to a client just killed lingers until iceoryx2
    // notices, so single samples vary by one file; that moves one of them, not both.)
    let st_after: Vec<&(f64, u64, u64)> = steady.iter().filter(|s| s.0 >= warm_s).collect();
    if st_after.len() >= 2 {
        let half = st_after.len() / 2;
        let (first, second) = st_after.split_at(half.max(1));
        let range = |f: fn(&(f64, u64, u64)) -> u64, v: &[&(f64, u64, u64)]| {
            let it = v.iter().map(|s| f(s));
            (it.clone().min().unwrap_or(0), it.max().unwrap_or(0))
        };
        let (f1, b1) = (range(|s| s.1, first), range(|s| s.2, first));
        let (f2, b2) = (range(|s| s.1, second), range(|s| s.2, second));
        let grew = |a: (u64, u64), b: (u64, u64)| b.0 > a.0 && b.1 > a.1;
        let mib = |b: u64| b as f64 / 1048576.0;
        check(
            "shared memory flat",
            !grew(f1, f2) && !grew(b1, b2),
            format!(
                "what the daemon maps, sampled at each of {} client cycles after warm-up: {}-{} files / {:.2}-{:.2} MiB in the first half, {}-{} files / {:.2}-{:.2} MiB in the second",
                st_after.len(),
                f1.0,
                f1.1,
                mib(b1.0),
                mib(b1.1),
                f2.0,
                f2.1,
                mib(b2.0),
                mib(b2.1)
            ),
        );
    } else {
        check(
            "shared memory flat",
            false,
            format!(
                "{} client cycles after warm-up ({warm_s:.0} s): too few to compare (run longer or restart clients more often)",
                st_after.len()
            ),
        );
    }
    check(
        "shared memory released",
        left_over.is_empty() && !segments.is_empty(),
        format!(
            "{} of the {} segments this run's processes mapped are left after everyone left{}; all iox2 files in /dev/shm (any application's): {} before, {} after",
            left_over.len(),
            segments.len(),
            left_over
                .first()
                .map(|p| format!(" (e.g. {})", p.display()))
                .unwrap_or_default(),
            shm_baseline.0,
            shm_end.0
        ),
    );
    check(
        "daemon exits 0 on SIGTERM",
        exit.is_some_and(|s| s.success()),
        format!("{exit:?}"),
    );
    let pass = checks.iter().all(|c| c["pass"] == true);

    let report = json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "loadavg_at_end": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().split_whitespace().take(3).collect::<Vec<_>>().join(" "),
        "machine": machine,
        "route": a.data.display().to_string(),
        "bank": bank.display().to_string(),
        "lap": a.lap, "lap_frames": lap.len(), "rate_hz": a.rate,
        "duration_s": soak_s, "daemon_start_s": start_s, "warm_up_s": warm_s,
        "client_restart_every_s": a.client_restart_every,
        "driver": {"sent": driven.sent, "late": driven.late, "laps": driven.laps},
        "daemon": {
            "frames_in": st.frames_in, "published": st.frames_out, "dropped": st.frames_dropped,
            "rejected": st.frames_rejected, "model_swaps": st.model_swaps,
            "model_misses": st.model_misses, "model_hits": st.model_hits,
            "prefetches": st.model_prefetches, "fallback_frames": st.fallback_frames,
            "daemon_p50_us": st.daemon_p50_ns as f64 / 1e3,
            "daemon_p99_us": st.daemon_p99_ns as f64 / 1e3,
            "daemon_max_us": st.daemon_max_ns as f64 / 1e3,
            "exit": format!("{exit:?}"),
            "memory_at_end_kib": final_mem,
        },
        "persistent_client": {"results": seen.results, "gaps": seen.missed, "not_ok": seen.rejected},
        "clean_clients": clean_runs, "killed_clients": kills,
        "shm": {"baseline_files": shm_baseline.0, "baseline_bytes": shm_baseline.1,
                "end_files": shm_end.0, "end_bytes": shm_end.1,
                "steady": steady.iter().map(|s| json!({"t_s": s.0, "files": s.1, "bytes": s.2})).collect::<Vec<_>>()},
        "samples": samples.len(),
        "checks": checks,
        "pass": pass,
    });
    write_outputs(&out, &report, &samples)?;
    Ok(report)
}

fn write_outputs(out: &Path, report: &Value, samples: &[Sample]) -> Result<()> {
    use placed_model_bank::atomic::write_atomic;
    write_atomic(
        &out.join("soak.json"),
        serde_json::to_string_pretty(report)?.as_bytes(),
    )?;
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
    write_atomic(&out.join("soak.csv"), csv.as_bytes())?;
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
    let mut md = String::from("# placed soak\n\n");
    md.push_str(&format!(
        "`{}`\n\nMachine: {}, {} cores, load average at start {}, at end {}. Route {} lap {} ({} frames) at {} Hz for {:.0} s, clients restarted every {} s.\n\n",
        report["command"].as_str().unwrap_or(""),
        report["machine"]["cpu"].as_str().unwrap_or("?"),
        report["machine"]["cores"],
        report["machine"]["loadavg_at_start"].as_str().unwrap_or("?"),
        report["loadavg_at_end"].as_str().unwrap_or("?"),
        report["route"].as_str().unwrap_or(""),
        report["lap"],
        report["lap_frames"],
        report["rate_hz"],
        report["duration_s"].as_f64().unwrap_or(0.0),
        report["client_restart_every_s"],
    ));
    md.push_str("| check | result | detail |\n|---|---|---|\n");
    for c in report["checks"].as_array().into_iter().flatten() {
        md.push_str(&format!(
            "| {} | {} | {} |\n",
            c["name"].as_str().unwrap_or(""),
            if c["pass"] == true { "pass" } else { "FAIL" },
            c["detail"].as_str().unwrap_or("")
        ));
    }
    let d = &report["daemon"];
    md.push_str(&format!(
        "\nDaemon: {} frames published, {} dropped, {} model swaps ({} misses on the hot path, {} prefetches); time per frame p50 {:.0} us, p99 {:.0} us, max {:.0} us.\n\nFiles: soak.json, soak.csv (one row per sample), soak-memory.png, placed.log, client logs.\n",
        d["published"], d["dropped"], d["model_swaps"], d["model_misses"], d["prefetches"],
        d["daemon_p50_us"].as_f64().unwrap_or(0.0),
        d["daemon_p99_us"].as_f64().unwrap_or(0.0),
        d["daemon_max_us"].as_f64().unwrap_or(0.0),
    ));
    write_atomic(&out.join("summary.md"), md.as_bytes())?;
    Ok(())
}
