//! `placectl bench latency`: end-to-end and per-stage latency distributions of `placed`, against
//! a raw iceoryx2 echo of the same payload, rate and wait mode, in the same run.
//!
//! Per configuration (rate x wait mode x clients) it runs, one after the other:
//! - **raw**: a publisher of frames (the same size and header) → an echo thread that takes each
//!   frame and publishes a `Detections`-sized sample → the clients. Two hops, like the daemon,
//!   no compute.
//! - **placed**: the daemon (in this process, its own thread pinned to the last core) on a
//!   bank, the same publisher (open loop: a late frame is sent at once, the schedule is not
//!   shifted, so queueing shows), a localisation event every `--swap-every` frames walking the
//!   route, and the clients.
//!
//! Each client records, with HdrHistogram, capture-to-client latency; the first also records the
//! daemon's stages from the result (queueing: capture → taken by the daemon; lookup/swap;
//! pyramid; scoring; NMS; publish) and the overhead `end-to-end − compute`. Then a swap pass
//! (LRU hits against misses with a cold page cache, prefetch off) and a route pass (miss rate
//! with prefetch on and off). Output: JSON, CSV, HdrHistogram percentile files, PNG plots and a
//! markdown summary with the machine's description; no verdict from a run that is too short or
//! too noisy.

use anyhow::{Context, Result};
use clap::Args;
use hdrhistogram::Histogram;
use placed_client::{
    Detections, FrameHeader, Localisation, PixelFormat, ServiceNames, Transport, flags,
    monotonic_ns,
};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

/// Arguments of `placectl bench latency`.
#[derive(Args, Debug, Clone)]
pub struct LatencyArgs {
    /// Frame rates to run, Hz.
    #[arg(long, value_delimiter = ',', default_value = "30,1000")]
    pub rate: Vec<f64>,
    /// Seconds per run (each configuration runs raw and placed for this long).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Frame size, `WxH`.
    #[arg(long, default_value = "640x480")]
    pub resolution: String,
    /// Wait modes: `event` (WaitSet), `poll` (spin).
    #[arg(long, value_delimiter = ',', default_value = "event,poll")]
    pub wait: Vec<String>,
    /// Client counts.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub clients: Vec<usize>,
    /// A localisation event (next place along the route) every K frames.
    #[arg(long, default_value_t = 10)]
    pub swap_every: u64,
    /// The bank (default: a synthetic bank of 200 random 32x64 models written to --out).
    #[arg(long)]
    pub bank: Option<PathBuf>,
    /// Report directory.
    #[arg(long, default_value = "latency-report")]
    pub out: PathBuf,
    /// Skip the raw iceoryx2 baseline.
    #[arg(long)]
    pub no_baseline: bool,
    /// Skip the swap and route passes.
    #[arg(long)]
    pub no_swap: bool,
    /// Measure the daemon running on this namespace (default: start one here).
    #[arg(long, value_name = "NAMESPACE")]
    pub attach: Option<String>,
    /// The attached daemon's camera name.
    #[arg(long, default_value = "cam0")]
    pub camera: String,
}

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

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("histogram bounds")
}

/// Percentile summary in microseconds (Apex.AI performance_test's statistics, plus percentiles).
fn stats(h: &Histogram<u64>) -> Value {
    if h.is_empty() {
        return json!({"count": 0});
    }
    let us = |v: u64| v as f64 / 1e3;
    json!({
        "count": h.len(),
        "mean_us": h.mean() / 1e3,
        "stdev_us": h.stdev() / 1e3,
        "min_us": us(h.min()),
        "p50_us": us(h.value_at_quantile(0.5)),
        "p90_us": us(h.value_at_quantile(0.9)),
        "p99_us": us(h.value_at_quantile(0.99)),
        "p999_us": us(h.value_at_quantile(0.999)),
        "max_us": us(h.max()),
    })
}

/// HdrHistogram's classic percentile distribution (`.hgrm`), values in microseconds.
fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    for v in h.iter_quantiles(5) {
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 {
            1.0 / (1.0 - q)
        } else {
            f64::INFINITY
        };
        s.push_str(&format!(
            "{:>12.3} {:>14.12} {:>10} {:>14.2}\n",
            v.value_iterated_to() as f64 / 1e3,
            q,
            v.count_since_last_iteration(),
            inv
        ));
    }
    s.push_str(&format!(
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]\n#[Max     = {:>12.3}, Total count    = {:>12}]\n",
        h.mean() / 1e3,
        h.stdev() / 1e3,
        h.max() as f64 / 1e3,
        h.len()
    ));
    s
}

/// The spectrum points `(1/(1-q), value_us)` for a plot.
fn spectrum(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    h.iter_quantiles(5)
        .filter(|v| v.quantile_iterated_to() < 1.0)
        .map(|v| {
            (
                1.0 / (1.0 - v.quantile_iterated_to()),
                v.value_iterated_to() as f64 / 1e3,
            )
        })
        .collect()
}

fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct.
    let mut r: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe {
        libc::getrusage(libc::RUSAGE_SELF, &mut r);
    }
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 / 1e6;
    t(r.ru_utime) + t(r.ru_stime)
}

fn pin(core: usize) -> Pinned {
    // SAFETY: cpu_set_t values on the stack, for the calling thread.
    unsafe {
        let mut before: libc::cpu_set_t = std::mem::zeroed();
        libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut before);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        Pinned(before)
    }
}

/// Restores the thread's previous CPU affinity when dropped: the publisher runs on the
/// harness's main thread, and threads it spawns later (the next run's daemon) inherit its mask.
struct Pinned(libc::cpu_set_t);

