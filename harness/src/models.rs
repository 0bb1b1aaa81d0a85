//! Models for the benchmarks: a model file or a bank's place model in the engine's form, the
//! scorer's instruction set from a `--cpu` name, and a fixed pseudo-random timing model.

use anyhow::{Context, Result};
use placed_detector::CpuLevel;
use placed_detector::detect::Model;
use placed_detector::model::AnyModel;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use placed_model_bank::{AnyModelFile, ModelFile};
use std::path::Path;

/// Parses `--cpu`, refusing levels this CPU lacks; `None` is the CPU's best.
pub fn cpu_level(s: Option<&str>) -> Result<CpuLevel> {
    match s {
        None => Ok(CpuLevel::detect()),
        Some(s) => {
            let l = CpuLevel::parse(s)
                .with_context(|| format!("unknown --cpu {s:?} (scalar, avx2, neon)"))?;
            anyhow::ensure!(l.is_supported(), "this CPU cannot run {l}");
            Ok(l)
        }
    }
}

/// Loads a model file into the engine's form.
pub fn load_model(path: &Path) -> Result<Model> {
    let m = ModelFile::read(path).with_context(|| format!("reading model {}", path.display()))?;
    Ok(m.to_model()?)
}

/// Loads a model file of either kind into the engine's form.
pub fn load_any_model(path: &Path) -> Result<AnyModel> {
    let m =
        AnyModelFile::read(path).with_context(|| format!("reading model {}", path.display()))?;
    Ok(m.to_model()?)
}

/// The bank block of map frame `place` (`fallback`: block 0), with the bank's error for an
/// unknown frame. A place whose entry chose the generic model (held-out measure) gives block
/// 0, as the daemon does.
fn bank_block(b: &placed_model_bank::Bank<Vec<u8>>, place: &str) -> Result<usize> {
    if place == "fallback" {
        return Ok(0);
    }
    let f: u32 = place
        .parse()
        .with_context(|| format!("--place {place:?}: a map frame number or `fallback`"))?;
    let i = b
        .entries()
        .iter()
        .position(|e| e.frame == f)
        .with_context(|| format!("the bank has no place model for map frame {f}"))?;
    let s = &b.entries()[i].summary;
    if !s.uses_place_model() {
        if let Some(h) = s.held_out {
            eprintln!(
                "map frame {f}: the bank chose the generic model for this place (held-out AP \
                 {:.3} against the generic model's {:.3}, {} people on {} frames)",
                h.place_ap, h.generic_ap, h.people, h.frames
            );
        }
        return Ok(0);
    }
    Ok(i + 1)
}

/// The linear model of map frame `place` (or the fallback, `place = "fallback"`) in a bank,
/// as the daemon loads it.
pub fn load_bank_model(bank: &Path, place: &str) -> Result<Model> {
    match load_bank_any_model(bank, place)? {
        AnyModel::Linear(m) => Ok(m),
        AnyModel::Boosted(_) => anyhow::bail!(
            "bank {} holds boosted models; this needs a linear one",
            bank.display()
        ),
    }
}

/// The model of map frame `place` (or the fallback) in a bank of either kind, as the daemon
/// loads it.
pub fn load_bank_any_model(bank: &Path, place: &str) -> Result<AnyModel> {
    let b = placed_model_bank::Bank::read(bank)
        .with_context(|| format!("reading bank {}", bank.display()))?;
    let block = bank_block(&b, place)?;
    Ok(b.any_model(block)?)
}

/// A fixed pseudo-random model of the toolbox's INRIA geometry (for timing only).
pub fn timing_model() -> Model {
    let g = ModelGeometry::inria();
    let n = g.cells_w() * g.cells_h() * 10;
    let mut rng = crate::synth::Rng::new(42);
    let w: Vec<f32> = (0..n).map(|_| rng.range(-0.05, 0.05)).collect();
    Model {
        geometry: g.clone(),
        lambdas: [0.0, 0.1105, 0.1083],
        packed: PackedModel::pack(g.cells_w(), g.cells_h(), 10, &w, -0.2)
            .expect("the INRIA geometry packs"),
        cascade: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_names_are_checked() {
        assert_eq!(cpu_level(Some("scalar")).unwrap(), CpuLevel::Scalar);
        assert_eq!(cpu_level(None).unwrap(), CpuLevel::detect());
        let e = cpu_level(Some("sse9")).unwrap_err().to_string();
        assert!(e.contains("unknown --cpu \"sse9\""), "{e}");
    }

    #[test]
    fn the_timing_model_is_fixed() {
        let (a, b) = (timing_model(), timing_model());
        assert_eq!(a.geometry.window_h, 128.0);
        assert_eq!(a.packed, b.packed, "same weights every time");
    }
}
