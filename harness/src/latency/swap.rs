//! The swap and route passes (the daemon's loop in this thread, in lockstep with the frames)
//! and the synthetic bank used when none is given.

use super::report::SwapReport;
use super::runs::place_route;
use super::stats::{LatencyStats, Stages};
use anyhow::Result;
use placed_client::{
    Counters, FrameHeader, Localisation, PixelFormat, ServiceNames, Transport, monotonic_ns,
};
use std::path::Path;
use std::time::{Duration, Instant};

/// A synthetic bank of `n` random 32x64 models with poses along a line (for when no bank is
/// given): weights small and bias low, so scoring costs what it always costs but few windows
/// pass the threshold (like a trained model on an empty scene).
pub(crate) fn synthetic_bank(path: &Path, n: u32) -> Result<()> {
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
pub(crate) fn swap_passes(bank: &Path, w: u32, h: u32) -> Result<SwapReport> {
    let route = place_route(bank)?;
    let pass = |tag: &str,
                lru: usize,
                prefetch: usize,
                seq: &[u64],
                idle_ms: u64|
     -> Result<(Stages, Counters)> {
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
    let rate = |c: &Counters| c.model_misses as f64 / c.frames_out.max(1) as f64;
    Ok(SwapReport {
        lookup_miss_cold: LatencyStats::of(&miss.lookup_miss),
        lookup_hit: LatencyStats::of(&hit.lookup_hit),
        route_frames: lap.len(),
        route_miss_rate_prefetch_on: rate(&on),
        route_miss_rate_prefetch_off: rate(&off),
        route_places: lap.iter().collect::<std::collections::BTreeSet<_>>().len(),
        route_misses_prefetch_on: on.model_misses,
        route_misses_prefetch_off: off.model_misses,
        route_prefetches: on.model_prefetches,
    })
}
