//! The CSV files: the one reader and writer of `gt.csv` ([`read_gt`], [`write_gt`]) and of
//! `dets.csv` ([`read_dets`], [`write_dets`]), the writers of the curve and per-box flag files,
//! and the dialect every CSV file of the project is read in ([`Table`]).
//!
//! # The dialect
//! A header line, then one data line per record; comma-separated, no quoting. Columns are found
//! by their header name, in any order, case-insensitive; `image_id` is another name for `frame`.
//! Columns a reader does not know are allowed and not read. A header that names a column twice
//! is refused. Whitespace around fields, blank lines, CRLF line ends and a UTF-8 BOM are
//! accepted. Every data line has as many fields as the header. An empty file is refused (it has
//! no header); a file with only its header holds no records.
//!
//! Numbers must be finite (`NaN`, `inf` are refused); integers (frames, tracks) are plain
//! non-negative decimal digits.
//!
//! # `gt.csv`
//! Columns `frame,x,y,w,h,ignore` and an optional `track`: `x, y` the top-left corner in pixels,
//! `w, h` the size, **both positive**; `ignore` 0 or 1; `track` empty or a person's id. Every
//! reader of ground truth (`placectl eval`, and the route reader of `placed-dataset`) applies
//! these rules.
//!
//! # `dets.csv`
//! Columns `frame,x,y,w,h,score`: the box as in `gt.csv` but with a width and height that may be
//! 0 (never negative), and a finite score.
//!
//! Every error names the file and its 1-based line, and the field and what is wrong with it
//! ([`EvalError::Parse`]); the first error in the file is the one reported.

use std::io::{self, Write};
use std::path::Path;

use crate::boxes::{DetResult, GtBox, GtResult, PrPoint, RocPoint, ScoredBox};
use crate::error::EvalError;

/// The columns `gt.csv` must have (in any order).
pub const GT_COLUMNS: [&str; 6] = ["frame", "x", "y", "w", "h", "ignore"];
/// The columns `dets.csv` must have (in any order).
pub const DET_COLUMNS: [&str; 6] = ["frame", "x", "y", "w", "h", "score"];

/// A CSV text in the project's dialect (see the module doc): its header, and its data lines
/// read one at a time by [`Table::rows`].
#[derive(Debug, Clone)]
pub struct Table<'a> {
    path: &'a Path,
    header_line: usize,
    names: Vec<String>,
    lines: Vec<(usize, &'a str)>,
}

impl<'a> Table<'a> {
    /// Reads the header of `text` and checks that it names each of `required` once; returns the
    /// table and the column index of each required name, in the order given. `path` only names
    /// the file in errors.
    ///
    /// Errors (at the header's line): an empty file, a name given twice, a required name absent.
    /// Data lines are checked as [`Table::rows`] reaches them.
    pub fn parse<const N: usize>(
        text: &'a str,
        path: &'a Path,
        required: [&str; N],
    ) -> Result<(Table<'a>, [usize; N]), EvalError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        let err = |line, message: String| EvalError::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        let Some((header_line, header)) = lines.next() else {
            return Err(err(
                1,
                format!(
                    "empty file: expected a header line with the columns {}",
                    required.join(",")
                ),
            ));
        };
        let raw: Vec<&str> = header.split(',').map(str::trim).collect();
        let names: Vec<String> = raw
            .iter()
            .map(|n| match n.to_ascii_lowercase() {
                n if n == "image_id" => "frame".to_string(),
                n => n,
            })
            .collect();
        for (j, n) in names.iter().enumerate() {
            if n.is_empty() {
                continue;
            }
            if let Some(i) = names[..j].iter().position(|m| m == n) {
                return Err(err(
                    header_line,
                    format!(
                        "header names the column {n:?} twice: {:?} (column {}) and {:?} (column {})",
                        raw[i],
                        i + 1,
                        raw[j],
                        j + 1
                    ),
                ));
            }
        }
        let mut cols = [0; N];
        for (c, want) in cols.iter_mut().zip(required) {
            *c = names.iter().position(|n| n == want).ok_or_else(|| {
                err(
                    header_line,
                    format!(
                        "header lacks column {want:?} (expected at least {}, in any order)",
                        required.join(",")
                    ),
                )
            })?;
        }
        let table = Table {
            path,
            header_line,
            names,
            lines: lines.collect(),
        };
        Ok((table, cols))
    }

    /// The file named in errors.
    pub fn path(&self) -> &Path {
        self.path
    }

    /// The 1-based line number of the header.
    pub fn header_line(&self) -> usize {
        self.header_line
    }

    /// The column names, trimmed and lower-cased (`image_id` read as `frame`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The index of the column named `name` (lower case), if the header has it.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The number of data lines (blank lines are not counted).
    pub fn len(&self) -> usize {
        self.lines.len()
    }

    /// Whether the file holds only its header.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }

    /// The data lines in file order, each split into fields; a line with another number of
    /// fields than the header is an error naming it.
    pub fn rows(&self) -> impl Iterator<Item = Result<Row<'_>, EvalError>> + '_ {
        self.lines.iter().map(|&(line, text)| {
            let row = Row {
                path: self.path,
                names: &self.names,
                line,
                fields: text.split(',').map(str::trim).collect(),
            };
            if row.fields.len() == self.names.len() {
                Ok(row)
            } else {
                Err(row.error(format!(
                    "{} fields, the header has {}",
                    row.fields.len(),
                    self.names.len()
                )))
            }
        })
    }
}

