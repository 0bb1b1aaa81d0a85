//! What an experiment runs: [`ExperimentPlan`] and its parts (place sizes, targets, how test
//! frames localise, the generic model's recipe).

use crate::world::WorldGeneric;
use anyhow::{Context, Result, bail};
use placed_trainer::build::{DEFAULT_CACHE_BYTES, PlaceTraining};
use placed_trainer::places::PlaceKind;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Everything one experiment run needs. The command line builds it; [`crate::run`] runs it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentPlan {
    /// The route recording (plain layout, two laps).
    pub data: PathBuf,
    /// Lap spec for recordings without `route.csv`, e.g. `1-397,398-795`.
    pub laps: Option<String>,
    /// Place sizes, in increasing N, the whole lap last, each once ([`Size::parse_list`]).
    pub sizes: Vec<Size>,
    /// Place definitions.
    pub places: Vec<PlaceKind>,
    /// Report folder (also caches the generic model and the banks).
    pub out: PathBuf,
    /// The generic model (default: the demo's, trained once with [`ExperimentPlan::world`]).
    pub generic: Option<PathBuf>,
    /// Baseline detections evaluated beside the models.
    pub baselines: Vec<Baseline>,
    /// Most mining rounds per place model.
    pub rounds: usize,
    /// No negative overlaps a person by more IoU than this.
    pub avoid_iou: f32,
    /// INRIA-style positive crops (default: the map lap's people).
    pub positives: Option<PathBuf>,
    /// How the place models are trained.
    pub training: PlaceTraining,
    /// Build a model for every K-th map frame only.
    pub stride: usize,
    /// Mapping laps (default: both, each tested on the other).
    pub map_laps: Option<Vec<u32>>,
    /// How test frames localise.
    pub localise: Localise,
    /// Smallest person height to find, px.
    pub min_height: f64,
    /// How the generic model is trained when none is given.
    pub world: WorldGeneric,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// What the report measures models against.
    pub targets: Targets,
    /// Most bytes of mining pyramids a bank build holds at once.
    pub bank_cache_bytes: usize,
    /// The command line that asked for the run, as the report records it (program name
    /// first).
    pub command: Vec<String>,
}

impl ExperimentPlan {
    /// A plan with the command line's defaults: N = 1, 10, 100, 1000 and the whole lap, every
    /// place definition, 20 mining rounds, a model for every map frame, localisation `auto`,
    /// people down to 50 px, the demo's generic model.
    pub fn new(data: PathBuf, out: PathBuf) -> ExperimentPlan {
        ExperimentPlan {
            data,
            laps: None,
            sizes: Size::parse_list("1,10,100,1000,lap").expect("the default sizes parse"),
            places: PlaceKind::ALL.to_vec(),
            out,
            generic: None,
            baselines: Vec::new(),
            rounds: 20,
            avoid_iou: 0.1,
            positives: None,
            training: PlaceTraining::default(),
            stride: 1,
            map_laps: None,
            localise: Localise::Auto,
            min_height: 50.0,
            world: WorldGeneric::demo(150, 10, 1),
            threads: None,
            targets: Targets::default(),
            bank_cache_bytes: DEFAULT_CACHE_BYTES,
            command: Vec::new(),
        }
    }

    /// The checks made before any work.
    pub fn validate(&self) -> Result<()> {
        anyhow::ensure!(!self.sizes.is_empty(), "--n lists no place size");
        anyhow::ensure!(!self.places.is_empty(), "--place lists no place definition");
        anyhow::ensure!(self.stride >= 1, "--stride must be at least 1");
        anyhow::ensure!(
            self.min_height.is_finite() && self.min_height > 0.0,
            "--min-height must be positive"
        );
        Ok(())
    }

    /// The place definitions' names.
    pub fn place_names(&self) -> Vec<String> {
        self.places.iter().map(|p| p.to_string()).collect()
    }
}

/// A place size as the experiment sees it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Size {
    /// As written on the command line (`10`, `lap`): names the outputs.
    pub label: String,
    /// Frames per place; `None` for the whole lap.
    pub n: Option<usize>,
}

impl Size {
    /// Parses a comma-separated list (`1,10,lap`): in increasing N, the whole lap last, each
    /// size once.
    pub fn parse_list(s: &str) -> Result<Vec<Size>> {
        let mut v = Vec::new();
        for p in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let n = if p == "lap" {
                None
            } else {
                let k: usize = p
                    .parse()
                    .with_context(|| format!("--n {p:?} is not a number or `lap`"))?;
                anyhow::ensure!(k >= 1, "--n must be at least 1");
                Some(k)
            };
            v.push(Size {
                label: p.to_string(),
                n,
            });
        }
        anyhow::ensure!(!v.is_empty(), "--n lists no place size");
        // Increasing N, the whole lap last (the tables and the shape read them in this order).
        v.sort_by_key(|s| s.n.unwrap_or(usize::MAX));
        v.dedup_by_key(|s| s.n);
        Ok(v)
    }

    /// Whether the size is the whole lap for a lap of `len` frames (`lap`, or N >= `len`).
    pub fn is_whole_lap(&self, len: usize) -> bool {
        self.n.is_none_or(|n| n >= len)
    }
}

/// Parses a comma-separated list of place definitions (`time,gist`).
pub fn parse_places(s: &str) -> Result<Vec<PlaceKind>> {
    let v: Vec<PlaceKind> = s
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| p.parse().map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    anyhow::ensure!(!v.is_empty(), "--place lists no place definition");
    Ok(v)
}

