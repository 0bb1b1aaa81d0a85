//! `placectl replay`: the camera driver and localiser for recorded data
//! ([`placed_harness::replay`] does the work; this parses the arguments and prints the summary).

use anyhow::Result;
use clap::{Args, ValueEnum};
use placed_dataset::LapSpec;
use placed_harness::replay::{self, ReplayConfig};
use std::path::PathBuf;

/// How the replay localises the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Localise {
    // (Plain comments, so that `--help` lists the values on one line.)
    // Send the recorded pose; the daemon finds the nearest map frame.
    Pose,
    // Send the map frame id: the map lap's frame nearest by pose (by position in the lap when
    // the route has no poses).
    Frame,
    // Send "lost" before every frame (the daemon uses its fallback model).
    Lost,
    // Send no localisation events.
    None,
}

/// Arguments of `placectl replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Route directory (plain layout: frames/, route.csv, gt.csv).
    #[arg(long)]
    pub data: PathBuf,
    /// Lap ranges for routes without route.csv, e.g. `1-397,398-795`.
    #[arg(long)]
    pub laps: Option<LapSpec>,
    /// The lap to replay.
    #[arg(long, default_value_t = 2)]
    pub lap: u32,
    /// The map lap (the bank's), for `--localise frame`.
    #[arg(long, default_value_t = 1)]
    pub map_lap: u32,
    /// Frames per second; 0 sends as fast as possible.
    #[arg(long, default_value_t = 20.0)]
    pub rate: f64,
    /// Wait for each frame's result before sending the next (no frame is dropped).
    #[arg(long)]
    pub lockstep: bool,
    /// Localisation events: the map frame, the pose, "lost", or none.
    #[arg(long, value_enum, default_value_t = Localise::Frame)]
    pub localise: Localise,
    /// Send only the first N frames of the lap (default: all).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Service namespace.
    #[arg(long, default_value = "placed")]
    pub namespace: String,
    /// Camera name.
    #[arg(long, default_value = "cam0")]
    pub camera: String,
    /// Wait this long for the daemon's services before the first frame, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait_daemon: f64,
}

impl From<Localise> for replay::Localise {
    fn from(l: Localise) -> Self {
        match l {
            Localise::Pose => replay::Localise::Pose,
            Localise::Frame => replay::Localise::Frame,
            Localise::Lost => replay::Localise::Lost,
            Localise::None => replay::Localise::None,
        }
    }
}

impl ReplayArgs {
    /// The replay these arguments ask for.
    pub fn config(&self) -> ReplayConfig {
        ReplayConfig {
            data: self.data.clone(),
            laps: self.laps.clone(),
            lap: self.lap,
            map_lap: self.map_lap,
            rate: self.rate,
            lockstep: self.lockstep,
            localise: self.localise.into(),
            limit: self.limit,
            namespace: self.namespace.clone(),
            camera: self.camera.clone(),
            wait_daemon: self.wait_daemon,
        }
    }
}

/// Runs the command.
pub fn run(a: &ReplayArgs) -> Result<()> {
    let s = replay::replay(&a.config())?;
    println!("{}", serde_json::to_string(&s)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: ReplayArgs,
    }

    #[test]
    fn the_flags_defaults_are_the_harness_defaults() {
        let c = Cli::parse_from(["replay", "--data", "d"]).a.config();
        let d = ReplayConfig::default();
        assert_eq!(
            (c.lap, c.map_lap, c.rate, c.lockstep, c.localise, c.limit),
            (d.lap, d.map_lap, d.rate, d.lockstep, d.localise, d.limit)
        );
        assert_eq!(
            (&c.namespace, &c.camera, c.wait_daemon, c.laps.is_none()),
            (&d.namespace, &d.camera, d.wait_daemon, true)
        );
    }
}
