//! The single-model file (`.model`): one linear sliding-window model and what it needs to run.
//!
//! Layout (all integers little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `PLCDMODL` |
//! | 4 | format version (`1`) |
//! | 4 | header length `H` |
//! | H | header, postcard: geometry, lambdas, bias, weight count, cascade stages, free-form metadata |
//! | 4 n | weights, `f32`, canonical order `[channel][cell row][cell column]` |
//! | 4 | CRC-32 (IEEE) of everything before it |
//!
//! A bank (`crate::bank`, docs/formats.md) holds many of these; a single model file is what
//! `placectl train` writes and `placectl detect --model` reads.

use crate::atomic::write_atomic;
use placed_detector::cascade::{Cascade, Stage};
use placed_detector::detect::Model;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// File magic.
pub const MAGIC: &[u8; 8] = b"PLCDMODL";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
const MAX_HEADER: usize = 1 << 20;
const MAX_WEIGHTS: usize = 1 << 24;

/// Errors reading or writing a model file.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// The file could not be read or written.
    // Shown in the message, not chained, so a `{:#}` report does not print it twice.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        err: std::io::Error,
    },
    /// Not a model file.
    #[error("not a placed model file (bad magic); is it a bank or an image?")]
    Magic,
    /// Written by another format version.
    #[error("model file format version {got}, this build reads version {expected}")]
    Version {
        /// What this build reads.
        expected: u32,
        /// What the file says.
        got: u32,
    },
    /// Shorter than its sections say.
    #[error("model file truncated: needs {need} bytes, has {have}")]
    Truncated {
        /// Bytes needed.
        need: usize,
        /// Bytes present.
        have: usize,
    },
    /// The checksum does not match: the file is corrupt.
    #[error(
        "model file checksum mismatch (stored {stored:08x}, computed {computed:08x}): the file is corrupt"
    )]
    Checksum {
        /// Stored CRC.
        stored: u32,
        /// Computed CRC.
        computed: u32,
    },
    /// The header does not decode or is inconsistent.
    #[error("model file header invalid: {0}")]
    Header(String),
}

/// The geometry as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct StoredGeometry {
    window_w: f64,
    window_h: f64,
    object_w: f64,
    object_h: f64,
    shrink: u32,
    stride: u32,
    channels: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Header {
    geometry: StoredGeometry,
    lambdas: [f32; 3],
    bias: f32,
    n_weights: u32,
    cascade: Vec<(u32, u32, u32, u32, f32)>,
    meta: BTreeMap<String, String>,
}

/// One linear model with everything needed to run it.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelFile {
    /// Window and object geometry.
    pub geometry: ModelGeometry,
    /// Channels per cell (10 for ACF with 6 orientations).
    pub channels: usize,
    /// Pyramid power-law exponents (colour, magnitude, histograms).
    pub lambdas: [f32; 3],
    /// Weights, canonical order `[channel][cell row][cell column]`.
    pub weights: Vec<f32>,
    /// Additive bias.
    pub bias: f32,
    /// Optional early-rejection stages `(first channel, end channel, first row, end row,
    /// reject threshold)`, in evaluation order (empty: none), calibrated on the training
    /// positives.
    pub cascade: Vec<(u32, u32, u32, u32, f32)>,
    /// Free-form provenance (training data, seed, rounds, ...).
    pub meta: BTreeMap<String, String>,
}

