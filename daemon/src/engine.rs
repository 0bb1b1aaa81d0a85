//! The hot path, without transport: a frame (header + pixels) and the pending localisation
//! events in, one [`Detections`] out, written in place (into shared memory by the caller).
//!
//! Every buffer is sized in [`Engine::open`] / [`Engine::warm_up`] for the configured largest
//! frame; afterwards [`Engine::process_frame`], [`Engine::on_localisation`] and
//! [`Engine::prefetch_one`] allocate nothing (a counting-allocator test checks it).
//!
//! The model is chosen per frame, between frames, by this single thread: a frame is scored by
//! exactly one model, whole, and its result names that model. Localisation events queue until
//! a frame captured at or after the event's time arrives; they are then applied in order, so a
//! frame is scored with the place the robot was at when it was captured.

use crate::config::Config;
use crate::localise::PoseIndex;
use crate::lru::ModelLru;
use hdrhistogram::Histogram;
use placed_client::{
    Counters, Detections, FrameHeader, Localisation, MAX_BOXES, NO_ID, PixelFormat, Stats,
    WIRE_VERSION, flags, loc_state, status,
};
use placed_detector::CpuLevel;
use placed_detector::detect::DetectorConfig;
use placed_detector::image::RgbView;
use placed_detector::model::{AnyDetector, AnyModel};
use placed_detector::nms::Detection;
use placed_model_bank::{Bank, BankError};
use std::collections::{HashMap, VecDeque};
use std::time::Instant;

/// Extra flag: the place's model failed its checks (corrupt block); the fallback was used.
pub const FLAG_MODEL_ERROR: u32 = 64;

/// Why the daemon cannot start.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The bank could not be opened or is invalid.
    #[error("bank {path}: {err}")]
    Bank {
        /// The file.
        path: String,
        /// What is wrong.
        err: String,
    },
    /// The configuration does not fit the bank or this CPU.
    #[error("{0}")]
    Config(String),
}

/// What a localisation event resolved to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Target {
    block: u32,
    flags: u32,
    loc_seq: u64,
}

const NO_EVENT_YET: Target = Target {
    block: 0,
    flags: flags::FALLBACK | flags::NO_EVENT,
    loc_seq: NO_ID,
};

/// The hot path's state.
/// The bank's bytes: mapped (default) or copied into memory (`[bank] load = "copy"`).
#[derive(Debug)]
pub enum BankBytes {
    /// A read-only shared mapping of the file.
    Mapped(memmap2::Mmap),
    /// A private copy.
    Copied(Vec<u8>),
}

impl AsRef<[u8]> for BankBytes {
    fn as_ref(&self) -> &[u8] {
        match self {
            BankBytes::Mapped(m) => m,
            BankBytes::Copied(v) => v,
        }
    }
}

