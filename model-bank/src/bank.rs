//! The model bank (`.bank`): one immutable file holding a model per map frame of a route, the
//! place index, and the generic model as the fallback.
//!
//! Layout (integers little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `PLCDBANK` |
//! | 4 | format version (`4`) |
//! | 4 | length `M` of the metadata section |
//! | 4 | length `I` of the index section |
//! | 4 | number of models `n` (the place models; the fallback is extra) |
//! | 4 | weights per model `d` |
//! | 4 | CRC-32 of the 28 bytes before it and of the metadata and index sections |
//! | M | metadata, postcard: geometry, channels, lambdas, place definition, fallback's bias and summary |
//! | I | index, postcard: per place model its map frame, lap, time, pose, appearance descriptor, bias, training summary, block CRC |
//! | .. | zero padding to a multiple of 64 |
//! | (n+1) blocks | weight blocks, 64-byte aligned: the fallback first, then the place models in index order |
//!
//! A weight block is exactly the scorer's packed storage ([`PackedModel`], see
//! `placed_detector::score`): the `d` weights as little-endian `f32`s in the packed order
//! `[cell column][channel][cell row]` (`packed[dx * (channels * cells_h) + c * cells_h + dy] =
//! w[c][dy][dx]`), zero padded to a multiple of 64 bytes. Its CRC-32 covers the whole padded
//! block. So loading a model ([`Bank::packed`], or [`Bank::packed_into`] into an existing
//! [`PackedModel`] without allocating) is a checked copy, not a repack.
//!
//! Opening ([`Bank::new`]) checks the magic, the version, every length against the file's size
//! and the header CRC, and decodes the index: O(size of the index). Weight blocks are checked
//! lazily, every time a model is taken ([`Bank::packed`], [`Bank::model`]...), or all at once by
//! [`Bank::verify`]: the block's CRC, then its content (every weight finite, the padding zero),
//! so that even a block whose CRC was forged or written by a faulty writer cannot load as a
//! wrong model silently. Nothing read from the file is trusted before it is bounds-checked.
//!
//! Version history: 1 stored the weights in canonical `[channel][cell row][cell column]`
//! order (never shipped; rejected as unsupported); 2 stores the packed layout; 3 adds each
//! model's training errors to its [`TrainingSummary`]; 4 adds the false positives its mining
//! ended with (older versions are rejected: rebuild, or let `placectl experiment` rewrite its
//! cached banks from their work folders).

use crate::atomic::write_atomic;
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File magic.
pub const MAGIC: &[u8; 8] = b"PLCDBANK";
/// The format version this build reads and writes.
pub const VERSION: u32 = 4;
const PREAMBLE: usize = 32;
const ALIGN: usize = 64;
const MAX_SECTION: usize = 1 << 30;

/// Errors opening, verifying or writing a bank.
#[derive(Debug, thiserror::Error)]
pub enum BankError {
    /// Not a bank file.
    #[error("not a placed bank file (bad magic); is it a single model (`.model`)?")]
    Magic,
    /// Another format version.
    #[error(
        "unsupported bank format version {got} (this build reads version {expected}): rebuild the bank with this placectl"
    )]
    Version {
        /// What this build reads.
        expected: u32,
        /// What the file says.
        got: u32,
    },
    /// Shorter than its sections say.
    #[error("bank truncated: its sections need {need} bytes, the file has {have}")]
    Truncated {
        /// Bytes needed.
        need: u64,
        /// Bytes present.
        have: u64,
    },
    /// The header or index is corrupt.
    #[error(
        "bank header checksum mismatch (stored {stored:08x}, computed {computed:08x}): the header or index is corrupt"
    )]
    HeaderChecksum {
        /// Stored CRC.
        stored: u32,
        /// Computed CRC.
        computed: u32,
    },
    /// A weight block is corrupt.
    #[error(
        "weight block {block} checksum mismatch (stored {stored:08x}, computed {computed:08x}): the bank is corrupt"
    )]
    BlockChecksum {
        /// Block number (0 = the fallback).
        block: usize,
        /// Stored CRC.
        stored: u32,
        /// Computed CRC.
        computed: u32,
    },
    /// A section does not decode or is inconsistent.
    #[error("bank {section} invalid: {why}")]
    Invalid {
        /// Which section.
        section: &'static str,
        /// What is wrong.
        why: String,
    },
    /// No such place model.
    #[error("the bank has {n} place models; {index} is out of range")]
    NoSuchModel {
        /// Requested index.
        index: usize,
        /// Models in the bank.
        n: usize,
    },
    /// The file could not be read or written.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        err: std::io::Error,
    },
}

