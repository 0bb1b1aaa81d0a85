//! The route: frames with lap, time, optional pose and ground-truth boxes; reading and writing
//! the plain layout.

use crate::error::{Error, Result, io};
use placed_eval::GtBox;
use placed_eval::csv::Table;
use placed_model_bank::bank::Pose;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// The columns `route.csv` must have (in any order).
pub const ROUTE_COLUMNS: [&str; 6] = ["frame", "lap", "t", "x", "y", "yaw"];

/// One frame of a route.
#[derive(Clone, Debug, PartialEq)]
pub struct RouteFrame {
    /// Frame number (the image file's name).
    pub frame: u32,
    /// Lap, 1-based.
    pub lap: u32,
    /// Time in seconds.
    pub t: f64,
    /// Pose, when known.
    pub pose: Option<Pose>,
    /// The image file.
    pub path: PathBuf,
}

/// Frame ranges, one per lap, in order: `1-397,398-795` makes frames 1..=397 lap 1 and
/// 398..=795 lap 2. Ranges must not overlap.
#[derive(Clone, Debug, PartialEq)]
pub struct LapSpec {
    /// Inclusive frame ranges; lap `i + 1` is `ranges[i]`.
    pub ranges: Vec<(u32, u32)>,
    /// Frame rate used for t = frame / fps when there is no `route.csv`.
    pub fps: f64,
}

impl LapSpec {
    /// Frame rate assumed when none is given (PETS 2009 was recorded at about 7 fps).
    pub const DEFAULT_FPS: f64 = 7.0;

    /// Parses `A-B,C-D,...` (a single number `A` means `A-A`).
    pub fn parse(spec: &str) -> Result<LapSpec> {
        let err = |msg: String| Error::LapSpec {
            spec: spec.to_string(),
            msg,
        };
        let mut ranges = Vec::new();
        for part in spec.split(',') {
            let part = part.trim();
            if part.is_empty() {
                return Err(err("empty range".into()));
            }
            let (a, b) = match part.split_once('-') {
                Some((a, b)) => (a.trim(), b.trim()),
                None => (part, part),
            };
            let num = |s: &str| {
                s.parse::<u32>()
                    .map_err(|_| err(format!("{s:?} is not a frame number")))
            };
            let (a, b) = (num(a)?, num(b)?);
            if a > b {
                return Err(err(format!("range {a}-{b} runs backwards")));
            }
            ranges.push((a, b));
        }
        let mut sorted = ranges.clone();
        sorted.sort();
        for w in sorted.windows(2) {
            if w[1].0 <= w[0].1 {
                return Err(err(format!(
                    "ranges {}-{} and {}-{} overlap",
                    w[0].0, w[0].1, w[1].0, w[1].1
                )));
            }
        }
        Ok(LapSpec {
            ranges,
            fps: Self::DEFAULT_FPS,
        })
    }

    /// The lap (1-based) of a frame, if any range holds it.
    pub fn lap_of(&self, frame: u32) -> Option<u32> {
        self.ranges
            .iter()
            .position(|&(a, b)| a <= frame && frame <= b)
            .map(|i| i as u32 + 1)
    }
}

impl std::str::FromStr for LapSpec {
    type Err = Error;
    fn from_str(s: &str) -> Result<LapSpec> {
        LapSpec::parse(s)
    }
}

/// A route recording: frames sorted by frame number, boxes by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Route {
    /// The frames, sorted by frame number.
    pub frames: Vec<RouteFrame>,
    /// Ground-truth boxes by frame number (frames without boxes may be absent); each box's
    /// `frame` is its key.
    pub gt: BTreeMap<u32, Vec<GtBox>>,
}

/// Per-lap summary (see [`Route::info`]).
#[derive(Clone, Debug, Serialize)]
pub struct LapInfo {
    /// The lap.
    pub lap: u32,
    /// Frames in it.
    pub frames: usize,
    /// First and last frame number.
    pub frame_range: [u32; 2],
    /// Time span in seconds.
    pub t_range: [f64; 2],
    /// Frames with a pose.
    pub frames_with_pose: usize,
    /// Ground-truth boxes (including ignored ones).
    pub boxes: usize,
    /// Ignored boxes.
    pub ignored: usize,
}

