//! The runs of one configuration: the raw iceoryx2 echo and the daemon, the open-loop frame
//! publisher and the clients that record what they receive.

use super::report::{ClientReport, DaemonCounts, PlacedRun, RawRun};
use super::stats::{LatencyStats, Stages, hist};
use crate::sys::{cores, cpu_seconds, pin};
use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use placed_client::{
    Counters, FrameHeader, Localisation, PixelFormat, ServiceNames, Transport, monotonic_ns,
};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

/// What one run gives: its report and, for the files, the first client's histograms.
pub(crate) struct RunOut<R> {
    pub report: R,
    pub e2e: Histogram<u64>,
    pub overhead: Option<Histogram<u64>>,
    pub series: Vec<(f64, f64)>,
}

/// One client's record.
struct ClientRec {
    e2e: Histogram<u64>,
    received: u64,
    series: Vec<(f64, f64)>,
    stages: Option<Stages>,
}

impl ClientRec {
    /// Its line of the report: `missed` of the `published` results.
    fn report(&self, published: u64) -> ClientReport {
        ClientReport {
            received: self.received,
            missed: published.saturating_sub(self.received),
            e2e: LatencyStats::of(&self.e2e),
            histogram_count: self.e2e.len(),
        }
    }
}

/// Whether clients spin too in poll mode: only with a core for each spinner (the daemon or
/// echo, the clients) besides the publisher's. On two cores only the daemon (or echo) spins and
/// the clients wait on events, in both the raw and the placed runs alike.
pub(crate) fn client_polls(poll: bool) -> bool {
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
    load: &Load,
    swap: Option<(u64, &[u64])>,
) -> Result<(u64, u64)> {
    let Load {
        w,
        h,
        rate,
        duration,
        ..
    } = *load;
    let len = (w * h * 3) as usize;
    let pixels: Vec<u8> = (0..len).map(|i| ((i * 7919) >> 3) as u8).collect();
    let publ = tr.frame_publisher(names, len)?;
    let locp = tr.localisation_publisher(names)?;
    publ.update_connections();
    locp.update_connections();
    let period = Duration::from_secs_f64(1.0 / rate);
    let n = frames_sent(duration, rate);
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

/// Frames a run of `duration` s at `rate` Hz sends (at least one).
fn frames_sent(duration: f64, rate: f64) -> u64 {
    (duration * rate).round().max(1.0) as u64
}

/// One configuration's load: frame size, rate, length, wait mode, clients, swaps.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Load {
    pub w: u32,
    pub h: u32,
    pub rate: f64,
    pub duration: f64,
    pub poll: bool,
    pub clients: usize,
    pub swap_every: u64,
}

/// Raw iceoryx2: frames → echo → clients.
pub(crate) fn run_raw(ns: &str, load: &Load) -> Result<RunOut<RawRun>> {
    let Load { poll, clients, .. } = *load;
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
    let (sent, late) = publish_frames(&names, &tr, load, None)?;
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
    let report = RawRun {
        sent,
        late,
        echoed,
        lost_before_echo: sent.saturating_sub(echoed),
        accounted: recs.iter().all(|r| r.received <= echoed) && echoed <= sent,
        cpu_cores_used: cpu,
        clients: recs.iter().map(|r| r.report(echoed)).collect(),
    };
    let first = recs.into_iter().next().context("no client")?;
    Ok(RunOut {
        report,
        e2e: first.e2e,
        overhead: None,
        series: first.series,
    })
}

/// The map frames of a bank's places, in bank order (the route).
pub(crate) fn place_route(bank: &Path) -> Result<Vec<u64>> {
    let b = placed_model_bank::Bank::read(bank)?;
    Ok(b.entries().iter().map(|e| e.frame as u64).collect())
}

/// The daemon under test: started in this process on a bank, or one already running.
pub(crate) enum Target<'a> {
    /// Start the daemon in this process (a namespace of its own) on this bank.
    InProcess(&'a Path),
    /// A daemon already running on this namespace and camera; its bank, when known.
    Attached {
        namespace: &'a str,
        camera: &'a str,
        bank: Option<&'a Path>,
    },
}

