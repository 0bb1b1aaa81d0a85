//! The measurement harnesses of `placed`: what `placectl bench latency`, `placectl soak`,
//! `placectl bench detect` and `placectl bench bank` run.
//!
//! Owns, per harness, a plain configuration (serde, its `Default` the command's defaults), the
//! run itself and its typed report, and the files the run writes:
//! - [`latency`]: the daemon end to end and stage by stage against a raw iceoryx2 echo of the
//!   same payload, rate and wait mode; the swap and route passes; JSON, CSV, HdrHistogram
//!   `.hgrm` files, PNG plots and a markdown summary;
//! - [`soak`]: the daemon as a process under a long load with clients restarted, its memory
//!   and shared memory sampled, every frame accounted for; JSON, CSV, a plot and a summary;
//! - [`bench::detect`]: the detector engine stage by stage against the FMA peak, the scalar
//!   scorer, the 8-bit screen and OpenCV's HOG people detector;
//! - [`bench::bank`]: bank building speed, warm and cold start;
//! - [`replay`]: a recorded lap replayed into a running daemon (the camera driver and the
//!   localiser for recorded data), and [`watch`], a client recording what the daemon publishes;
//! - the pieces they share: the machine's description and CPU time ([`sys`]), model loading
//!   and `--cpu` levels ([`models`]), deterministic synthetic frames ([`synth`]), the map frame
//!   of each replayed frame ([`route`]).
//!
//! Does not own: argument parsing, progress display and printing (`placectl`, which gets
//! progress through callbacks and prints the reports); the daemon (`placed-daemon`), the wire
//! types (`placed-client`), detection (`placed-detector`), bank building
//! (`placed-trainer`'s builder, which the caller hands in as a [`bench::bank::BankBuilder`], so
//! the benchmark's own tests can time a stand-in), plotting (`placed-eval`).
#![warn(missing_docs)]

pub mod bench;
pub mod latency;
pub mod models;
pub mod replay;
pub mod route;
pub mod soak;
pub mod synth;
pub mod sys;
pub mod watch;

/// Writes `value` as pretty JSON with every object's keys in sorted order (the order the
/// report files have always had), whatever the order of the struct's fields.
pub(crate) fn sorted_json<T: serde::Serialize>(value: &T) -> serde_json::Result<String> {
    serde_json::to_string_pretty(&serde_json::to_value(value)?)
}