/// How a model was trained (from hard negative mining).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Mining rounds run.
    pub rounds: u32,
    /// Whether mining converged (false: the round cap was hit).
    pub converged: bool,
    /// Negatives in the final pool.
    pub negatives: u32,
    /// The final model's errors on its own training set, `[positives, negatives]` (positives
    /// scored at or below 0, negatives of the final pool above 0); `None` when not recorded.
    /// Any error means the linear model could not separate its place's training data (the
    /// paper's loss of class separability).
    pub train_errors: Option<[u32; 2]>,
    /// The false positives the final model still finds on its place's frames (the detector's
    /// boxes after NMS scored above 0, overlapping no box to avoid, taken already or not);
    /// `None` when not recorded.
    pub false_positives: Option<u32>,
}

impl TrainingSummary {
    /// The summary a model file's metadata records (`rounds`, `converged`, `negatives`,
    /// `train_errors` as `positives,negatives`, `false_positives`), as `placectl bank build`
    /// writes it; a key missing or unreadable leaves its field at the default (`None` for the
    /// optional ones).
    pub fn from_meta(meta: &std::collections::BTreeMap<String, String>) -> TrainingSummary {
        let get = |k: &str| meta.get(k).and_then(|v| v.parse().ok());
        let train_errors = meta.get("train_errors").and_then(|v| {
            let (p, n) = v.split_once(',')?;
            Some([p.trim().parse().ok()?, n.trim().parse().ok()?])
        });
        TrainingSummary {
            rounds: get("rounds").unwrap_or(0),
            converged: meta.get("converged").is_some_and(|v| v == "true"),
            negatives: get("negatives").unwrap_or(0),
            train_errors,
            false_positives: get("false_positives"),
        }
    }

    /// Whether the model separates its training data with no error (`None`: not recorded).
    pub fn separable(&self) -> Option<bool> {
        self.train_errors.map(|[p, n]| p == 0 && n == 0)
    }

    /// How mining ended, in the paper's terms (`None`: it stopped before the cap, but its
    /// false positives were not recorded).
    pub fn mining_end(&self) -> Option<MiningEnd> {
        match (self.false_positives, self.converged) {
            (Some(0), _) => Some(MiningEnd::Converged),
            (Some(_), true) => Some(MiningEnd::Stalled),
            (_, false) => Some(MiningEnd::HitCap),
            (None, true) => None,
        }
    }
}

/// How hard negative mining ended for one model.
///
/// The paper's loop adds "the highest scoring false positives to the training data, retraining
/// and iterating until convergence (or a maximum of 20 iterations)", and explains its large
/// places' round-cap hits by lost separability: its convergence is a model with no false
/// positive left on its frames. This miner takes every window scored above the margin (-1),
/// not only false positives, and stops when a round finds none it has not already taken. So
/// it can reach its cap with no false positive left (still mining windows inside the margin):
/// the paper's loop would have converged, and so that counts as [`MiningEnd::Converged`]. And
/// it can stop with false positives left, all taken before: a fixed point (the next round
/// would retrain on the same set, get the same model and find the same windows), which a
/// loop that stops only when no false positive is left would repeat up to its cap unless it
/// takes windows again (`--remine-false-positives`): [`MiningEnd::Stalled`]. Not converged,
/// the paper's way, is stalled or at the cap.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MiningEnd {
    /// No false positive left (mining stopped or reached the cap).
    Converged,
    /// Mining stopped (no new hard negative) with false positives left, all taken before.
    Stalled,
    /// Mining reached the round cap with false positives left (or not recorded).
    HitCap,
}

/// A robot pose on the ground plane: metres and radians (yaw counter-clockwise from +x). The
/// one pose type of the project: a route's frames carry it (`placed-dataset` re-exports it) and
/// the bank's index stores it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians.
    pub yaw: f64,
}

impl Pose {
    /// Euclidean distance between the positions (yaw ignored).
    pub fn dist(&self, o: &Pose) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
}

/// One place model's entry in the index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaceEntry {
    /// The map frame the model belongs to.
    pub frame: u32,
    /// Its lap.
    pub lap: u32,
    /// Its time, seconds.
    pub t: f64,
    /// Its pose, when known.
    pub pose: Option<Pose>,
    /// Its appearance descriptor (e.g. GIST), possibly empty.
    pub appearance: Vec<f32>,
    /// The model's bias.
    pub bias: f32,
    /// How it was trained.
    pub summary: TrainingSummary,
    /// CRC-32 of its weight block (set by the writer).
    pub crc: u32,
}

/// Bank-wide metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BankMeta {
    /// Window width, height; object width, height (pixels).
    pub geometry: [f64; 4],
    /// Cell size and window stride (pixels).
    pub shrink_stride: [u32; 2],
    /// Channels per cell.
    pub channels: u32,
    /// Pyramid lambdas (colour, magnitude, histograms).
    pub lambdas: [f32; 3],
    /// The place definition the models were fitted with, e.g. `time-n10`.
    pub place: String,
    /// The fallback (generic) model's bias.
    pub fallback_bias: f32,
    /// How the fallback was trained.
    pub fallback_summary: TrainingSummary,
    /// CRC-32 of the fallback's weight block (set by the writer).
    pub fallback_crc: u32,
}

