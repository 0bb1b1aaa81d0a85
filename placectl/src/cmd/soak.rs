//! `placectl soak`: the command line of the soak ([`placed_harness::soak`]: the daemon as a
//! process under a long, realistic load, clients restarted, memory, shared memory and every
//! frame checked), its summary, and a failure when a check fails.
//!
//! It counts every `iox2_*` file in `/dev/shm`: run it where no other iceoryx2 application
//! starts or stops meanwhile.

use anyhow::{Result, bail};
use clap::Args;
use placed_harness::soak::{SUMMARY_FILE, SoakConfig};
use std::path::PathBuf;

/// Arguments of `placectl soak`.
#[derive(Args, Debug, Clone)]
pub struct SoakArgs {
    /// Route directory (the demo's).
    #[arg(long, value_name = "DIR", default_value = "placed-demo/route")]
    pub data: PathBuf,
    /// The route's bank (the demo's).
    #[arg(long, value_name = "BANK", default_value = "placed-demo/route.bank")]
    pub bank: PathBuf,
    /// The lap to replay, in a loop.
    #[arg(long, default_value_t = 2)]
    pub lap: u32,
    /// The bank's (map) lap.
    #[arg(long, default_value_t = 1)]
    pub map_lap: u32,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Seconds to run.
    #[arg(long, default_value_t = 600.0)]
    pub duration: f64,
    /// Restart the clients every this many seconds.
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub client_restart_every: f64,
    /// Sample memory and stats every this many seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub sample_every: f64,
    /// Allowed growth of the daemon's heap (RssAnon) after warm-up, KiB.
    #[arg(long, value_name = "KIB", default_value_t = 1024)]
    pub max_heap_growth_kib: u64,
    /// The daemon binary (default: `placed` next to this `placectl`).
    #[arg(long, value_name = "PATH")]
    pub placed: Option<PathBuf>,
    /// Report directory.
    #[arg(long, default_value = "soak-report")]
    pub out: PathBuf,
}

impl SoakArgs {
    /// The harness's configuration; the restarted clients are this `placectl`'s `watch`.
    pub fn config(&self) -> SoakConfig {
        SoakConfig {
            data: self.data.clone(),
            bank: self.bank.clone(),
            lap: self.lap,
            map_lap: self.map_lap,
            rate: self.rate,
            duration: self.duration,
            client_restart_every: self.client_restart_every,
            sample_every: self.sample_every,
            max_heap_growth_kib: self.max_heap_growth_kib,
            placed: self.placed.clone(),
            watch_client: None,
            out: self.out.clone(),
        }
    }
}

/// Runs the command: prints the summary, fails when a check fails.
pub fn run(a: &SoakArgs) -> Result<()> {
    let report = placed_harness::soak::run(&a.config())?;
    println!("{}", std::fs::read_to_string(a.out.join(SUMMARY_FILE))?);
    // Quoted as JSON strings.
    let q = |s: &str| serde_json::Value::from(s).to_string();
    let failed: Vec<String> = report
        .checks
        .iter()
        .filter(|c| !c.pass)
        .map(|c| format!("{}: {}", q(&c.name), q(&c.detail)))
        .collect();
    if !failed.is_empty() {
        bail!("soak failed:\n  {}", failed.join("\n  "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: SoakArgs,
    }

    #[test]
    fn the_flags_defaults_are_the_harness_defaults() {
        assert_eq!(Cli::parse_from(["soak"]).a.config(), SoakConfig::default());
    }
}
