//! The single-model file (`.model`): one model of either kind, linear or boosted, and what it
//! needs to run.
//!
//! Layout of version 2 (all integers little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `PLCDMODL` |
//! | 4 | format version (`2`) |
//! | 4 | model kind: `0` linear, `1` boosted |
//! | 4 | header length `H` |
//! | 4 | body length `B` |
//! | H | header, postcard. Linear: geometry, lambdas, bias, weight count, cascade stages, free-form metadata. Boosted: geometry, pad, pyramid options, NMS overlap, free-form metadata |
//! | B | body. Linear: the weights, `f32`, canonical order `[channel][cell row][cell column]`. Boosted: the trees block (`BoostedModel::trees_block`: tree shape, cascade threshold, then `fids`, `thrs`, `child`, `hs`) |
//! | 4 | CRC-32 (IEEE) of everything before it |
//!
//! Version 1 (linear only: magic, version, header length, the linear header, weights, CRC)
//! is still read. [`AnyModelFile`] reads either kind; [`ModelFile`] is the linear kind and
//! [`BoostedFile`] the boosted one, each refusing the other with a message naming both.
//!
//! A bank (`crate::bank`, docs/formats.md) holds many of these; a single model file is what
//! `placectl train` and `placectl model import-acf` write and `placectl detect --model` reads.

