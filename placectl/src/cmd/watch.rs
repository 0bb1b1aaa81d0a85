//! `placectl watch`: a client of the daemon ([`placed_harness::watch`] does the work; this
//! parses the arguments and prints the summary).

use anyhow::Result;
use clap::Args;
use placed_harness::watch::{WatchConfig, watch};
use std::path::PathBuf;

/// Arguments of `placectl watch`.
#[derive(Args, Debug)]
pub struct WatchArgs {
    /// Service namespace.
    #[arg(long, default_value = "placed")]
    pub namespace: String,
    /// Camera name.
    #[arg(long, default_value = "cam0")]
    pub camera: String,
    /// Stop after this many results (default: never).
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Stop when no result came for this long, seconds (0: never).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub idle_timeout: f64,
    /// Write the boxes as `frame,x,y,w,h,score` CSV (frame: id, else sequence).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write a CSV line per frame: status, model used, boxes, latencies.
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Draw the boxes on the frames into PNGs in this directory.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Only boxes scoring at least this are printed and drawn (all go to --csv).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub min_score: f32,
    /// No line per result.
    #[arg(long)]
    pub quiet: bool,
    /// The daemon's `[stats] interval_ms`; three without stats: daemon gone.
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    pub stats_interval_ms: u64,
}

impl WatchArgs {
    /// The watch these arguments ask for.
    pub fn config(&self) -> WatchConfig {
        WatchConfig {
            namespace: self.namespace.clone(),
            camera: self.camera.clone(),
            count: self.count,
            idle_timeout: self.idle_timeout,
            csv: self.csv.clone(),
            models: self.models.clone(),
            overlay: self.overlay.clone(),
            min_score: self.min_score,
            quiet: self.quiet,
            stats_interval_ms: self.stats_interval_ms,
            lines_to_stderr: false,
        }
    }
}

/// Runs the command.
pub fn run(a: &WatchArgs) -> Result<()> {
    let s = watch(&a.config(), || {})?;
    eprintln!("{}", serde_json::to_string(&s)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: WatchArgs,
    }

    #[test]
    fn the_flags_defaults_are_the_harness_defaults() {
        assert_eq!(
            Cli::parse_from(["watch"]).a.config(),
            WatchConfig::default()
        );
    }
}