/// One data line of a [`Table`], with the field parsers whose errors name the file, the line,
/// the column and the text found.
#[derive(Debug, Clone)]
pub struct Row<'t> {
    path: &'t Path,
    names: &'t [String],
    line: usize,
    fields: Vec<&'t str>,
}

impl Row<'_> {
    /// The 1-based line number in the file.
    pub fn line(&self) -> usize {
        self.line
    }

    /// The text of column `col`, trimmed.
    pub fn get(&self, col: usize) -> &str {
        self.fields[col]
    }

    /// An error on this line.
    pub fn error(&self, message: impl Into<String>) -> EvalError {
        EvalError::Parse {
            path: self.path.to_path_buf(),
            line: self.line,
            message: message.into(),
        }
    }

    /// An error about column `col`: `<name> "<text>" <why>`.
    pub fn bad(&self, col: usize, why: &str) -> EvalError {
        self.error(format!("{} {:?} {why}", self.names[col], self.fields[col]))
    }

    /// Column `col` as a finite number.
    pub fn f64(&self, col: usize) -> Result<f64, EvalError> {
        let v: f64 = self.fields[col]
            .parse()
            .map_err(|_| self.bad(col, "is not a number"))?;
        if !v.is_finite() {
            return Err(self.bad(col, "is not finite"));
        }
        Ok(v)
    }

    /// Column `col` as a non-negative integer written in decimal digits.
    pub fn u64(&self, col: usize) -> Result<u64, EvalError> {
        let t = self.fields[col];
        if t.is_empty() || !t.bytes().all(|c| c.is_ascii_digit()) {
            return Err(self.bad(col, "is not a non-negative integer"));
        }
        t.parse()
            .map_err(|_| self.bad(col, &format!("is out of range (at most {})", u64::MAX)))
    }

    /// Column `col` as a non-negative integer that fits in 32 bits.
    pub fn u32(&self, col: usize) -> Result<u32, EvalError> {
        u32::try_from(self.u64(col)?)
            .map_err(|_| self.bad(col, &format!("is out of range (at most {})", u32::MAX)))
    }

    /// Column `col` as a flag: the number 0 or 1.
    pub fn flag(&self, col: usize) -> Result<bool, EvalError> {
        let v = self.f64(col)?;
        if v == 0.0 {
            Ok(false)
        } else if v == 1.0 {
            Ok(true)
        } else {
            Err(self.bad(col, "is not 0 or 1"))
        }
    }

    /// Columns `cols` (`x, y, w, h`) as a box; `w` and `h` must be positive when `positive`,
    /// else not negative.
    fn bbox(&self, cols: [usize; 4], positive: bool) -> Result<[f64; 4], EvalError> {
        let [x, y, w, h] = cols.map(|c| self.f64(c));
        let v = [x?, y?, w?, h?];
        for (k, what) in [(2, "width"), (3, "height")] {
            let c = cols[k];
            if positive && v[k] <= 0.0 {
                return Err(self.bad(c, &format!("is not positive: a box's {what} must be > 0")));
            }
            if v[k] < 0.0 {
                return Err(self.bad(c, &format!("is negative: a box's {what} must be >= 0")));
            }
        }
        Ok(v)
    }
}

