//! The files an experiment reads and writes beside its report: detection files, ground truth
//! of a subset of frames, curves, a synthetic route's decoys.

use anyhow::{Context, Result};
use placed_detector::nms::Detection;
use placed_eval::{EvalOptions, EvalResult, FrameRange, FrameSelection, GtBox, Object, evaluate};
use std::path::Path;

/// Writes detections as `frame,x,y,w,h,score` CSV (with a header line; `placed-eval`'s
/// writer), atomically.
pub fn write_dets(path: &Path, rows: &[(u64, Vec<Detection>)]) -> Result<()> {
    let boxes: Vec<placed_eval::ScoredBox> = rows
        .iter()
        .flat_map(|(f, ds)| {
            ds.iter()
                .map(move |d| placed_eval::ScoredBox::from((*f, d)))
        })
        .collect();
    let mut buf = Vec::new();
    placed_eval::write_dets(&mut buf, &boxes)?;
    placed_model_bank::atomic::write_atomic(path, &buf)
        .with_context(|| format!("writing {}", path.display()))
}

/// `p` relative to the report folder `out` when it lies inside it.
pub fn rel(out: &Path, p: &Path) -> String {
    p.strip_prefix(out).unwrap_or(p).display().to_string()
}

/// Writes a curve file with `f`.
pub fn write_curve(
    path: &Path,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    use std::io::Write;
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w)
        .and_then(|()| w.flush())
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes the ground truth of `frames` only (`frame,x,y,w,h,ignore`), atomically.
pub fn write_gt_subset(path: &Path, gt: &[GtBox], frames: &[u32]) -> Result<()> {
    let keep: std::collections::HashSet<u64> = frames.iter().map(|&f| u64::from(f)).collect();
    let subset: Vec<GtBox> = gt
        .iter()
        .filter(|b| keep.contains(&b.frame))
        .cloned()
        .collect();
    let mut buf = Vec::new();
    placed_eval::write_gt_with(&mut buf, &subset, false, &[], |_| Vec::new())?;
    placed_model_bank::atomic::write_atomic(path, &buf)
        .with_context(|| format!("writing {}", path.display()))
}

/// Evaluates a detection file as `placectl eval --gt GT --dets DETS [--frames a-b]` does.
pub fn eval_files(gt: &Path, dets: &Path, frames: Option<FrameRange>) -> Result<EvalResult> {
    let g = placed_eval::read_gt(gt).with_context(|| format!("reading {}", gt.display()))?;
    let d = placed_eval::read_dets(dets).with_context(|| format!("reading {}", dets.display()))?;
    let opts = EvalOptions {
        frames: frames.map_or(FrameSelection::Present, FrameSelection::Range),
        ..EvalOptions::default()
    };
    Ok(evaluate(&g, &d, &opts)?)
}

/// The decoys of a synthetic route: `DIR/decoys.csv` (`frame,x,y,w,h,...` with an optional
/// `kind` column), or none when the file is absent.
pub fn read_decoys(dir: &Path) -> Result<Vec<Object>> {
    let p = dir.join("decoys.csv");
    if !p.is_file() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .with_context(|| format!("{}: empty (no header line)", p.display()))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let need = |name: &str| {
        col(name).with_context(|| format!("{}: no {name:?} column in {header:?}", p.display()))
    };
    let (cf, cx, cy, cw, ch) = (
        need("frame")?,
        need("x")?,
        need("y")?,
        need("w")?,
        need("h")?,
    );
    let ck = col("kind");
    let mut out = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        anyhow::ensure!(
            f.len() == cols.len(),
            "{}:{}: {} fields, the header has {}",
            p.display(),
            i + 1,
            f.len(),
            cols.len()
        );
        let num = |c: usize| -> Result<f64> {
            let v: f64 = f[c].parse().with_context(|| {
                format!("{}:{}: {:?} is not a number", p.display(), i + 1, f[c])
            })?;
            anyhow::ensure!(
                v.is_finite(),
                "{}:{}: {v} is not finite",
                p.display(),
                i + 1
            );
            Ok(v)
        };
        let frame: u64 = f[cf]
            .parse()
            .with_context(|| format!("{}:{}: bad frame {:?}", p.display(), i + 1, f[cf]))?;
        out.push(Object {
            frame,
            bbox: [num(cx)?, num(cy)?, num(cw)?, num(ch)?],
            label: ck.map_or("decoy", |k| f[k]).to_string(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoys_csv_is_read_or_refused_with_its_line() {
        let d = std::env::temp_dir().join(format!("placed-decoys-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        // No file: no decoys.
        assert!(read_decoys(&d).unwrap().is_empty());
        let write = |text: &str| std::fs::write(d.join("decoys.csv"), text).unwrap();
        write("frame,x,y,w,h,ignore,track,kind\n3,1.5,2,4.1,10,0,7,statue\n\n4,0,0,1,2,0,8,prop\n");
        let v = read_decoys(&d).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(
            (v[0].frame, v[0].bbox, v[0].label.as_str()),
            (3, [1.5, 2.0, 4.1, 10.0], "statue")
        );
        assert_eq!(v[1].label, "prop");
        // Without a kind column every decoy is "decoy".
        write("frame,x,y,w,h\n3,1,2,4,10\n");
        assert_eq!(read_decoys(&d).unwrap()[0].label, "decoy");
        for (text, want) in [
            ("", "empty"),
            ("frame,x,y,w\n", "no \"h\" column"),
            ("frame,x,y,w,h\n3,1,2,4\n", "decoys.csv:2: 4 fields"),
            (
                "frame,x,y,w,h\n3,1,2,four,10\n",
                "decoys.csv:2: \"four\" is not a number",
            ),
            (
                "frame,x,y,w,h\n3,1,2,4,10\nx,1,2,4,10\n",
                "decoys.csv:3: bad frame",
            ),
            (
                "frame,x,y,w,h\n3,1,2,inf,10\n",
                "decoys.csv:2: inf is not finite",
            ),
        ] {
            write(text);
            let e = format!("{:#}", read_decoys(&d).unwrap_err());
            assert!(e.contains(want), "{text:?}: {e}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}