impl BankMeta {
    /// Metadata for a bank whose fallback is `generic` (its geometry, channels, lambdas, bias,
    /// and the summary its metadata records) and whose models were fitted with `place`.
    pub fn of_generic(generic: &crate::model_file::ModelFile, place: &str) -> BankMeta {
        BankMeta {
            fallback_summary: TrainingSummary::from_meta(&generic.meta),
            ..BankMeta::new(
                &generic.geometry,
                generic.channels as u32,
                generic.lambdas,
                place,
                generic.bias,
            )
        }
    }

    /// Metadata for a bank of models of geometry `g` (the fallback's summary left empty and the
    /// checksum filled in by the writer).
    pub fn new(
        g: &ModelGeometry,
        channels: u32,
        lambdas: [f32; 3],
        place: &str,
        fallback_bias: f32,
    ) -> BankMeta {
        BankMeta {
            geometry: [g.window_w, g.window_h, g.object_w, g.object_h],
            shrink_stride: [g.shrink as u32, g.stride as u32],
            channels,
            lambdas,
            place: place.to_string(),
            fallback_bias,
            fallback_summary: TrainingSummary::default(),
            fallback_crc: 0,
        }
    }

    /// The geometry as the engine's type.
    pub fn model_geometry(&self) -> ModelGeometry {
        let g = self.geometry;
        ModelGeometry {
            window_w: g[0],
            window_h: g[1],
            object_w: g[2],
            object_h: g[3],
            shrink: self.shrink_stride[0] as usize,
            stride: self.shrink_stride[1] as usize,
        }
    }
}

fn padded(n: usize) -> usize {
    n.div_ceil(ALIGN) * ALIGN
}

/// The weight block of one model: its packed weights as little-endian bytes, zero padded.
fn block_bytes(p: &PackedModel) -> Vec<u8> {
    let mut out = Vec::with_capacity(p.padded_bytes());
    for v in p.packed_weights() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.resize(p.padded_bytes(), 0);
    out
}

/// Serialises a bank: `fallback` weights, then `(entry, weights)` per place model, the weights
/// in canonical `[channel][cell row][cell column]` order (they are packed here).
pub fn write_bank_bytes(
    meta: BankMeta,
    fallback: &[f32],
    places: &[(PlaceEntry, Vec<f32>)],
) -> Result<Vec<u8>, BankError> {
    let g = meta.model_geometry();
    g.validate().map_err(|why| BankError::Invalid {
        section: "metadata",
        why,
    })?;
    let (cw, ch, nc) = (g.cells_w(), g.cells_h(), meta.channels as usize);
    let d = cw * ch * nc;
    if fallback.len() != d || d == 0 {
        return Err(BankError::Invalid {
            section: "metadata",
            why: format!("fallback has {} weights for the geometry", fallback.len()),
        });
    }
    let pack = |what: String, w: &[f32], bias: f32| {
        if w.len() != d {
            return Err(BankError::Invalid {
                section: "index",
                why: format!("{what} has {} weights, not {d}", w.len()),
            });
        }
        PackedModel::pack(cw, ch, nc, w, bias).map_err(|e| BankError::Invalid {
            section: "index",
            why: format!("{what}: {e}"),
        })
    };
    let fallback = pack("the fallback".into(), fallback, meta.fallback_bias)?;
    let mut packed = Vec::with_capacity(places.len());
    for (i, (e, w)) in places.iter().enumerate() {
        packed.push((e, pack(format!("place model {i}"), w, e.bias)?));
    }
    write_packed_bank_bytes(meta, &fallback, &packed)
}