/// Reads a ground-truth file (see the module doc).
pub fn read_gt(path: impl AsRef<Path>) -> Result<Vec<GtBox>, EvalError> {
    Ok(read_gt_with_lines(path)?
        .into_iter()
        .map(|(_, b)| b)
        .collect())
}

/// [`read_gt`], each box with the 1-based line it was read from (for errors a caller finds
/// later, such as a frame with no image).
pub fn read_gt_with_lines(path: impl AsRef<Path>) -> Result<Vec<(usize, GtBox)>, EvalError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    parse_gt_with_lines(&text, path)
}

/// Parses the text of a ground-truth file; `path` only names the file in errors.
pub fn parse_gt(text: &str, path: &Path) -> Result<Vec<GtBox>, EvalError> {
    Ok(parse_gt_with_lines(text, path)?
        .into_iter()
        .map(|(_, b)| b)
        .collect())
}

/// [`parse_gt`], each box with its 1-based line.
pub fn parse_gt_with_lines(text: &str, path: &Path) -> Result<Vec<(usize, GtBox)>, EvalError> {
    let (table, [frame, x, y, w, h, ignore]) = Table::parse(text, path, GT_COLUMNS)?;
    let track = table.column("track");
    let mut out = Vec::with_capacity(table.len());
    for row in table.rows() {
        let row = row?;
        let frame = row.u64(frame)?;
        let [x, y, w, h] = row.bbox([x, y, w, h], true)?;
        let ignore = row.flag(ignore)?;
        let track = match track {
            Some(c) if !row.get(c).is_empty() => Some(row.u32(c)?),
            _ => None,
        };
        out.push((
            row.line(),
            GtBox {
                frame,
                x,
                y,
                w,
                h,
                ignore,
                track,
            },
        ));
    }
    Ok(out)
}

/// Reads a detection file (see the module doc). A file with only its header holds no
/// detections and is valid.
pub fn read_dets(path: impl AsRef<Path>) -> Result<Vec<ScoredBox>, EvalError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    parse_dets(&text, path)
}

/// Parses the text of a detection file; `path` only names the file in errors.
pub fn parse_dets(text: &str, path: &Path) -> Result<Vec<ScoredBox>, EvalError> {
    let (table, [frame, x, y, w, h, score]) = Table::parse(text, path, DET_COLUMNS)?;
    let mut out = Vec::with_capacity(table.len());
    for row in table.rows() {
        let row = row?;
        let frame = row.u64(frame)?;
        let [x, y, w, h] = row.bbox([x, y, w, h], false)?;
        out.push(ScoredBox {
            frame,
            x,
            y,
            w,
            h,
            score: row.f64(score)?,
        });
    }
    Ok(out)
}

/// Writes a ground-truth file: `frame,x,y,w,h,ignore`, and `track` when any box has one (empty
/// for a box without). Numbers are written in their shortest form that reads back exactly, so
/// [`read_gt`] returns the same boxes (when they are [`GtBox::is_valid`]).
pub fn write_gt<W: Write>(w: W, boxes: &[GtBox]) -> io::Result<()> {
    let track = boxes.iter().any(|b| b.track.is_some());
    write_gt_with(w, boxes, track, &[], |_| Vec::new())
}

/// [`write_gt`], saying whether to write the `track` column (without it the boxes' tracks are
/// not written), and with more columns after the box's: `extra` names them and `fields(i)`
/// gives the values of box `i` (as many as `extra`; no commas in them).
pub fn write_gt_with<W: Write>(
    mut w: W,
    boxes: &[GtBox],
    track: bool,
    extra: &[&str],
    mut fields: impl FnMut(usize) -> Vec<String>,
) -> io::Result<()> {
    let mut header = GT_COLUMNS.join(",");
    if track {
        header.push_str(",track");
    }
    for e in extra {
        header.push(',');
        header.push_str(e);
    }
    writeln!(w, "{header}")?;
    for (i, b) in boxes.iter().enumerate() {
        write!(
            w,
            "{},{},{},{},{},{}",
            b.frame,
            b.x,
            b.y,
            b.w,
            b.h,
            u8::from(b.ignore)
        )?;
        match (track, b.track) {
            (false, _) => {}
            (true, Some(t)) => write!(w, ",{t}")?,
            (true, None) => write!(w, ",")?,
        }
        let more = fields(i);
        debug_assert_eq!(more.len(), extra.len());
        for f in more {
            write!(w, ",{f}")?;
        }
        writeln!(w)?;
    }
    Ok(())
}