/// The hot path: one frame in, its boxes out. Holds the bank, the fallback model, the LRU of
/// packed place models, the detector's buffers and the counters; allocates nothing per frame
/// after warm-up.
pub struct Engine {
    bank: Bank<BankBytes>,
    fallback: AnyModel,
    /// Bytes one model takes in the LRU (for the stats).
    model_bytes: u64,
    /// A boosted bank's block with the most trees (warm-up sizes the layouts for it).
    largest_block: u32,
    lru: ModelLru,
    bad: Vec<bool>,
    /// Per block: its place chose the generic model (held-out measure in the bank).
    generic_chosen: Vec<bool>,
    detector: AnyDetector,
    dcfg: DetectorConfig,
    dets: Vec<Detection>,
    rgb: Vec<u8>,
    by_frame: HashMap<u64, u32>,
    frame_of_block: Vec<u64>,
    poses: PoseIndex,
    queue: VecDeque<Localisation>,
    queue_cap: usize,
    newest_event_ns: Option<u64>,
    target: Target,
    current_block: Option<u32>,
    current_slot: Option<usize>,
    last_sequence: Option<u64>,
    prefetch_ahead: usize,
    max_w: u32,
    max_h: u32,
    counters: Counters,
    rejected_by_cause: [u64; 5],
    daemon_ns: Histogram<u64>,
    e2e_ns: Histogram<u64>,
    started: Instant,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("places", &self.bank.entries().len())
            .field("lru", &self.lru.capacity())
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

/// Loads bank block `block` (0 = fallback) into `model`: a checked copy of the block as stored
/// (the bank holds the scorer's layout for linear models, validated trees for boosted ones),
/// no allocation.
fn load_block(bank: &Bank<BankBytes>, block: u32, model: &mut AnyModel) -> Result<(), BankError> {
    bank.any_model_into(block as usize, model)
}

fn histogram() -> Histogram<u64> {
    // 1 ns .. 1 hour at 3 significant digits: recording never allocates.
    Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid histogram bounds")
}

impl Engine {
    /// Opens the bank (mapped read-only, validated), builds the indexes and sizes the LRU.
    pub fn open(cfg: &Config) -> Result<Engine, EngineError> {
        let path = cfg.bank.path.display().to_string();
        let bank_err = |err: String| EngineError::Bank {
            path: path.clone(),
            err,
        };
        let bytes = match cfg.bank.load {
            crate::config::BankLoad::Map => {
                let file =
                    std::fs::File::open(&cfg.bank.path).map_err(|e| bank_err(e.to_string()))?;
                // SAFETY: banks are immutable once written and replaced by rename, never in
                // place: a replaced bank's old inode stays valid under this mapping. (A file
                // truncated in place by another program would fault; `load = "copy"` is immune.)
                // Every offset read from it is bounds-checked by `Bank::new`.
                let map =
                    unsafe { memmap2::Mmap::map(&file) }.map_err(|e| bank_err(e.to_string()))?;
                BankBytes::Mapped(map)
            }
            crate::config::BankLoad::Copy => BankBytes::Copied(
                std::fs::read(&cfg.bank.path).map_err(|e| bank_err(e.to_string()))?,
            ),
        };
        let bank = Bank::new(bytes).map_err(|e| bank_err(e.to_string()))?;
        if cfg.bank.verify_on_start {
            bank.verify().map_err(|e| bank_err(e.to_string()))?;
        }
        // The fallback is also every LRU slot's template: a linear model of the bank's shape,
        // or a boosted one with room for the bank's largest model.
        let fallback = bank
            .any_model(0)
            .map_err(|e| bank_err(format!("fallback: {e}")))?;
        let model_bytes = match &fallback {
            AnyModel::Linear(m) => m.packed.bytes(),
            AnyModel::Boosted(_) => bank.block_bytes(),
        }
        .max(1) as u64;
        let by_bytes = (cfg.models.lru_bytes / model_bytes).max(1) as usize;
        let n_places = bank.entries().len();
        let cap = cfg.models.lru_models.min(by_bytes).min(n_places.max(1));
        let lru = ModelLru::new(cap, &fallback);
        let largest_block = bank.largest_block() as u32;
        let mut by_frame = HashMap::with_capacity(n_places);
        let mut frame_of_block = vec![NO_ID; n_places + 1];
        for (i, e) in bank.entries().iter().enumerate() {
            by_frame.insert(e.frame as u64, i as u32 + 1);
            frame_of_block[i + 1] = e.frame as u64;
        }
        let poses = PoseIndex::new(
            bank.entries()
                .iter()
                .enumerate()
                .filter_map(|(i, e)| e.pose.map(|p| (p.x, p.y, i as u32 + 1))),
            cfg.localisation.max_pose_distance_m,
        );
        let cpu = if cfg.detector.cpu == "auto" {
            CpuLevel::detect()
        } else {
            let l = CpuLevel::parse(&cfg.detector.cpu).ok_or_else(|| {
                EngineError::Config(format!("detector.cpu {:?}", cfg.detector.cpu))
            })?;
            if !l.is_supported() {
                return Err(EngineError::Config(format!("this CPU cannot run {l}")));
            }
            l
        };
        let dcfg = DetectorConfig {
            threshold: cfg.detector.threshold,
            nms_overlap: cfg.detector.nms_overlap,
            min_height: cfg.detector.min_height,
            max_candidates: cfg.detector.max_candidates,
            cpu,
            cascade: false,
            quant_margin: cfg.detector.quant_margin,
        };
        let (mw, mh) = (cfg.detector.max_width, cfg.detector.max_height);
        Ok(Engine {
            bad: vec![false; n_places + 1],
            generic_chosen: std::iter::once(false)
                .chain(bank.entries().iter().map(|e| !e.summary.uses_place_model()))
                .collect(),
            bank,
            fallback,
            model_bytes,
            largest_block,
            lru,
            detector: AnyDetector::new(),
            dcfg,
            dets: Vec::new(),
            rgb: vec![0; mw as usize * mh as usize * 3],
            by_frame,
            frame_of_block,
            poses,
            queue: VecDeque::with_capacity(cfg.localisation.queue),
            queue_cap: cfg.localisation.queue,
            newest_event_ns: None,
            target: NO_EVENT_YET,
            current_block: None,
            current_slot: None,
            last_sequence: None,
            prefetch_ahead: cfg.models.prefetch_ahead.min(cap.saturating_sub(1)),
            max_w: mw,
            max_h: mh,
            counters: Counters::default(),
            rejected_by_cause: [0; 5],
            daemon_ns: histogram(),
            e2e_ns: histogram(),
            started: Instant::now(),
        })
    }

