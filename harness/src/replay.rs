//! Replaying a recorded lap into a running daemon: the camera driver and the localiser for
//! recorded data, as `placectl replay` runs them. Frames are decoded, then copied once into the
//! loaned sample (a real driver writes into the loan directly with
//! `FramePublisher::send_with`), at a rate, open loop (a late frame is sent at once, the
//! schedule is not shifted), or in lockstep with the daemon's results; before each frame goes
//! the localisation event for it.

use crate::route::map_frames;
use anyhow::{Context, Result, bail};
use placed_client::{FrameHeader, Localisation, PixelFormat, ServiceNames, Transport};
use placed_dataset::{LapSpec, Route};
use placed_detector::image::RgbImage;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How the replay localises the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Localise {
    /// Send the recorded pose; the daemon finds the nearest map frame.
    Pose,
    /// Send the map frame id: the map lap's frame nearest by pose (by position in the lap when
    /// the route has no poses).
    Frame,
    /// Send "lost" before every frame (the daemon uses its fallback model).
    Lost,
    /// Send no localisation events.
    None,
}

/// What to replay, where, and how fast.
#[derive(Clone, Debug)]
pub struct ReplayConfig {
    /// Route directory (plain layout: frames/, route.csv, gt.csv).
    pub data: PathBuf,
    /// Lap ranges for routes without route.csv.
    pub laps: Option<LapSpec>,
    /// The lap to replay.
    pub lap: u32,
    /// The map lap (the bank's), for [`Localise::Frame`].
    pub map_lap: u32,
    /// Frames per second; 0 sends as fast as possible.
    pub rate: f64,
    /// Wait for each frame's result before sending the next (no frame is dropped).
    pub lockstep: bool,
    /// Localisation events.
    pub localise: Localise,
    /// Send only the first N frames of the lap (default: all).
    pub limit: Option<usize>,
    /// Service namespace.
    pub namespace: String,
    /// Camera name.
    pub camera: String,
    /// How long to wait for the daemon's services before the first frame, seconds.
    pub wait_daemon: f64,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig {
            data: PathBuf::new(),
            laps: None,
            lap: 2,
            map_lap: 1,
            rate: 20.0,
            lockstep: false,
            localise: Localise::Frame,
            limit: None,
            namespace: "placed".into(),
            camera: "cam0".into(),
            wait_daemon: 10.0,
        }
    }
}

/// What a replay did.
#[derive(Debug, Default, Serialize)]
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

/// Replays the lap; returns what was sent.
pub fn replay(a: &ReplayConfig) -> Result<ReplaySummary> {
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