impl Drop for Pinned {
    fn drop(&mut self) {
        // SAFETY: restores a mask read from this same thread.
        unsafe {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.0);
        }
    }
}

/// CPU seconds the whole machine has spent busy (`/proc/stat`: all but idle and iowait), NaN
/// when unreadable.
fn machine_busy_seconds() -> f64 {
    let Some(line) = std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|t| t.lines().next().map(str::to_string))
    else {
        return f64::NAN;
    };
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    if v.len() < 8 {
        return f64::NAN;
    }
    // user nice system idle iowait irq softirq steal
    let busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7];
    // SAFETY: sysconf reads a system constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    busy as f64 / hz
}

/// The machine's online cores, read once. Not `available_parallelism`: that follows this
/// thread's affinity, which the runs narrow to one core (and threads spawned later inherit).
fn cores() -> usize {
    static N: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *N.get_or_init(|| {
        // SAFETY: sysconf reads a system constant.
        let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        if n >= 1 { n as usize } else { 1 }
    })
}

/// What one run gives: its JSON summary and, for the report, the first client's histograms.
struct RunOut {
    json: Value,
    e2e: Histogram<u64>,
    overhead: Option<Histogram<u64>>,
    series: Vec<(f64, f64)>,
}

/// p99 of the first and second half of a time series (for the noise check).
fn halves_p99(series: &[(f64, f64)]) -> (f64, f64) {
    let q = |v: &[(f64, f64)]| {
        let mut x: Vec<f64> = v.iter().map(|p| p.1).collect();
        x.sort_by(f64::total_cmp);
        if x.is_empty() {
            0.0
        } else {
            x[((x.len() as f64 * 0.99) as usize).min(x.len() - 1)]
        }
    };
    let m = series.len() / 2;
    (q(&series[..m]), q(&series[m..]))
}

/// One client's record.
struct ClientRec {
    e2e: Histogram<u64>,
    received: u64,
    series: Vec<(f64, f64)>,
    stages: Option<Stages>,
}

struct Stages {
    queue: Histogram<u64>,
    lookup_hit: Histogram<u64>,
    lookup_miss: Histogram<u64>,
    pyramid: Histogram<u64>,
    score: Histogram<u64>,
    nms: Histogram<u64>,
    publish: Histogram<u64>,
    compute: Histogram<u64>,
    overhead: Histogram<u64>,
    misses: u64,
}

impl Stages {
    fn new() -> Stages {
        Stages {
            queue: hist(),
            lookup_hit: hist(),
            lookup_miss: hist(),
            pyramid: hist(),
            score: hist(),
            nms: hist(),
            publish: hist(),
            compute: hist(),
            overhead: hist(),
            misses: 0,
        }
    }

    fn record(&mut self, d: &Detections, e2e: u64) {
        let r = |h: &mut Histogram<u64>, v: u64| h.saturating_record(v.max(1));
        let compute = d.pyramid_ns as u64 + d.score_ns as u64 + d.nms_ns as u64;
        r(
            &mut self.queue,
            d.received_ns.saturating_sub(d.frame_timestamp_ns),
        );
        if d.flags & flags::MISS != 0 {
            self.misses += 1;
            r(&mut self.lookup_miss, d.lookup_ns as u64);
        } else {
            r(&mut self.lookup_hit, d.lookup_ns as u64);
        }
        r(&mut self.pyramid, d.pyramid_ns as u64);
        r(&mut self.score, d.score_ns as u64);
        r(&mut self.nms, d.nms_ns as u64);
        r(
            &mut self.publish,
            d.published_ns
                .saturating_sub(d.received_ns)
                .saturating_sub(compute + d.lookup_ns as u64),
        );
        r(&mut self.compute, compute);
        r(&mut self.overhead, e2e.saturating_sub(compute));
    }
}

/// Whether clients spin too in poll mode: only with a core for each spinner (the daemon or
/// echo, the clients) besides the publisher's. On two cores only the daemon (or echo) spins and
/// the clients wait on events, in both the raw and the placed runs alike.
fn client_polls(poll: bool) -> bool {
    poll && cores() >= 3
}

/// Receives results until `stop`, then drains.
fn client_loop(
    names: &ServiceNames,
    poll: bool,
    with_stages: bool,
    ready: &Barrier,
    stop: &AtomicBool,
    t0: u64,
) -> Result<ClientRec> {
    // Clients share core 0 with the publisher; the daemon (or echo) has the last core.
    let _pinned = pin(0);
    let tr = Transport::new("latency-client")?;
    let sub = tr.detections_subscriber(names)?;
    ready.wait();
    let mut rec = ClientRec {
        e2e: hist(),
        received: 0,
        series: Vec::new(),
        stages: with_stages.then(Stages::new),
    };
    let mut idle_after_stop = 0;
    loop {
        let got = if poll {
            sub.try_receive()?
        } else {
            sub.receive_timeout(Duration::from_millis(20))?
        };
        match got {
            Some(d) => {
                let now = monotonic_ns();
                let e2e = now.saturating_sub(d.frame_timestamp_ns);
                rec.e2e.saturating_record(e2e.max(1));
                rec.received += 1;
                if rec.series.len() < 200_000 {
                    rec.series.push((
                        d.frame_timestamp_ns.saturating_sub(t0) as f64 / 1e9,
                        e2e as f64 / 1e3,
                    ));
                }
                if let Some(s) = rec.stages.as_mut() {
                    s.record(&d, e2e);
                }
                idle_after_stop = 0;
            }
            None => {
                if stop.load(Ordering::Relaxed) {
                    idle_after_stop += 1;
                    if idle_after_stop > if poll { 200_000 } else { 5 } {
                        break;
                    }
                }
                if poll {
                    // A polling client yields its core to the publisher when it has work
                    // (on two cores only the daemon can own a core outright).
                    std::thread::yield_now();
                }
            }
        }
    }
    Ok(rec)
}