/// `after - before`, counter by counter (a daemon restarted meanwhile shows as a wrap: refused).
pub(crate) fn counters_delta(before: &Counters, after: &Counters) -> Result<Counters> {
    after
        .checked_sub(before)
        .context("the attached daemon's counters went backwards: it restarted during the run")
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
pub(crate) fn run_placed(ns: &str, target: &Target, load: &Load) -> Result<RunOut<PlacedRun>> {
    let Load {
        w,
        h,
        rate,
        duration,
        poll,
        ..
    } = *load;
    let run =
        |names: &ServiceNames, route: &[u64], finish: &mut dyn FnMut() -> Result<Counters>| {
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
                std::thread::spawn(move || -> Result<Counters> {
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
            let c0 = before.counters;
            let sent = frames_sent(duration, rate);
            run(&names, &route, &mut || {
                // This run's counters: stats published once every frame was handled, waiting
                // at most a few seconds (a frame still in flight shows as unaccounted).
                let t = Instant::now();
                let mut seq = None;
                loop {
                    let s = latest_stats(&stats, seq, Duration::from_secs(2))?
                        .context("the attached daemon stopped publishing stats")?;
                    seq = Some(s.sequence);
                    let d = counters_delta(&c0, &s.counters)?;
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
    finish: &mut dyn FnMut() -> Result<Counters>,
) -> Result<RunOut<PlacedRun>> {
    let Load {
        poll,
        clients,
        swap_every,
        ..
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
    let (sent, late) = publish_frames(names, &tr, load, Some((swap_every.max(1), route)))?;
    // Let the daemon finish what is queued (one frame's compute is well under a second).
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Relaxed);
    let recs: Vec<ClientRec> = handles
        .into_iter()
        .map(|h| h.join().map_err(|_| anyhow::anyhow!("client panicked"))?)
        .collect::<Result<_>>()?;
    let c = finish()?;
    let cpu = (cpu_seconds() - cpu0) / wall.elapsed().as_secs_f64();
    let first = recs.first().context("no client")?;
    let st = first.stages.as_ref().context("stages")?;
    let report = PlacedRun {
        sent,
        late,
        daemon: DaemonCounts::of(&c),
        accounted: sent == c.frames_out + c.frames_dropped + c.frames_rejected,
        cpu_cores_used: cpu,
        clients: recs.iter().map(|r| r.report(c.frames_out)).collect(),
        stages: st.report(),
    };
    let overhead = Some(st.overhead.clone());
    let first = recs.into_iter().next().context("no client")?;
    Ok(RunOut {
        report,
        overhead,
        e2e: first.e2e,
        series: first.series,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_delta_is_this_run_and_refuses_a_restart() {
        let before = Counters {
            frames_in: 100,
            frames_out: 90,
            frames_dropped: 10,
            model_hits: 50,
            model_misses: 5,
            ..Counters::default()
        };
        let after = Counters {
            frames_in: 140,
            frames_out: 125,
            frames_dropped: 15,
            model_hits: 80,
            model_misses: 6,
            ..Counters::default()
        };
        let d = counters_delta(&before, &after).unwrap();
        assert_eq!((d.frames_in, d.frames_out, d.frames_dropped), (40, 35, 5));
        assert_eq!((d.model_hits, d.model_misses, d.model_swaps), (30, 1, 0));
        let restarted = Counters {
            frames_in: 3,
            ..after
        };
        let e = counters_delta(&before, &restarted).unwrap_err().to_string();
        assert!(e.contains("restarted during the run"), "{e}");
    }

    #[test]
    fn a_run_sends_its_duration_times_its_rate() {
        assert_eq!(frames_sent(2.0, 20.0), 40);
        assert_eq!(frames_sent(0.001, 30.0), 1);
        assert_eq!(frames_sent(30.0, 1000.0), 30_000);
    }
}
