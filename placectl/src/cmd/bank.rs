//! `placectl bank build|merge|info|verify`: build, inspect and check a model bank.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use placed_model_bank::Bank;
use placed_model_bank::bank::MiningEnd;
use std::path::PathBuf;

/// Arguments of `placectl bank`.
#[derive(Args, Debug)]
pub struct BankArgs {
    #[command(subcommand)]
    what: BankWhat,
}

#[derive(Subcommand, Debug)]
enum BankWhat {
    /// Build a bank: one model per map frame, fitted to its place (resumable, shardable).
    Build(Box<crate::cmd::build::BuildCli>),
    /// Write the bank from the models of several shards' work folders.
    Merge(crate::cmd::build::MergeArgs),
    /// Geometry, place definition, number of models and their training summaries, as JSON.
    Info {
        /// The bank file.
        bank: PathBuf,
    },
    /// Check every model block's checksum and content (opening already checks the header and
    /// index).
    Verify {
        /// The bank file.
        bank: PathBuf,
    },
}

/// Runs the command.
pub fn run(a: &BankArgs) -> Result<()> {
    match &a.what {
        BankWhat::Build(b) => crate::cmd::build::build_with(&b.base, &(&b.training).into())?,
        BankWhat::Merge(m) => crate::cmd::build::merge(m)?,
        BankWhat::Info { bank } => {
            let b = Bank::read(bank).with_context(|| format!("opening {}", bank.display()))?;
            let m = b.meta();
            let converged = b.entries().iter().filter(|e| e.summary.converged).count();
            let separable = |want: Option<bool>| {
                b.entries()
                    .iter()
                    .filter(|e| e.summary.separable() == want)
                    .count()
            };
            let v = serde_json::json!({
                "bank": bank,
                "kind": b.kind().name(),
                "models": b.entries().len(),
                "weights_per_model": b.weights_per_model(),
                "block_bytes": b.block_bytes(),
                "geometry": { "window": [m.geometry[0], m.geometry[1]], "object": [m.geometry[2], m.geometry[3]], "shrink": m.shrink_stride[0], "stride": m.shrink_stride[1] },
                "channels": m.channels,
                "lambdas": m.lambdas,
                "place": m.place,
                "fallback": m.fallback_summary,
                "converged_models": converged,
                "stalled_models": b
                    .entries()
                    .iter()
                    .filter(|e| e.summary.mining_end() == Some(MiningEnd::Stalled))
                    .count(),
                "separable_models": separable(Some(true)),
                "not_separable_models": separable(Some(false)),
                "training_errors_unrecorded": separable(None),
                "held_out_measured": b.entries().iter().filter(|e| e.summary.held_out.is_some()).count(),
                "places_using_own_model": b.entries().iter().filter(|e| e.summary.uses_place_model()).count(),
                "places_using_generic_model": b.entries().iter().filter(|e| !e.summary.uses_place_model()).count(),
                "frames": b.entries().iter().map(|e| e.frame).collect::<Vec<_>>(),
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        }
        BankWhat::Verify { bank } => {
            let b = Bank::read(bank).with_context(|| format!("opening {}", bank.display()))?;
            b.verify()
                .with_context(|| format!("verifying {}", bank.display()))?;
            println!(
                "{}: ok ({} place models + fallback, every block's checksum and content verified)",
                bank.display(),
                b.entries().len()
            );
        }
    }
    Ok(())
}
