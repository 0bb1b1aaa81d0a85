//! One module per subcommand.

pub mod bank;
pub mod bench;
pub mod build;
pub mod dataset;
pub mod demo;
pub mod detect;
pub mod experiment;
pub mod latency;
pub mod model;
pub mod places;
pub mod replay;
pub mod soak;
pub mod train;
pub mod watch;
