//! `placed-eval`: the evaluation of one detector run against ground truth, exactly as Piotr Dollar's
//! toolbox scores it (`detector/bbGt.m`: `evalRes`, `compRoc`, `compOas`; `detector/acfTest.m`).
//!
//! # What this crate owns
//! - **Reading** the two CSV files of an evaluation ([`read_gt`], [`read_dets`]):
//!   `gt.csv` = `frame,x,y,w,h,ignore[,extra columns…]` and `dets.csv` = `frame,x,y,w,h,score`, each with a
//!   header line whose first name is `frame` or `image_id`. Whitespace around fields, blank lines, CRLF
//!   line ends and a UTF-8 BOM are accepted; anything else that is not a well-formed row is an error that
//!   names the file and the line ([`EvalError::Parse`]).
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
//! wrote. The paper's experiments (which runs to compare, with which models) live with the tools that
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
#![deny(missing_docs)]

pub mod cli;
mod csv;
mod diagnose;
mod error;
mod frames;
mod matching;
mod metrics;
pub mod plot;
pub mod report;

pub use crate::csv::{
    Detection, GtBox, parse_dets, parse_gt, read_dets, read_gt, write_det_flags_csv,
    write_gt_flags_csv, write_pr_csv, write_roc_csv,
};
pub use crate::diagnose::{
    Diagnosis, FalsePositives, Misses, OBJECT_IOU, Object, background_on_objects, diagnose,
};
pub use crate::error::EvalError;
pub use crate::frames::{FrameRange, FrameSelection};
pub use crate::matching::{DetResult, Flag, GtResult, match_frame, overlap};
pub use crate::metrics::{
    Counts, DEFAULT_IOU, EvalOptions, EvalResult, EvalSummary, PeopleOverlap, PrPoint, RocPoint,
    ap_11pt_recalls, evaluate, lamr_fppi_refs, people_overlap,
};
