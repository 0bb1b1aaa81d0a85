//! A client of the daemon that records what it publishes: each result printed as a line,
//! optionally the boxes as `frame,x,y,w,h,score` CSV (the format `placectl detect` writes), the
//! model used per frame, and PNG overlays of the boxes on the frames. `placectl watch` and the
//! demo run it.

use anyhow::{Context, Result};
use placed_client::{Detections, NO_ID, ServiceNames, Transport, status};
use placed_detector::nms::Detection;
use placed_eval::ScoredBox;
use std::collections::VecDeque;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What to watch and what to write.
#[derive(Clone, Debug, PartialEq)]
pub struct WatchConfig {
    /// Service namespace.
    pub namespace: String,
    /// Camera name.
    pub camera: String,
    /// Stop after this many results (default: never).
    pub count: Option<u64>,
    /// Stop when no result came for this long, seconds (0: never).
    pub idle_timeout: f64,
    /// Write the boxes as `frame,x,y,w,h,score` CSV (frame: id, else sequence).
    pub csv: Option<PathBuf>,
    /// Write a CSV line per frame: status, model used, boxes, latencies.
    pub models: Option<PathBuf>,
    /// Draw the boxes on the frames into PNGs in this directory.
    pub overlay: Option<PathBuf>,
    /// Only boxes scoring at least this are printed and drawn (all go to `csv`).
    pub min_score: f32,
    /// No line per result.
    pub quiet: bool,
    /// The daemon's `[stats] interval_ms`; three without stats: daemon gone.
    pub stats_interval_ms: u64,
    /// Print the lines on stderr (when stdout carries something else, e.g. the demo's JSON).
    pub lines_to_stderr: bool,
}

impl Default for WatchConfig {
    fn default() -> Self {
        WatchConfig {
            namespace: "placed".into(),
            camera: "cam0".into(),
            count: None,
            idle_timeout: 0.0,
            csv: None,
            models: None,
            overlay: None,
            min_score: 0.0,
            quiet: false,
            stats_interval_ms: 1000,
            lines_to_stderr: false,
        }
    }
}

/// What a watch saw.
#[derive(Debug, Default, serde::Serialize)]
pub struct WatchSummary {
    /// Results received.
    pub results: u64,
    /// Results for which the daemon used its fallback model.
    pub fallback: u64,
    /// Gaps in the frames' sequence numbers (results this client never saw).
    pub missed: u64,
    /// End-to-end latency (capture to receipt here), median and max, microseconds.
    pub e2e_p50_us: f64,
    /// Maximum of the above.
    pub e2e_max_us: f64,
    /// Times the daemon went away (its stats stopped) while watching.
    pub daemon_gone: u64,
}

struct FrameCopy {
    sequence: u64,
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

fn draw(img: &mut image::RgbImage, d: &placed_client::DetBox) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let x0 = d.x.round() as i64;
    let y0 = d.y.round() as i64;
    let x1 = (d.x + d.w).round() as i64;
    let y1 = (d.y + d.h).round() as i64;
    let col = image::Rgb([0u8, 255, 0]);
    for t in 0..2 {
        for x in x0.max(0)..=x1.min(w - 1) {
            for y in [y0 + t, y1 - t] {
                if (0..h).contains(&y) {
                    img.put_pixel(x as u32, y as u32, col);
                }
            }
        }
        for y in y0.max(0)..=y1.min(h - 1) {
            for x in [x0 + t, x1 - t] {
                if (0..w).contains(&x) {
                    img.put_pixel(x as u32, y as u32, col);
                }
            }
        }
    }
}

/// Copies every waiting frame into the ring (the last 16 are kept).
fn drain_frames(
    frames: Option<&placed_client::FrameSubscriber>,
    ring: &mut VecDeque<FrameCopy>,
) -> Result<()> {
    if let Some(fs) = frames {
        while let Some(f) = fs.try_receive()? {
            let h = *f.user_header();
            if h.validate(f.payload().len(), 8192, 8192).is_ok() {
                let (w, hh, st) = (h.width as usize, h.height as usize, h.stride as usize);
                let mut rgb = Vec::with_capacity(w * hh * 3);
                for y in 0..hh {
                    rgb.extend_from_slice(&f.payload()[y * st..y * st + w * 3]);
                }
                if h.pixel_format == placed_client::PixelFormat::Bgr8 as u32 {
                    rgb.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
                }
                ring.push_back(FrameCopy {
                    sequence: h.sequence,
                    width: w,
                    height: hh,
                    rgb,
                });
                if ring.len() > 16 {
                    ring.pop_front();
                }
            }
        }
    }
    Ok(())
}

