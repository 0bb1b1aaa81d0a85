//! The experiment's caches: the folder of a run's banks is named by what their models depend
//! on, so a cached bank is reused only when it would be trained again the same way.
//!
//! `banks/m<mining version>-d<route hash>-g<generic hash>-r<rounds>[-t<inputs hash>]/`: the
//! mining procedure's version ([`placed_trainer::hnm::MINING_VERSION`]), a fingerprint of the
//! recording ([`route_fingerprint`]), a hash of the generic model's bytes, the round cap, and,
//! when any differs from its default, a hash of the serialised [`BankInputs`] (the avoid IoU,
//! the positives, every [`PlaceTraining`] option and a fingerprint of the folders they name).
//! A cache that does not match is simply not found: its banks are built again.

use crate::plan::ExperimentPlan;
use anyhow::{Context, Result};
use placed_dataset::Route;
use placed_trainer::build::PlaceTraining;
use serde::Serialize;
use std::path::{Path, PathBuf};

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

fn fnv(h: &mut u64, bytes: &[u8]) {
    for &x in bytes {
        *h ^= u64::from(x);
        *h = h.wrapping_mul(0x0100_0000_01b3);
    }
}

/// The 32-bit name of an FNV-1a hash.
fn short(h: u64) -> String {
    format!("{:08x}", h >> 32)
}

/// FNV-1a of a file's bytes (the upper 32 bits, in hex): names the bank cache of a generic
/// model.
pub fn file_hash(path: &Path) -> Result<String> {
    let b = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut h = FNV_OFFSET;
    fnv(&mut h, &b);
    Ok(short(h))
}

/// FNV-1a of a value's JSON serialisation (the upper 32 bits, in hex).
pub fn value_hash(v: &impl Serialize) -> Result<String> {
    let mut h = FNV_OFFSET;
    fnv(&mut h, &serde_json::to_vec(v)?);
    Ok(short(h))
}

/// A fingerprint of the recording (lap spec, ground truth, route file, frame files and their
/// sizes and times), so cached banks of another or re-rendered route are never reused.
pub fn route_fingerprint(route: &Route, data: &Path, laps: Option<&str>) -> Result<String> {
    let mut h = FNV_OFFSET;
    fnv(&mut h, laps.unwrap_or("").as_bytes());
    for f in ["gt.csv", "route.csv"] {
        if let Ok(b) = std::fs::read(data.join(f)) {
            fnv(&mut h, &b);
        }
    }
    for f in &route.frames {
        let m = std::fs::metadata(&f.path).with_context(|| format!("{}", f.path.display()))?;
        let mtime = m
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        fnv(&mut h, &f.frame.to_le_bytes());
        fnv(&mut h, &f.lap.to_le_bytes());
        fnv(&mut h, &m.len().to_le_bytes());
        fnv(&mut h, &mtime.to_le_bytes());
    }
    Ok(short(h))
}

/// A folder the models are trained from, by its name and number of entries.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct FolderPrint {
    /// The folder's last path component.
    pub name: String,
    /// How many entries it holds.
    pub entries: usize,
    /// A hash of its `gt.csv` (the people of a route), when it has one.
    pub gt: Option<String>,
}

impl FolderPrint {
    fn name_of(dir: &Path) -> String {
        dir.file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// A folder that must be listed, with its `gt.csv` when it has one.
    fn of(dir: &Path) -> Result<FolderPrint> {
        let entries = std::fs::read_dir(dir)
            .with_context(|| format!("listing {}", dir.display()))?
            .count();
        let gt = dir.join("gt.csv");
        Ok(FolderPrint {
            name: FolderPrint::name_of(dir),
            entries,
            gt: gt.is_file().then(|| file_hash(&gt)).transpose()?,
        })
    }

    /// A folder of images; one that cannot be listed counts as empty (the build says why).
    fn of_images(dir: &Path) -> FolderPrint {
        FolderPrint {
            name: FolderPrint::name_of(dir),
            entries: std::fs::read_dir(dir).map(|d| d.count()).unwrap_or(0),
            gt: None,
        }
    }
}

/// Everything a bank's models depend on beyond the route, the generic model and the round
/// cap: serialised and hashed into the cache folder's name.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BankInputs<'a> {
    /// No negative overlaps a person by more IoU than this.
    pub avoid_iou: f32,
    /// The INRIA-style positives' folder.
    pub positives: Option<FolderPrint>,
    /// How the place models are trained.
    pub training: &'a PlaceTraining,
    /// Another route's people as positives: its ground truth's hash.
    pub positives_route_gt: Option<String>,
    /// The seed negatives' folder.
    pub seed_negatives: Option<FolderPrint>,
}

