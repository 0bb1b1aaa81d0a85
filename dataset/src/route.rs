//! The route: frames with lap, time, optional pose and ground-truth boxes; reading and writing
//! the plain layout.

use crate::error::{Error, Result, io};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// A robot pose on the ground plane: metres and radians (yaw counter-clockwise from +x).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians.
    pub yaw: f64,
}

impl Pose {
    /// Euclidean distance between the positions (yaw ignored).
    pub fn dist(&self, o: &Pose) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
}

/// A ground-truth person box in pixels (top-left corner, size).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GtBox {
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width.
    pub w: f64,
    /// Height.
    pub h: f64,
    /// Matched or not, it counts neither way (toolbox `ignore`).
    pub ignore: bool,
    /// The person's identity across frames, when known (optional `track` column of gt.csv).
    pub track: Option<u32>,
}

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
    /// Ground-truth boxes by frame number (frames without boxes may be absent).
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

/// Reads a CSV with a header; returns column indices of `want` and the data lines (1-based
/// line number, fields). Blank lines are skipped.
type Rows = Vec<(usize, Vec<String>)>;
fn read_csv(path: &Path, want: &[&str]) -> Result<(Vec<usize>, Vec<String>, Rows)> {
    let text = fs::read_to_string(path).map_err(io(path))?;
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (hline, header) = loop {
        match lines.next() {
            None => return Err(parse_err(path, 1, "empty file: expected a header line")),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((n, l)) => break (n, l),
        }
    };
    let cols: Vec<String> = header
        .split(',')
        .map(|c| c.trim().trim_start_matches('\u{feff}').to_ascii_lowercase())
        .collect();
    let mut idx = Vec::new();
    for w in want {
        match cols.iter().position(|c| c == w) {
            Some(i) => idx.push(i),
            None => {
                return Err(parse_err(
                    path,
                    hline,
                    format!(
                        "header lacks column {w:?} (expected at least {})",
                        want.join(",")
                    ),
                ));
            }
        }
    }
    let mut rows = Vec::new();
    for (n, l) in lines {
        let l = l.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let f: Vec<String> = l.split(',').map(|s| s.trim().to_string()).collect();
        if f.len() != cols.len() {
            return Err(parse_err(
                path,
                n,
                format!("{} fields, the header has {}", f.len(), cols.len()),
            ));
        }
        rows.push((n, f));
    }
    Ok((idx, cols, rows))
}

fn field_f64(path: &Path, line: usize, name: &str, s: &str) -> Result<f64> {
    let v: f64 = s
        .parse()
        .map_err(|_| parse_err(path, line, format!("{name} {s:?} is not a number")))?;
    if !v.is_finite() {
        return Err(parse_err(path, line, format!("{name} {s:?} is not finite")));
    }
    Ok(v)
}

fn field_u32(path: &Path, line: usize, name: &str, s: &str) -> Result<u32> {
    s.parse().map_err(|_| {
        parse_err(
            path,
            line,
            format!("{name} {s:?} is not a non-negative integer"),
        )
    })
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
            let (ix, _, rows) = read_csv(&rpath, &["frame", "lap", "t", "x", "y", "yaw"])?;
            let mut seen: BTreeMap<u32, usize> = BTreeMap::new();
            for (n, f) in rows {
                let frame = field_u32(&rpath, n, "frame", &f[ix[0]])?;
                if let Some(prev) = seen.insert(frame, n) {
                    return Err(parse_err(
                        &rpath,
                        n,
                        format!("duplicate frame {frame} (first on line {prev})"),
                    ));
                }
                let lap = field_u32(&rpath, n, "lap", &f[ix[1]])?;
                if lap == 0 {
                    return Err(parse_err(&rpath, n, "lap must be >= 1"));
                }
                let t = field_f64(&rpath, n, "t", &f[ix[2]])?;
                let (xs, ys, ws) = (&f[ix[3]], &f[ix[4]], &f[ix[5]]);
                let pose = match (xs.is_empty(), ys.is_empty(), ws.is_empty()) {
                    (true, true, true) => None,
                    (false, false, false) => Some(Pose {
                        x: field_f64(&rpath, n, "x", xs)?,
                        y: field_f64(&rpath, n, "y", ys)?,
                        yaw: field_f64(&rpath, n, "yaw", ws)?,
                    }),
                    _ => {
                        return Err(parse_err(
                            &rpath,
                            n,
                            "pose must be all of x,y,yaw or none of them",
                        ));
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
            let (ix, cols, rows) = read_csv(&gpath, &["frame", "x", "y", "w", "h", "ignore"])?;
            let track_col = cols.iter().position(|c| c == "track");
            for (n, f) in rows {
                let frame = field_u32(&gpath, n, "frame", &f[ix[0]])?;
                if !images.contains_key(&frame) {
                    return Err(parse_err(&gpath, n, format!("frame {frame} has no image")));
                }
                let x = field_f64(&gpath, n, "x", &f[ix[1]])?;
                let y = field_f64(&gpath, n, "y", &f[ix[2]])?;
                let w = field_f64(&gpath, n, "w", &f[ix[3]])?;
                let h = field_f64(&gpath, n, "h", &f[ix[4]])?;
                if w <= 0.0 || h <= 0.0 {
                    return Err(parse_err(
                        &gpath,
                        n,
                        format!("box size {w}x{h} is not positive"),
                    ));
                }
                let ignore = match f[ix[5]].as_str() {
                    "0" => false,
                    "1" => true,
                    s => return Err(parse_err(&gpath, n, format!("ignore {s:?} is not 0 or 1"))),
                };
                let track = match track_col.map(|i| f[i].as_str()) {
                    None | Some("") => None,
                    Some(s) => Some(field_u32(&gpath, n, "track", s)?),
                };
                gt.entry(frame).or_default().push(GtBox {
                    x,
                    y,
                    w,
                    h,
                    ignore,
                    track,
                });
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
    /// values, boxes only on known frames.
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
        let tracks = self.gt.values().flatten().any(|b| b.track.is_some());
        let mut g = String::from(if tracks {
            "frame,x,y,w,h,ignore,track\n"
        } else {
            "frame,x,y,w,h,ignore\n"
        });
        for (fr, bs) in &self.gt {
            for b in bs {
                let _ = write!(g, "{fr},{},{},{},{},{}", b.x, b.y, b.w, b.h, b.ignore as u8);
                match (tracks, b.track) {
                    (false, _) => g.push('\n'),
                    (true, Some(t)) => {
                        let _ = writeln!(g, ",{t}");
                    }
                    (true, None) => g.push_str(",\n"),
                }
            }
        }
        for (name, text) in [("route.csv", r), ("gt.csv", g)] {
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
