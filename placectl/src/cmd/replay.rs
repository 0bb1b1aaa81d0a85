//! `placectl replay`: the camera driver and localiser for recorded data. Publishes a lap's
//! frames into shared memory (decoded, then copied once into the loaned sample; a real driver
//! writes into the loan directly with `FramePublisher::send_with`) at a rate, open loop
//! (a late frame is sent at once, the schedule is not shifted), or in lockstep with the
//! daemon's results, and before each frame the localisation event for it.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use placed_client::{FrameHeader, Localisation, NO_ID, PixelFormat, ServiceNames, Transport};
use placed_dataset::{LapSpec, Route, RouteFrame};
use placed_detector::image::RgbImage;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How the replay localises the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Localise {
    // (Plain comments, so that `--help` lists the values on one line.)
    // Send the recorded pose; the daemon finds the nearest map frame.
    Pose,
    // Send the map frame id: the map lap's frame nearest by pose (by position in the lap when
    // the route has no poses).
    Frame,
    // Send "lost" before every frame (the daemon uses its fallback model).
    Lost,
    // Send no localisation events.
    None,
}

/// Arguments of `placectl replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Route directory (plain layout: frames/, route.csv, gt.csv).
    #[arg(long)]
    pub data: PathBuf,
    /// Lap ranges for routes without route.csv, e.g. `1-397,398-795`.
    #[arg(long)]
    pub laps: Option<LapSpec>,
    /// The lap to replay.
    #[arg(long, default_value_t = 2)]
    pub lap: u32,
    /// The map lap (the bank's), for `--localise frame`.
    #[arg(long, default_value_t = 1)]
    pub map_lap: u32,
    /// Frames per second; 0 sends as fast as possible.
    #[arg(long, default_value_t = 20.0)]
    pub rate: f64,
    /// Wait for each frame's result before sending the next (no frame is dropped).
    #[arg(long)]
    pub lockstep: bool,
    /// Localisation events: the map frame, the pose, "lost", or none.
    #[arg(long, value_enum, default_value_t = Localise::Frame)]
    pub localise: Localise,
    /// Send only the first N frames of the lap (default: all).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Service namespace.
    #[arg(long, default_value = "placed")]
    pub namespace: String,
    /// Camera name.
    #[arg(long, default_value = "cam0")]
    pub camera: String,
    /// Wait this long for the daemon's services before the first frame, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait_daemon: f64,
}

/// The map frame for each frame of the replayed lap.
pub(crate) fn map_frames(route: &Route, frames: &[&RouteFrame], map_lap: u32) -> Vec<u64> {
    let map = route.frames_of_lap(map_lap);
    frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if let Some(p) = &f.pose
                && let Some((m, _)) = route.nearest_in_lap(map_lap, p)
            {
                return m.frame as u64;
            }
            if map.is_empty() {
                return NO_ID;
            }
            let j = (i * map.len()) / frames.len().max(1);
            map[j.min(map.len() - 1)].frame as u64
        })
        .collect()
}

/// What a replay did.
#[derive(Debug, Default, serde::Serialize)]
pub struct ReplaySummary {
    /// Frames sent.
    pub frames: u64,
    /// Localisation events sent.
    pub events: u64,
    /// Seconds from the first frame to the last.
    pub seconds: f64,
    /// Frames sent later than their schedule (open loop).
    pub late: u64,
    /// Results received (lockstep only).
    pub results: u64,
}

/// Runs the command.
pub fn run(a: &ReplayArgs) -> Result<()> {
    let s = replay(a)?;
    println!("{}", serde_json::to_string(&s)?);
    Ok(())
}

/// Replays; returns what was sent.
pub fn replay(a: &ReplayArgs) -> Result<ReplaySummary> {
    anyhow::ensure!(
        a.rate.is_finite() && a.rate >= 0.0,
        "--rate must be >= 0 (0: as fast as possible)"
    );
    let route = Route::open(&a.data, a.laps.as_ref())
        .with_context(|| format!("opening route {}", a.data.display()))?;
    let mut frames = route.frames_of_lap(a.lap);
    if frames.is_empty() {
        bail!("lap {} has no frames (laps: {:?})", a.lap, route.laps());
    }
    if let Some(n) = a.limit {
        frames.truncate(n);
    }
    let maps = map_frames(&route, &frames, a.map_lap);
    let names = ServiceNames::new(&a.namespace, &a.camera)?;
    let tr = Transport::new("placectl-replay")?;
    let first = RgbImage::open(&frames[0].path)?;
    let publ = tr.frame_publisher(&names, first.width * first.height * 3)?;
    let locp = tr.localisation_publisher(&names)?;
    let results = if a.lockstep {
        Some(tr.detections_subscriber(&names)?)
    } else {
        None
    };
    // Wait until the daemon subscribes (its stats service announces it).
    let stats = tr.stats_subscriber(&names)?;
    let t_wait = Instant::now();
    while stats.try_receive()?.is_none() {
        anyhow::ensure!(
            t_wait.elapsed().as_secs_f64() < a.wait_daemon,
            "no daemon on {names} after {} s (is `placed` running with this namespace/camera?)",
            a.wait_daemon
        );
        if !tr.wait(Duration::from_millis(10)) {
            bail!("interrupted");
        }
    }
    publ.update_connections();
    locp.update_connections();
    let mut sum = ReplaySummary::default();
    let period = if a.rate > 0.0 {
        Some(Duration::from_secs_f64(1.0 / a.rate))
    } else {
        None
    };
    let start = Instant::now();
    let mut next_img = Some(first);
    for (k, f) in frames.iter().enumerate() {
        let img = match next_img.take() {
            Some(i) => i,
            None => RgbImage::open(&f.path)?,
        };
        if let Some(p) = period {
            let due = start + p * k as u32;
            let now = Instant::now();
            if now < due {
                std::thread::sleep(due - now);
            } else if now > due + p / 2 {
                sum.late += 1;
            }
        }
        let seq = k as u64;
        let now = placed_client::monotonic_ns();
        let ev = match a.localise {
            Localise::Pose => f
                .pose
                .map(|p| Localisation::at_pose(p.x, p.y, p.yaw, seq, now)),
            Localise::Frame => Some(Localisation::at_frame(maps[k], seq, now)),
            Localise::Lost => Some(Localisation::lost(seq, now)),
            Localise::None => None,
        };
        if let Some(ev) = ev {
            locp.send(&ev)?;
            sum.events += 1;
        }
        let mut h = FrameHeader::new(PixelFormat::Rgb8, img.width as u32, img.height as u32, seq);
        h.frame_id = f.frame as u64;
        h.timestamp_ns = placed_client::monotonic_ns();
        publ.send(&h, &img.data)?;
        sum.frames += 1;
        if let Some(sub) = &results {
            let t0 = Instant::now();
            loop {
                match sub.receive_timeout(Duration::from_millis(100))? {
                    Some(d) if d.frame_sequence == seq => {
                        sum.results += 1;
                        break;
                    }
                    Some(_) => {}
                    None => {
                        anyhow::ensure!(
                            t0.elapsed() < Duration::from_secs(30),
                            "no result for frame {} (sequence {seq}) within 30 s",
                            f.frame
                        );
                    }
                }
            }
        }
    }
    sum.seconds = start.elapsed().as_secs_f64();
    Ok(sum)
}