/// The open-loop frame publisher (this thread). Returns (sent, late).
fn publish_frames(
    names: &ServiceNames,
    tr: &Transport,
    w: u32,
    h: u32,
    rate: f64,
    duration: f64,
    swap: Option<(u64, &[u64])>,
) -> Result<(u64, u64)> {
    let len = (w * h * 3) as usize;
    let pixels: Vec<u8> = (0..len).map(|i| ((i * 7919) >> 3) as u8).collect();
    let publ = tr.frame_publisher(names, len)?;
    let locp = tr.localisation_publisher(names)?;
    publ.update_connections();
    locp.update_connections();
    let period = Duration::from_secs_f64(1.0 / rate);
    let n = (duration * rate).round().max(1.0) as u64;
    let start = Instant::now();
    let mut late = 0;
    for k in 0..n {
        let due = start + period.mul_f64(k as f64);
        let now = Instant::now();
        if now < due {
            let left = due - now;
            if left > Duration::from_micros(200) {
                std::thread::sleep(left - Duration::from_micros(100));
            }
            while Instant::now() < due {
                std::hint::spin_loop();
            }
        } else if now > due + period / 2 {
            late += 1;
        }
        if let Some((every, route)) = swap
            && k % every == 0
            && !route.is_empty()
        {
            let mf = route[((k / every) as usize) % route.len()];
            locp.send(&Localisation::at_frame(mf, k / every, monotonic_ns()))?;
        }
        let hd = FrameHeader::new(PixelFormat::Rgb8, w, h, k);
        publ.send_with_stamped(&hd, len, |w| w.extend_from_slice(&pixels))?;
    }
    Ok((n, late))
}

/// One configuration's load: frame size, rate, length, wait mode, clients, swaps.
#[derive(Clone, Copy, Debug)]
struct Load {
    w: u32,
    h: u32,
    rate: f64,
    duration: f64,
    poll: bool,
    clients: usize,
    swap_every: u64,
}

