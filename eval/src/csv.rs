//! Reading `gt.csv` / `dets.csv` and writing the curve and per-box CSV files.
//!
//! The readers are liberal in whitespace (fields are trimmed, blank lines skipped, CRLF and a UTF-8 BOM
//! accepted) and strict in content: every row must have exactly as many fields as the header, frame
//! numbers are non-negative integers, every number is finite, widths and heights are not negative,
//! `ignore` is 0 or 1. The first error found is returned with the file and its 1-based line number.

use std::io::{self, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::matching::{DetResult, GtResult};
use crate::metrics::{PrPoint, RocPoint};

/// One ground-truth box: `x, y` is the top-left corner, `w, h` the size, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtBox {
    /// Frame (image) number.
    pub frame: u64,
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width (not negative).
    pub w: f64,
    /// Height (not negative).
    pub h: f64,
    /// An "ignore" box: it may absorb detections, but counts neither as a hit nor as a miss.
    pub ignore: bool,
}

/// One detection: `x, y` is the top-left corner, `w, h` the size, in pixels; higher scores first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Frame (image) number.
    pub frame: u64,
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width (not negative).
    pub w: f64,
    /// Height (not negative).
    pub h: f64,
    /// Detector confidence.
    pub score: f64,
}

/// Reads a ground-truth file `frame,x,y,w,h,ignore[,…]` (first header name `frame` or `image_id`;
/// columns after `ignore` are accepted and not read).
pub fn read_gt(path: impl AsRef<Path>) -> Result<Vec<GtBox>, EvalError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    parse_gt(&text, path)
}

/// Reads a detection file `frame,x,y,w,h,score` (first header name `frame` or `image_id`). A file with
/// only its header holds no detections and is valid.
pub fn read_dets(path: impl AsRef<Path>) -> Result<Vec<Detection>, EvalError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    parse_dets(&text, path)
}

/// Parses the text of a ground-truth file; `path` only names the file in errors.
pub fn parse_gt(text: &str, path: &Path) -> Result<Vec<GtBox>, EvalError> {
    let mut out = Vec::new();
    parse_table(text, path, &GT_COLUMNS, true, |row| {
        let v = row.number(5)?;
        let ignore = if v == 0.0 {
            false
        } else if v == 1.0 {
            true
        } else {
            return Err(row.bad(5, "expected 0 or 1"));
        };
        let (x, y, w, h) = row.bbox()?;
        out.push(GtBox {
            frame: row.frame()?,
            x,
            y,
            w,
            h,
            ignore,
        });
        Ok(())
    })?;
    Ok(out)
}

/// Parses the text of a detection file; `path` only names the file in errors.
pub fn parse_dets(text: &str, path: &Path) -> Result<Vec<Detection>, EvalError> {
    let mut out = Vec::new();
    parse_table(text, path, &DET_COLUMNS, false, |row| {
        let (x, y, w, h) = row.bbox()?;
        out.push(Detection {
            frame: row.frame()?,
            x,
            y,
            w,
            h,
            score: row.number(5)?,
        });
        Ok(())
    })?;
    Ok(out)
}

const GT_COLUMNS: [&str; 6] = ["frame", "x", "y", "w", "h", "ignore"];
const DET_COLUMNS: [&str; 6] = ["frame", "x", "y", "w", "h", "score"];

/// One data row being parsed.
struct Row<'a> {
    path: &'a Path,
    line: usize,
    names: &'a [String],
    fields: Vec<&'a str>,
}

impl Row<'_> {
    fn error(&self, message: String) -> EvalError {
        EvalError::Parse {
            path: self.path.to_path_buf(),
            line: self.line,
            message,
        }
    }

    fn bad(&self, col: usize, why: &str) -> EvalError {
        self.error(format!(
            "column {} ({}): {why}, got {:?}",
            col + 1,
            self.names[col],
            self.fields[col]
        ))
    }

    fn number(&self, col: usize) -> Result<f64, EvalError> {
        let t = self.fields[col];
        let v: f64 = t.parse().map_err(|_| self.bad(col, "expected a number"))?;
        if !v.is_finite() {
            return Err(self.bad(col, "expected a finite number"));
        }
        Ok(v)
    }

    fn frame(&self) -> Result<u64, EvalError> {
        let t = self.fields[0];
        if t.is_empty() || !t.bytes().all(|c| c.is_ascii_digit()) {
            return Err(self.bad(0, "expected a non-negative integer frame number"));
        }
        t.parse()
            .map_err(|_| self.bad(0, "frame number out of range"))
    }

    fn bbox(&self) -> Result<(f64, f64, f64, f64), EvalError> {
        let (x, y, w, h) = (
            self.number(1)?,
            self.number(2)?,
            self.number(3)?,
            self.number(4)?,
        );
        if w < 0.0 {
            return Err(self.bad(3, "width must not be negative"));
        }
        if h < 0.0 {
            return Err(self.bad(4, "height must not be negative"));
        }
        Ok((x, y, w, h))
    }
}

fn split_fields(line: &str) -> Vec<&str> {
    line.split(',').map(str::trim).collect()
}