/// Baseline detections: a name and a detection file, evaluated on each test lap.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Baseline {
    /// The row's name.
    pub name: String,
    /// `frame,x,y,w,h,score` CSV.
    pub dets: PathBuf,
}

impl std::str::FromStr for Baseline {
    type Err = anyhow::Error;

    /// Parses `NAME=CSV`.
    fn from_str(spec: &str) -> Result<Baseline> {
        let (name, p) = spec
            .split_once('=')
            .with_context(|| format!("--baseline {spec:?} is not NAME=CSV"))?;
        Ok(Baseline {
            name: name.to_string(),
            dets: PathBuf::from(p),
        })
    }
}

/// How test frames localise to built map frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Localise {
    /// By pose when every frame has one, by GIST otherwise.
    Auto,
    /// The nearest pose.
    Pose,
    /// The nearest GIST descriptor.
    Gist,
    /// The map frame at the nearest relative position in its lap (a static camera's frame
    /// correspondence).
    Time,
}

impl Localise {
    /// Every way, in the order `--help` lists them.
    pub const ALL: [Localise; 4] = [
        Localise::Auto,
        Localise::Pose,
        Localise::Gist,
        Localise::Time,
    ];

    /// The name on the command line and in the report.
    pub fn name(self) -> &'static str {
        match self {
            Localise::Auto => "auto",
            Localise::Pose => "pose",
            Localise::Gist => "gist",
            Localise::Time => "time",
        }
    }

    /// The way actually used on a route where `all_pose` says whether every frame has a pose
    /// (never [`Localise::Auto`]); an error for [`Localise::Pose`] without poses.
    pub fn resolve(self, all_pose: bool) -> Result<Localise> {
        Ok(match self {
            Localise::Auto if all_pose => Localise::Pose,
            Localise::Auto => Localise::Gist,
            Localise::Pose => {
                anyhow::ensure!(all_pose, "--localise pose: some frames have no pose");
                Localise::Pose
            }
            other => other,
        })
    }
}

impl std::fmt::Display for Localise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Localise {
    type Err = String;

    fn from_str(s: &str) -> Result<Localise, String> {
        Localise::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("unknown --localise {s:?} (auto, pose, gist, time)"))
    }
}

/// What the report measures models against (`--target`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    /// AP at least this.
    pub ap: Option<f64>,
    /// LAMR at most this.
    pub lamr: Option<f64>,
    /// Max F1 at least this.
    pub f1: Option<f64>,
}

impl Targets {
    /// Parses `METRIC=VALUE` specs (`ap=0.89`, `lamr=0.25`, `f1=0.93`), values in 0..=1.
    pub fn parse(specs: &[String]) -> Result<Targets> {
        let mut t = Targets::default();
        for spec in specs.iter().map(|x| x.trim()).filter(|x| !x.is_empty()) {
            let (k, v) = spec
                .split_once('=')
                .with_context(|| format!("--target {spec:?} is not METRIC=VALUE"))?;
            let x: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|x: &f64| (0.0..=1.0).contains(x))
                .with_context(|| format!("--target {spec:?}: the value must be in 0..=1"))?;
            let slot = match k.trim() {
                "ap" => &mut t.ap,
                "lamr" => &mut t.lamr,
                "f1" | "max_f1" => &mut t.f1,
                other => bail!("--target {spec:?}: unknown metric {other:?} (ap, lamr, f1)"),
            };
            *slot = Some(x);
        }
        Ok(t)
    }

    /// Whether any target is set.
    pub fn any(&self) -> bool {
        self.ap.is_some() || self.lamr.is_some() || self.f1.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_places_parse() {
        let s = Size::parse_list("1,10,lap").unwrap();
        assert_eq!(s[2].n, None);
        assert_eq!(s[1].n, Some(10));
        assert!(Size::parse_list("0").is_err());
        assert!(Size::parse_list("x").is_err());
        assert!(parse_places("time,gist").is_ok());
        assert!(parse_places("space").is_err());
        // Increasing N, the whole lap last, each once.
        let s = Size::parse_list("lap,100,1,10,100").unwrap();
        let labels: Vec<&str> = s.iter().map(|x| x.label.as_str()).collect();
        assert_eq!(labels, ["1", "10", "100", "lap"]);
        assert!(s[2].is_whole_lap(60) && !s[2].is_whole_lap(101));
    }

    #[test]
    fn targets_localise_and_baselines_parse() {
        let t = Targets::parse(&["ap=0.9".into(), " f1=0.5".into()]).unwrap();
        assert_eq!((t.ap, t.lamr, t.f1), (Some(0.9), None, Some(0.5)));
        assert!(t.any() && !Targets::default().any());
        let e = format!("{:#}", Targets::parse(&["apx=0.9".into()]).unwrap_err());
        assert!(e.contains("unknown metric \"apx\""), "{e}");
        assert!(Targets::parse(&["ap=2".into()]).is_err());
        for l in Localise::ALL {
            assert_eq!(l.to_string().parse::<Localise>(), Ok(l));
        }
        assert!("gps".parse::<Localise>().is_err());
        assert_eq!(Localise::Auto.resolve(true).unwrap(), Localise::Pose);
        assert_eq!(Localise::Auto.resolve(false).unwrap(), Localise::Gist);
        assert!(Localise::Pose.resolve(false).is_err());
        let b: Baseline = "hog=a/b.csv".parse().unwrap();
        assert_eq!((b.name.as_str(), b.dets), ("hog", PathBuf::from("a/b.csv")));
        assert!("nocsv".parse::<Baseline>().is_err());
    }
}
