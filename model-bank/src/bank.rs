//! The model bank (`.bank`): one immutable file holding a model per map frame of a route, the
//! place index, and the generic model as the fallback.
//!
//! Layout (integers little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `PLCDBANK` |
//! | 4 | format version (`5`) |
//! | 4 | length `M` of the metadata section |
//! | 4 | length `I` of the index section |
//! | 4 | number of models `n` (the place models; the fallback is extra) |
//! | 4 | bytes per model block `b` (a multiple of 64) |
//! | 4 | CRC-32 of the 28 bytes before it and of the metadata and index sections |
//! | M | metadata, postcard: geometry, channels, lambdas, place definition, fallback's bias and summary, model kind (linear, or boosted with its pad, pyramid and NMS options) |
//! | I | index, postcard: per place model its map frame, lap, time, pose, appearance descriptor, bias, training summary, block CRC |
//! | .. | zero padding to a multiple of 64 |
//! | (n+1) blocks | model blocks of `b` bytes, 64-byte aligned: the fallback first, then the place models in index order |
//!
//! Every model of a bank has the bank's kind. A linear model's block is exactly the scorer's packed storage ([`PackedModel`], see
//! `placed_detector::score`): the `d` weights as little-endian `f32`s in the packed order
//! `[cell column][channel][cell row]` (`packed[dx * (channels * cells_h) + c * cells_h + dy] =
//! w[c][dy][dx]`), zero padded to a multiple of 64 bytes. Its CRC-32 covers the whole padded
//! block. So loading a model ([`Bank::packed`], or [`Bank::packed_into`] into an existing
//! [`PackedModel`] without allocating) is a checked copy, not a repack. A boosted model's block
//! is its trees block (`BoostedModel::trees_block`: tree shape, cascade threshold, then the
//! `fids`, `thrs`, `child` and `hs` arrays) zero padded to `b`, the largest model's size
//! rounded up to 64 bytes; [`Bank::boosted_into`] validates it in place and copies it into an
//! existing model without allocating when that model has room for `(b - 16) / 16` node rows
//! ([`Bank::max_node_rows`]). [`Bank::any_model`] / [`Bank::any_model_into`] serve either kind as
//! the engine's [`AnyModel`].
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
//! ended with; 5 adds the model kind (boosted banks) and stores the block size instead of the
//! weight count. Version 4 banks (linear) still open; older versions are rejected: rebuild, or
//! let `placectl experiment` rewrite its cached banks from their work folders.

use crate::atomic::write_atomic;
use crate::stored::StoredPyramid;
use placed_detector::boosted::{AcfDetector, BoostedModel};
use placed_detector::detect::Model;
use placed_detector::model::{AnyModel, ModelKind};
use placed_detector::params::ModelGeometry;
use placed_detector::score::PackedModel;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File magic.
pub const MAGIC: &[u8; 8] = b"PLCDBANK";
/// The format version this build reads and writes.
pub const VERSION: u32 = 5;
/// The oldest version this build still opens (linear banks without a model kind).
pub const OLDEST_READ: u32 = 4;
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
    /// A model of the other kind than the bank holds was asked for.
    #[error("this bank holds {found} models; a {wanted} model was asked for")]
    Kind {
        /// The bank's kind.
        found: ModelKind,
        /// The kind asked for.
        wanted: ModelKind,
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
    /// The place model against the generic model on mapping frames it did not train on, when
    /// the builder held some out (`bank build --hold-out`); `None`: not measured, the place
    /// model is used.
    pub held_out: Option<HeldOut>,
}

/// A place model measured against the generic model on held-out mapping frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// Frames held out.
    pub frames: u32,
    /// People (ground-truth boxes not marked ignore) on them.
    pub people: u32,
    /// The place model's average precision there.
    pub place_ap: f32,
    /// The generic model's.
    pub generic_ap: f32,
}

impl HeldOut {
    /// Whether the place model is used: it must find people the generic model's way or
    /// better, strictly (no people held out, or a tie: the generic model is kept).
    pub fn place_wins(&self) -> bool {
        self.people > 0 && self.place_ap > self.generic_ap
    }

    /// The metadata value [`TrainingSummary::from_meta`] reads back: `frames,people,place
    /// AP,generic AP`.
    pub fn to_meta(&self) -> String {
        format!(
            "{},{},{},{}",
            self.frames, self.people, self.place_ap, self.generic_ap
        )
    }