/// Raw iceoryx2: frames → echo → clients.
fn run_raw(ns: &str, load: &Load) -> Result<RunOut> {
    let Load {
        w,
        h,
        rate,
        duration,
        poll,
        clients,
        ..
    } = *load;
    let names = ServiceNames::new(ns, "cam0")?;
    let stop = Arc::new(AtomicBool::new(false));
    let echo_stop = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(Barrier::new(clients + 2));
    let echoed = Arc::new(AtomicU64::new(0));
    let last_core = cores().saturating_sub(1);
    let echo = {
        let (names, ready, stop, echoed) = (
            names.clone(),
            ready.clone(),
            echo_stop.clone(),
            echoed.clone(),
        );
        std::thread::spawn(move || -> Result<()> {
            let _pinned = pin(last_core);
            let tr = Transport::new("latency-echo")?;
            let sub = tr.frame_subscriber(&names)?;
            let publ = tr.detections_publisher(&names)?;
            ready.wait();
            while !stop.load(Ordering::Relaxed) {
                let f = if poll {
                    sub.try_receive()?
                } else {
                    sub.receive_timeout(Duration::from_millis(20))?
                };
                let Some(f) = f else {
                    if poll {
                        std::hint::spin_loop();
                    }
                    continue;
                };
                let hd = *f.user_header();
                let received = monotonic_ns();
                publ.send_with(|d| {
                    d.version = placed_client::WIRE_VERSION;
                    d.frame_sequence = hd.sequence;
                    d.frame_timestamp_ns = hd.timestamp_ns;
                    d.received_ns = received;
                    d.published_ns = monotonic_ns();
                })?;
                echoed.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
    };
    let t0 = monotonic_ns();
    let handles: Vec<_> = (0..clients)
        .map(|_| {
            let (names, ready, stop) = (names.clone(), ready.clone(), stop.clone());
            std::thread::spawn(move || {
                client_loop(&names, client_polls(poll), false, &ready, &stop, t0)
            })
        })
        .collect();
    let tr = Transport::new("latency-publisher")?;
    let _pinned = pin(0);
    ready.wait();
    std::thread::sleep(Duration::from_millis(100));
    let cpu0 = cpu_seconds();
    let wall = Instant::now();
    let (sent, late) = publish_frames(&names, &tr, w, h, rate, duration, None)?;
    std::thread::sleep(Duration::from_millis(200));
    stop.store(true, Ordering::Relaxed);
    let recs: Vec<ClientRec> = handles
        .into_iter()
        .map(|h| h.join().map_err(|_| anyhow::anyhow!("client panicked"))?)
        .collect::<Result<_>>()?;
    echo_stop.store(true, Ordering::Relaxed);
    echo.join()
        .map_err(|_| anyhow::anyhow!("echo panicked"))??;
    let cpu = (cpu_seconds() - cpu0) / wall.elapsed().as_secs_f64();
    let echoed = echoed.load(Ordering::Relaxed);
    let json = json!({
        "sent": sent, "late": late, "echoed": echoed,
        "lost_before_echo": sent.saturating_sub(echoed),
        "accounted": recs.iter().all(|r| r.received <= echoed) && echoed <= sent,
        "cpu_cores_used": cpu,
        "clients": recs.iter().map(|r| json!({
            "received": r.received, "missed": echoed.saturating_sub(r.received), "e2e": stats(&r.e2e),
            "histogram_count": r.e2e.len(),
        })).collect::<Vec<_>>(),
    });
    let first = recs.into_iter().next().context("no client")?;
    Ok(RunOut {
        json,
        e2e: first.e2e,
        overhead: None,
        series: first.series,
    })
}

fn place_route(bank: &Path) -> Result<Vec<u64>> {
    let b = placed_model_bank::Bank::read(bank)?;
    Ok(b.entries().iter().map(|e| e.frame as u64).collect())
}

/// The daemon under test: started in this process on a bank, or one already running.
enum Target<'a> {
    /// Start the daemon in this process (a namespace of its own) on this bank.
    InProcess(&'a Path),
    /// A daemon already running on this namespace and camera; its bank, when known.
    Attached {
        namespace: &'a str,
        camera: &'a str,
        bank: Option<&'a Path>,
    },
}

/// The daemon's counters as its stats service publishes them.
fn counters_of(s: &placed_client::Stats) -> placed_daemon::Counters {
    placed_daemon::Counters {
        frames_in: s.frames_in,
        frames_out: s.frames_out,
        frames_dropped: s.frames_dropped,
        frames_rejected: s.frames_rejected,
        model_hits: s.model_hits,
        model_misses: s.model_misses,
        model_swaps: s.model_swaps,
        model_prefetches: s.model_prefetches,
        ..placed_daemon::Counters::default()
    }
}

/// `after - before`, counter by counter (a daemon restarted meanwhile shows as a wrap: refused).
fn counters_delta(
    before: &placed_daemon::Counters,
    after: &placed_daemon::Counters,
) -> Result<placed_daemon::Counters> {
    let d = |a: u64, b: u64| {
        a.checked_sub(b)
            .context("the attached daemon's counters went backwards: it restarted during the run")
    };
    Ok(placed_daemon::Counters {
        frames_in: d(after.frames_in, before.frames_in)?,
        frames_out: d(after.frames_out, before.frames_out)?,
        frames_dropped: d(after.frames_dropped, before.frames_dropped)?,
        frames_rejected: d(after.frames_rejected, before.frames_rejected)?,
        model_hits: d(after.model_hits, before.model_hits)?,
        model_misses: d(after.model_misses, before.model_misses)?,
        model_swaps: d(after.model_swaps, before.model_swaps)?,
        model_prefetches: d(after.model_prefetches, before.model_prefetches)?,
        ..placed_daemon::Counters::default()
    })
}

/// The newest stats an attached daemon has published, waiting up to `wait` for one newer than
/// `after_seq`.
fn latest_stats(
    sub: &placed_client::Subscriber<placed_client::Stats>,
    after_seq: Option<u64>,
    wait: Duration,
) -> Result<Option<placed_client::Stats>> {
    let t = Instant::now();
    let mut newest = None;
    loop {
        while let Some(s) = sub.try_receive()? {
            newest = Some(*s);
        }
        if let Some(s) = newest
            && after_seq.is_none_or(|q| s.sequence > q)
        {
            return Ok(Some(s));
        }
        if t.elapsed() > wait {
            return Ok(newest);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The daemon (in this process, or attached), the publisher and the clients.
fn run_placed(ns: &str, target: &Target, load: &Load) -> Result<RunOut> {
    let Load {
        w,
        h,
        rate,
        duration,
        poll,
        ..
    } = *load;
    let run = |names: &ServiceNames,
               route: &[u64],
               finish: &mut dyn FnMut() -> Result<placed_daemon::Counters>| {
        drive(names, load, route, finish)
    };
    match target {
        Target::InProcess(bank) => {
            let names = ServiceNames::new(ns, "cam0")?;
            let last_core = cores().saturating_sub(1);
            let cfg_text = format!(
                "[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n[bank]\npath = \"{}\"\n[detector]\nmax_width = {w}\nmax_height = {h}\n[runtime]\nwait = \"{}\"\nworker_core = {last_core}\n",
                bank.display(),
                if poll { "poll" } else { "event" }
            );
            let cfg = placed_daemon::Config::parse(&cfg_text, "bench latency")?;
            let route = place_route(bank)?;
            let stop_daemon = Arc::new(AtomicBool::new(false));
            let (tx, rx) = std::sync::mpsc::channel();
            let daemon = {
                let stop = stop_daemon.clone();
                std::thread::spawn(move || -> Result<placed_daemon::Counters> {
                    placed_daemon::runtime::apply(&cfg.runtime).map_err(|e| anyhow::anyhow!(e))?;
                    let mut d = placed_daemon::Daemon::new(&cfg)?;
                    let _ = tx.send(());
                    d.run_until(&stop)?;
                    Ok(*d.engine().counters())
                })
            };
            if rx.recv_timeout(Duration::from_secs(60)).is_err() {
                stop_daemon.store(true, Ordering::Relaxed);
                return match daemon.join() {
                    Ok(Err(e)) => Err(e),
                    _ => Err(anyhow::anyhow!("the daemon did not start")),
                };
            }
            let mut daemon = Some(daemon);
            run(&names, &route, &mut || {
                stop_daemon.store(true, Ordering::Relaxed);
                daemon
                    .take()
                    .context("daemon already stopped")?
                    .join()
                    .map_err(|_| anyhow::anyhow!("daemon panicked"))?
            })
        }
        Target::Attached {
            namespace,
            camera,
            bank,
        } => {
            let names = ServiceNames::new(namespace, camera)?;
            let route = match bank {
                Some(b) => place_route(b)?,
                None => Vec::new(),
            };
            let tr = Transport::new("latency-attach")?;
            let stats = tr.stats_subscriber(&names)?;
            let before = latest_stats(&stats, None, Duration::from_secs(10))?.with_context(|| {
                format!("--attach: no daemon publishes stats on {names} (is `placed` running with this namespace and camera?)")
            })?;
            let c0 = counters_of(&before);
            let sent = (duration * rate).round().max(1.0) as u64;
            run(&names, &route, &mut || {
                // This run's counters: stats published once every frame was handled, waiting
                // at most a few seconds (a frame still in flight shows as unaccounted).
                let t = Instant::now();
                let mut seq = None;
                loop {
                    let s = latest_stats(&stats, seq, Duration::from_secs(2))?
                        .context("the attached daemon stopped publishing stats")?;
                    seq = Some(s.sequence);
                    let d = counters_delta(&c0, &counters_of(&s))?;
                    if d.frames_out + d.frames_dropped >= sent
                        || t.elapsed() > Duration::from_secs(5)
                    {
                        return Ok(d);
                    }
                }
            })
        }
    }
}

/// Publishes frames (and localisation events along `route`) to the daemon on `names`, with the
/// clients receiving; `finish` then returns the daemon's counters for the run.
fn drive(
    names: &ServiceNames,
    load: &Load,
    route: &[u64],
    finish: &mut dyn FnMut() -> Result<placed_daemon::Counters>,
) -> Result<RunOut> {
    let Load {
        w,
        h,
        rate,
        duration,
        poll,
        clients,
        swap_every,
    } = *load;
    let stop = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(Barrier::new(clients + 1));
    let t0 = monotonic_ns();
    let handles: Vec<_> = (0..clients)
        .map(|i| {
            let (names, ready, stop) = (names.clone(), ready.clone(), stop.clone());
            std::thread::spawn(move || {
                client_loop(&names, client_polls(poll), i == 0, &ready, &stop, t0)
            })
        })
        .collect();
    let tr = Transport::new("latency-publisher")?;
    let _pinned = pin(0);
    ready.wait();
    std::thread::sleep(Duration::from_millis(100));
    let cpu0 = cpu_seconds();
    let wall = Instant::now();
    let (sent, late) = publish_frames(
        names,
        &tr,
        w,
        h,
        rate,
        duration,
        Some((swap_every.max(1), route)),
    )?;
    // Let the daemon finish what is queued (one frame's compute is well under a second).
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let recs: Vec<ClientRec> = handles
        .into_iter()
        .map(|h| h.join().map_err(|_| anyhow::anyhow!("client panicked"))?)
        .collect::<Result<_>>()?;
    let c = finish()?;
    let cpu = (cpu_seconds() - cpu0) / wall.elapsed().as_secs_f64();
    let mut recs = recs.into_iter();
    let first = recs.next().context("no client")?;
    let st = first.stages.as_ref().context("stages")?;
    let mut clients_json = vec![json!({
        "received": first.received, "missed": c.frames_out.saturating_sub(first.received), "e2e": stats(&first.e2e),
        "histogram_count": first.e2e.len(),
    })];
    for r in recs {
        clients_json.push(json!({
            "received": r.received, "missed": c.frames_out.saturating_sub(r.received), "e2e": stats(&r.e2e),
            "histogram_count": r.e2e.len(),
        }));
    }
    let json = json!({
        "sent": sent, "late": late,
        "daemon": {
            "frames_in": c.frames_in, "scored": c.frames_out, "dropped": c.frames_dropped,
            "rejected": c.frames_rejected, "model_hits": c.model_hits, "model_misses": c.model_misses,
            "model_swaps": c.model_swaps, "prefetches": c.model_prefetches,
        },
        "accounted": sent == c.frames_out + c.frames_dropped + c.frames_rejected,
        "cpu_cores_used": cpu,
        "clients": clients_json,
        "stages": {
            "queue": stats(&st.queue), "lookup_hit": stats(&st.lookup_hit), "lookup_miss": stats(&st.lookup_miss),
            "pyramid": stats(&st.pyramid), "score": stats(&st.score), "nms": stats(&st.nms),
            "publish": stats(&st.publish), "compute": stats(&st.compute), "overhead": stats(&st.overhead),
        },
    });
    Ok(RunOut {
        json,
        overhead: Some(st.overhead.clone()),
        e2e: first.e2e,
        series: first.series,
    })
}

/// A synthetic bank of `n` random 32x64 models with poses along a line (for when no bank is
/// given): weights small and bias low, so scoring costs what it always costs but few windows
/// pass the threshold (like a trained model on an empty scene).
fn synthetic_bank(path: &Path, n: u32) -> Result<()> {
    use placed_model_bank::bank::{BankMeta, PlaceEntry, Pose, TrainingSummary, write_bank};
    let g = placed_detector::params::ModelGeometry::caltech();
    let d = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(&g, 10, [0.0, 0.11, 0.11], "synthetic", -3.0);
    let mut s = 0x1234_5678_u64;
    let mut r = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.02
    };
    let mut places = Vec::new();
    for k in 0..n {
        let w: Vec<f32> = (0..d).map(|_| r()).collect();
        places.push((
            PlaceEntry {
                frame: k + 1,
                lap: 1,
                t: k as f64 * 0.1,
                pose: Some(Pose {
                    x: k as f64,
                    y: 0.0,
                    yaw: 0.0,
                }),
                appearance: vec![],
                bias: -3.0,
                summary: TrainingSummary::default(),
                crc: 0,
            },
            w,
        ));
    }
    let fb: Vec<f32> = (0..d).map(|_| r()).collect();
    write_bank(path, meta, &fb, &places)?;
    Ok(())
}

/// Drops the bank file's pages from the page cache (the next read of a block is a disk read),
/// so the swap pass's misses are cold page-ins. Only works while no one maps the file.
fn drop_page_cache(path: &Path) {
    if let Ok(f) = std::fs::File::open(path) {
        use std::os::fd::AsRawFd;
        // SAFETY: plain syscall on an open descriptor.
        unsafe {
            libc::posix_fadvise(f.as_raw_fd(), 0, 0, libc::POSIX_FADV_DONTNEED);
        }
    }
}

/// Swap pass: LRU of 4, prefetch off, a random place every frame (misses, cold page cache),
/// then the same 3 places over and over (hits). Route pass: one event per frame along the
/// route, prefetch on and off. Runs the daemon's loop in-process in lockstep.
fn swap_passes(bank: &Path, w: u32, h: u32) -> Result<Value> {
    let route = place_route(bank)?;
    let pass = |tag: &str,
                lru: usize,
                prefetch: usize,
                seq: &[u64],
                idle_ms: u64|
     -> Result<(Stages, placed_daemon::Counters)> {
        let ns = format!("placed-lat-{}-{tag}", std::process::id());
        let cfg = placed_daemon::Config::parse(
            &format!(
                "[service]\nnamespace = \"{ns}\"\n[bank]\npath = \"{}\"\n[detector]\nmax_width = {w}\nmax_height = {h}\n[models]\nlru_models = {lru}\nprefetch_ahead = {prefetch}\n",
                bank.display()
            ),
            "bench latency",
        )?;
        let names = ServiceNames::new(&ns, "cam0")?;
        let mut d = placed_daemon::Daemon::new(&cfg)?;
        let tr = Transport::new("latency-swap")?;
        let len = (w * h * 3) as usize;
        let px = vec![100u8; len];
        let publ = tr.frame_publisher(&names, len)?;
        let locp = tr.localisation_publisher(&names)?;
        let sub = tr.detections_subscriber(&names)?;
        let mut st = Stages::new();
        for (k, &mf) in seq.iter().enumerate() {
            locp.send(&Localisation::at_frame(mf, k as u64, monotonic_ns()))?;
            let mut hd = FrameHeader::new(PixelFormat::Rgb8, w, h, k as u64);
            hd.timestamp_ns = monotonic_ns();
            publ.send(&hd, &px)?;
            let t = Instant::now();
            loop {
                d.poll_once()?;
                if let Some(r) = sub.try_receive()? {
                    st.record(&r, 0);
                    break;
                }
                anyhow::ensure!(
                    t.elapsed() < Duration::from_secs(10),
                    "no result in the swap pass"
                );
            }
            // Idle time between frames (what prefetching uses), as at a camera's rate.
            let idle = Instant::now();
            while idle.elapsed() < Duration::from_millis(idle_ms) {
                d.poll_once()?;
            }
        }
        Ok((st, *d.engine().counters()))
    };
    // Misses: every place once, in a shuffled order, page cache dropped first.
    let mut order = route.clone();
    let mut s = 99u64;
    for i in (1..order.len()).rev() {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
        order.swap(i, (s >> 33) as usize % (i + 1));
    }
    order.truncate(100);
    drop_page_cache(bank);
    let (miss, _) = pass("miss", 4, 0, &order, 0)?;
    let hits: Vec<u64> = (0..100).map(|i| route[i % 3.min(route.len())]).collect();
    let (hit, _) = pass("hit", 4, 0, &hits, 0)?;
    // Route replay: one event per frame, in route order, 33 ms apart (30 Hz).
    let lap: Vec<u64> = route.iter().copied().take(120).collect();
    let (_, on) = pass("route-on", 64, 8, &lap, 33)?;
    let (_, off) = pass("route-off", 64, 0, &lap, 33)?;
    let rate = |c: &placed_daemon::Counters| c.model_misses as f64 / c.frames_out.max(1) as f64;
    Ok(json!({
        "lookup_miss_cold": stats(&miss.lookup_miss),
        "lookup_hit": stats(&hit.lookup_hit),
        "route_frames": lap.len(),
        "route_miss_rate_prefetch_on": rate(&on),
        "route_miss_rate_prefetch_off": rate(&off),
        // The counts behind the rates: without prefetch every place is a miss (each is new to
        // the LRU), so the run without records what prefetching has to remove.
        "route_places": lap.iter().collect::<std::collections::BTreeSet<_>>().len(),
        "route_misses_prefetch_on": on.model_misses,
        "route_misses_prefetch_off": off.model_misses,
        "route_prefetches": on.model_prefetches,
    }))
}

pub(crate) fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let gov = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "not readable (no cpufreq driver)".into());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    json!({
        "cpu": cpu, "cores": cores(), "governor": gov,
        "loadavg_at_start": load.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
        "kernel": std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim(),
        "pinning": format!(
            "publisher and clients on core 0, daemon or echo on core {}; in poll mode {}",
            cores().saturating_sub(1),
            if client_polls(true) { "the clients spin too" } else { "only the daemon or echo spins, clients wait on events (2 cores)" }
        ),
    })
}

/// Runs the command.
pub fn run(a: &LatencyArgs) -> Result<()> {
    let report = bench_latency(a)?;
    println!("{}", std::fs::read_to_string(a.out.join("summary.md"))?);
    let _ = report;
    Ok(())
}

/// Runs every configuration and writes the report; returns the JSON.
pub fn bench_latency(a: &LatencyArgs) -> Result<Value> {
    let (w, h) = parse_res(&a.resolution)?;
    anyhow::ensure!(a.duration > 0.0, "--duration must be positive");
    for r in &a.rate {
        anyhow::ensure!(*r > 0.0 && *r <= 100_000.0, "--rate {r} out of range");
    }
    for m in &a.wait {
        anyhow::ensure!(m == "event" || m == "poll", "--wait {m:?}: event or poll");
    }
    anyhow::ensure!(
        a.clients.iter().all(|&c| (1..=8).contains(&c)),
        "--clients in 1..=8"
    );
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let bank = match (&a.bank, &a.attach) {
        (Some(b), _) => Some(b.clone()),
        (None, Some(_)) => None,
        (None, None) => {
            let p = a.out.join("synthetic.bank");
            synthetic_bank(&p, 200)?;
            Some(p)
        }
    };
    let target = match (&a.attach, &bank) {
        (Some(ns), b) => Target::Attached {
            namespace: ns,
            camera: &a.camera,
            bank: b.as_deref(),
        },
        (None, Some(b)) => Target::InProcess(b),
        (None, None) => unreachable!("a bank is made when not attaching"),
    };
    // Before any run pins this thread (which narrows what `cores()` sees).
    let daemon_desc = match &a.attach {
        Some(ns) => format!(
            "attached to the daemon running on namespace {ns:?}, camera {:?} (its config sets its wait mode and pinning)",
            a.camera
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
    let mut spectra: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let mut verdicts = Vec::new();
    let mut md_rows = Vec::new();
    let mut k = 0;
    for mode in &a.wait {
        let poll = mode == "poll";
        for &rate in &a.rate {
            for &clients in &a.clients {
                k += 1;
                let tag = format!("{mode}-{rate}hz-{clients}c");
                eprintln!(
                    "bench latency: {tag}: raw iceoryx2 baseline, then placed, {} s each",
                    a.duration
                );
                let ns = format!("placed-lat-{}-{k}", std::process::id());
                let (busy0, own0, t_config) =
                    (machine_busy_seconds(), cpu_seconds(), Instant::now());
                let load = Load {
                    w,
                    h,
                    rate,
                    duration: a.duration,
                    poll,
                    clients,
                    swap_every: a.swap_every,
                };
                let raw = if a.no_baseline {
                    None
                } else {
                    Some(run_raw(&format!("{ns}-raw"), &load)?)
                };
                let pl = run_placed(&ns, &target, &load)?;
                let ov = pl.overhead.clone().context("overhead histogram")?;
                std::fs::write(a.out.join(format!("{tag}-placed-e2e.hgrm")), hgrm(&pl.e2e))?;
                std::fs::write(a.out.join(format!("{tag}-placed-overhead.hgrm")), hgrm(&ov))?;
                let mut rows = vec![("placed", "e2e", &pl.e2e), ("placed", "overhead", &ov)];
                if let Some(r) = &raw {
                    std::fs::write(a.out.join(format!("{tag}-raw-e2e.hgrm")), hgrm(&r.e2e))?;
                    rows.push(("raw", "e2e", &r.e2e));
                }
                for (sys, metric, hh) in &rows {
                    let st = stats(hh);
                    csv.push_str(&format!(
                        "{mode},{rate},{clients},{sys},{metric},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}\n",
                        hh.len(),
                        st["mean_us"].as_f64().unwrap_or(0.0),
                        st["min_us"].as_f64().unwrap_or(0.0),
                        st["p50_us"].as_f64().unwrap_or(0.0),
                        st["p99_us"].as_f64().unwrap_or(0.0),
                        st["p999_us"].as_f64().unwrap_or(0.0),
                        st["max_us"].as_f64().unwrap_or(0.0),
                    ));
                }
                let mut series = vec![
                    ("placed end-to-end".to_string(), spectrum(&pl.e2e)),
                    (
                        "placed overhead (end-to-end - compute)".to_string(),
                        spectrum(&ov),
                    ),
                ];
                if let Some(r) = &raw {
                    series.push(("raw iceoryx2 echo".to_string(), spectrum(&r.e2e)));
                }
                placed_eval::plot::LineChart {
                    title: format!("latency spectrum, {tag}, {}", a.resolution),
                    x_label: "1/(1-percentile)".into(),
                    y_label: "latency, us".into(),
                    x_log: true,
                    series,
                    points: false,
                }
                .save_png(a.out.join(format!("{tag}-spectrum.png")), 900, 600)?;
                let mut ts = vec![("placed end-to-end".to_string(), pl.series.clone())];
                if let Some(r) = &raw {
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
                .save_png(a.out.join(format!("{tag}-timeseries.png")), 900, 600)?;
                // Verdict: refuse one from a run too short or too noisy.
                let p99 = |hh: &Histogram<u64>| hh.value_at_quantile(0.99) as f64 / 1e3;
                let scored = pl.json["daemon"]["scored"].as_u64().unwrap_or(0);
                let sent = pl.json["sent"].as_u64().unwrap_or(0).max(1);
                let mut why_not = Vec::new();
                // Other work on the machine during both runs: its busy CPU time minus ours.
                let others = ((machine_busy_seconds() - busy0) - (cpu_seconds() - own0))
                    / t_config.elapsed().as_secs_f64();
                if others > 0.25 {
                    why_not.push(format!(
                        "other processes kept {others:.2} of the {} cores busy during the runs",
                        cores()
                    ));
                }
                if a.duration < 10.0 {
                    why_not.push(format!("run of {} s is shorter than 10 s", a.duration));
                }
                if pl.e2e.len() < 1000 {
                    why_not.push(format!(
                        "{} placed samples (p99 needs >= 1000)",
                        pl.e2e.len()
                    ));
                }
                let verdict = match &raw {
                    None => "no baseline run".to_string(),
                    Some(r) => {
                        if r.e2e.len() < 1000 {
                            why_not.push(format!("{} raw samples", r.e2e.len()));
                        }
                        let (h1, h2) = halves_p99(&r.series);
                        if h1 > 0.0 && h2 > 0.0 && (h1 / h2).max(h2 / h1) > 2.0 {
                            why_not.push(format!(
                                "raw baseline p99 moved from {h1:.0} us to {h2:.0} us between halves (noisy machine)"
                            ));
                        }
                        let ratio = p99(&ov) / p99(&r.e2e).max(1e-3);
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
                };
                let us = |v: &Value, q: &str| v[q].as_f64().unwrap_or(f64::NAN);
                let (ps, os) = (stats(&pl.e2e), stats(&ov));
                let rs = raw.as_ref().map(|r| stats(&r.e2e)).unwrap_or(Value::Null);
                md_rows.push(format!(
                    "| {mode} | {rate} | {clients} | {:.1} / {:.1} / {:.1} / {:.1} | {:.1} / {:.1} / {:.1} / {:.1} | {:.1} / {:.1} / {:.1} / {:.1} | {:.1} | {}/{} | {} |",
                    us(&rs, "p50_us"), us(&rs, "p99_us"), us(&rs, "p999_us"), us(&rs, "max_us"),
                    us(&ps, "p50_us"), us(&ps, "p99_us"), us(&ps, "p999_us"), us(&ps, "max_us"),
                    us(&os, "p50_us"), us(&os, "p99_us"), us(&os, "p999_us"), us(&os, "max_us"),
                    us(&pl.json["stages"]["compute"], "p50_us"),
                    scored, sent, verdict
                ));
                verdicts.push(verdict.clone());
                runs.push(json!({
                    "mode": mode, "rate_hz": rate, "clients": clients,
                    "cores": {"publisher_and_clients": 0, "daemon_and_echo": cores().saturating_sub(1), "machine": cores()},
                    "raw": raw.as_ref().map(|r| r.json.clone()), "placed": pl.json, "verdict": verdict,
                }));
            }
        }
    }
    let _ = &mut spectra;
    let swap = match &bank {
        Some(b) if !a.no_swap => {
            eprintln!(
                "bench latency: swap pass (cold misses, hits) and route pass (prefetch on/off)"
            );
            swap_passes(b, w, h)?
        }
        _ => Value::Null,
    };
    let report = json!({
        "machine": mach, "resolution": a.resolution, "duration_s": a.duration,
        "bank": bank, "daemon": daemon_desc, "swap_every": a.swap_every, "runs": runs, "swap": swap,
    });
    std::fs::write(
        a.out.join("latency.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    std::fs::write(a.out.join("latency.csv"), &csv)?;
    let mut md = format!(
        "# placed latency, {}\n\nMachine: {}, {} cores, governor {}, load average at start {}; {}.\nDaemon: {daemon_desc}. Bank: {}. A localisation event every {} frames. Each run {} s. Values in microseconds, p50 / p99 / p99.9 / max.\n\n",
        a.resolution,
        mach["cpu"].as_str().unwrap_or(""),
        mach["cores"],
        mach["governor"].as_str().unwrap_or(""),
        mach["loadavg_at_start"].as_str().unwrap_or(""),
        mach["pinning"].as_str().unwrap_or(""),
        bank.as_ref()
            .map(|b| b.display().to_string())
            .unwrap_or_else(|| "unknown (attached, no --bank: no localisation events)".into()),
        a.swap_every,
        a.duration
    );
    md.push_str("| wait | rate Hz | clients | raw iceoryx2 echo | placed end-to-end | placed overhead (e2e - compute) | compute p50 | scored/sent | verdict |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in &md_rows {
        md.push_str(r);
        md.push('\n');
    }
    if !swap.is_null() {
        let u = |v: &Value, q: &str| v[q].as_f64().unwrap_or(f64::NAN);
        md.push_str(&format!(
            "\nModel swap (lookup + swap inside the daemon): LRU hit p50 {:.2} / p99 {:.2} / max {:.2} us (target p99 <= 2 us); miss with a cold page cache p50 {:.1} / p99 {:.1} / max {:.1} us (target p99 <= 1000 us). Route replay of {} frames, one event per frame at 30 Hz: misses {:.1}% of frames with prefetch, {:.1}% without (target <= 1%).\n",
            u(&swap["lookup_hit"], "p50_us"), u(&swap["lookup_hit"], "p99_us"), u(&swap["lookup_hit"], "max_us"),
            u(&swap["lookup_miss_cold"], "p50_us"), u(&swap["lookup_miss_cold"], "p99_us"), u(&swap["lookup_miss_cold"], "max_us"),
            swap["route_frames"],
            100.0 * swap["route_miss_rate_prefetch_on"].as_f64().unwrap_or(f64::NAN),
            100.0 * swap["route_miss_rate_prefetch_off"].as_f64().unwrap_or(f64::NAN),
        ));
    }
    md.push_str("\nFiles: latency.json (every number), latency.csv, *.hgrm (HdrHistogram percentile distributions), *-spectrum.png, *-timeseries.png.\n");
    std::fs::write(a.out.join("summary.md"), md)?;
    Ok(report)
}
