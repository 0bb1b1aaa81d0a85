//! `placed-eval`: the evaluation of one detector run against ground truth, exactly as Piotr Dollar's
//! toolbox scores it (`detector/bbGt.m`: `evalRes`, `compRoc`, `compOas`; `detector/acfTest.m`).
//!
//! # What this crate owns
//! - **The data model** of an evaluation ([`GtBox`], [`ScoredBox`], their flagged forms
//!   [`GtResult`], [`DetResult`], and the curve points [`PrPoint`], [`RocPoint`]).
//! - **The CSV files**: the one reader and writer of `gt.csv` ([`read_gt`], [`write_gt`]) and of
//!   `dets.csv` ([`read_dets`], [`write_dets`]), used by `placectl eval` and by the route reader of
//!   `placed-dataset` alike, and the dialect of every CSV file of the project ([`csv::Table`]):
//!   columns found by header name in any order (`image_id` is another name for `frame`), extra
//!   columns allowed, whitespace around fields, blank lines, CRLF line ends and a UTF-8 BOM
//!   accepted. Ground-truth boxes have a positive size, detections a size that is not negative;
//!   anything else that is not a well-formed row is an error that names the file, the line and
//!   the field ([`EvalError::Parse`]). See [`csv`] for the rules.
//! - **Matching** per frame with the toolbox's modified Pascal criterion ([`match_frame`],
//!   [`overlap`]): detections by descending score, greedy, non-ignored ground truth by IoU, "ignore"
//!   ground truth by intersection over detection area (an ignore box may absorb several detections, which
//!   are then dropped from the evaluation). The tie-breaking and the floating-point formula are the
//!   reference's, so every per-box flag agrees with `bbGt('evalRes')`.
//! - **Curves and metrics** over all frames ([`evaluate`] → [`EvalResult`]): the PR curve, the ROC as
//!   miss rate against false positives per image (FPPI), the log-average miss rate over the nine FPPI
//!   points `10.^(-2:.25:0)` (`acfTest.m`), the 11-point average precision without interpolation, the
//!   same AP sampled at the nine log-spaced recalls (`dbEval.m`), and the maximum F1.
//! - **Reports** of one evaluation ([`report`]): the JSON summary, curve and per-box CSV files, and
//!   [`plot`]s (PR, and log-log miss rate vs FPPI as in Dollar's figures) as PNG and SVG, several named
//!   curves on one figure, solid or dotted.
//! - **Diagnosis** of one evaluation ([`diagnose`]): the recall reached and the AP it allows, the
//!   highest-scoring false positives by their overlap with people (duplicates, near misses,
//!   parts, background), and the missed people by whether any box came close.
//! - The `placectl eval` command's arguments and body ([`cli`]).
//!
//! # What it does not do
//! It runs no detector and knows nothing of models, banks or places: it reads boxes that something else
//! wrote (from `placed-detector` it takes only the type of the detector's boxes, to convert them into
//! [`ScoredBox`]es). Routes (frames, laps, poses: `placed-dataset`) are not its business beyond the
//! ground-truth file they carry. The paper's experiments (which runs to compare, with which models) live with the tools that
//! make those runs; they call this crate once per run and [`plot`] to put runs on one figure.
//!
//! # Counting frames
//! FPPI divides by a number of frames. By default ([`FrameSelection::Present`]) that is the number of
//! distinct frames that appear in `gt.csv` or in `dets.csv`; a frame with no box in either file is then
//! invisible. Give a range `a-b` ([`FrameSelection::Range`], `--frames a-b`) to keep only the boxes of
//! frames `a..=b` from both files and count every frame of the range, as the toolbox counts every image
//! of its ground-truth folder. [`FrameSelection::Span`] counts `min..=max` of the frames present.
//!
//! # Fonts
//! Plot text is drawn with DejaVu Sans embedded in the binary (the `dejavu` crate), through plotters'
//! `ab_glyph` feature: no system font, fontconfig or FreeType is needed, for PNG or SVG.
//!
//! # Features
//! - `plot` (default): [`plot`] and [`report`], with their dependencies (plotters, the embedded
//!   font, PNG encoding, JSON).
//! - `cli` (default, implies `plot`): [`cli`], the `placectl eval` command (clap, anyhow).
//!
//! Without them (`default-features = false`) the crate is the data model, the CSV files, the
//! matching, the metrics and the diagnosis: what a reader of ground truth needs.
//!
//! # Modules
//! Each module builds only on the ones before it: `boxes` (the data model) → [`csv`] →
//! `matching` → `metrics` → `diagnose` → [`plot`] → [`report`] → [`cli`]. `error` and `frames`
//! stand apart. The items of the private modules are re-exported here.
#![warn(missing_docs)]

mod boxes;
mod error;
mod frames;

pub mod csv;
mod matching;
mod metrics;

mod diagnose;

#[cfg(feature = "cli")]
pub mod cli;
#[cfg(feature = "plot")]
pub mod plot;
#[cfg(feature = "plot")]
pub mod report;

pub use crate::boxes::{DetResult, Flag, GtBox, GtResult, PrPoint, RocPoint, ScoredBox};
pub use crate::csv::{
    DET_COLUMNS, GT_COLUMNS, parse_dets, parse_gt, parse_gt_with_lines, read_dets, read_gt,
    read_gt_with_lines, write_det_flags_csv, write_dets, write_gt, write_gt_flags_csv,
    write_gt_with, write_pr_csv, write_roc_csv,
};
pub use crate::diagnose::{
    Diagnosis, FalsePositives, Misses, OBJECT_IOU, Object, background_on_objects, diagnose,
};
pub use crate::error::EvalError;
pub use crate::frames::{FrameRange, FrameSelection};
pub use crate::matching::{match_frame, overlap};
pub use crate::metrics::{
    Counts, DEFAULT_IOU, EvalOptions, EvalResult, EvalSummary, PeopleOverlap, ap_11pt_recalls,
    evaluate, lamr_fppi_refs, people_overlap,
};