    /// Sizes every buffer for the largest frame by scoring a grey frame of that size, so the
    /// first real frame allocates nothing either.
    pub fn warm_up(&mut self) -> Result<(), EngineError> {
        self.detector
            .warm_up(
                self.max_w as usize,
                self.max_h as usize,
                &self.fallback,
                &self.dcfg,
                &mut self.dets,
            )
            .map_err(|e| EngineError::Config(format!("warm-up at the largest frame size: {e}")))?;
        if self.largest_block != 0 {
            // Boosted: the per-level tables grow to the largest model's trees once, here, so
            // that no later swap allocates.
            let largest = self
                .bank
                .any_model(self.largest_block as usize)
                .map_err(|e| EngineError::Config(format!("warm-up with the largest model: {e}")))?;
            self.detector
                .warm_up(
                    self.max_w as usize,
                    self.max_h as usize,
                    &largest,
                    &self.dcfg,
                    &mut self.dets,
                )
                .map_err(|e| {
                    EngineError::Config(format!("warm-up at the largest frame size: {e}"))
                })?;
        }
        Ok(())
    }

    /// Place models in the bank.
    pub fn places(&self) -> usize {
        self.bank.entries().len()
    }

    /// Slots in the LRU.
    pub fn lru_capacity(&self) -> usize {
        self.lru.capacity()
    }