/// Watches until the count, the idle timeout or SIGINT/SIGTERM. `on_ready` is called once the
/// subscribers exist: every result the daemon publishes after that reaches this watch.
pub fn watch(a: &WatchConfig, on_ready: impl FnOnce()) -> Result<WatchSummary> {
    let names = ServiceNames::new(&a.namespace, &a.camera)?;
    let tr = Transport::new("placectl-watch")?;
    let sub = tr.detections_subscriber(&names)?;
    let mut daemon =
        placed_client::DaemonWatch::new(&tr, &names, Duration::from_millis(a.stats_interval_ms))?;
    let mut daemon_state = placed_client::DaemonState::Unknown;
    let frames = match &a.overlay {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            Some(tr.frame_subscriber(&names)?)
        }
        None => None,
    };
    on_ready();
    let mut ring: VecDeque<FrameCopy> = VecDeque::new();
    let mut rows: Vec<(u64, Vec<Detection>)> = Vec::new();
    let mut model_rows = String::from(
        "frame,sequence,status,model_frame,model_index,flags,localisation_sequence,boxes,daemon_us,e2e_us\n",
    );
    let mut sum = WatchSummary::default();
    let mut e2e = Vec::new();
    let mut last_seq: Option<u64> = None;
    let mut last_result = Instant::now();
    let mut out: Box<dyn Write> = if a.lines_to_stderr {
        Box::new(std::io::stderr())
    } else {
        Box::new(std::io::stdout().lock())
    };
    loop {
        if a.count.is_some_and(|c| sum.results >= c) {
            break;
        }
        if a.idle_timeout > 0.0 && last_result.elapsed().as_secs_f64() > a.idle_timeout {
            break;
        }
        drain_frames(frames.as_ref(), &mut ring)?;
        let Some(d) = sub.receive_timeout(Duration::from_millis(50))? else {
            if !tr.wait(Duration::ZERO) {
                break;
            }
            let now = daemon.poll()?;
            match (daemon_state, now) {
                (
                    placed_client::DaemonState::Alive | placed_client::DaemonState::Unknown,
                    placed_client::DaemonState::Gone { silent_for },
                ) => {
                    eprintln!(
                        "watch: the daemon on {names} is gone (no stats for {:.1} s); waiting for it",
                        silent_for.as_secs_f64()
                    );
                    sum.daemon_gone += 1;
                }
                (placed_client::DaemonState::Gone { .. }, placed_client::DaemonState::Alive) => {
                    eprintln!(
                        "watch: the daemon on {names} is back ({} restarts seen)",
                        daemon.restarts()
                    );
                }
                _ => {}
            }
            daemon_state = now;
            continue;
        };
        let d: &Detections = &d;
        // The frame was published before its result: take it now to draw on it.
        drain_frames(frames.as_ref(), &mut ring)?;
        let now = placed_client::monotonic_ns();
        last_result = Instant::now();
        sum.results += 1;
        if let Some(l) = last_seq
            && d.frame_sequence > l + 1
        {
            sum.missed += d.frame_sequence - l - 1;
        }
        last_seq = Some(d.frame_sequence);
        if d.is_fallback() {
            sum.fallback += 1;
        }
        let e2e_us = now.saturating_sub(d.frame_timestamp_ns) as f64 / 1e3;
        e2e.push(e2e_us);
        let frame = if d.frame_id == NO_ID {
            d.frame_sequence
        } else {
            d.frame_id
        };
        let boxes = d.boxes();
        rows.push((
            frame,
            boxes
                .iter()
                .map(|b| Detection {
                    x: b.x,
                    y: b.y,
                    w: b.w,
                    h: b.h,
                    score: b.score,
                    level: 0,
                    row: 0,
                    col: 0,
                })
                .collect(),
        ));
        let model = if d.model_frame == NO_ID {
            "fallback".to_string()
        } else {
            d.model_frame.to_string()
        };
        let loc = if d.localisation_sequence == NO_ID {
            String::new()
        } else {
            d.localisation_sequence.to_string()
        };
        let daemon_us = d.published_ns.saturating_sub(d.received_ns) as f64 / 1e3;
        model_rows.push_str(&format!(
            "{frame},{},{},{model},{},{},{loc},{},{daemon_us:.1},{e2e_us:.1}\n",
            d.frame_sequence,
            d.status,
            d.model_index,
            d.flags,
            boxes.len()
        ));
        if !a.quiet {
            let shown = boxes.iter().filter(|b| b.score >= a.min_score).count();
            let st = match d.status {
                status::OK => "ok",
                status::REJECTED => "rejected",
                _ => "error",
            };
            let top = boxes.first().map(|b| b.score).unwrap_or(f32::NAN);
            let _ = writeln!(
                out,
                "frame {frame} seq {} {st} model {model}{} boxes {shown} (top {top:.2}) daemon {daemon_us:.0} us, capture-to-here {e2e_us:.0} us",
                d.frame_sequence,
                if d.is_fallback() { " (fallback)" } else { "" },
            );
        }
        if let (Some(dir), Some(pos)) = (
            &a.overlay,
            ring.iter().position(|f| f.sequence == d.frame_sequence),
        ) {
            let f = &ring[pos];
            if let Some(mut img) =
                image::RgbImage::from_raw(f.width as u32, f.height as u32, f.rgb.clone())
            {
                for b in boxes.iter().filter(|b| b.score >= a.min_score) {
                    draw(&mut img, b);
                }
                let p = dir.join(format!("{frame:06}.png"));
                img.save(&p)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
        }
    }
    if let Some(p) = &a.csv {
        let boxes: Vec<ScoredBox> = rows
            .iter()
            .flat_map(|(f, ds)| ds.iter().map(move |d| ScoredBox::from((*f, d))))
            .collect();
        let mut buf = Vec::new();
        placed_eval::write_dets(&mut buf, &boxes)?;
        placed_model_bank::atomic::write_atomic(p, &buf)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.models {
        placed_model_bank::atomic::write_atomic(p, model_rows.as_bytes())
            .with_context(|| format!("writing {}", p.display()))?;
    }
    e2e.sort_by(f64::total_cmp);
    if !e2e.is_empty() {
        sum.e2e_p50_us = e2e[e2e.len() / 2];
        sum.e2e_max_us = e2e[e2e.len() - 1];
    }
    Ok(sum)
}