/// Serialises a bank from models already packed for the scorer (the fallback, then
/// `(entry, model)` per place model; each entry's bias is the model's).
pub fn write_packed_bank_bytes(
    mut meta: BankMeta,
    fallback: &PackedModel,
    places: &[(&PlaceEntry, PackedModel)],
) -> Result<Vec<u8>, BankError> {
    let g = meta.model_geometry();
    g.validate().map_err(|why| BankError::Invalid {
        section: "metadata",
        why,
    })?;
    let shape = (g.cells_w(), g.cells_h(), meta.channels as usize);
    let shape_of = |p: &PackedModel| (p.cells_w(), p.cells_h(), p.channels());
    if shape_of(fallback) != shape {
        return Err(BankError::Invalid {
            section: "metadata",
            why: format!(
                "the fallback is {:?} cells x channels, the geometry {shape:?}",
                shape_of(fallback)
            ),
        });
    }
    let d = fallback.n_weights();
    let fb = block_bytes(fallback);
    meta.fallback_crc = crc32fast::hash(&fb);
    meta.fallback_bias = fallback.bias();
    let mut entries = Vec::with_capacity(places.len());
    let mut blocks = vec![fb];
    for (i, (e, p)) in places.iter().enumerate() {
        if shape_of(p) != shape {
            return Err(BankError::Invalid {
                section: "index",
                why: format!(
                    "place model {i} is {:?} cells x channels, not {shape:?}",
                    shape_of(p)
                ),
            });
        }
        let b = block_bytes(p);
        let mut e = (*e).clone();
        e.crc = crc32fast::hash(&b);
        e.bias = p.bias();
        entries.push(e);
        blocks.push(b);
    }
    let m = postcard::to_stdvec(&meta).map_err(|e| BankError::Invalid {
        section: "metadata",
        why: e.to_string(),
    })?;
    let idx = postcard::to_stdvec(&entries).map_err(|e| BankError::Invalid {
        section: "index",
        why: e.to_string(),
    })?;
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(m.len() as u32).to_le_bytes());
    out.extend_from_slice(&(idx.len() as u32).to_le_bytes());
    out.extend_from_slice(&(places.len() as u32).to_le_bytes());
    out.extend_from_slice(&(d as u32).to_le_bytes());
    let mut h = crc32fast::Hasher::new();
    h.update(&out);
    h.update(&m);
    h.update(&idx);
    out.extend_from_slice(&h.finalize().to_le_bytes());
    out.extend_from_slice(&m);
    out.extend_from_slice(&idx);
    out.resize(padded(out.len()), 0);
    out.reserve(blocks.len() * padded(d * 4));
    for b in &blocks {
        debug_assert_eq!(b.len(), padded(d * 4));
        out.extend_from_slice(b);
    }
    Ok(out)
}

/// Writes a bank atomically (temporary file, fsync, rename).
pub fn write_bank(
    path: &Path,
    meta: BankMeta,
    fallback: &[f32],
    places: &[(PlaceEntry, Vec<f32>)],
) -> Result<(), BankError> {
    let b = write_bank_bytes(meta, fallback, places)?;
    write_atomic(path, &b).map_err(|err| BankError::Io {
        path: path.display().to_string(),
        err,
    })
}

/// An opened bank over any byte source (a `Vec<u8>` or a memory map).
#[derive(Debug)]
pub struct Bank<D: AsRef<[u8]>> {
    data: D,
    meta: BankMeta,
    entries: Vec<PlaceEntry>,
    d: usize,
    blocks_at: usize,
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

impl<D: AsRef<[u8]>> Bank<D> {
    /// Opens a bank: checks magic, version, every section length against the size, the header
    /// CRC, and decodes metadata and index. Weight blocks are checked when used.
    pub fn new(data: D) -> Result<Bank<D>, BankError> {
        let b = data.as_ref();
        let have = b.len() as u64;
        if b.len() < 8 || &b[..8] != MAGIC {
            return Err(if b.len() < 8 && MAGIC.starts_with(b) && !b.is_empty() {
                BankError::Truncated {
                    need: PREAMBLE as u64,
                    have,
                }
            } else {
                BankError::Magic
            });
        }
        if b.len() < PREAMBLE {
            return Err(BankError::Truncated {
                need: PREAMBLE as u64,
                have,
            });
        }
        let version = u32_at(b, 8);
        if version != VERSION {
            return Err(BankError::Version {
                expected: VERSION,
                got: version,
            });
        }
        let (m, i, n, d) = (
            u32_at(b, 12) as usize,
            u32_at(b, 16) as usize,
            u32_at(b, 20) as usize,
            u32_at(b, 24) as usize,
        );
        if m > MAX_SECTION || i > MAX_SECTION || d == 0 || d > (1 << 24) || n > (1 << 24) {
            return Err(BankError::Invalid {
                section: "header",
                why: format!(
                    "implausible sizes: metadata {m}, index {i}, {n} models of {d} weights"
                ),
            });
        }
        let sections = PREAMBLE + m + i;
        let blocks_at = padded(sections);
        let block = padded(d * 4) as u64;
        let need = blocks_at as u64 + (n as u64 + 1) * block;
        if have < need {
            return Err(BankError::Truncated { need, have });
        }
        if have > need {
            return Err(BankError::Invalid {
                section: "file",
                why: format!("{} bytes after the last weight block", have - need),
            });
        }
        let mut h = crc32fast::Hasher::new();
        h.update(&b[..28]);
        h.update(&b[PREAMBLE..sections]);
        let (stored, computed) = (u32_at(b, 28), h.finalize());
        if stored != computed {
            return Err(BankError::HeaderChecksum { stored, computed });
        }
        if b[sections..blocks_at].iter().any(|&v| v != 0) {
            return Err(BankError::Invalid {
                section: "header",
                why: "the padding before the weight blocks is not zero".into(),
            });
        }
        let meta: BankMeta =
            postcard::from_bytes(&b[PREAMBLE..PREAMBLE + m]).map_err(|e| BankError::Invalid {
                section: "metadata",
                why: e.to_string(),
            })?;
        let entries: Vec<PlaceEntry> =
            postcard::from_bytes(&b[PREAMBLE + m..sections]).map_err(|e| BankError::Invalid {
                section: "index",
                why: e.to_string(),
            })?;
        if entries.len() != n {
            return Err(BankError::Invalid {
                section: "index",
                why: format!("{} entries for {n} models", entries.len()),
            });
        }
        let g = meta.model_geometry();
        g.validate().map_err(|why| BankError::Invalid {
            section: "metadata",
            why,
        })?;
        if g.cells_w() * g.cells_h() * meta.channels as usize != d {
            return Err(BankError::Invalid {
                section: "metadata",
                why: format!("{d} weights per model do not fit the geometry"),
            });
        }
        Ok(Bank {
            data,
            meta,
            entries,
            d,
            blocks_at,
        })
    }