/// A summary of a route: frames per lap, people, box heights, pose availability.
#[derive(Clone, Debug, Serialize)]
pub struct RouteInfo {
    /// Total frames.
    pub frames: usize,
    /// Per lap, in lap order.
    pub laps: Vec<LapInfo>,
    /// Ground-truth boxes (people instances) over all frames.
    pub boxes: usize,
    /// Of which ignored.
    pub ignored: usize,
    /// Frames with at least one box.
    pub frames_with_people: usize,
    /// Distinct people (tracks), when gt.csv has a `track` column.
    pub people: Option<usize>,
    /// Min, median and max box height in pixels (over non-ignored boxes; absent when none).
    pub box_height_px: Option<[f64; 3]>,
    /// Frames with a pose.
    pub frames_with_pose: usize,
    /// `"all"`, `"none"` or `"partial"`.
    pub pose: &'static str,
}

fn parse_err(path: &Path, line: usize, msg: impl Into<String>) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        line,
        msg: msg.into(),
    }
}

fn invalid(path: &Path, msg: impl Into<String>) -> Error {
    Error::Invalid {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Lists `frames/`: frame number → image path. Rejects duplicate numbers and image files whose
/// name is not a number; ignores other files.
fn list_frames(dir: &Path) -> Result<BTreeMap<u32, PathBuf>> {
    let fdir = dir.join("frames");
    if !fdir.is_dir() {
        return Err(invalid(&fdir, "missing frames directory"));
    }
    let mut out: BTreeMap<u32, PathBuf> = BTreeMap::new();
    for e in fs::read_dir(&fdir).map_err(io(&fdir))? {
        let p = e.map_err(io(&fdir))?.path();
        let (Some(stem), Some(ext)) = (
            p.file_stem().and_then(|s| s.to_str()),
            p.extension().and_then(|s| s.to_str()),
        ) else {
            continue;
        };
        if !matches!(ext.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg") {
            continue;
        }
        if stem.is_empty() || !stem.bytes().all(|b| b.is_ascii_digit()) {
            return Err(invalid(
                &p,
                "frame image name is not a frame number (expected NNNNNN.png|jpg)",
            ));
        }
        let n: u32 = stem
            .parse()
            .map_err(|_| invalid(&p, "frame number out of range"))?;
        if let Some(prev) = out.insert(n, p.clone()) {
            return Err(invalid(
                &p,
                format!("duplicate frame number {n} (also {})", prev.display()),
            ));
        }
    }
    if out.is_empty() {
        return Err(invalid(&fdir, "no frame images (NNNNNN.png|jpg)"));
    }
    Ok(out)
}

impl Route {
    /// Opens the plain layout in `dir`, validating everything (see the crate doc). `laps`
    /// assigns laps by frame range; it is required when there is no `route.csv`.
    pub fn open(dir: &Path, laps: Option<&LapSpec>) -> Result<Route> {
        let images = list_frames(dir)?;
        let rpath = dir.join("route.csv");
        let mut frames = Vec::with_capacity(images.len());
        if rpath.exists() {
            let text = fs::read_to_string(&rpath).map_err(io(&rpath))?;
            let (table, [c_frame, c_lap, c_t, c_x, c_y, c_yaw]) =
                Table::parse(&text, &rpath, ROUTE_COLUMNS)?;
            let mut seen: BTreeMap<u32, usize> = BTreeMap::new();
            for row in table.rows() {
                let row = row?;
                let n = row.line();
                let frame = row.u32(c_frame)?;
                if let Some(prev) = seen.insert(frame, n) {
                    return Err(row
                        .error(format!("duplicate frame {frame} (first on line {prev})"))
                        .into());
                }
                let lap = row.u32(c_lap)?;
                if lap == 0 {
                    return Err(row.error("lap must be >= 1").into());
                }
                let t = row.f64(c_t)?;
                let empty = [c_x, c_y, c_yaw].map(|c| row.get(c).is_empty());
                let pose = match empty {
                    [true, true, true] => None,
                    [false, false, false] => Some(Pose {
                        x: row.f64(c_x)?,
                        y: row.f64(c_y)?,
                        yaw: row.f64(c_yaw)?,
                    }),
                    _ => {
                        return Err(row
                            .error("pose must be all of x,y,yaw or none of them")
                            .into());
                    }
                };
                let lap = match laps {
                    Some(s) => s.lap_of(frame).ok_or_else(|| {
                        parse_err(
                            &rpath,
                            n,
                            format!("frame {frame} is in no range of the lap spec"),
                        )
                    })?,
                    None => lap,
                };
                let Some(path) = images.get(&frame) else {
                    return Err(parse_err(
                        &rpath,
                        n,
                        format!("frame {frame} has no image frames/{frame:06}.png|jpg"),
                    ));
                };
                frames.push(RouteFrame {
                    frame,
                    lap,
                    t,
                    pose,
                    path: path.clone(),
                });
            }
            if let Some((n, p)) = images.iter().find(|(n, _)| !seen.contains_key(n)) {
                return Err(invalid(
                    &rpath,
                    format!("frame {n} ({}) has no row", p.display()),
                ));
            }
            frames.sort_by_key(|f| f.frame);
        } else {
            let Some(spec) = laps else {
                return Err(invalid(
                    &rpath,
                    "missing; give a lap spec (--laps FIRST-LAST,FIRST-LAST,...) to read frames without it",
                ));
            };
            for (&frame, path) in &images {
                let lap = spec.lap_of(frame).ok_or_else(|| {
                    invalid(
                        path,
                        format!("frame {frame} is in no range of the lap spec"),
                    )
                })?;
                frames.push(RouteFrame {
                    frame,
                    lap,
                    t: frame as f64 / spec.fps,
                    pose: None,
                    path: path.clone(),
                });
            }
        }
        let mut gt: BTreeMap<u32, Vec<GtBox>> = BTreeMap::new();
        let gpath = dir.join("gt.csv");
        if gpath.exists() {
            for (n, b) in placed_eval::read_gt_with_lines(&gpath)? {
                let frame = u32::try_from(b.frame)
                    .ok()
                    .filter(|f| images.contains_key(f))
                    .ok_or_else(|| {
                        parse_err(&gpath, n, format!("frame {} has no image", b.frame))
                    })?;
                gt.entry(frame).or_default().push(b);
            }
        }
        Ok(Route { frames, gt })
    }

    /// Writes the plain layout to `dir` atomically: everything goes to a sibling temporary
    /// directory first, which then replaces `dir`. Images are copied (hard-linked when possible)
    /// to `frames/NNNNNN.<ext>`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        self.check()?;
        let tmp = tmp_sibling(dir, "tmp");
        let _ = fs::remove_dir_all(&tmp);
        let fdir = tmp.join("frames");
        fs::create_dir_all(&fdir).map_err(io(&fdir))?;
        let r = (|| {
            for f in &self.frames {
                let ext = f
                    .path
                    .extension()
                    .and_then(|e| e.to_str())
                    .unwrap_or("png")
                    .to_ascii_lowercase();
                let dst = fdir.join(format!("{:06}.{ext}", f.frame));
                if fs::hard_link(&f.path, &dst).is_err() {
                    fs::copy(&f.path, &dst).map_err(io(&f.path))?;
                }
            }
            self.write_csvs(&tmp)
        })();
        if let Err(e) = r {
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
        replace_dir(&tmp, dir)
    }

    /// Checks the invariants `open` guarantees: unique frame numbers, laps >= 1, finite
    /// values, boxes only on known frames (filed under their own frame) and valid
    /// ([`GtBox::is_valid`]).
    fn check(&self) -> Result<()> {
        let here = Path::new("<route>");
        let mut seen = std::collections::BTreeSet::new();
        for f in &self.frames {
            if !seen.insert(f.frame) {
                return Err(invalid(here, format!("duplicate frame {}", f.frame)));
            }
            if f.lap == 0 || !f.t.is_finite() {
                return Err(invalid(here, format!("frame {}: bad lap or t", f.frame)));
            }
            if let Some(p) = f.pose
                && !(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite())
            {
                return Err(invalid(here, format!("frame {}: non-finite pose", f.frame)));
            }
        }
        for (fr, bs) in &self.gt {
            if !bs.is_empty() && !seen.contains(fr) {
                return Err(invalid(here, format!("boxes on unknown frame {fr}")));
            }
            for b in bs {
                if b.frame != u64::from(*fr) {
                    return Err(invalid(
                        here,
                        format!("a box of frame {} is filed under frame {fr}", b.frame),
                    ));
                }
                if !b.is_valid() {
                    return Err(invalid(
                        here,
                        format!("frame {fr}: box {b:?} is not finite with a positive size"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Writes `route.csv` and `gt.csv` into `dir` (which holds or will hold `frames/`).
    pub(crate) fn write_csvs(&self, dir: &Path) -> Result<()> {
        use std::fmt::Write;
        let mut r = String::from("frame,lap,t,x,y,yaw\n");
        for f in &self.frames {
            let _ = write!(r, "{},{},{}", f.frame, f.lap, f.t);
            match f.pose {
                Some(p) => {
                    let _ = writeln!(r, ",{},{},{}", p.x, p.y, p.yaw);
                }
                None => r.push_str(",,,\n"),
            }
        }
        let boxes: Vec<GtBox> = self.gt.values().flatten().copied().collect();
        let mut g = Vec::new();
        placed_eval::write_gt(&mut g, &boxes).expect("writing to memory");
        for (name, text) in [("route.csv", r.into_bytes()), ("gt.csv", g)] {
            let p = dir.join(name);
            fs::write(&p, text).map_err(io(&p))?;
        }
        Ok(())
    }

    /// The laps present, ascending.
    pub fn laps(&self) -> Vec<u32> {
        let mut l: Vec<u32> = self.frames.iter().map(|f| f.lap).collect();
        l.sort_unstable();
        l.dedup();
        l
    }

    /// The frames of lap `lap`, sorted by time (then frame number).
    pub fn frames_of_lap(&self, lap: u32) -> Vec<&RouteFrame> {
        let mut v: Vec<&RouteFrame> = self.frames.iter().filter(|f| f.lap == lap).collect();
        v.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.frame.cmp(&b.frame)));
        v
    }

    /// The frame with number `frame`.
    pub fn frame(&self, frame: u32) -> Option<&RouteFrame> {
        self.frames
            .binary_search_by_key(&frame, |f| f.frame)
            .ok()
            .map(|i| &self.frames[i])
    }

    /// The ground-truth boxes of a frame (empty when none).
    pub fn boxes(&self, frame: u32) -> &[GtBox] {
        self.gt.get(&frame).map(|v| v.as_slice()).unwrap_or(&[])
    }

    /// Total ground-truth boxes.
    pub fn n_boxes(&self) -> usize {
        self.gt.values().map(|v| v.len()).sum()
    }

    /// The frame of lap `lap` whose pose is nearest to `pose`, with the distance in metres.
    pub fn nearest_in_lap(&self, lap: u32, pose: &Pose) -> Option<(&RouteFrame, f64)> {
        self.frames
            .iter()
            .filter(|f| f.lap == lap)
            .filter_map(|f| f.pose.map(|p| (f, p.dist(pose))))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Frames per lap, people, box height range and pose availability.
    pub fn info(&self) -> RouteInfo {
        let laps = self
            .laps()
            .into_iter()
            .map(|l| {
                let fs = self.frames_of_lap(l);
                let bs: Vec<&GtBox> = fs.iter().flat_map(|f| self.boxes(f.frame)).collect();
                LapInfo {
                    lap: l,
                    frames: fs.len(),
                    frame_range: [
                        fs.iter().map(|f| f.frame).min().unwrap_or(0),
                        fs.iter().map(|f| f.frame).max().unwrap_or(0),
                    ],
                    t_range: [
                        fs.first().map_or(0.0, |f| f.t),
                        fs.last().map_or(0.0, |f| f.t),
                    ],
                    frames_with_pose: fs.iter().filter(|f| f.pose.is_some()).count(),
                    boxes: bs.len(),
                    ignored: bs.iter().filter(|b| b.ignore).count(),
                }
            })
            .collect();
        let mut hs: Vec<f64> = self
            .gt
            .values()
            .flatten()
            .filter(|b| !b.ignore)
            .map(|b| b.h)
            .collect();
        hs.sort_by(f64::total_cmp);
        let with_pose = self.frames.iter().filter(|f| f.pose.is_some()).count();
        RouteInfo {
            frames: self.frames.len(),
            laps,
            boxes: self.n_boxes(),
            ignored: self.gt.values().flatten().filter(|b| b.ignore).count(),
            frames_with_people: self.gt.values().filter(|v| !v.is_empty()).count(),
            people: {
                let t: std::collections::BTreeSet<u32> =
                    self.gt.values().flatten().filter_map(|b| b.track).collect();
                (!t.is_empty()).then_some(t.len())
            },
            box_height_px: (!hs.is_empty()).then(|| [hs[0], hs[hs.len() / 2], hs[hs.len() - 1]]),
            frames_with_pose: with_pose,
            pose: if with_pose == self.frames.len() {
                "all"
            } else if with_pose == 0 {
                "none"
            } else {
                "partial"
            },
        }
    }
}

/// `dir` with a suffix, beside it: `DIR.<what>-<pid>`.
pub(crate) fn tmp_sibling(dir: &Path, what: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "route".into());
    dir.with_file_name(format!(".{name}.{what}-{}", std::process::id()))
}

/// Moves the finished `tmp` onto `dir`, replacing any previous `dir`.
pub(crate) fn replace_dir(tmp: &Path, dir: &Path) -> Result<()> {
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).map_err(io(parent))?;
    }
    if dir.exists() {
        let old = tmp_sibling(dir, "old");
        let _ = fs::remove_dir_all(&old);
        fs::rename(dir, &old).map_err(io(dir))?;
        fs::rename(tmp, dir).map_err(io(dir))?;
        let _ = fs::remove_dir_all(&old);
    } else {
        fs::rename(tmp, dir).map_err(io(dir))?;
    }
    Ok(())
}