use crate::atomic::write_atomic;
use crate::stored::{StoredGeometry, StoredPyramid};
use placed_detector::boosted::{AcfDetector, BoostedModel};
use placed_detector::cascade::{Cascade, Stage};
use placed_detector::detect::Model;
use placed_detector::model::{AnyModel, ModelKind};
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// File magic.
pub const MAGIC: &[u8; 8] = b"PLCDMODL";
/// The format version this build writes (it also reads version 1).
pub const VERSION: u32 = 2;
const KIND_LINEAR: u32 = 0;
const KIND_BOOSTED: u32 = 1;
/// Bytes before the header in version 2.
const PREAMBLE: usize = 24;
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
    /// A model of the other kind than the reader takes.
    #[error("this is a {found} model; {wanted} model needed here")]
    Kind {
        /// The kind in the file.
        found: ModelKind,
        /// The kind the reader takes.
        wanted: ModelKind,
    },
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
    /// Serialises the model (format version 2, kind linear).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let header = Header {
            geometry: StoredGeometry::new(&self.geometry, self.channels),
            lambdas: self.lambdas,
            bias: self.bias,
            n_weights: self.weights.len() as u32,
            cascade: self.cascade.clone(),
            meta: self.meta.clone(),
        };
        self.check()?;
        let h = postcard::to_stdvec(&header).map_err(|e| ModelFileError::Header(e.to_string()))?;
        let body: Vec<u8> = self.weights.iter().flat_map(|w| w.to_le_bytes()).collect();
        Ok(frame(KIND_LINEAR, &h, &body))
    }

    /// Parses and validates a linear model file's bytes (version 1 or 2); a boosted model is
    /// refused with [`ModelFileError::Kind`].
    pub fn from_bytes(b: &[u8]) -> Result<ModelFile, ModelFileError> {
        match unframe(b)? {
            Framed::V1 => Self::from_bytes_v1(b),
            Framed::V2 {
                kind: KIND_LINEAR,
                header,
                body,
            } => {
                let header: Header = postcard::from_bytes(header)
                    .map_err(|e| ModelFileError::Header(e.to_string()))?;
                if body.len() != 4 * header.n_weights as usize {
                    return Err(ModelFileError::Header(format!(
                        "{} body bytes for {} weights",
                        body.len(),
                        header.n_weights
                    )));
                }
                Self::from_parts(header, body)
            }
            Framed::V2 { kind, .. } => Err(ModelFileError::Kind {
                found: kind_of(kind)?,
                wanted: ModelKind::Linear,
            }),
        }
    }

    /// Version 1: magic, version, header length, header, weights, CRC.
    fn from_bytes_v1(b: &[u8]) -> Result<ModelFile, ModelFileError> {
        let trunc = |need: usize| ModelFileError::Truncated {
            need,
            have: b.len(),
        };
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
        Self::from_parts(header, &b[hend..hend + 4 * n])
    }

    /// The model from its decoded header and its weight bytes (checked).
    fn from_parts(header: Header, body: &[u8]) -> Result<ModelFile, ModelFileError> {
        let weights: Vec<f32> = body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let g = header.geometry;
        let m = ModelFile {
            geometry: g.geometry(),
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

/// What [`unframe`] found.
enum Framed<'a> {
    /// A version 1 file (linear; parsed by its own reader).
    V1,
    /// A version 2 file whose checksum and lengths are good.
    V2 {
        kind: u32,
        header: &'a [u8],
        body: &'a [u8],
    },
}

/// Wraps a version 2 header and body: magic, version, kind, lengths, then the CRC.
fn frame(kind: u32, header: &[u8], body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(PREAMBLE + header.len() + body.len() + 4);
    out.extend_from_slice(MAGIC);
    for v in [VERSION, kind, header.len() as u32, body.len() as u32] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(header);
    out.extend_from_slice(body);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Checks magic and version, and for version 2 the lengths and the CRC, before anything is
/// decoded.
fn unframe(b: &[u8]) -> Result<Framed<'_>, ModelFileError> {
    let trunc = |need: usize| ModelFileError::Truncated {
        need,
        have: b.len(),
    };
    if b.len() < 8 {
        return Err(if b.is_empty() || !MAGIC.starts_with(b) {
            ModelFileError::Magic
        } else {
            trunc(PREAMBLE)
        });
    }
    if &b[..8] != MAGIC {
        return Err(ModelFileError::Magic);
    }
    if b.len() < 16 {
        return Err(trunc(20));
    }
    let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"));
    match word(8) {
        1 => return Ok(Framed::V1),
        VERSION => {}
        got => {
            return Err(ModelFileError::Version {
                expected: VERSION,
                got,
            });
        }
    }
    if b.len() < PREAMBLE + 4 {
        return Err(trunc(PREAMBLE + 4));
    }
    let (kind, hlen, blen) = (word(12), word(16) as usize, word(20) as usize);
    if hlen > MAX_HEADER || blen > 4 * MAX_WEIGHTS + 16 {
        return Err(ModelFileError::Header(format!(
            "implausible lengths: header {hlen}, body {blen}"
        )));
    }
    let body_end = PREAMBLE + hlen + blen;
    if b.len() < body_end + 4 {
        return Err(trunc(body_end + 4));
    }
    let stored = word(body_end);
    let computed = crc32fast::hash(&b[..body_end]);
    if stored != computed {
        return Err(ModelFileError::Checksum { stored, computed });
    }
    if b.len() != body_end + 4 {
        return Err(ModelFileError::Header(format!(
            "{} trailing bytes after the checksum",
            b.len() - body_end - 4
        )));
    }
    Ok(Framed::V2 {
        kind,
        header: &b[PREAMBLE..PREAMBLE + hlen],
        body: &b[PREAMBLE + hlen..body_end],
    })
}

fn kind_of(kind: u32) -> Result<ModelKind, ModelFileError> {
    match kind {
        KIND_LINEAR => Ok(ModelKind::Linear),
        KIND_BOOSTED => Ok(ModelKind::Boosted),
        k => Err(ModelFileError::Header(format!(
            "unknown model kind {k} (0 linear, 1 boosted)"
        ))),
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct BoostedHeader {
    geometry: StoredGeometry,
    pad: [u32; 2],
    pyramid: StoredPyramid,
    nms_overlap: f32,
    meta: BTreeMap<String, String>,
}

/// One boosted model (trees, cascade threshold, window) with the pyramid and NMS options it
/// detects with, and free-form provenance.
#[derive(Clone, Debug)]
pub struct BoostedFile {
    /// The model and its options.
    pub detector: AcfDetector,
    /// Free-form provenance (source, training options, ...).
    pub meta: BTreeMap<String, String>,
}

impl BoostedFile {
    /// Serialises the model (format version 2, kind boosted).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let d = &self.detector;
        let m = &d.model;
        if !(d.nms_overlap.is_finite() && d.nms_overlap > 0.0 && d.nms_overlap <= 1.0) {
            return Err(ModelFileError::Header(format!(
                "NMS overlap {} is not in (0, 1]",
                d.nms_overlap
            )));
        }
        let header = BoostedHeader {
            geometry: StoredGeometry::new(m.geometry(), m.channels()),
            pad: [m.pad()[0] as u32, m.pad()[1] as u32],
            pyramid: StoredPyramid::from(&d.pyramid),
            nms_overlap: d.nms_overlap,
            meta: self.meta.clone(),
        };
        let h = postcard::to_stdvec(&header).map_err(|e| ModelFileError::Header(e.to_string()))?;
        Ok(frame(KIND_BOOSTED, &h, &m.trees_block()))
    }

    /// Parses and validates a boosted model file's bytes; a linear model is refused with
    /// [`ModelFileError::Kind`].
    pub fn from_bytes(b: &[u8]) -> Result<BoostedFile, ModelFileError> {
        match unframe(b)? {
            Framed::V2 {
                kind: KIND_BOOSTED,
                header,
                body,
            } => {
                let h: BoostedHeader = postcard::from_bytes(header)
                    .map_err(|e| ModelFileError::Header(e.to_string()))?;
                let bad = |e: String| ModelFileError::Header(e);
                let pad = [h.pad[0] as usize, h.pad[1] as usize];
                let model = BoostedModel::from_trees_block(
                    h.geometry.geometry(),
                    h.geometry.channels as usize,
                    pad,
                    body,
                )
                .map_err(|e| bad(e.to_string()))?;
                let pyramid = h.pyramid.to_params().map_err(bad)?;
                if pyramid.pad != pad
                    || pyramid.chns.shrink != model.geometry().shrink
                    || pyramid.chns.n_channels() != model.channels()
                {
                    return Err(bad(format!(
                        "the pyramid (pad {:?}, shrink {}, {} channels) does not fit the model \
                         (pad {pad:?}, shrink {}, {} channels)",
                        pyramid.pad,
                        pyramid.chns.shrink,
                        pyramid.chns.n_channels(),
                        model.geometry().shrink,
                        model.channels()
                    )));
                }
                if !(h.nms_overlap.is_finite() && h.nms_overlap > 0.0 && h.nms_overlap <= 1.0) {
                    return Err(bad(format!("NMS overlap {}", h.nms_overlap)));
                }
                Ok(BoostedFile {
                    detector: AcfDetector {
                        model,
                        pyramid,
                        nms_overlap: h.nms_overlap,
                    },
                    meta: h.meta,
                })
            }
            Framed::V2 { kind, .. } => Err(ModelFileError::Kind {
                found: kind_of(kind)?,
                wanted: ModelKind::Boosted,
            }),
            Framed::V1 => Err(ModelFileError::Kind {
                found: ModelKind::Linear,
                wanted: ModelKind::Boosted,
            }),
        }
    }

    /// Reads and validates a boosted model file.
    pub fn read(path: &Path) -> Result<BoostedFile, ModelFileError> {
        Self::from_bytes(&read_file(path)?)
    }

    /// Writes the model atomically.
    pub fn write(&self, path: &Path) -> Result<(), ModelFileError> {
        write_file(path, &self.to_bytes()?)
    }
}

/// A model file of either kind.
#[derive(Clone, Debug)]
pub enum AnyModelFile {
    /// A linear model.
    Linear(ModelFile),
    /// A boosted model.
    Boosted(Box<BoostedFile>),
}

impl AnyModelFile {
    /// Parses and validates a model file of either kind.
    pub fn from_bytes(b: &[u8]) -> Result<AnyModelFile, ModelFileError> {
        match unframe(b)? {
            Framed::V2 {
                kind: KIND_BOOSTED, ..
            } => Ok(AnyModelFile::Boosted(Box::new(BoostedFile::from_bytes(b)?))),
            Framed::V2 { kind, .. } if kind != KIND_LINEAR => {
                Err(kind_of(kind).expect_err("an unknown kind"))
            }
            _ => Ok(AnyModelFile::Linear(ModelFile::from_bytes(b)?)),
        }
    }

    /// Reads and validates a model file of either kind.
    pub fn read(path: &Path) -> Result<AnyModelFile, ModelFileError> {
        Self::from_bytes(&read_file(path)?)
    }

    /// Writes the model atomically.
    pub fn write(&self, path: &Path) -> Result<(), ModelFileError> {
        match self {
            AnyModelFile::Linear(m) => m.write(path),
            AnyModelFile::Boosted(m) => m.write(path),
        }
    }

    /// Its kind.
    pub fn kind(&self) -> ModelKind {
        match self {
            AnyModelFile::Linear(_) => ModelKind::Linear,
            AnyModelFile::Boosted(_) => ModelKind::Boosted,
        }
    }

    /// Its free-form provenance.
    pub fn meta(&self) -> &BTreeMap<String, String> {
        match self {
            AnyModelFile::Linear(m) => &m.meta,
            AnyModelFile::Boosted(m) => &m.meta,
        }
    }

    /// The engine's view of the model.
    pub fn to_model(&self) -> Result<AnyModel, ModelFileError> {
        Ok(match self {
            AnyModelFile::Linear(m) => AnyModel::Linear(m.to_model()?),
            AnyModelFile::Boosted(m) => AnyModel::Boosted(m.detector.clone()),
        })
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, ModelFileError> {
    std::fs::read(path).map_err(|err| ModelFileError::Io {
        path: path.display().to_string(),
        err,
    })
}

fn write_file(path: &Path, b: &[u8]) -> Result<(), ModelFileError> {
    write_atomic(path, b).map_err(|err| ModelFileError::Io {
        path: path.display().to_string(),
        err,
    })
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

    /// A small boosted model: full depth-2 trees over the Caltech window.
    fn boosted_sample() -> BoostedFile {
        use placed_detector::boosted::TreeArrays;
        use placed_detector::params::PyramidParams;
        let g = ModelGeometry::caltech();
        let nf = (g.cells_w() * g.cells_h() * 10) as u32;
        let mut t = TreeArrays {
            nodes: 7,
            tree_depth: 2,
            ..TreeArrays::default()
        };
        for i in 0..5u32 {
            for k in 0..7u32 {
                let internal = k < 3;
                t.fids
                    .push(if internal { (i * 31 + k * 7) % nf } else { 0 });
                t.thrs.push(if internal { 0.1 * k as f32 } else { 0.0 });
                t.child.push(if internal { 2 * k + 2 } else { 0 });
                t.hs.push(if internal { 0.0 } else { k as f32 - 4.0 });
            }
        }
        let pyramid = PyramidParams::for_model(&g);
        BoostedFile {
            detector: AcfDetector {
                model: BoostedModel::new(g, 10, -1.0, pyramid.pad, t).unwrap(),
                pyramid,
                nms_overlap: 0.65,
            },
            meta: [("source".to_string(), "test".to_string())].into(),
        }
    }

    /// The version 1 bytes of a linear model, as that format wrote them.
    fn v1_bytes(m: &ModelFile) -> Vec<u8> {
        let header = Header {
            geometry: StoredGeometry::new(&m.geometry, m.channels),
            lambdas: m.lambdas,
            bias: m.bias,
            n_weights: m.weights.len() as u32,
            cascade: m.cascade.clone(),
            meta: m.meta.clone(),
        };
        let h = postcard::to_stdvec(&header).unwrap();
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&1u32.to_le_bytes());
        out.extend_from_slice(&(h.len() as u32).to_le_bytes());
        out.extend_from_slice(&h);
        m.weights
            .iter()
            .for_each(|w| out.extend_from_slice(&w.to_le_bytes()));
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    #[test]
    fn version_1_files_still_read() {
        let m = sample();
        let b = v1_bytes(&m);
        assert_eq!(ModelFile::from_bytes(&b).unwrap(), m);
        let any = AnyModelFile::from_bytes(&b).unwrap();
        assert_eq!(any.kind(), ModelKind::Linear);
        for len in (0..b.len()).step_by(if cfg!(miri) { 97 } else { 3 }) {
            assert!(ModelFile::from_bytes(&b[..len]).is_err(), "v1 cut at {len}");
        }
    }

    #[test]
    fn boosted_round_trips_and_kinds_are_refused_by_name() {
        let m = boosted_sample();
        let b = m.to_bytes().unwrap();
        let back = BoostedFile::from_bytes(&b).unwrap();
        assert_eq!(back.detector.model.trees(), m.detector.model.trees());
        assert_eq!(back.detector.pyramid, m.detector.pyramid);
        assert_eq!(back.meta, m.meta);
        let any = AnyModelFile::from_bytes(&b).unwrap();
        assert_eq!(any.kind(), ModelKind::Boosted);
        assert_eq!(any.to_model().unwrap().kind(), ModelKind::Boosted);
        let e = ModelFile::from_bytes(&b).unwrap_err();
        assert_eq!(
            e.to_string(),
            "this is a boosted model; linear model needed here"
        );
        let lin = sample().to_bytes().unwrap();
        let e = BoostedFile::from_bytes(&lin).unwrap_err();
        assert!(matches!(
            e,
            ModelFileError::Kind {
                found: ModelKind::Linear,
                ..
            }
        ));
        let (len_step, flip_step) = if cfg!(miri) { (151, 307) } else { (1, 5) };
        for len in (0..b.len()).step_by(len_step) {
            assert!(AnyModelFile::from_bytes(&b[..len]).is_err(), "cut at {len}");
        }
        for i in (0..b.len()).step_by(flip_step) {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(
                AnyModelFile::from_bytes(&c).is_err(),
                "flip at {i} accepted"
            );
        }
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