/// Writes a detection file `frame,x,y,w,h,score`, at the detector's precision: the box to
/// 1/100 pixel, the score to 5 decimals (what `placectl detect`, `watch` and `experiment` write).
pub fn write_dets<W: Write>(mut w: W, dets: &[ScoredBox]) -> io::Result<()> {
    writeln!(w, "{}", DET_COLUMNS.join(","))?;
    for d in dets {
        writeln!(
            w,
            "{},{:.2},{:.2},{:.2},{:.2},{:.5}",
            d.frame, d.x, d.y, d.w, d.h, d.score
        )?;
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

    fn gt_err(text: &str) -> String {
        parse_gt(text, p()).unwrap_err().to_string()
    }

    fn dets_err(text: &str) -> String {
        parse_dets(text, p()).unwrap_err().to_string()
    }

    #[test]
    fn header_variants_and_whitespace() {
        let t = "\u{feff} image_id , x,y , w,h,ignore,track\r\n\r\n 1, 2.5 ,3,4,5, 1 ,7\r\n";
        let g = parse_gt(t, p()).unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].frame, 1);
        assert_eq!(g[0].x, 2.5);
        assert!(g[0].ignore);
        assert_eq!(g[0].track, Some(7));
    }

    #[test]
    fn columns_in_any_order_with_extra_ones() {
        let g = parse_gt(
            "Track,ignore,kind,h,w,y,x,Frame\n3,0,statue,20,10,2,1,5\n,1,,8,4,0,0,6\n",
            p(),
        )
        .unwrap();
        assert_eq!(
            g,
            [
                GtBox {
                    frame: 5,
                    x: 1.0,
                    y: 2.0,
                    w: 10.0,
                    h: 20.0,
                    ignore: false,
                    track: Some(3),
                },
                GtBox {
                    frame: 6,
                    x: 0.0,
                    y: 0.0,
                    w: 4.0,
                    h: 8.0,
                    ignore: true,
                    track: None,
                }
            ]
        );
        let d = parse_dets("score,h,w,y,x,image_id,model\n0.5,20,10,2,1,5,m1\n", p()).unwrap();
        assert_eq!(
            d,
            [ScoredBox {
                frame: 5,
                x: 1.0,
                y: 2.0,
                w: 10.0,
                h: 20.0,
                score: 0.5,
            }]
        );
        // A header alone: no boxes, no error.
        assert!(
            parse_gt("frame,x,y,w,h,ignore\n\n", p())
                .unwrap()
                .is_empty()
        );
        assert!(parse_dets("h,w,y,x,frame,score", p()).unwrap().is_empty());
    }

    #[test]
    fn errors_name_line() {
        let t = "frame,x,y,w,h,score\n1,0,0,1,1,0.5\n\n2,0,0,-1,1,0.5\n";
        let e = dets_err(t);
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
            let e = dets_err(&t);
            assert!(e.contains("line 2") && e.contains(what), "{row}: {e}");
        }
        let e = gt_err("frame,x,y,w,h,ignore\n1,0,0,1,1,2\n");
        assert!(e.contains("line 2") && e.contains("0 or 1"), "{e}");
        let e = gt_err("frame,x,y,w,h\n");
        assert!(e.contains("line 1") && e.contains("header"), "{e}");
        let e = dets_err("   \n");
        assert!(e.contains("empty file"), "{e}");
    }

    /// Every refusal, with the file, the line and what is wrong.
    #[test]
    fn every_refusal_names_file_line_and_field() {
        let gt_cases: &[(&str, usize, &[&str])] = &[
            ("", 1, &["empty file", "frame,x,y,w,h,ignore"]),
            ("\n  \n", 1, &["empty file"]),
            ("frame,x,y,w,ignore\n", 1, &["lacks column \"h\""]),
            ("\nframe,x,y,w,h\n", 2, &["header lacks column \"ignore\""]),
            (
                "frame,x,y,w,h,ignore,x\n",
                1,
                &["column \"x\" twice", "column 2", "column 7"],
            ),
            (
                "frame,x,y,w,h,ignore,image_id\n",
                1,
                &["column \"frame\" twice", "\"image_id\" (column 7)"],
            ),
            ("frame,x,y,w,h,ignore,X\n", 1, &["\"x\" twice"]),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,1\n",
                2,
                &["5 fields, the header has 6"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,1,0,3\n",
                2,
                &["7 fields, the header has 6"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,a,0,1,1,0\n",
                2,
                &["x \"a\" is not a number"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,nan,1,1,0\n",
                2,
                &["y \"nan\" is not finite"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,inf,1,0\n",
                2,
                &["w \"inf\" is not finite"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,-inf,0\n",
                2,
                &["h \"-inf\" is not finite"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,0,1,0\n",
                2,
                &["w \"0\" is not positive", "width"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,-2,0\n",
                2,
                &["h \"-2\" is not positive", "height"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,1,yes\n",
                2,
                &["ignore \"yes\" is not a number"],
            ),
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,1,2\n",
                2,
                &["ignore \"2\" is not 0 or 1"],
            ),
            (
                "frame,x,y,w,h,ignore\n+1,0,0,1,1,0\n",
                2,
                &["frame \"+1\" is not a non-negative"],
            ),
            (
                "frame,x,y,w,h,ignore\n99999999999999999999,0,0,1,1,0\n",
                2,
                &["frame", "out of range"],
            ),
            (
                "frame,x,y,w,h,ignore,track\n1,0,0,1,1,0,z\n",
                2,
                &["track \"z\" is not a non-negative integer"],
            ),
            (
                "frame,x,y,w,h,ignore,track\n1,0,0,1,1,0,4294967296\n",
                2,
                &["track", "out of range (at most 4294967295)"],
            ),
            // The first bad line is reported, whatever is wrong with later ones.
            (
                "frame,x,y,w,h,ignore\n1,0,0,1,1,0\n\n1,0,0,1,1,7\n1,0\n",
                4,
                &["ignore \"7\""],
            ),
        ];
        for (text, line, want) in gt_cases {
            let e = parse_gt(text, Path::new("dir/gt.csv")).unwrap_err();
            assert!(
                matches!(&e, EvalError::Parse { line: l, .. } if l == line),
                "{text:?}: {e}"
            );
            let s = e.to_string();
            assert!(s.starts_with(&format!("dir/gt.csv: line {line}: ")), "{s}");
            for w in *want {
                assert!(s.contains(w), "{text:?}: {s:?} lacks {w:?}");
            }
        }
        let det_cases: &[(&str, usize, &[&str])] = &[
            ("", 1, &["empty file", "frame,x,y,w,h,score"]),
            ("frame,x,y,w,h\n", 1, &["lacks column \"score\""]),
            ("frame,x,y,w,h,score,score\n", 1, &["\"score\" twice"]),
            ("frame,x,y,w,h,score\n1,0,0,1,1\n", 2, &["5 fields"]),
            (
                "frame,x,y,w,h,score\n1,0,0,1,1,x\n",
                2,
                &["score \"x\" is not a number"],
            ),
            (
                "frame,x,y,w,h,score\n1,0,0,1,1,NaN\n",
                2,
                &["score \"NaN\" is not finite"],
            ),
            (
                "frame,x,y,w,h,score\n1,0,0,-1,1,0\n",
                2,
                &["w \"-1\" is negative", "width"],
            ),
            (
                "frame,x,y,w,h,score\n1,0,0,1,-1,0\n",
                2,
                &["h \"-1\" is negative", "height"],
            ),
        ];
        for (text, line, want) in det_cases {
            let s = parse_dets(text, Path::new("dets.csv"))
                .unwrap_err()
                .to_string();
            assert!(s.starts_with(&format!("dets.csv: line {line}: ")), "{s}");
            for w in *want {
                assert!(s.contains(w), "{text:?}: {s:?} lacks {w:?}");
            }
        }
        // Zero-size detections are boxes that overlap nothing: accepted.
        assert_eq!(
            parse_dets("frame,x,y,w,h,score\n1,0,0,0,0,1\n", p())
                .unwrap()
                .len(),
            1
        );
    }

    #[test]
    fn gt_round_trips_through_the_writer() {
        let b = GtBox {
            frame: 12,
            x: 1.0 / 3.0,
            y: -2e-7,
            w: 41.0 / 3.0,
            h: 1e6 + 0.25,
            ignore: true,
            track: None,
        };
        let boxes = [
            b,
            GtBox {
                frame: 3,
                ignore: false,
                track: Some(9),
                ..b
            },
        ];
        let mut out = Vec::new();
        write_gt(&mut out, &boxes[..1]).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("frame,x,y,w,h,ignore\n12,"), "{text}");
        assert_eq!(parse_gt(&text, p()).unwrap(), &boxes[..1]);
        let mut out = Vec::new();
        write_gt(&mut out, &boxes).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("frame,x,y,w,h,ignore,track\n"), "{text}");
        assert!(text.contains(",1,\n3,"), "{text}");
        assert_eq!(parse_gt(&text, p()).unwrap(), boxes);
        // Extra columns after the box's.
        let mut out = Vec::new();
        write_gt_with(&mut out, &boxes, true, &["kind"], |i| vec![format!("k{i}")]).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.starts_with("frame,x,y,w,h,ignore,track,kind\n"),
            "{text}"
        );
        assert!(text.ends_with(",0,9,k1\n"), "{text}");
        assert_eq!(parse_gt(&text, p()).unwrap(), boxes);
        // The track column on request: always, even with no box, or never.
        let mut out = Vec::new();
        write_gt_with(&mut out, &[], true, &["kind"], |_| Vec::new()).unwrap();
        assert_eq!(out, b"frame,x,y,w,h,ignore,track,kind\n");
        let mut out = Vec::new();
        write_gt_with(&mut out, &boxes, false, &[], |_| Vec::new()).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("frame,x,y,w,h,ignore\n"), "{text}");
        let untracked: Vec<GtBox> = boxes.iter().map(|&b| GtBox { track: None, ..b }).collect();
        assert_eq!(parse_gt(&text, p()).unwrap(), untracked);
    }

    #[test]
    fn dets_writer_keeps_the_detector_precision() {
        let d = placed_detector::nms::Detection {
            x: 10.126,
            y: -2.5,
            w: 41.3,
            h: 100.7,
            score: 3.123456,
            level: 0,
            row: 0,
            col: 0,
        };
        let mut out = Vec::new();
        write_dets(&mut out, &[ScoredBox::from((4, &d))]).unwrap();
        let text = String::from_utf8(out).unwrap();
        // Formatted from f64 exactly as the f32 itself formats.
        let want = format!(
            "frame,x,y,w,h,score\n4,{:.2},{:.2},{:.2},{:.2},{:.5}\n",
            d.x, d.y, d.w, d.h, d.score
        );
        assert_eq!(text, want);
        assert_eq!(
            text,
            "frame,x,y,w,h,score\n4,10.13,-2.50,41.30,100.70,3.12346\n"
        );
        let back = parse_dets(&text, p()).unwrap();
        assert_eq!(
            (back[0].frame, back[0].x, back[0].score),
            (4, 10.13, 3.12346)
        );
        // Many f32 values: the f64 conversion never changes the rounded text.
        let mut v = 0.001f32;
        while v < 5000.0 {
            assert_eq!(format!("{:.2}", v), format!("{:.2}", f64::from(v)), "{v}");
            assert_eq!(format!("{:.5}", -v), format!("{:.5}", f64::from(-v)), "{v}");
            v *= 1.0007;
        }
    }

    #[test]
    fn table_gives_rows_and_columns() {
        let (t, [a, c]) = Table::parse(
            "\n\nA,b,c\n1,2,3\n\n4,5,6\n",
            Path::new("x.csv"),
            ["a", "c"],
        )
        .unwrap();
        assert_eq!((a, c), (0, 2));
        assert_eq!(t.header_line(), 3);
        assert_eq!(t.names(), ["a", "b", "c"]);
        assert_eq!(t.column("b"), Some(1));
        assert_eq!(t.column("d"), None);
        assert_eq!((t.len(), t.is_empty()), (2, false));
        assert_eq!(t.path(), Path::new("x.csv"));
        let rows: Vec<Row<'_>> = t.rows().collect::<Result<_, _>>().unwrap();
        assert_eq!(rows[1].line(), 6);
        assert_eq!(rows[1].get(c), "6");
        assert_eq!(rows[0].u32(a).unwrap(), 1);
        assert_eq!(rows[0].f64(1).unwrap(), 2.0);
        assert!(rows[0].flag(a).unwrap());
        let e = rows[0].flag(1).unwrap_err().to_string();
        assert_eq!(e, "x.csv: line 4: b \"2\" is not 0 or 1");
        let e = rows[1].error("custom").to_string();
        assert_eq!(e, "x.csv: line 6: custom");
        // Empty header names may repeat (a trailing comma on every line).
        let (t, _) = Table::parse("a,,\n1,,\n", Path::new("x.csv"), ["a"]).unwrap();
        assert_eq!(t.rows().count(), 1);
    }
}
