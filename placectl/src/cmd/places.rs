//! `placectl places`: the N nearest frames of the mapping lap to some of its frames, by time,
//! GIST or mutual information, printed as JSON (to look at what a place is on one's own data).

use anyhow::{Context, Result};
use clap::Args;
use placed_dataset::{LapSpec, Route};
use placed_trainer::places::{
    DescriptorParams, PlaceKind, PlaceSize, map_frames_from_paths, try_nearest_frames,
};
use std::path::PathBuf;

/// Arguments of `placectl places`.
#[derive(Args, Debug)]
pub struct PlacesArgs {
    /// A route recording (the plain layout).
    #[arg(long)]
    data: PathBuf,
    /// Lap spec for recordings without route.csv, e.g. `1-397,398-795`.
    #[arg(long)]
    laps: Option<LapSpec>,
    /// The mapping lap.
    #[arg(long, default_value_t = 1)]
    lap: u32,
    /// Map frames (frame numbers) whose places to print.
    #[arg(long, value_delimiter = ',', required = true)]
    frames: Vec<u32>,
    /// Place size: a number of frames, or `lap`.
    #[arg(long, default_value = "10")]
    n: PlaceSize,
    /// Place definitions to print: any of time, gist, mi.
    #[arg(long, value_delimiter = ',', default_value = "time,gist,mi")]
    place: Vec<PlaceKind>,
}

/// Runs the command.
pub fn run(a: &PlacesArgs) -> Result<()> {
    let route = Route::open(&a.data, a.laps.as_ref())
        .with_context(|| format!("opening {}", a.data.display()))?;
    let lap = route.frames_of_lap(a.lap);
    anyhow::ensure!(!lap.is_empty(), "lap {} has no frames", a.lap);
    let needs_images = a.place.iter().any(|k| *k != PlaceKind::Time);
    let times: Vec<f64> = lap.iter().map(|f| f.t).collect();
    let paths: Vec<PathBuf> = lap.iter().map(|f| f.path.clone()).collect();
    let params = if needs_images {
        DescriptorParams::default()
    } else {
        DescriptorParams {
            gist: None,
            mi_size: None,
            ..DescriptorParams::default()
        }
    };
    let t = std::time::Instant::now();
    let map = map_frames_from_paths(&times, &paths, &params)?;
    let secs = t.elapsed().as_secs_f64();
    let mut out = serde_json::Map::new();
    for &f in &a.frames {
        let i = lap
            .iter()
            .position(|x| x.frame == f)
            .with_context(|| format!("frame {f} is not in lap {}", a.lap))?;
        let mut per = serde_json::Map::new();
        for &kind in &a.place {
            let near = try_nearest_frames(kind, &map, i, a.n)?;
            per.insert(
                kind.to_string(),
                serde_json::json!(near.iter().map(|&j| lap[j].frame).collect::<Vec<_>>()),
            );
        }
        out.insert(f.to_string(), serde_json::Value::Object(per));
    }
    let v = serde_json::json!({ "data": a.data, "lap": a.lap, "lap_frames": lap.len(), "descriptor_seconds": secs, "places": out });
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}