/// Checks the header against `expected` (the first name may also be `image_id`; with `extra`, more
/// columns may follow) and calls `each` on every data row.
fn parse_table<'a>(
    text: &'a str,
    path: &'a Path,
    expected: &[&str],
    extra: bool,
    mut each: impl FnMut(&Row<'_>) -> Result<(), EvalError>,
) -> Result<(), EvalError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let expected_text = if extra {
        format!("{},...", expected.join(","))
    } else {
        expected.join(",")
    };
    let err = |line, message| EvalError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let Some((hline, header)) = lines.next() else {
        return Err(err(
            1,
            format!("empty file: expected a header line `{expected_text}`"),
        ));
    };
    let names: Vec<String> = split_fields(header)
        .into_iter()
        .map(str::to_ascii_lowercase)
        .collect();
    let header_ok = (if extra {
        names.len() >= expected.len()
    } else {
        names.len() == expected.len()
    }) && names
        .iter()
        .zip(expected)
        .enumerate()
        .all(|(i, (n, e))| n == e || (i == 0 && n == "image_id"));
    if !header_ok {
        return Err(err(
            hline,
            format!(
                "bad header {header:?}: expected `{expected_text}` (first name `frame` or `image_id`)"
            ),
        ));
    }
    for (line, l) in lines {
        let fields = split_fields(l);
        let row = Row {
            path,
            line,
            names: &names,
            fields,
        };
        if row.fields.len() != names.len() {
            return Err(row.error(format!(
                "expected {} comma-separated fields as in the header, found {}",
                names.len(),
                row.fields.len()
            )));
        }
        each(&row)?;
    }
    Ok(())
}

/// Writes the ground-truth match flags as `frame,x,y,w,h,match` (the reference's `evalres_gt.csv`;
/// match: 1 matched, 0 missed, -1 ignore).
pub fn write_gt_flags_csv<W: Write>(mut w: W, gt: &[GtResult]) -> io::Result<()> {
    writeln!(w, "frame,x,y,w,h,match")?;
    for g in gt {
        let b = &g.gt;
        writeln!(
            w,
            "{},{},{},{},{},{}",
            b.frame,
            b.x,
            b.y,
            b.w,
            b.h,
            g.flag.as_i8()
        )?;
    }
    Ok(())
}

/// Writes the detection match flags as `frame,x,y,w,h,score,match` (the reference's
/// `evalres_dt.csv`; match: 1 true positive, 0 false positive, -1 dropped on an ignore box).
pub fn write_det_flags_csv<W: Write>(mut w: W, dets: &[DetResult]) -> io::Result<()> {
    writeln!(w, "frame,x,y,w,h,score,match")?;
    for d in dets {
        let b = &d.det;
        writeln!(
            w,
            "{},{},{},{},{},{},{}",
            b.frame,
            b.x,
            b.y,
            b.w,
            b.h,
            b.score,
            d.flag.as_i8()
        )?;
    }
    Ok(())
}

/// Writes the PR curve as `recall,precision,score`.
pub fn write_pr_csv<W: Write>(mut w: W, pr: &[PrPoint]) -> io::Result<()> {
    writeln!(w, "recall,precision,score")?;
    for p in pr {
        writeln!(w, "{},{},{}", p.recall, p.precision, p.score)?;
    }
    Ok(())
}

/// Writes the ROC curve as `fppi,miss_rate,recall,score`.
pub fn write_roc_csv<W: Write>(mut w: W, roc: &[RocPoint]) -> io::Result<()> {
    writeln!(w, "fppi,miss_rate,recall,score")?;
    for p in roc {
        writeln!(w, "{},{},{},{}", p.fppi, p.miss_rate, p.recall, p.score)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.csv")
    }

    #[test]
    fn header_variants_and_whitespace() {
        let t = "\u{feff} image_id , x,y , w,h,ignore,track\r\n\r\n 1, 2.5 ,3,4,5, 1 ,7\r\n";
        let g = parse_gt(t, p()).unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].frame, 1);
        assert_eq!(g[0].x, 2.5);
        assert!(g[0].ignore);
    }

    #[test]
    fn errors_name_line() {
        let t = "frame,x,y,w,h,score\n1,0,0,1,1,0.5\n\n2,0,0,-1,1,0.5\n";
        let e = parse_dets(t, p()).unwrap_err().to_string();
        assert!(e.contains("line 4"), "{e}");
        assert!(e.contains("width"), "{e}");
        for (row, what) in [
            ("1,0,0,1,NaN,0.5", "finite"),
            ("1,0,0,1,1,inf", "finite"),
            ("1,0,0,1,1", "fields"),
            ("1,0,0,1,1,1,1", "fields"),
            ("x,0,0,1,1,1", "frame"),
            ("-1,0,0,1,1,1", "frame"),
            ("1.5,0,0,1,1,1", "frame"),
            ("1,a,0,1,1,1", "number"),
            ("1,,0,1,1,1", "number"),
        ] {
            let t = format!("frame,x,y,w,h,score\n{row}\n");
            let e = parse_dets(&t, p()).unwrap_err().to_string();
            assert!(e.contains("line 2") && e.contains(what), "{row}: {e}");
        }
        let e = parse_gt("frame,x,y,w,h,ignore\n1,0,0,1,1,2\n", p())
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("0 or 1"), "{e}");
        let e = parse_gt("frame,x,y,w,h\n", p()).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("header"), "{e}");
        let e = parse_dets("   \n", p()).unwrap_err().to_string();
        assert!(e.contains("empty file"), "{e}");
    }
}
