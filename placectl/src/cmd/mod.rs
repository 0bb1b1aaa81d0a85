//! One module per subcommand.

pub mod bench;
pub mod detect;
pub mod model;
pub mod train;