    fn from_meta(v: &str) -> Option<HeldOut> {
        let mut it = v.split(',').map(str::trim);
        let h = HeldOut {
            frames: it.next()?.parse().ok()?,
            people: it.next()?.parse().ok()?,
            place_ap: it.next()?.parse().ok()?,
            generic_ap: it.next()?.parse().ok()?,
        };
        (it.next().is_none() && h.place_ap.is_finite() && h.generic_ap.is_finite()).then_some(h)
    }
}

/// Version 4's [`TrainingSummary`] (no held-out measure).
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct TrainingSummaryV4 {
    rounds: u32,
    converged: bool,
    negatives: u32,
    train_errors: Option<[u32; 2]>,
    false_positives: Option<u32>,
}

impl From<TrainingSummaryV4> for TrainingSummary {
    fn from(s: TrainingSummaryV4) -> TrainingSummary {
        TrainingSummary {
            rounds: s.rounds,
            converged: s.converged,
            negatives: s.negatives,
            train_errors: s.train_errors,
            false_positives: s.false_positives,
            held_out: None,
        }
    }
}

/// Version 4's [`PlaceEntry`].
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct PlaceEntryV4 {
    frame: u32,
    lap: u32,
    t: f64,
    pose: Option<Pose>,
    appearance: Vec<f32>,
    bias: f32,
    summary: TrainingSummaryV4,
    crc: u32,
}

impl From<PlaceEntryV4> for PlaceEntry {
    fn from(e: PlaceEntryV4) -> PlaceEntry {
        PlaceEntry {
            frame: e.frame,
            lap: e.lap,
            t: e.t,
            pose: e.pose,
            appearance: e.appearance,
            bias: e.bias,
            summary: e.summary.into(),
            crc: e.crc,
        }
    }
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
            held_out: meta.get("held_out").and_then(|v| HeldOut::from_meta(v)),
        }
    }

    /// Whether the daemon and `placectl detect --bank` use this place model (or the generic
    /// model instead): yes unless a held-out measure says the generic model is at least as good.
    pub fn uses_place_model(&self) -> bool {
        self.held_out.is_none_or(|h| h.place_wins())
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
    /// The kind of every model in the bank.
    pub kind: BankKind,
}

/// The kind of a bank's models, with what a boosted model detects with.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum BankKind {
    /// Linear models (packed weights and a bias per block).
    #[default]
    Linear,
    /// Boosted tree models (a trees block per model) sharing these options.
    Boosted {
        /// Pyramid padding the models were trained with `[top/bottom, left/right]`, pixels.
        pad: [u32; 2],
        /// The pyramid options they detect with.
        pyramid: StoredPyramid,
        /// NMS overlap (intersection over the smaller area).
        nms_overlap: f32,
    },
}

impl BankKind {
    /// The engine's name for the kind.
    pub fn model_kind(&self) -> ModelKind {
        match self {
            BankKind::Linear => ModelKind::Linear,
            BankKind::Boosted { .. } => ModelKind::Boosted,
        }
    }
}

/// Version 4's metadata: [`BankMeta`] without the kind (linear).
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct BankMetaV4 {
    geometry: [f64; 4],
    shrink_stride: [u32; 2],
    channels: u32,
    lambdas: [f32; 3],
    place: String,
    fallback_bias: f32,
    fallback_summary: TrainingSummaryV4,
    fallback_crc: u32,
}