impl<'a> BankInputs<'a> {
    /// The inputs of `plan`'s banks (reads the folders they name: a route given as positives
    /// must have its `gt.csv`).
    pub fn of(plan: &'a ExperimentPlan) -> Result<BankInputs<'a>> {
        let t = &plan.training;
        Ok(BankInputs {
            avoid_iou: plan.avoid_iou,
            positives: plan.positives.as_deref().map(FolderPrint::of_images),
            training: t,
            positives_route_gt: t
                .positives_route
                .as_ref()
                .map(|p| file_hash(&p.join("gt.csv")))
                .transpose()?,
            seed_negatives: t
                .seed_negatives
                .as_deref()
                .map(FolderPrint::of)
                .transpose()?,
        })
    }

    /// Whether every input is its default (the cache folder then has no inputs hash, so
    /// caches of default-trained banks keep their name).
    pub fn is_default(&self) -> bool {
        self.avoid_iou == 0.1
            && self.positives.is_none()
            && *self.training == PlaceTraining::default()
    }
}

/// The name of the folder holding `plan`'s banks, for a route fingerprinted `route_hash` and
/// a generic model hashed `generic_hash`.
pub fn bank_key(plan: &ExperimentPlan, route_hash: &str, generic_hash: &str) -> Result<String> {
    let mut key = format!(
        "m{}-d{route_hash}-g{generic_hash}-r{}",
        placed_trainer::hnm::MINING_VERSION,
        plan.rounds
    );
    let inputs = BankInputs::of(plan)?;
    if !inputs.is_default() {
        key.push_str("-t");
        key.push_str(&value_hash(&inputs)?);
    }
    Ok(key)
}

/// `out/banks/<bank_key>`.
pub fn bank_dir(plan: &ExperimentPlan, route_hash: &str, generic_hash: &str) -> Result<PathBuf> {
    Ok(plan
        .out
        .join("banks")
        .join(bank_key(plan, route_hash, generic_hash)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Targets;

    fn plan() -> ExperimentPlan {
        ExperimentPlan::new("route".into(), "report".into())
    }

    fn key(p: &ExperimentPlan) -> String {
        bank_key(p, "d0", "g0").unwrap()
    }

    /// Every training option is part of the key, options that do not change a model are not,
    /// and different options give different keys (a cached bank is never reused wrongly).
    #[test]
    fn the_bank_key_changes_with_training_options_only() {
        let base = key(&plan());
        assert_eq!(
            base,
            format!("m{}-dd0-gg0-r20", placed_trainer::hnm::MINING_VERSION)
        );
        // Detection, localisation, targets and threads do not change a model.
        let unrelated = ExperimentPlan {
            min_height: 30.0,
            stride: 4,
            threads: Some(1),
            localise: crate::plan::Localise::Time,
            targets: Targets {
                ap: Some(0.9),
                ..Targets::default()
            },
            command: vec!["placectl".into()],
            ..plan()
        };
        assert_eq!(key(&unrelated), base);
        let with = |t: PlaceTraining| ExperimentPlan {
            training: t,
            ..plan()
        };
        let d = PlaceTraining::default;
        let variants = [
            with(PlaceTraining {
                max_negatives: 100_000,
                ..d()
            }),
            with(PlaceTraining {
                per_image: 10,
                ..d()
            }),
            with(PlaceTraining {
                frame_step: 4,
                ..d()
            }),
            with(PlaceTraining { c: 0.01, ..d() }),
            with(PlaceTraining {
                remine_false_positives: true,
                ..d()
            }),
            with(PlaceTraining {
                map_positives: true,
                ..d()
            }),
            with(PlaceTraining { adapt: true, ..d() }),
            with(PlaceTraining {
                hold_out: true,
                ..d()
            }),
            ExperimentPlan {
                avoid_iou: 0.3,
                ..plan()
            },
            ExperimentPlan {
                rounds: 5,
                ..plan()
            },
        ];
        let keys: Vec<String> = variants.iter().map(key).collect();
        for (i, k) in keys.iter().enumerate() {
            assert_ne!(k, &base);
            assert!(keys[..i].iter().all(|o| o != k), "{keys:?}");
            // The same options, the same key (a rerun finds its cache).
            assert_eq!(&key(&variants[i]), k);
        }
    }

    #[test]
    fn another_routes_people_are_keyed_by_their_ground_truth() {
        let tmp = tempfile::tempdir().unwrap();
        let world = tmp.path().join("world");
        std::fs::create_dir_all(&world).unwrap();
        std::fs::write(world.join("gt.csv"), "frame,x,y,w,h\n1,0,0,10,20\n").unwrap();
        let routed = ExperimentPlan {
            training: PlaceTraining {
                positives_route: Some(world.clone()),
                ..PlaceTraining::default()
            },
            ..plan()
        };
        let k1 = key(&routed);
        assert_ne!(k1, key(&plan()));
        std::fs::write(world.join("gt.csv"), "frame,x,y,w,h\n1,0,0,10,21\n").unwrap();
        assert_ne!(key(&routed), k1, "other ground truth, other key");
        let no_gt = ExperimentPlan {
            training: PlaceTraining {
                positives_route: Some(tmp.path().join("nowhere")),
                ..PlaceTraining::default()
            },
            ..plan()
        };
        assert!(bank_key(&no_gt, "d0", "g0").is_err());
        // Seed negatives: one more image, another key.
        let negs = tmp.path().join("negs");
        std::fs::create_dir_all(&negs).unwrap();
        std::fs::write(negs.join("a.png"), b"").unwrap();
        let seeded = ExperimentPlan {
            training: PlaceTraining {
                seed_negatives: Some(negs.clone()),
                ..PlaceTraining::default()
            },
            ..plan()
        };
        let k2 = key(&seeded);
        std::fs::write(negs.join("b.png"), b"").unwrap();
        assert_ne!(key(&seeded), k2);
    }
}