    /// Bank-wide metadata.
    pub fn meta(&self) -> &BankMeta {
        &self.meta
    }

    /// The place index.
    pub fn entries(&self) -> &[PlaceEntry] {
        &self.entries
    }

    /// Weights per model.
    pub fn weights_per_model(&self) -> usize {
        self.d
    }

    /// The model shape `(cells_w, cells_h, channels)` of every block.
    fn shape(&self) -> (usize, usize, usize) {
        let g = self.meta.model_geometry();
        (g.cells_w(), g.cells_h(), self.meta.channels as usize)
    }

    /// Block `k` (0 = the fallback) after its checks: the CRC over the whole padded block and
    /// zero padding. Returns the `d * 4` weight bytes and the bias; the weights themselves are
    /// checked (finite) by the copy into a [`PackedModel`].
    fn checked(&self, k: usize) -> Result<(&[u8], f32), BankError> {
        let size = padded(self.d * 4);
        let at = self.blocks_at + k * size;
        // In bounds: `new` checked that the file holds `blocks_at + (n + 1) * size` bytes.
        let b = &self.data.as_ref()[at..at + size];
        let (stored, bias) = if k == 0 {
            (self.meta.fallback_crc, self.meta.fallback_bias)
        } else {
            (self.entries[k - 1].crc, self.entries[k - 1].bias)
        };
        let computed = crc32fast::hash(b);
        if stored != computed {
            return Err(BankError::BlockChecksum {
                block: k,
                stored,
                computed,
            });
        }
        let (w, pad) = b.split_at(self.d * 4);
        if pad.iter().any(|&v| v != 0) {
            return Err(BankError::Invalid {
                section: "weights",
                why: format!("block {k}'s padding is not zero"),
            });
        }
        Ok((w, bias))
    }

    fn invalid_block(k: usize, e: placed_detector::score::ScoreError) -> BankError {
        BankError::Invalid {
            section: "weights",
            why: format!("block {k}: {e}"),
        }
    }

    fn packed_block(&self, k: usize) -> Result<PackedModel, BankError> {
        let (w, bias) = self.checked(k)?;
        let (cw, ch, nc) = self.shape();
        PackedModel::from_packed_le_bytes(cw, ch, nc, w, bias)
            .map_err(|e| Self::invalid_block(k, e))
    }

    fn packed_block_into(&self, k: usize, dst: &mut PackedModel) -> Result<(), BankError> {
        let (w, bias) = self.checked(k)?;
        let (cw, ch, nc) = self.shape();
        dst.assign_packed_le_bytes(cw, ch, nc, w, bias)
            .map_err(|e| Self::invalid_block(k, e))
    }

    fn check_index(&self, index: usize) -> Result<usize, BankError> {
        if index >= self.entries.len() {
            return Err(BankError::NoSuchModel {
                index,
                n: self.entries.len(),
            });
        }
        Ok(index + 1)
    }

    /// Place model `index`, ready for the scorer: its block checked (CRC, finite weights, zero
    /// padding) and copied as it is, no repacking.
    pub fn packed(&self, index: usize) -> Result<PackedModel, BankError> {
        self.packed_block(self.check_index(index)?)
    }

    /// Place model `index` copied into `dst`, with the same checks as [`Bank::packed`]. Does not
    /// allocate when `dst` already has the bank's shape (any model from this bank, e.g. an LRU
    /// slot being reused); on an error `dst` is left unchanged.
    pub fn packed_into(&self, index: usize, dst: &mut PackedModel) -> Result<(), BankError> {
        self.packed_block_into(self.check_index(index)?, dst)
    }

