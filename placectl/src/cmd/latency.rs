//! `placectl bench latency`: the command line of the latency harness
//! ([`placed_harness::latency`]: the daemon end to end and per stage against a raw iceoryx2
//! echo of the same payload, rate and wait mode, in the same run), its progress lines and its
//! summary.

use anyhow::Result;
use clap::Args;
use placed_harness::latency::{LatencyConfig, LatencyProgress, SUMMARY_FILE};
use std::path::PathBuf;

/// Arguments of `placectl bench latency`.
#[derive(Args, Debug, Clone)]
pub struct LatencyArgs {
    /// Frame rates to run, Hz.
    #[arg(long, value_delimiter = ',', default_value = "30,1000")]
    pub rate: Vec<f64>,
    /// Seconds per run (each configuration runs raw and placed for this long).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Frame size, `WxH`.
    #[arg(long, default_value = "640x480")]
    pub resolution: String,
    /// Wait modes: `event` (WaitSet), `poll` (spin).
    #[arg(long, value_delimiter = ',', default_value = "event,poll")]
    pub wait: Vec<String>,
    /// Client counts.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub clients: Vec<usize>,
    /// A localisation event (next place along the route) every K frames.
    #[arg(long, default_value_t = 10)]
    pub swap_every: u64,
    /// The bank (default: a synthetic bank of 200 random 32x64 models written to --out).
    #[arg(long)]
    pub bank: Option<PathBuf>,
    /// Report directory.
    #[arg(long, default_value = "latency-report")]
    pub out: PathBuf,
    /// Skip the raw iceoryx2 baseline.
    #[arg(long)]
    pub no_baseline: bool,
    /// Skip the swap and route passes.
    #[arg(long)]
    pub no_swap: bool,
    /// Measure the daemon running on this namespace (default: start one here).
    #[arg(long, value_name = "NAMESPACE")]
    pub attach: Option<String>,
    /// The attached daemon's camera name.
    #[arg(long, default_value = "cam0")]
    pub camera: String,
}

impl LatencyArgs {
    /// The harness's configuration.
    pub fn config(&self) -> Result<LatencyConfig> {
        Ok(LatencyConfig {
            rate: self.rate.clone(),
            duration: self.duration,
            resolution: self.resolution.clone(),
            wait: self.wait.iter().map(|m| m.parse()).collect::<Result<_>>()?,
            clients: self.clients.clone(),
            swap_every: self.swap_every,
            bank: self.bank.clone(),
            out: self.out.clone(),
            no_baseline: self.no_baseline,
            no_swap: self.no_swap,
            attach: self.attach.clone(),
            camera: self.camera.clone(),
        })
    }
}

/// Runs the command: progress on stderr, the summary on stdout.
pub fn run(a: &LatencyArgs) -> Result<()> {
    let cfg = a.config()?;
    placed_harness::latency::run(&cfg, &mut |p| match p {
        LatencyProgress::Config { tag, duration } => {
            eprintln!("bench latency: {tag}: raw iceoryx2 baseline, then placed, {duration} s each")
        }
        LatencyProgress::SwapPasses => eprintln!(
            "bench latency: swap pass (cold misses, hits) and route pass (prefetch on/off)"
        ),
    })?;
    println!("{}", std::fs::read_to_string(cfg.out.join(SUMMARY_FILE))?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: LatencyArgs,
    }

    #[test]
    fn the_flags_defaults_are_the_harness_defaults() {
        let a = Cli::parse_from(["bench-latency"]).a;
        assert_eq!(a.config().unwrap(), LatencyConfig::default());
        let a = Cli::parse_from(["bench-latency", "--wait", "poll,spin"]).a;
        let e = a.config().unwrap_err().to_string();
        assert_eq!(e, "--wait \"spin\": event or poll");
    }
}