    /// Whether bank block `block` is loaded in the LRU.
    pub fn lru_holds(&self, block: u32) -> bool {
        self.lru.peek(block).is_some()
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The map frame id of bank block `block` (`NO_ID` for the fallback).
    pub fn frame_of_block(&self, block: u32) -> u64 {
        self.frame_of_block
            .get(block as usize)
            .copied()
            .unwrap_or(NO_ID)
    }

    /// Takes one localisation event: malformed and out-of-order events are counted and
    /// ignored; the rest wait for the first frame captured at or after their time.
    pub fn on_localisation(&mut self, ev: &Localisation) {
        self.counters.loc_events += 1;
        if ev.version != WIRE_VERSION
            || !matches!(ev.state, loc_state::OK | loc_state::LOST)
            || (ev.state == loc_state::OK && ev.map_frame == NO_ID && ev.has_pose != 1)
        {
            self.counters.loc_rejected += 1;
            return;
        }
        if self.newest_event_ns.is_some_and(|t| ev.timestamp_ns < t) {
            self.counters.loc_out_of_order += 1;
            return;
        }
        self.newest_event_ns = Some(ev.timestamp_ns);
        if self.queue.len() == self.queue_cap
            && let Some(old) = self.queue.pop_front()
        {
            self.apply(&old);
        }
        self.queue.push_back(*ev);
    }

    /// The bank block of the event's place (`None`: unknown). A place whose bank entry chose
    /// the generic model resolves to block 0.
    fn resolve(&self, ev: &Localisation) -> Option<u32> {
        let block = if ev.map_frame != NO_ID {
            self.by_frame.get(&ev.map_frame).copied()
        } else {
            self.poses.nearest(ev.x, ev.y).map(|(b, _)| b)
        }?;
        Some(if self.generic_chosen[block as usize] {
            0
        } else {
            block
        })
    }

    fn apply(&mut self, ev: &Localisation) {
        self.target = if ev.state == loc_state::LOST {
            self.counters.loc_lost += 1;
            Target {
                block: 0,
                flags: flags::FALLBACK | flags::LOST,
                loc_seq: ev.sequence,
            }
        } else {
            match self.resolve(ev) {
                Some(0) => Target {
                    block: 0,
                    flags: flags::FALLBACK | flags::GENERIC_CHOSEN,
                    loc_seq: ev.sequence,
                },
                Some(block) => Target {
                    block,
                    flags: 0,
                    loc_seq: ev.sequence,
                },
                None => {
                    self.counters.loc_unknown += 1;
                    Target {
                        block: 0,
                        flags: flags::FALLBACK | flags::UNKNOWN_PLACE,
                        loc_seq: ev.sequence,
                    }
                }
            }
        };
    }

    /// Makes the target's model current: `(slot or None for the fallback, flags)`.
    fn select(&mut self) -> (Option<usize>, u32) {
        let t = self.target;
        let mut fl = t.flags;
        let mut slot = None;
        if t.block != 0 && !self.bad[t.block as usize] {
            if let Some(s) = self.lru.get(t.block) {
                self.counters.model_hits += 1;
                slot = Some(s);
            } else {
                self.counters.model_misses += 1;
                fl |= flags::MISS;
                let bank = &self.bank;
                match self
                    .lru
                    .insert_with(t.block, None, |m| load_block(bank, t.block, m))
                {
                    Ok(s) => slot = Some(s),
                    Err(e) => {
                        self.counters.model_errors += 1;
                        self.bad[t.block as usize] = true;
                        tracing::error!(
                            block = t.block,
                            "place model unusable, using the fallback: {e}"
                        );
                    }
                }
            }
        }
        if t.block != 0 && slot.is_none() {
            fl |= flags::FALLBACK | FLAG_MODEL_ERROR;
        }
        let block = if slot.is_some() { t.block } else { 0 };
        if self.current_block != Some(block) {
            if self.current_block.is_some() {
                self.counters.model_swaps += 1;
            }
            self.current_block = Some(block);
        }
        self.current_slot = slot;
        (slot, fl)
    }

    /// Scores one frame into `out` (every field written). `pixels` is the frame's payload;
    /// `received_ns` when it was taken from shared memory. Never fails: a malformed frame or
    /// an unusable model yields a result with a status saying so.
    pub fn process_frame(
        &mut self,
        hdr: &FrameHeader,
        pixels: &[u8],
        received_ns: u64,
        out: &mut Detections,
    ) {
        self.counters.frames_in += 1;
        out.version = WIRE_VERSION;
        out.frame_sequence = hdr.sequence;
        out.frame_timestamp_ns = hdr.timestamp_ns;
        out.frame_id = hdr.frame_id;
        out.received_ns = received_ns;
        out.n_boxes = 0;
        out.frames_dropped = self.counters.frames_dropped;
        let fmt = match hdr.validate(pixels.len(), self.max_w, self.max_h) {
            Ok(f) => f,
            Err(e) => {
                self.counters.frames_rejected += 1;
                let cause = match e {
                    placed_client::FrameError::Version(_) => 0,
                    placed_client::FrameError::PixelFormat(_) => 1,
                    placed_client::FrameError::Size { .. } => 2,
                    placed_client::FrameError::Stride { .. } => 3,
                    placed_client::FrameError::Truncated { .. } => 4,
                };
                // Logged the first time per cause, then once per 1,000 (a hostile or broken
                // driver must not flood the log); the counter counts them all.
                let n = self.rejected_by_cause[cause];
                self.rejected_by_cause[cause] += 1;
                if n.is_multiple_of(1000) {
                    tracing::warn!(sequence = hdr.sequence, times = n + 1, "frame refused: {e}");
                }
                out.status = status::REJECTED;
                out.model_frame = NO_ID;
                out.model_index = 0;
                out.localisation_sequence = self.target.loc_seq;
                out.flags = 0;
                return;
            }
        };
        while self
            .queue
            .front()
            .is_some_and(|e| e.timestamp_ns <= hdr.timestamp_ns)
        {
            if let Some(ev) = self.queue.pop_front() {
                self.apply(&ev);
            }
        }
        let t0 = Instant::now();
        let (slot, mut fl) = self.select();
        let lookup = t0.elapsed();
        let model = match slot {
            Some(s) => self.lru.model(s),
            None => &self.fallback,
        };
        if slot.is_none() {
            self.counters.fallback_frames += 1;
        }
        let (w, h, stride) = (hdr.width as usize, hdr.height as usize, hdr.stride as usize);
        let view = match fmt {
            PixelFormat::Rgb8 => RgbView::new(pixels, w, h, stride),
            PixelFormat::Bgr8 => {
                let dst = &mut self.rgb[..w * h * 3];
                for y in 0..h {
                    let src = &pixels[y * stride..y * stride + w * 3];
                    for (d, s) in dst[y * w * 3..(y + 1) * w * 3]
                        .chunks_exact_mut(3)
                        .zip(src.chunks_exact(3))
                    {
                        d[0] = s[2];
                        d[1] = s[1];
                        d[2] = s[0];
                    }
                }
                RgbView::new(&self.rgb[..w * h * 3], w, h, w * 3)
            }
        };
        let block = if slot.is_some() { self.target.block } else { 0 };
        out.model_index = block;
        out.model_frame = self.frame_of_block(block);
        out.localisation_sequence = self.target.loc_seq;
        out.lookup_ns = lookup.as_nanos().min(u32::MAX as u128) as u32;
        let res = view.map_err(|e| e.to_string()).and_then(|v| {
            self.detector
                .detect(&v, model, &self.dcfg, &mut self.dets)
                .map_err(|e| e.to_string())
        });
        match res {
            Ok(t) => {
                out.status = status::OK;
                out.pyramid_ns = t.pyramid.as_nanos().min(u32::MAX as u128) as u32;
                out.score_ns = t.score.as_nanos().min(u32::MAX as u128) as u32;
                out.nms_ns = t.nms.as_nanos().min(u32::MAX as u128) as u32;
                let n = self.dets.len().min(MAX_BOXES);
                if self.dets.len() > MAX_BOXES {
                    fl |= flags::TRUNCATED;
                }
                for (b, d) in out.boxes.iter_mut().zip(&self.dets[..n]) {
                    b.x = d.x;
                    b.y = d.y;
                    b.w = d.w;
                    b.h = d.h;
                    b.score = d.score;
                }
                out.n_boxes = n as u32;
            }
            Err(e) => {
                tracing::error!(sequence = hdr.sequence, "scoring failed: {e}");
                out.status = status::ERROR;
            }
        }
        out.flags = fl;
        self.counters.frames_out += 1;
    }

    /// Records a published result's latencies.
    pub fn record_published(&mut self, frame_ts_ns: u64, received_ns: u64, published_ns: u64) {
        self.daemon_ns
            .saturating_record(published_ns.saturating_sub(received_ns).max(1));
        self.e2e_ns
            .saturating_record(published_ns.saturating_sub(frame_ts_ns).max(1));
    }

    /// Notes the sequence number of every frame taken from shared memory (scored or not):
    /// a gap means frames lost before the daemon (the driver's queue overflowed), counted as
    /// dropped. A smaller number means the driver restarted: a new stream, no gap.
    pub fn note_sequence(&mut self, sequence: u64) {
        if let Some(last) = self.last_sequence
            && sequence > last
        {
            self.counters.frames_dropped += sequence - last - 1;
        }
        self.last_sequence = Some(sequence);
    }

    /// Counts a frame skipped unscored because a newer one was waiting.
    pub fn count_skipped(&mut self) {
        self.counters.frames_in += 1;
        self.counters.frames_dropped += 1;
    }

    /// Loads one model the robot is about to need (the newest queued event's place, then the
    /// places after the current one along the map's sequence). Returns false when there was
    /// nothing to load. Call it when idle; each call does at most one load.
    pub fn prefetch_one(&mut self) -> bool {
        let n = self.places() as u32;
        if n == 0 {
            return false;
        }
        let mut want = [0u32; 1];
        if let Some(b) = self.queue.back().and_then(|e| {
            if e.state == loc_state::OK {
                self.resolve(e)
            } else {
                None
            }
        }) {
            want[0] = b;
            if self.try_prefetch(b) {
                return true;
            }
        }
        let base = if self.target.block != 0 {
            self.target.block
        } else if want[0] != 0 {
            want[0]
        } else {
            return false;
        };
        for k in 0..=self.prefetch_ahead as u32 {
            let b = (base - 1 + k) % n + 1;
            if self.try_prefetch(b) {
                return true;
            }
        }
        false
    }

    fn try_prefetch(&mut self, b: u32) -> bool {
        if b == 0
            || self.bad[b as usize]
            || self.generic_chosen[b as usize]
            || self.lru.peek(b).is_some()
        {
            return false;
        }
        let bank = &self.bank;
        match self
            .lru
            .insert_with(b, self.current_slot, |m| load_block(bank, b, m))
        {
            Ok(_) => self.counters.model_prefetches += 1,
            Err(e) => {
                self.counters.model_errors += 1;
                self.bad[b as usize] = true;
                tracing::error!(block = b, "place model unusable: {e}");
            }
        }
        true
    }

    /// Fills a [`Stats`] message.
    pub fn fill_stats(&self, s: &mut Stats, sequence: u64) {
        let c = &self.counters;
        s.version = WIRE_VERSION;
        s.sequence = sequence;
        s.timestamp_ns = placed_client::monotonic_ns();
        s.uptime_ns = self.started.elapsed().as_nanos() as u64;
        s.counters = *c;
        let q = |h: &Histogram<u64>, p: f64| {
            if h.is_empty() {
                0
            } else {
                h.value_at_quantile(p)
            }
        };
        s.daemon_p50_ns = q(&self.daemon_ns, 0.5);
        s.daemon_p99_ns = q(&self.daemon_ns, 0.99);
        s.daemon_max_ns = self.daemon_ns.max();
        s.e2e_p50_ns = q(&self.e2e_ns, 0.5);
        s.e2e_p99_ns = q(&self.e2e_ns, 0.99);
        s.e2e_max_ns = self.e2e_ns.max();
        s.lru_models = self.lru.len() as u32;
        s.lru_bytes = self.lru.len() as u64 * self.model_bytes;
    }
}