impl From<BankMetaV4> for BankMeta {
    fn from(m: BankMetaV4) -> BankMeta {
        BankMeta {
            geometry: m.geometry,
            shrink_stride: m.shrink_stride,
            channels: m.channels,
            lambdas: m.lambdas,
            place: m.place,
            fallback_bias: m.fallback_bias,
            fallback_summary: m.fallback_summary.into(),
            fallback_crc: m.fallback_crc,
            kind: BankKind::Linear,
        }
    }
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
            kind: BankKind::Linear,
        }
    }

    /// Metadata for a bank of boosted models like `generic` (its geometry, channels, pad,
    /// pyramid and NMS options) fitted with `place`.
    pub fn of_boosted(generic: &AcfDetector, place: &str) -> BankMeta {
        let m = &generic.model;
        let pad = m.pad();
        BankMeta {
            kind: BankKind::Boosted {
                pad: [pad[0] as u32, pad[1] as u32],
                pyramid: StoredPyramid::from(&generic.pyramid),
                nms_overlap: generic.nms_overlap,
            },
            ..BankMeta::new(
                m.geometry(),
                m.channels() as u32,
                generic.pyramid.lambdas.unwrap_or_default(),
                place,
                0.0,
            )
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
    if meta.kind != BankKind::Linear {
        return Err(BankError::Kind {
            found: meta.kind.model_kind(),
            wanted: ModelKind::Linear,
        });
    }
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
    assemble(meta, &entries, &blocks)
}

/// Serialises a bank of boosted models: `meta` from [`BankMeta::of_boosted`], the fallback,
/// then `(entry, model)` per place model. Every model must have the metadata's geometry,
/// channels and pad; blocks are padded to the largest.
pub fn write_boosted_bank_bytes(
    mut meta: BankMeta,
    fallback: &BoostedModel,
    places: &[(&PlaceEntry, &BoostedModel)],
) -> Result<Vec<u8>, BankError> {
    let g = meta.model_geometry();
    g.validate().map_err(|why| BankError::Invalid {
        section: "metadata",
        why,
    })?;
    let BankKind::Boosted { pad, .. } = meta.kind else {
        return Err(BankError::Kind {
            found: meta.kind.model_kind(),
            wanted: ModelKind::Boosted,
        });
    };
    let pad = [pad[0] as usize, pad[1] as usize];
    let fits = |what: String, m: &BoostedModel| {
        if *m.geometry() != g || m.channels() != meta.channels as usize || m.pad() != pad {
            return Err(BankError::Invalid {
                section: "index",
                why: format!("{what} has another geometry, channel count or pad than the bank"),
            });
        }
        Ok(m.trees_block())
    };
    let mut blocks = vec![fits("the fallback".into(), fallback)?];
    for (i, (_, m)) in places.iter().enumerate() {
        blocks.push(fits(format!("place model {i}"), m)?);
    }
    let size = padded(blocks.iter().map(Vec::len).max().unwrap_or(0));
    for b in &mut blocks {
        b.resize(size, 0);
    }
    meta.fallback_crc = crc32fast::hash(&blocks[0]);
    meta.fallback_bias = 0.0;
    let entries: Vec<PlaceEntry> = places
        .iter()
        .zip(&blocks[1..])
        .map(|((e, _), b)| PlaceEntry {
            crc: crc32fast::hash(b),
            bias: 0.0,
            ..(*e).clone()
        })
        .collect();
    assemble(meta, &entries, &blocks)
}

/// The file from its metadata, index and equally sized blocks.
fn assemble(
    meta: BankMeta,
    entries: &[PlaceEntry],
    blocks: &[Vec<u8>],
) -> Result<Vec<u8>, BankError> {
    let size = blocks[0].len();
    debug_assert!(size.is_multiple_of(ALIGN) && blocks.iter().all(|b| b.len() == size));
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
    out.extend_from_slice(&(entries.len() as u32).to_le_bytes());
    out.extend_from_slice(&(size as u32).to_le_bytes());
    let mut h = crc32fast::Hasher::new();
    h.update(&out);
    h.update(&m);
    h.update(&idx);
    out.extend_from_slice(&h.finalize().to_le_bytes());
    out.extend_from_slice(&m);
    out.extend_from_slice(&idx);
    out.resize(padded(out.len()), 0);
    out.reserve(blocks.len() * size);
    for b in blocks {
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
    /// Weights per linear model (0 in a boosted bank).
    d: usize,
    /// Bytes per block.
    block: usize,
    blocks_at: usize,
    /// A boosted bank's pyramid options, checked at open.
    boosted: Option<(placed_detector::params::PyramidParams, [usize; 2], f32)>,
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

impl<D: AsRef<[u8]>> Bank<D> {
    /// Opens a bank: checks magic, version, every section length against the size, the header
    /// CRC, and decodes metadata and index. Model blocks are checked when used.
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
        if !(OLDEST_READ..=VERSION).contains(&version) {
            return Err(BankError::Version {
                expected: VERSION,
                got: version,
            });
        }
        let (m, i, n, sixth) = (
            u32_at(b, 12) as usize,
            u32_at(b, 16) as usize,
            u32_at(b, 20) as usize,
            u32_at(b, 24) as usize,
        );
        // Version 4 stores the weights per model; the block is those weights padded.
        let block = if version == 4 {
            padded(sixth.saturating_mul(4))
        } else {
            sixth
        };
        if m > MAX_SECTION
            || i > MAX_SECTION
            || block == 0
            || block > (1 << 28)
            || !block.is_multiple_of(ALIGN)
            || n > (1 << 24)
        {
            return Err(BankError::Invalid {
                section: "header",
                why: format!(
                    "implausible sizes: metadata {m}, index {i}, {n} models of {block} bytes"
                ),
            });
        }
        let sections = PREAMBLE + m + i;
        let blocks_at = padded(sections);
        let need = blocks_at as u64 + (n as u64 + 1) * block as u64;
        if have < need {
            return Err(BankError::Truncated { need, have });
        }
        if have > need {
            return Err(BankError::Invalid {
                section: "file",
                why: format!("{} bytes after the last model block", have - need),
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
                why: "the padding before the model blocks is not zero".into(),
            });
        }
        let meta_bytes = &b[PREAMBLE..PREAMBLE + m];
        let invalid_meta = |e: postcard::Error| BankError::Invalid {
            section: "metadata",
            why: e.to_string(),
        };
        let meta: BankMeta = if version == 4 {
            postcard::from_bytes::<BankMetaV4>(meta_bytes)
                .map_err(invalid_meta)?
                .into()
        } else {
            postcard::from_bytes(meta_bytes).map_err(invalid_meta)?
        };
        let index_bytes = &b[PREAMBLE + m..sections];
        let invalid_index = |e: postcard::Error| BankError::Invalid {
            section: "index",
            why: e.to_string(),
        };
        let entries: Vec<PlaceEntry> = if version == 4 {
            postcard::from_bytes::<Vec<PlaceEntryV4>>(index_bytes)
                .map_err(invalid_index)?
                .into_iter()
                .map(PlaceEntry::from)
                .collect()
        } else {
            postcard::from_bytes(index_bytes).map_err(invalid_index)?
        };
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
        let cells = g.cells_w() * g.cells_h() * meta.channels as usize;
        let invalid = |why: String| BankError::Invalid {
            section: "metadata",
            why,
        };
        let (d, boosted) = match &meta.kind {
            BankKind::Linear => {
                if padded(cells * 4) != block || meta.channels == 0 {
                    return Err(invalid(format!(
                        "blocks of {block} bytes do not fit the geometry's {cells} weights"
                    )));
                }
                (cells, None)
            }
            BankKind::Boosted {
                pad,
                pyramid,
                nms_overlap,
            } => {
                let p = pyramid.to_params().map_err(invalid)?;
                let pad = [pad[0] as usize, pad[1] as usize];
                if p.pad != pad
                    || p.chns.shrink != g.shrink
                    || p.chns.n_channels() != meta.channels as usize
                {
                    return Err(invalid(
                        "the pyramid options do not fit the models' pad, shrink or channels".into(),
                    ));
                }
                if !(nms_overlap.is_finite() && *nms_overlap > 0.0 && *nms_overlap <= 1.0) {
                    return Err(invalid(format!("NMS overlap {nms_overlap}")));
                }
                if block < 32 {
                    return Err(invalid(format!("boosted blocks of {block} bytes")));
                }
                (0, Some((p, pad, *nms_overlap)))
            }
        };
        Ok(Bank {
            data,
            meta,
            entries,
            d,
            block,
            blocks_at,
            boosted,
        })
    }

    /// Bank-wide metadata.
    pub fn meta(&self) -> &BankMeta {
        &self.meta
    }

    /// The kind of every model in the bank.
    pub fn kind(&self) -> ModelKind {
        self.meta.kind.model_kind()
    }

    /// The place index.
    pub fn entries(&self) -> &[PlaceEntry] {
        &self.entries
    }

    /// Weights per linear model (0 in a boosted bank).
    pub fn weights_per_model(&self) -> usize {
        self.d
    }

    /// Bytes per model block.
    pub fn block_bytes(&self) -> usize {
        self.block
    }

    /// The most node rows a boosted model of this bank can hold (what a model reserves with
    /// `BoostedModel::reserve_nodes` so that loading any of them allocates nothing); 0 in a
    /// linear bank.
    pub fn max_node_rows(&self) -> usize {
        if self.boosted.is_some() {
            (self.block - 16) / 16
        } else {
            0
        }
    }

    /// In a boosted bank, the block (0 = the fallback) whose model has the most node rows, read
    /// from the blocks' headers without their checks (a hint for sizing buffers; loading the
    /// block checks it); 0 in a linear bank.
    pub fn largest_block(&self) -> usize {
        if self.boosted.is_none() {
            return 0;
        }
        let b = self.data.as_ref();
        (0..=self.entries.len())
            .max_by_key(|&k| {
                let at = self.blocks_at + k * self.block;
                (u32_at(b, at) as u64) * (u32_at(b, at + 4) as u64)
            })
            .unwrap_or(0)
    }

    /// The model shape `(cells_w, cells_h, channels)` of every block.
    fn shape(&self) -> (usize, usize, usize) {
        let g = self.meta.model_geometry();
        (g.cells_w(), g.cells_h(), self.meta.channels as usize)
    }

    fn need(&self, wanted: ModelKind) -> Result<(), BankError> {
        if self.kind() != wanted {
            return Err(BankError::Kind {
                found: self.kind(),
                wanted,
            });
        }
        Ok(())
    }

    /// Block `k` (0 = the fallback) after its CRC check (over the whole padded block).
    fn checked_block(&self, k: usize) -> Result<&[u8], BankError> {
        let at = self.blocks_at + k * self.block;
        // In bounds: `new` checked that the file holds `blocks_at + (n + 1) * block` bytes.
        let b = &self.data.as_ref()[at..at + self.block];
        let stored = if k == 0 {
            self.meta.fallback_crc
        } else {
            self.entries[k - 1].crc
        };
        let computed = crc32fast::hash(b);
        if stored != computed {
            return Err(BankError::BlockChecksum {
                block: k,
                stored,
                computed,
            });
        }
        Ok(b)
    }

    /// Linear block `k` after its checks: the CRC and zero padding. Returns the `d * 4`
    /// weight bytes and the bias; the weights themselves are checked (finite) by the copy
    /// into a [`PackedModel`].
    fn checked(&self, k: usize) -> Result<(&[u8], f32), BankError> {
        self.need(ModelKind::Linear)?;
        let b = self.checked_block(k)?;
        let bias = if k == 0 {
            self.meta.fallback_bias
        } else {
            self.entries[k - 1].bias
        };
        let (w, pad) = b.split_at(self.d * 4);
        if pad.iter().any(|&v| v != 0) {
            return Err(BankError::Invalid {
                section: "weights",
                why: format!("block {k}'s padding is not zero"),
            });
        }
        Ok((w, bias))
    }

    fn invalid_block(k: usize, e: impl std::fmt::Display) -> BankError {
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

    fn boosted_block(&self, k: usize) -> Result<AcfDetector, BankError> {
        self.need(ModelKind::Boosted)?;
        let (p, pad, nms_overlap) = self.boosted.as_ref().expect("a boosted bank");
        let b = self.checked_block(k)?;
        let g = self.meta.model_geometry();
        let mut model = BoostedModel::from_trees_block(g, self.meta.channels as usize, *pad, b)
            .map_err(|e| Self::invalid_block(k, e))?;
        model.reserve_nodes(self.max_node_rows());
        Ok(AcfDetector {
            model,
            pyramid: p.clone(),
            nms_overlap: *nms_overlap,
        })
    }

    fn boosted_block_into(&self, k: usize, dst: &mut BoostedModel) -> Result<(), BankError> {
        self.need(ModelKind::Boosted)?;
        let (_, pad, _) = self.boosted.as_ref().expect("a boosted bank");
        let (cw, ch, nc) = self.shape();
        let g = dst.geometry();
        if (g.cells_w(), g.cells_h(), dst.channels()) != (cw, ch, nc) || dst.pad() != *pad {
            return Err(BankError::Invalid {
                section: "weights",
                why: "the destination model has another window, channel count or pad".into(),
            });
        }
        let b = self.checked_block(k)?;
        dst.assign_trees_block(b)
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

    /// Place model `index` of a linear bank, ready for the scorer: its block checked (CRC,
    /// finite weights, zero padding) and copied as it is, no repacking.
    pub fn packed(&self, index: usize) -> Result<PackedModel, BankError> {
        self.packed_block(self.check_index(index)?)
    }

    /// Place model `index` copied into `dst`, with the same checks as [`Bank::packed`]. Does not
    /// allocate when `dst` already has the bank's shape (any model from this bank, e.g. an LRU
    /// slot being reused); on an error `dst` is left unchanged.
    pub fn packed_into(&self, index: usize, dst: &mut PackedModel) -> Result<(), BankError> {
        self.packed_block_into(self.check_index(index)?, dst)
    }

    /// The fallback (generic) model of a linear bank, ready for the scorer (checked as
    /// [`Bank::packed`]).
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

    /// Place model `index` of a boosted bank with the bank's pyramid and NMS options (its
    /// block checked: CRC, every tree validated, zero padding), with room reserved for any
    /// model of the bank ([`Bank::max_node_rows`]).
    pub fn boosted(&self, index: usize) -> Result<AcfDetector, BankError> {
        self.boosted_block(self.check_index(index)?)
    }

    /// The fallback of a boosted bank (as [`Bank::boosted`]).
    pub fn fallback_boosted(&self) -> Result<AcfDetector, BankError> {
        self.boosted_block(0)
    }

    /// Place model `index` of a boosted bank copied into `dst` (a model of this bank's window,
    /// channels and pad): checked as [`Bank::boosted`], no allocation when `dst` has room for
    /// [`Bank::max_node_rows`], `dst` unchanged on an error.
    pub fn boosted_into(&self, index: usize, dst: &mut BoostedModel) -> Result<(), BankError> {
        self.boosted_block_into(self.check_index(index)?, dst)
    }

    /// Block `block` (0 = the fallback, `i + 1` = place model `i`) as the engine's model,
    /// whatever the bank's kind.
    pub fn any_model(&self, block: usize) -> Result<AnyModel, BankError> {
        if block > self.entries.len() {
            return Err(BankError::NoSuchModel {
                index: block.wrapping_sub(1),
                n: self.entries.len(),
            });
        }
        Ok(match self.kind() {
            ModelKind::Linear => AnyModel::Linear(Model {
                geometry: self.meta.model_geometry(),
                lambdas: self.meta.lambdas,
                packed: self.packed_block(block)?,
                cascade: None,
            }),
            ModelKind::Boosted => AnyModel::Boosted(self.boosted_block(block)?),
        })
    }

    /// Block `block` (as [`Bank::any_model`]) copied into `dst`, a model taken from this bank
    /// before (e.g. an LRU slot): no allocation, `dst` unchanged on an error.
    pub fn any_model_into(&self, block: usize, dst: &mut AnyModel) -> Result<(), BankError> {
        if block > self.entries.len() {
            return Err(BankError::NoSuchModel {
                index: block.wrapping_sub(1),
                n: self.entries.len(),
            });
        }
        match dst {
            AnyModel::Linear(m) => self.packed_block_into(block, &mut m.packed),
            AnyModel::Boosted(d) => self.boosted_block_into(block, &mut d.model),
        }
    }

    /// Checks every model block: its checksum and its content (finite weights and zero
    /// padding; or valid trees).
    pub fn verify(&self) -> Result<(), BankError> {
        let mut scratch = self.any_model(0)?;
        for k in 1..=self.entries.len() {
            self.any_model_into(k, &mut scratch)?;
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
                held_out: None,
            },
            fallback_crc: 0,
            kind: BankKind::Linear,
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
                        held_out: None,
                    },
                    crc: 0,
                };
                (e, (0..d).map(|i| ((i + k) as f32 * 0.03).cos()).collect())
            })
            .collect();
        write_bank_bytes(meta, &fallback, &places).unwrap()
    }

    #[test]
    fn a_held_out_measure_decides_which_model_a_place_uses() {
        let meta = |v: &str| [("held_out".to_string(), v.to_string())].into();
        let s = TrainingSummary::from_meta(&meta("6,14,0.8,0.7"));
        assert_eq!(
            s.held_out,
            Some(HeldOut {
                frames: 6,
                people: 14,
                place_ap: 0.8,
                generic_ap: 0.7
            })
        );
        assert!(s.uses_place_model());
        assert_eq!(
            TrainingSummary::from_meta(&meta(&s.held_out.unwrap().to_meta())),
            s
        );
        // A tie, a loss, or no people held out: the generic model.
        for v in ["6,14,0.7,0.7", "6,14,0.6,0.7", "6,0,0,0"] {
            assert!(
                !TrainingSummary::from_meta(&meta(v)).uses_place_model(),
                "{v}"
            );
        }
        // Not measured (or unreadable): the place model, as before selection existed.
        for v in ["", "6,14,0.8", "6,14,x,0.7", "6,14,NaN,0.1", "1,2,3,4,5"] {
            let s = TrainingSummary::from_meta(&meta(v));
            assert_eq!(s.held_out, None, "{v}");
            assert!(s.uses_place_model());
        }
    }

    #[test]
    fn mining_ends_the_papers_way() {
        let s = |converged, false_positives| TrainingSummary {
            rounds: 5,
            converged,
            negatives: 10,
            train_errors: Some([0, 3]),
            false_positives,
            held_out: None,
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
                held_out: None,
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

    fn v4_summary(s: &TrainingSummary) -> TrainingSummaryV4 {
        TrainingSummaryV4 {
            rounds: s.rounds,
            converged: s.converged,
            negatives: s.negatives,
            train_errors: s.train_errors,
            false_positives: s.false_positives,
        }
    }

    /// `sample(n)` as version 4 wrote it: the metadata without the kind, the weight count
    /// in the preamble.
    fn v4_bytes(n: usize) -> Vec<u8> {
        let b = sample(n);
        let bank = Bank::new(b.as_slice()).unwrap();
        let m = bank.meta().clone();
        let v4 = BankMetaV4 {
            geometry: m.geometry,
            shrink_stride: m.shrink_stride,
            channels: m.channels,
            lambdas: m.lambdas,
            place: m.place.clone(),
            fallback_bias: m.fallback_bias,
            fallback_summary: v4_summary(&m.fallback_summary),
            fallback_crc: m.fallback_crc,
        };
        let mb = postcard::to_stdvec(&v4).unwrap();
        let entries: Vec<PlaceEntryV4> = bank
            .entries()
            .iter()
            .map(|e| PlaceEntryV4 {
                frame: e.frame,
                lap: e.lap,
                t: e.t,
                pose: e.pose,
                appearance: e.appearance.clone(),
                bias: e.bias,
                summary: v4_summary(&e.summary),
                crc: e.crc,
            })
            .collect();
        let idx = postcard::to_stdvec(&entries).unwrap();
        let mut out = MAGIC.to_vec();
        for v in [4, mb.len(), idx.len(), n, bank.weights_per_model()] {
            out.extend_from_slice(&(v as u32).to_le_bytes());
        }
        let mut h = crc32fast::Hasher::new();
        h.update(&out);
        h.update(&mb);
        h.update(&idx);
        out.extend_from_slice(&h.finalize().to_le_bytes());
        out.extend_from_slice(&mb);
        out.extend_from_slice(&idx);
        out.resize(padded(out.len()), 0);
        out.extend_from_slice(&b[bank.blocks_at..]);
        out
    }

    #[test]
    fn version_4_banks_still_open_as_linear() {
        let v5 = sample(3);
        let new = Bank::new(v5.as_slice()).unwrap();
        let b = v4_bytes(3);
        let old = Bank::new(b.as_slice()).unwrap();
        assert_eq!(old.kind(), ModelKind::Linear);
        assert_eq!(old.meta(), new.meta());
        assert_eq!(old.entries(), new.entries());
        for i in 0..3 {
            assert_eq!(old.packed(i).unwrap(), new.packed(i).unwrap());
        }
        old.verify().unwrap();
        assert!(matches!(
            old.boosted(0),
            Err(BankError::Kind {
                found: ModelKind::Linear,
                wanted: ModelKind::Boosted
            })
        ));
    }

    /// A boosted bank over `odd_geometry`: `n` place models of different tree counts.
    fn boosted_sample(n: usize) -> (Vec<u8>, Vec<BoostedModel>) {
        use placed_detector::boosted::TreeArrays;
        use placed_detector::params::PyramidParams;
        let g = odd_geometry();
        let nf = (g.cells_w() * g.cells_h() * 10) as u32;
        let model = |trees: u32, salt: u32| {
            let mut t = TreeArrays {
                nodes: 7,
                tree_depth: 2,
                ..TreeArrays::default()
            };
            for i in 0..trees {
                for k in 0..7u32 {
                    let internal = k < 3;
                    t.fids.push(if internal {
                        (i * 13 + k * 5 + salt) % nf
                    } else {
                        0
                    });
                    t.thrs.push(if internal {
                        0.01 * (k + salt) as f32
                    } else {
                        0.0
                    });
                    t.child.push(if internal { 2 * k + 2 } else { 0 });
                    t.hs.push(if internal {
                        0.0
                    } else {
                        (k + salt) as f32 * 0.1 - 0.5
                    });
                }
            }
            BoostedModel::new(g.clone(), 10, -1.0, [4, 4], t).unwrap()
        };
        let mut pyramid = PyramidParams::for_model(&g);
        pyramid.pad = [4, 4];
        let fallback = AcfDetector {
            model: model(6, 0),
            pyramid,
            nms_overlap: 0.65,
        };
        let places: Vec<BoostedModel> = (0..n)
            .map(|k| model(6 + 3 * k as u32, k as u32 + 1))
            .collect();
        let entries: Vec<PlaceEntry> = (0..n)
            .map(|k| PlaceEntry {
                frame: 10 + k as u32,
                lap: 1,
                t: k as f64,
                pose: None,
                appearance: vec![],
                bias: 0.0,
                summary: TrainingSummary::default(),
                crc: 0,
            })
            .collect();
        let pairs: Vec<(&PlaceEntry, &BoostedModel)> = entries.iter().zip(&places).collect();
        let meta = BankMeta::of_boosted(&fallback, "time-n5");
        let b = write_boosted_bank_bytes(meta, &fallback.model, &pairs).unwrap();
        let mut all = vec![fallback.model];
        all.extend(places);
        (b, all)
    }

    #[test]
    fn boosted_banks_round_trip_and_refuse_linear_reads() {
        let (b, models) = boosted_sample(3);
        let bank = Bank::new(b.as_slice()).unwrap();
        assert_eq!(bank.kind(), ModelKind::Boosted);
        assert_eq!(bank.block_bytes() % 64, 0);
        assert!(bank.max_node_rows() >= models.iter().map(|m| m.n_nodes()).max().unwrap());
        bank.verify().unwrap();
        let fb = bank.fallback_boosted().unwrap();
        assert_eq!(fb.model.trees(), models[0].trees());
        assert_eq!(fb.pyramid.pad, [4, 4]);
        let mut slot = bank.any_model(0).unwrap();
        for i in 0..3 {
            assert_eq!(
                bank.boosted(i).unwrap().model.trees(),
                models[i + 1].trees()
            );
            bank.any_model_into(i + 1, &mut slot).unwrap();
            let AnyModel::Boosted(d) = &slot else {
                panic!("boosted")
            };
            assert_eq!(d.model.trees(), models[i + 1].trees());
        }
        assert!(matches!(
            bank.packed(0),
            Err(BankError::Kind {
                found: ModelKind::Boosted,
                ..
            })
        ));
        assert!(matches!(
            bank.any_model(4),
            Err(BankError::NoSuchModel { .. })
        ));
        // A flipped byte in a block is caught by its CRC; a forged CRC by the tree checks.
        let at = bank.blocks_at + 2 * bank.block_bytes() + 20;
        let mut c = b.clone();
        c[at] ^= 0x40;
        let damaged = Bank::new(c.as_slice()).unwrap();
        assert!(matches!(
            damaged.boosted(1),
            Err(BankError::BlockChecksum { block: 2, .. })
        ));
        assert!(damaged.verify().is_err());
        let before = slot.clone();
        assert!(damaged.any_model_into(2, &mut slot).is_err());
        let (AnyModel::Boosted(x), AnyModel::Boosted(y)) = (&slot, &before) else {
            panic!("boosted")
        };
        assert_eq!(x.model.trees(), y.model.trees(), "unchanged on an error");
        for len in (0..b.len()).step_by(if cfg!(miri) { 211 } else { 13 }) {
            assert!(Bank::new(&b[..len]).is_err(), "cut at {len}");
        }
    }

    #[test]
    fn older_versions_are_unsupported() {
        for old in [1u32, 2, 3] {
            let mut b = sample(1);
            b[8..12].copy_from_slice(&old.to_le_bytes());
            let e = Bank::new(b.as_slice()).unwrap_err();
            assert!(
                matches!(e, BankError::Version { got, expected: VERSION } if got == old),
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
                block: good.block,
                blocks_at: good.blocks_at,
                boosted: None,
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
                block: good.block,
                blocks_at: good.blocks_at,
                boosted: None,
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
            kind: BankKind::Linear,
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