impl ModelFile {
    /// Serialises the model.
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let g = &self.geometry;
        let header = Header {
            geometry: StoredGeometry {
                window_w: g.window_w,
                window_h: g.window_h,
                object_w: g.object_w,
                object_h: g.object_h,
                shrink: g.shrink as u32,
                stride: g.stride as u32,
                channels: self.channels as u32,
            },
            lambdas: self.lambdas,
            bias: self.bias,
            n_weights: self.weights.len() as u32,
            cascade: self.cascade.clone(),
            meta: self.meta.clone(),
        };
        self.check()?;
        let h = postcard::to_stdvec(&header).map_err(|e| ModelFileError::Header(e.to_string()))?;
        let mut out = Vec::with_capacity(20 + h.len() + 4 * self.weights.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(h.len() as u32).to_le_bytes());
        out.extend_from_slice(&h);
        for w in &self.weights {
            out.extend_from_slice(&w.to_le_bytes());
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// Parses and validates a model file's bytes.
    pub fn from_bytes(b: &[u8]) -> Result<ModelFile, ModelFileError> {
        let trunc = |need: usize| ModelFileError::Truncated {
            need,
            have: b.len(),
        };
        if b.len() < 8 {
            return Err(if b.is_empty() || !MAGIC.starts_with(b) {
                ModelFileError::Magic
            } else {
                trunc(20)
            });
        }
        if &b[..8] != MAGIC {
            return Err(ModelFileError::Magic);
        }
        if b.len() < 16 {
            return Err(trunc(20));
        }
        let version = u32::from_le_bytes(b[8..12].try_into().unwrap());
        if version != VERSION {
            return Err(ModelFileError::Version {
                expected: VERSION,
                got: version,
            });
        }
        let hlen = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
        if hlen > MAX_HEADER {
            return Err(ModelFileError::Header(format!(
                "header length {hlen} is implausible"
            )));
        }
        let hend = 16 + hlen;
        if b.len() < hend + 4 {
            return Err(trunc(hend + 4));
        }
        // Check the CRC before trusting the header's sizes, unless the file is simply short.
        let header: Result<Header, _> = postcard::from_bytes(&b[16..hend]);
        let n = header.as_ref().map(|h| h.n_weights as usize).unwrap_or(0);
        if n > MAX_WEIGHTS {
            return Err(ModelFileError::Header(format!(
                "{n} weights is implausible"
            )));
        }
        let total = hend + 4 * n + 4;
        if header.is_ok() && b.len() < total {
            return Err(trunc(total));
        }
        let body_end = if header.is_ok() {
            total - 4
        } else {
            b.len() - 4
        };
        let stored = u32::from_le_bytes(b[body_end..body_end + 4].try_into().unwrap());
        let computed = crc32fast::hash(&b[..body_end]);
        if stored != computed {
            return Err(ModelFileError::Checksum { stored, computed });
        }
        let header = header.map_err(|e| ModelFileError::Header(e.to_string()))?;
        if b.len() != total {
            return Err(ModelFileError::Header(format!(
                "{} trailing bytes after the checksum",
                b.len() - total
            )));
        }
        let weights: Vec<f32> = b[hend..hend + 4 * n]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let g = header.geometry;
        let m = ModelFile {
            geometry: ModelGeometry {
                window_w: g.window_w,
                window_h: g.window_h,
                object_w: g.object_w,
                object_h: g.object_h,
                shrink: g.shrink as usize,
                stride: g.stride as usize,
            },
            channels: g.channels as usize,
            lambdas: header.lambdas,
            weights,
            bias: header.bias,
            cascade: header.cascade,
            meta: header.meta,
        };
        m.check()?;
        Ok(m)
    }

    /// Checks internal consistency (geometry valid, weight count, finite numbers).
    pub fn check(&self) -> Result<(), ModelFileError> {
        self.geometry.validate().map_err(ModelFileError::Header)?;
        let need = self.geometry.cells_w() * self.geometry.cells_h() * self.channels;
        if self.channels == 0 || self.weights.len() != need {
            return Err(ModelFileError::Header(format!(
                "{} weights for a {}x{}-cell window of {} channels (needs {need})",
                self.weights.len(),
                self.geometry.cells_w(),
                self.geometry.cells_h(),
                self.channels
            )));
        }
        if self.cascade.iter().any(|s| s.4.is_nan()) {
            return Err(ModelFileError::Header("NaN cascade threshold".into()));
        }
        if !self.bias.is_finite()
            || !self.weights.iter().all(|w| w.is_finite())
            || !self.lambdas.iter().all(|l| l.is_finite())
        {
            return Err(ModelFileError::Header(
                "non-finite weight, bias or lambda".into(),
            ));
        }
        Ok(())
    }

    /// Reads and validates a model file.
    pub fn read(path: &Path) -> Result<ModelFile, ModelFileError> {
        let b = std::fs::read(path).map_err(|err| ModelFileError::Io {
            path: path.display().to_string(),
            err,
        })?;
        Self::from_bytes(&b)
    }

    /// Writes the model atomically.
    pub fn write(&self, path: &Path) -> Result<(), ModelFileError> {
        let b = self.to_bytes()?;
        write_atomic(path, &b).map_err(|err| ModelFileError::Io {
            path: path.display().to_string(),
            err,
        })
    }

    /// The engine's view of the model (weights packed for the scorer).
    pub fn to_model(&self) -> Result<Model, ModelFileError> {
        let g = &self.geometry;
        let packed = PackedModel::pack(
            g.cells_w(),
            g.cells_h(),
            self.channels,
            &self.weights,
            self.bias,
        )
        .map_err(|e| ModelFileError::Header(e.to_string()))?;
        let cascade = if self.cascade.is_empty() {
            None
        } else {
            let stages = self
                .cascade
                .iter()
                .map(|&(first, end, row0, row1, reject)| Stage {
                    first: first as usize,
                    end: end as usize,
                    row0: row0 as usize,
                    row1: row1 as usize,
                    reject,
                })
                .collect();
            let c = Cascade::new(
                g.cells_w(),
                g.cells_h(),
                self.channels,
                &self.weights,
                self.bias,
                stages,
            );
            Some(c.map_err(ModelFileError::Header)?)
        };
        Ok(Model {
            geometry: g.clone(),
            lambdas: self.lambdas,
            packed,
            cascade,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ModelFile {
        let g = ModelGeometry::caltech();
        let n = g.cells_w() * g.cells_h() * 10;
        ModelFile {
            geometry: g,
            channels: 10,
            lambdas: [0.0, 0.1105, 0.1083],
            weights: (0..n).map(|i| (i as f32 * 0.37).sin()).collect(),
            bias: -1.5,
            cascade: vec![
                (0, 10, 4, 12, -0.5),
                (0, 10, 0, 4, 0.0),
                (0, 10, 12, 16, 0.0),
            ],
            meta: [("trained_on".to_string(), "test".to_string())].into(),
        }
    }

    // File I/O is refused under Miri's isolation; `from_bytes` is also run by the next test.
    #[test]
    #[cfg_attr(miri, ignore)]
    fn round_trip() {
        let m = sample();
        let b = m.to_bytes().unwrap();
        assert_eq!(ModelFile::from_bytes(&b).unwrap(), m);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.model");
        m.write(&p).unwrap();
        assert_eq!(ModelFile::read(&p).unwrap(), m);
        assert!(m.to_model().is_ok());
    }

    #[test]
    fn every_truncation_and_flip_is_an_error() {
        let b = sample().to_bytes().unwrap();
        // Miri interprets every byte: there, a spread of lengths and flips instead of all.
        let (len_step, flip_step) = if cfg!(miri) { (151, 307) } else { (1, 7) };
        for len in (0..b.len()).step_by(len_step).chain([b.len() - 1]) {
            assert!(
                ModelFile::from_bytes(&b[..len]).is_err(),
                "truncated to {len} accepted"
            );
        }
        for i in (0..b.len()).step_by(flip_step) {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(ModelFile::from_bytes(&c).is_err(), "flip at {i} accepted");
        }
        let mut v = b.clone();
        v[8] = 9;
        assert!(matches!(
            ModelFile::from_bytes(&v),
            Err(ModelFileError::Version { got: 9, .. })
        ));
        assert!(matches!(
            ModelFile::from_bytes(b"hello world, not a model"),
            Err(ModelFileError::Magic)
        ));
    }
}
