//! Writing everything about one evaluation into a folder.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::csv::{write_det_flags_csv, write_gt_flags_csv, write_pr_csv, write_roc_csv};
use crate::error::EvalError;
use crate::metrics::EvalResult;
use crate::plot::{Figure, PlotCurve};

/// File names [`write_report`] writes, in that order.
pub const REPORT_FILES: [&str; 9] = [
    "summary.json",
    "pr.csv",
    "roc.csv",
    "evalres_gt.csv",
    "evalres_dt.csv",
    "pr.png",
    "pr.svg",
    "roc.png",
    "roc.svg",
];

/// Writes one evaluation into `dir` (created if missing): `summary.json` (the [`EvalResult::summary`]),
/// `pr.csv` and `roc.csv` (the curves), `evalres_gt.csv` and `evalres_dt.csv` (per-box flags in the
/// reference's layout) and the PR and miss-rate/FPPI figures as PNG and SVG, with one curve labelled
/// `name`. Returns the paths written.
pub fn write_report(
    dir: &Path,
    name: &str,
    result: &EvalResult,
) -> Result<Vec<PathBuf>, EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
    let p: Vec<PathBuf> = REPORT_FILES.iter().map(|f| dir.join(f)).collect();

    let summary = serde_json::to_string_pretty(&result.summary()).expect("summary serialises");
    std::fs::write(&p[0], summary + "\n").map_err(|e| EvalError::io(&p[0], e))?;
    write_csv(&p[1], |w| write_pr_csv(w, &result.pr))?;
    write_csv(&p[2], |w| write_roc_csv(w, &result.roc))?;
    write_csv(&p[3], |w| write_gt_flags_csv(w, &result.gt))?;
    write_csv(&p[4], |w| write_det_flags_csv(w, &result.dets))?;

    let mut pr = Figure::pr("Precision-recall");
    pr.push(PlotCurve::pr(name, result));
    pr.save_png(&p[5])?;
    pr.save_svg(&p[6])?;
    let mut roc = Figure::roc("Miss rate vs false positives per image");
    roc.push(PlotCurve::roc(name, result));
    roc.save_png(&p[7])?;
    roc.save_svg(&p[8])?;
    Ok(p)
}

fn write_csv(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), EvalError> {
    let file = File::create(path).map_err(|e| EvalError::io(path, e))?;
    let mut w = BufWriter::new(file);
    f(&mut w)
        .and_then(|()| w.flush())
        .map_err(|e| EvalError::io(path, e))
}
