//! Route datasets for `placed`: recordings of a robot driving the same route lap after lap.
//!
//! **Owns**: the on-disk route format ([`Route::open`], [`Route::write`]), its validation with
//! errors that name the file and line, the lap-spec adapter for sequences without `route.csv`
//! ([`LapSpec`], e.g. PETS 2009 S2.L1), summaries ([`Route::info`]) and a deterministic synthetic
//! route generator ([`synth`]) that needs nothing from outside the repository, and folders of
//! images numbered as frames ([`frames`]).
//!
//! **Does not own**: decoding frames for detection, features, training, evaluation, places or the
//! model bank (those live in `placed-detector`, `placed-trainer`, `placed-eval`,
//! `placed-model-bank`). Nor the ground-truth format: `gt.csv` is read and written by
//! `placed-eval` ([`placed_eval::read_gt`], [`placed_eval::write_gt`]), the same reader
//! `placectl eval` uses, so a file one accepts the other accepts; [`GtBox`] is its type. The
//! CSV dialect of `route.csv` is `placed-eval`'s too ([`placed_eval::csv::Table`]), and [`Pose`]
//! is the pose the model bank stores (`placed-model-bank`).
//!
//! # The plain layout
//!
//! ```text
//! DIR/frames/NNNNNN.png|jpg   one image per frame; the frame number is the file name (digits)
//! DIR/route.csv               header `frame,lap,t,x,y,yaw`: lap >= 1, t in seconds,
//!                             pose x, y in metres and yaw in radians (all three empty = no pose)
//! DIR/gt.csv                  header with at least `frame,x,y,w,h,ignore` (extra columns allowed,
//!                             any order): x,y the top-left corner in pixels, w,h > 0, ignore 0|1;
//!                             an optional `track` column (empty or a person id) is kept
//! ```
//!
//! Columns are found by header name, in any order, in both files. Lines are comma-separated
//! with no quoting; blank lines are skipped; every data line has as many fields as the header;
//! a header naming a column twice is refused. Numbers must be finite. Writing produces exactly these files
//! (`gt.csv` gains `track` when any box has one) and round-trips every value exactly
//! (floats are written in Rust's shortest round-trip form).
//!
//! Every frame image has exactly one row in `route.csv` and every row has exactly one image.
//! `gt.csv` is optional (absent = no annotations); its frames must exist. Boxes follow the
//! toolbox's person convention: the full person height, width 0.41 x height, centred.
//!
//! Without `route.csv`, a [`LapSpec`] (`--laps 1-397,398-795`) assigns frame ranges to laps
//! 1, 2, ...; then t = frame / fps (7 fps by default) and there is no pose. With `route.csv`, a
//! lap spec overrides its lap column.
#![warn(missing_docs)]

mod error;
pub mod frames;
mod route;
pub mod synth;

pub use error::Error;
pub use placed_eval::GtBox;
pub use placed_model_bank::bank::Pose;
pub use route::{LapInfo, LapSpec, ROUTE_COLUMNS, Route, RouteFrame, RouteInfo};
