//! Model storage for `placed`: the single-model file and the place-model bank.
//!
//! # What this crate owns
//! The on-disk formats that cross from training to detection: reading them with every size,
//! version and checksum validated before use, and writing them atomically (a temporary file in
//! the same directory, fsynced, then renamed over the target), so a reader never sees a half
//! written model.
//!
//! # What it does not own
//! How weights are learnt (`placed-trainer`) or scored (`placed-detector`): a model here is
//! plain numbers plus the geometry and pyramid parameters needed to use them.
#![deny(missing_docs)]

pub mod atomic;
pub mod bank;
pub mod model_file;
pub mod stored;

pub use bank::{Bank, BankError, BankKind, BankMeta, PlaceEntry};
pub use model_file::{AnyModelFile, BoostedFile, ModelFile, ModelFileError};