    /// The fallback (generic) model, ready for the scorer (checked as [`Bank::packed`]).
    pub fn fallback_packed(&self) -> Result<PackedModel, BankError> {
        self.packed_block(0)
    }

    /// The fallback copied into `dst` (as [`Bank::packed_into`]: no allocation when `dst`
    /// has the bank's shape, unchanged on an error).
    pub fn fallback_packed_into(&self, dst: &mut PackedModel) -> Result<(), BankError> {
        self.packed_block_into(0, dst)
    }

    /// The fallback (generic) model's weights (canonical `[channel][cell row][cell column]`
    /// order, a copy) and bias, checked as [`Bank::packed`].
    pub fn fallback(&self) -> Result<(Vec<f32>, f32), BankError> {
        let p = self.fallback_packed()?;
        Ok((p.weights(), p.bias()))
    }

    /// Place model `index`'s weights (canonical order, a copy) and bias, checked as
    /// [`Bank::packed`].
    pub fn model(&self, index: usize) -> Result<(Vec<f32>, f32), BankError> {
        let p = self.packed(index)?;
        Ok((p.weights(), p.bias()))
    }

    /// Checks every weight block: its checksum and its content (finite weights, zero padding).
    pub fn verify(&self) -> Result<(), BankError> {
        let mut scratch = self.fallback_packed()?;
        for k in 1..=self.entries.len() {
            self.packed_block_into(k, &mut scratch)?;
        }
        Ok(())
    }
}

impl Bank<Vec<u8>> {
    /// Reads a bank file into memory and opens it.
    pub fn read(path: &Path) -> Result<Bank<Vec<u8>>, BankError> {
        let b = std::fs::read(path).map_err(|err| BankError::Io {
            path: path.display().to_string(),
            err,
        })?;
        Bank::new(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small geometry whose blocks need padding: 5 x 9 cells x 10 channels = 1,800 bytes.
    fn odd_geometry() -> ModelGeometry {
        ModelGeometry {
            window_w: 20.0,
            window_h: 36.0,
            object_w: 12.0,
            object_h: 30.0,
            shrink: 4,
            stride: 4,
        }
    }

    fn sample(n: usize) -> Vec<u8> {
        let g = odd_geometry();
        let d = g.cells_w() * g.cells_h() * 10;
        let meta = BankMeta {
            geometry: [g.window_w, g.window_h, g.object_w, g.object_h],
            shrink_stride: [4, 4],
            channels: 10,
            lambdas: [0.0, 0.15, 0.15],
            place: "time-n10".into(),
            fallback_bias: -1.0,
            fallback_summary: TrainingSummary {
                rounds: 20,
                converged: false,
                negatives: 5000,
                train_errors: None,
                false_positives: None,
            },
            fallback_crc: 0,
        };
        let fallback: Vec<f32> = (0..d).map(|i| (i as f32 * 0.01).sin()).collect();
        let places: Vec<(PlaceEntry, Vec<f32>)> = (0..n)
            .map(|k| {
                let e = PlaceEntry {
                    frame: k as u32 + 1,
                    lap: 1,
                    t: k as f64 * 0.5,
                    pose: Some(Pose {
                        x: k as f64,
                        y: 0.0,
                        yaw: 0.1,
                    }),
                    appearance: vec![k as f32; 8],
                    bias: k as f32,
                    summary: TrainingSummary {
                        rounds: 3,
                        converged: true,
                        negatives: 100,
                        train_errors: Some([k as u32, 2]),
                        false_positives: Some(k as u32),
                    },
                    crc: 0,
                };
                (e, (0..d).map(|i| ((i + k) as f32 * 0.03).cos()).collect())
            })
            .collect();
        write_bank_bytes(meta, &fallback, &places).unwrap()
    }

    #[test]
    fn mining_ends_the_papers_way() {
        let s = |converged, false_positives| TrainingSummary {
            rounds: 5,
            converged,
            negatives: 10,
            train_errors: Some([0, 3]),
            false_positives,
        };
        assert_eq!(s(false, None).mining_end(), Some(MiningEnd::HitCap));
        assert_eq!(s(false, Some(4)).mining_end(), Some(MiningEnd::HitCap));
        // At the cap with no false positive left (still mining inside the margin): the
        // paper's loop would have stopped.
        assert_eq!(s(false, Some(0)).mining_end(), Some(MiningEnd::Converged));
        assert_eq!(s(true, Some(0)).mining_end(), Some(MiningEnd::Converged));
        assert_eq!(s(true, Some(2)).mining_end(), Some(MiningEnd::Stalled));
        // Converged before the false positives were recorded: unknown, not guessed from the
        // training errors (which also count windows NMS merges into a person's box).
        assert_eq!(s(true, None).mining_end(), None);
    }

    #[test]
    fn summaries_from_model_metadata() {
        let meta = |kv: &[(&str, &str)]| {
            kv.iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect::<std::collections::BTreeMap<_, _>>()
        };
        let s = TrainingSummary::from_meta(&meta(&[
            ("rounds", "7"),
            ("converged", "true"),
            ("negatives", "1200"),
            ("train_errors", "0,3"),
            ("false_positives", "2"),
        ]));
        assert_eq!(
            s,
            TrainingSummary {
                rounds: 7,
                converged: true,
                negatives: 1200,
                train_errors: Some([0, 3]),
                false_positives: Some(2),
            }
        );
        assert_eq!(s.mining_end(), Some(MiningEnd::Stalled));
        assert_eq!(s.separable(), Some(false));
        let old = TrainingSummary::from_meta(&meta(&[("rounds", "2"), ("converged", "false")]));
        assert_eq!(
            (
                old.rounds,
                old.converged,
                old.train_errors,
                old.false_positives
            ),
            (2, false, None, None)
        );
        for bad in ["", "1", "1,x", "-1,0"] {
            let s = TrainingSummary::from_meta(&meta(&[("train_errors", bad)]));
            assert_eq!(s.train_errors, None, "{bad:?}");
        }
        let ok = TrainingSummary::from_meta(&meta(&[("train_errors", "0,0")]));
        assert_eq!(ok.separable(), Some(true));
    }

    #[test]
    fn round_trip_and_alignment() {
        let b = sample(3);
        let bank = Bank::new(b.as_slice()).unwrap();
        assert_eq!(bank.entries().len(), 3);
        assert_eq!(bank.entries()[2].frame, 3);
        let s = &bank.entries()[2].summary;
        assert_eq!(
            (s.rounds, s.train_errors, s.false_positives),
            (3, Some([2, 2]), Some(2))
        );
        assert_eq!(s.separable(), Some(false));
        assert_eq!(bank.meta().fallback_summary.separable(), None);
        bank.verify().unwrap();
        let (w, bias) = bank.model(1).unwrap();
        assert_eq!(bias, 1.0);
        assert_eq!(w[5], ((5 + 1) as f32 * 0.03).cos());
        assert_eq!(bank.fallback().unwrap().1, -1.0);
        assert!(matches!(
            bank.model(3),
            Err(BankError::NoSuchModel { index: 3, n: 3 })
        ));
        assert_eq!(bank.blocks_at % 64, 0);
        assert_eq!(b.len() % 64, 0);
    }

    #[test]
    fn every_truncation_is_an_error_and_flips_are_caught() {
        let b = sample(2);
        // Miri interprets every byte: there, a spread of lengths and flips instead of all.
        let (len_step, flip_step) = if cfg!(miri) { (409, 823) } else { (1, 13) };
        for len in (0..b.len()).step_by(len_step).chain([b.len() - 1]) {
            assert!(Bank::new(&b[..len]).is_err(), "truncated to {len} accepted");
        }
        let bank = Bank::new(b.as_slice()).unwrap();
        let blocks_at = bank.blocks_at;
        // A flip in the preamble, metadata or index fails at open; in a weight block, at verify.
        for i in (0..b.len()).step_by(flip_step) {
            let mut c = b.clone();
            c[i] ^= 0x04;
            match Bank::new(c.as_slice()) {
                Err(_) => assert!(
                    i < blocks_at,
                    "flip at {i} in a weight block failed at open"
                ),
                Ok(bank) => {
                    // The CRC covers the whole padded block, padding included.
                    assert!(i >= blocks_at, "flip at {i} before the blocks opened");
                    assert!(
                        matches!(bank.verify(), Err(BankError::BlockChecksum { .. })),
                        "flip at {i} not caught by verify"
                    );
                }
            }
        }
        let mut v = b.clone();
        v[8] = 7;
        assert!(matches!(
            Bank::new(v.as_slice()),
            Err(BankError::Version { got: 7, .. })
        ));
        assert!(matches!(
            Bank::new(&b"PLCDMODL and more bytes than a preamble"[..]),
            Err(BankError::Magic)
        ));
        let mut long = b.clone();
        long.push(0);
        assert!(Bank::new(long.as_slice()).is_err());
    }

    #[test]
    fn blocks_hold_the_scorers_packed_layout() {
        let b = sample(2);
        let bank = Bank::new(b.as_slice()).unwrap();
        let g = bank.meta().model_geometry();
        let (cw, ch) = (g.cells_w(), g.cells_h());
        for k in 0..2 {
            let (w, bias) = bank.model(k).unwrap();
            let want = PackedModel::pack(cw, ch, 10, &w, bias).unwrap();
            let got = bank.packed(k).unwrap();
            assert_eq!(got, want);
            // The block on disk is the packed storage byte for byte, zero padded.
            let size = padded(bank.weights_per_model() * 4);
            let at = bank.blocks_at + (k + 1) * size;
            let block = &b[at..at + size];
            let mut expect: Vec<u8> = want
                .packed_weights()
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            expect.resize(size, 0);
            assert_eq!(block, expect.as_slice());
        }
        let mut dst = bank.fallback_packed().unwrap();
        assert_eq!(dst.bias(), -1.0);
        bank.packed_into(1, &mut dst).unwrap();
        assert_eq!(dst, bank.packed(1).unwrap());
        bank.fallback_packed_into(&mut dst).unwrap();
        assert_eq!(dst, bank.fallback_packed().unwrap());
        assert!(matches!(
            bank.packed_into(2, &mut dst),
            Err(BankError::NoSuchModel { .. })
        ));
    }

    #[test]
    fn older_versions_are_unsupported() {
        for old in [1u32, 2, 3] {
            let mut b = sample(1);
            b[8..12].copy_from_slice(&old.to_le_bytes());
            let e = Bank::new(b.as_slice()).unwrap_err();
            assert!(
                matches!(e, BankError::Version { got, expected: 4 } if got == old),
                "{e}"
            );
            assert!(
                e.to_string()
                    .contains(&format!("unsupported bank format version {old}")),
                "{e}"
            );
        }
    }

    /// A block corrupted and given a matching CRC (a faulty writer, or a forged file) is still
    /// refused: non-finite weights and non-zero padding are caught by the content checks, and
    /// the destination of `packed_into` is left as it was.
    #[test]
    fn crc_valid_but_corrupt_blocks_are_refused() {
        let b = sample(2);
        let good = Bank::new(b.as_slice()).unwrap();
        let d = good.weights_per_model();
        let size = padded(d * 4);
        let at = good.blocks_at + 2 * size; // place model 1
        let corrupt = |edit: &dyn Fn(&mut [u8])| {
            let mut c = b.clone();
            edit(&mut c[at..at + size]);
            let crc = crc32fast::hash(&c[at..at + size]);
            let mut entries = good.entries.clone();
            entries[1].crc = crc;
            (c, entries)
        };
        let nan = corrupt(&|blk| blk[8..12].copy_from_slice(&f32::NAN.to_le_bytes()));
        let inf = corrupt(&|blk| blk[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes()));
        assert!(size > d * 4, "the sample's blocks have padding");
        {
            let pad = corrupt(&|blk| blk[size - 1] = 1);
            let bank = Bank {
                data: pad.0.as_slice(),
                meta: good.meta.clone(),
                entries: pad.1,
                d,
                blocks_at: good.blocks_at,
            };
            let e = bank.packed(1).unwrap_err();
            assert!(e.to_string().contains("padding"), "{e}");
            assert!(bank.verify().is_err());
        }
        for (c, entries) in [nan, inf] {
            let bank = Bank {
                data: c.as_slice(),
                meta: good.meta.clone(),
                entries,
                d,
                blocks_at: good.blocks_at,
            };
            let e = bank.packed(1).unwrap_err();
            assert!(e.to_string().contains("not finite"), "{e}");
            assert!(bank.verify().is_err());
            assert!(bank.model(1).is_err());
            let mut dst = bank.packed(0).unwrap();
            let before = dst.clone();
            assert!(bank.packed_into(1, &mut dst).is_err());
            assert_eq!(dst, before, "a refused block changed the destination");
        }
    }

    #[test]
    fn writer_rejects_bad_models() {
        let g = ModelGeometry::caltech();
        let meta = BankMeta {
            geometry: [g.window_w, g.window_h, g.object_w, g.object_h],
            shrink_stride: [4, 4],
            channels: 10,
            lambdas: [0.0; 3],
            place: String::new(),
            fallback_bias: 0.0,
            fallback_summary: TrainingSummary::default(),
            fallback_crc: 0,
        };
        assert!(write_bank_bytes(meta.clone(), &[0.0; 3], &[]).is_err());
        let d = g.cells_w() * g.cells_h() * 10;
        let e = PlaceEntry {
            frame: 1,
            lap: 1,
            t: 0.0,
            pose: None,
            appearance: vec![],
            bias: 0.0,
            summary: TrainingSummary::default(),
            crc: 0,
        };
        assert!(
            write_bank_bytes(
                meta.clone(),
                &vec![0.0; d],
                &[(e.clone(), vec![0.0; d - 1])]
            )
            .is_err()
        );
        assert!(write_bank_bytes(meta, &vec![0.0; d], &[(e, vec![f32::NAN; d])]).is_err());
    }
}
