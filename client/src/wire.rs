//! The payloads: plain `#[repr(C)]` data, the same bytes in Rust, C (`include/placed.h`) and
//! Python (`python/placed_client.py`). Every struct starts with a `version` field; readers check
//! it (and every count and size) before trusting the rest, since a peer may be buggy or hostile.

use iceoryx2::prelude::*;

/// Version of every payload below. Bumped on any layout change.
pub const WIRE_VERSION: u32 = 1;
/// "No id": the value of an id field that carries none (e.g. no map frame, no source frame).
pub const NO_ID: u64 = u64::MAX;
/// Most boxes one [`Detections`] carries; the strongest are kept when a frame has more.
pub const MAX_BOXES: usize = 128;

/// Pixel formats a frame may carry.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    /// 8-bit R, G, B interleaved.
    Rgb8 = 1,
    /// 8-bit B, G, R interleaved (OpenCV's order).
    Bgr8 = 2,
}

impl PixelFormat {
    /// The format with wire code `code`, if known.
    pub fn from_code(code: u32) -> Option<PixelFormat> {
        match code {
            1 => Some(PixelFormat::Rgb8),
            2 => Some(PixelFormat::Bgr8),
            _ => None,
        }
    }

    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        3
    }
}

/// The user header of a frame sample; the pixels are the sample's `[u8]` payload, written by
/// the camera driver straight into shared memory.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("placed::FrameHeader")]
pub struct FrameHeader {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// A [`PixelFormat`] code.
    pub pixel_format: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row to the next (at least `width * 3`).
    pub stride: u32,
    /// Zero.
    pub reserved: u32,
    /// The driver's frame counter, +1 per frame: gaps are frames lost before the daemon.
    pub sequence: u64,
    /// Capture time, CLOCK_MONOTONIC nanoseconds.
    pub timestamp_ns: u64,
    /// The frame's number in its recording (file name), or [`NO_ID`].
    pub frame_id: u64,
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Wrong `version`.
    #[error("frame header version {0}, expected {WIRE_VERSION}")]
    Version(u32),
    /// Unknown pixel format code.
    #[error("unknown pixel format code {0}")]
    PixelFormat(u32),
    /// Zero or too large dimensions.
    #[error("frame size {width}x{height} outside 1x1..{max_width}x{max_height}")]
    Size {
        /// Width in the header.
        width: u32,
        /// Height in the header.
        height: u32,
        /// Largest width accepted.
        max_width: u32,
        /// Largest height accepted.
        max_height: u32,
    },
    /// Stride shorter than a row.
    #[error("stride {stride} shorter than a row of {row} bytes")]
    Stride {
        /// Stride in the header.
        stride: u32,
        /// Bytes of one row of pixels.
        row: u64,
    },
    /// Payload shorter than the header says.
    #[error("payload of {got} bytes, the header needs {need}")]
    Truncated {
        /// Bytes the header implies.
        need: u64,
        /// Bytes received.
        got: usize,
    },
}

impl FrameHeader {
    /// A header for a tightly packed frame (`stride = width * 3`).
    pub fn new(format: PixelFormat, width: u32, height: u32, sequence: u64) -> FrameHeader {
        FrameHeader {
            version: WIRE_VERSION,
            pixel_format: format as u32,
            width,
            height,
            stride: width * format.bytes_per_pixel() as u32,
            reserved: 0,
            sequence,
            timestamp_ns: crate::monotonic_ns(),
            frame_id: NO_ID,
        }
    }

    /// Bytes of pixels the header implies: `stride * (height - 1) + width * 3`.
    pub fn payload_len(&self) -> u64 {
        if self.height == 0 {
            return 0;
        }
        (self.stride as u64)
            .saturating_mul(self.height as u64 - 1)
            .saturating_add(self.width as u64 * 3)
    }

    /// Checks the header against a payload of `payload_len` bytes and the largest frame the
    /// reader accepts.
    pub fn validate(
        &self,
        payload_len: usize,
        max_width: u32,
        max_height: u32,
    ) -> Result<PixelFormat, FrameError> {
        if self.version != WIRE_VERSION {
            return Err(FrameError::Version(self.version));
        }
        let fmt = PixelFormat::from_code(self.pixel_format)
            .ok_or(FrameError::PixelFormat(self.pixel_format))?;
        if self.width == 0 || self.height == 0 || self.width > max_width || self.height > max_height
        {
            return Err(FrameError::Size {
                width: self.width,
                height: self.height,
                max_width,
                max_height,
            });
        }
        let row = self.width as u64 * fmt.bytes_per_pixel() as u64;
        if (self.stride as u64) < row {
            return Err(FrameError::Stride {
                stride: self.stride,
                row,
            });
        }
        let need = self.payload_len();
        if (payload_len as u64) < need {
            return Err(FrameError::Truncated {
                need,
                got: payload_len,
            });
        }
        Ok(fmt)
    }
}

/// Localisation states.
pub mod loc_state {
    /// The localiser knows where the robot is.
    pub const OK: u32 = 0;
    /// The localiser is lost: the daemon uses the generic (fallback) model.
    pub const LOST: u32 = 1;
}

/// A localisation event: where the robot is, as a map frame id and/or a pose.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("placed::Localisation")]
pub struct Localisation {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`loc_state::OK`] or [`loc_state::LOST`].
    pub state: u32,
    /// The localiser's counter, +1 per event.
    pub sequence: u64,
    /// When the robot was there, CLOCK_MONOTONIC nanoseconds. Events apply to frames captured
    /// at or after this time; an event older than one already applied is out of order.
    pub timestamp_ns: u64,
    /// The map frame the robot is at (the bank's frame id), or [`NO_ID`] to localise by pose.
    pub map_frame: u64,
    /// Pose x, metres (when `has_pose` is 1).
    pub x: f64,
    /// Pose y, metres.
    pub y: f64,
    /// Heading, radians.
    pub yaw: f64,
    /// 1 when `x`, `y`, `yaw` hold a pose.
    pub has_pose: u32,
    /// The localiser's confidence in [0, 1] (informational).
    pub confidence: f32,
}

impl Localisation {
    /// An event naming a map frame.
    pub fn at_frame(map_frame: u64, sequence: u64, timestamp_ns: u64) -> Localisation {
        Localisation {
            version: WIRE_VERSION,
            state: loc_state::OK,
            sequence,
            timestamp_ns,
            map_frame,
            confidence: 1.0,
            ..Default::default()
        }
    }

    /// An event giving a pose.
    pub fn at_pose(x: f64, y: f64, yaw: f64, sequence: u64, timestamp_ns: u64) -> Localisation {
        Localisation {
            version: WIRE_VERSION,
            state: loc_state::OK,
            sequence,
            timestamp_ns,
            map_frame: NO_ID,
            x,
            y,
            yaw,
            has_pose: 1,
            confidence: 1.0,
        }
    }

    /// A "lost" event.
    pub fn lost(sequence: u64, timestamp_ns: u64) -> Localisation {
        Localisation {
            version: WIRE_VERSION,
            state: loc_state::LOST,
            sequence,
            timestamp_ns,
            map_frame: NO_ID,
            ..Default::default()
        }
    }
}

/// One box in image coordinates (pixels).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("placed::DetBox")]
pub struct DetBox {
    /// Left.
    pub x: f32,
    /// Top.
    pub y: f32,
    /// Width.
    pub w: f32,
    /// Height.
    pub h: f32,
    /// Detector score (higher is more confident).
    pub score: f32,
}

/// Result status of one frame.
pub mod status {
    /// Scored.
    pub const OK: u32 = 0;
    /// The frame was malformed (bad header, size or format) and was not scored.
    pub const REJECTED: u32 = 1;
    /// Scoring failed (the model could not be used); no boxes.
    pub const ERROR: u32 = 2;
}

/// Flags of one result.
pub mod flags {
    /// Scored with the generic (fallback) model.
    pub const FALLBACK: u32 = 1;
    /// ... because the localiser said it was lost.
    pub const LOST: u32 = 2;
    /// ... because the place was unknown to the bank.
    pub const UNKNOWN_PLACE: u32 = 4;
    /// ... because no localisation event has arrived yet.
    pub const NO_EVENT: u32 = 8;
    /// The model was not in the LRU and was loaded on the hot path (a miss).
    pub const MISS: u32 = 16;
    /// More boxes than [`MAX_BOXES`](super::MAX_BOXES): only the strongest were kept.
    pub const TRUNCATED: u32 = 32;
    /// ... because the bank chose the generic model for this place: its own model did no
    /// better on held-out mapping frames (`bank build --hold-out`).
    pub const GENERIC_CHOSEN: u32 = 128;
}

/// The boxes of one frame and how they were made.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("placed::Detections")]
pub struct Detections {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// A [`status`] code.
    pub status: u32,
    /// The frame's `sequence`.
    pub frame_sequence: u64,
    /// The frame's capture `timestamp_ns`.
    pub frame_timestamp_ns: u64,
    /// The frame's `frame_id`.
    pub frame_id: u64,
    /// Sequence of the localisation event that chose the model, or [`NO_ID`].
    pub localisation_sequence: u64,
    /// Map frame id of the model used, or [`NO_ID`] for the fallback model.
    pub model_frame: u64,
    /// Block index of the model in the bank (0 is the fallback).
    pub model_index: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// When the daemon took the frame from shared memory, CLOCK_MONOTONIC ns.
    pub received_ns: u64,
    /// When the daemon published this result, CLOCK_MONOTONIC ns.
    pub published_ns: u64,
    /// Model lookup and swap, ns.
    pub lookup_ns: u32,
    /// Channels and pyramid, ns.
    pub pyramid_ns: u32,
    /// Sliding-window scoring, ns.
    pub score_ns: u32,
    /// Non-maximum suppression, ns.
    pub nms_ns: u32,
    /// Frames the daemon has dropped as stale so far (total).
    pub frames_dropped: u64,
    /// Boxes used in `boxes`.
    pub n_boxes: u32,
    /// Zero.
    pub reserved: u32,
    /// Boxes by decreasing score; `n_boxes` are valid.
    pub boxes: [DetBox; MAX_BOXES],
}

impl Default for Detections {
    /// All fields zero (what a publisher's loan starts as before it is filled).
    fn default() -> Detections {
        Detections {
            version: 0,
            status: 0,
            frame_sequence: 0,
            frame_timestamp_ns: 0,
            frame_id: 0,
            localisation_sequence: 0,
            model_frame: 0,
            model_index: 0,
            flags: 0,
            received_ns: 0,
            published_ns: 0,
            lookup_ns: 0,
            pyramid_ns: 0,
            score_ns: 0,
            nms_ns: 0,
            frames_dropped: 0,
            n_boxes: 0,
            reserved: 0,
            boxes: [DetBox::default(); MAX_BOXES],
        }
    }
}

impl Detections {
    /// The valid boxes (`n_boxes` clamped to [`MAX_BOXES`]).
    pub fn boxes(&self) -> &[DetBox] {
        &self.boxes[..(self.n_boxes as usize).min(MAX_BOXES)]
    }

    /// True when scored with the fallback model.
    pub fn is_fallback(&self) -> bool {
        self.flags & flags::FALLBACK != 0
    }
}

/// The daemon's event counters since it started: what it took in, published, dropped and
/// refused, the localisation events and the model lookups. Each only ever grows while the
/// daemon runs, so the counters of an interval are the difference of two messages
/// ([`Counters::checked_sub`]). Carried in [`Stats::counters`]; the daemon keeps its own
/// running copy in this form.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("placed::Counters")]
pub struct Counters {
    /// Frames taken from shared memory (scored, rejected or dropped).
    pub frames_in: u64,
    /// Results published.
    pub frames_out: u64,
    /// Frames skipped because a newer one was waiting, plus sequence gaps (lost before us).
    pub frames_dropped: u64,
    /// Malformed frames refused.
    pub frames_rejected: u64,
    /// Localisation events received.
    pub loc_events: u64,
    /// ... of which ignored as out of order (older than one already applied).
    pub loc_out_of_order: u64,
    /// ... of which named a place the bank does not know (fallback used).
    pub loc_unknown: u64,
    /// ... of which said "lost".
    pub loc_lost: u64,
    /// ... of which were malformed (bad version or state).
    pub loc_rejected: u64,
    /// Model lookups served from the LRU.
    pub model_hits: u64,
    /// Model lookups that loaded from the bank on the hot path.
    pub model_misses: u64,
    /// Times the current model changed.
    pub model_swaps: u64,
    /// Models loaded ahead of the robot.
    pub model_prefetches: u64,
    /// Models that failed to load (corrupt block): fallback used.
    pub model_errors: u64,
    /// Frames scored with the fallback model.
    pub fallback_frames: u64,
}

impl Counters {
    /// `self - earlier`, counter by counter: what happened between two readings of the same
    /// daemon. `None` when any counter went backwards (the daemon restarted in between).
    pub fn checked_sub(&self, earlier: &Counters) -> Option<Counters> {
        Some(Counters {
            frames_in: self.frames_in.checked_sub(earlier.frames_in)?,
            frames_out: self.frames_out.checked_sub(earlier.frames_out)?,
            frames_dropped: self.frames_dropped.checked_sub(earlier.frames_dropped)?,
            frames_rejected: self.frames_rejected.checked_sub(earlier.frames_rejected)?,
            loc_events: self.loc_events.checked_sub(earlier.loc_events)?,
            loc_out_of_order: self
                .loc_out_of_order
                .checked_sub(earlier.loc_out_of_order)?,
            loc_unknown: self.loc_unknown.checked_sub(earlier.loc_unknown)?,
            loc_lost: self.loc_lost.checked_sub(earlier.loc_lost)?,
            loc_rejected: self.loc_rejected.checked_sub(earlier.loc_rejected)?,
            model_hits: self.model_hits.checked_sub(earlier.model_hits)?,
            model_misses: self.model_misses.checked_sub(earlier.model_misses)?,
            model_swaps: self.model_swaps.checked_sub(earlier.model_swaps)?,
            model_prefetches: self
                .model_prefetches
                .checked_sub(earlier.model_prefetches)?,
            model_errors: self.model_errors.checked_sub(earlier.model_errors)?,
            fallback_frames: self.fallback_frames.checked_sub(earlier.fallback_frames)?,
        })
    }
}

/// The daemon's state, published periodically (also its heartbeat): the [`Counters`], the
/// latency percentiles and the LRU's size.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("placed::Stats")]
pub struct Stats {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Models in the LRU now.
    pub lru_models: u32,
    /// Counter, +1 per stats message.
    pub sequence: u64,
    /// When published, CLOCK_MONOTONIC ns.
    pub timestamp_ns: u64,
    /// Since the daemon started, ns.
    pub uptime_ns: u64,
    /// The event counters since the daemon started (the same bytes as the fields
    /// `frames_in` .. `fallback_frames` laid out one after the other).
    pub counters: Counters,
    /// Daemon time per frame (received to published), p50, ns.
    pub daemon_p50_ns: u64,
    /// ... p99.
    pub daemon_p99_ns: u64,
    /// ... max.
    pub daemon_max_ns: u64,
    /// Capture to published, p50, ns.
    pub e2e_p50_ns: u64,
    /// ... p99.
    pub e2e_p99_ns: u64,
    /// ... max.
    pub e2e_max_ns: u64,
    /// Bytes held by the LRU's models.
    pub lru_bytes: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_validation_catches_every_bad_field() {
        let mut h = FrameHeader::new(PixelFormat::Rgb8, 4, 3, 0);
        assert_eq!(h.payload_len(), 36);
        assert_eq!(h.validate(36, 10, 10), Ok(PixelFormat::Rgb8));
        assert!(matches!(
            h.validate(35, 10, 10),
            Err(FrameError::Truncated { .. })
        ));
        assert!(matches!(
            h.validate(36, 3, 10),
            Err(FrameError::Size { .. })
        ));
        h.stride = 11;
        assert!(matches!(
            h.validate(36, 10, 10),
            Err(FrameError::Stride { .. })
        ));
        h.stride = 16;
        assert_eq!(h.payload_len(), 44);
        assert!(h.validate(44, 10, 10).is_ok());
        h.pixel_format = 9;
        assert_eq!(h.validate(44, 10, 10), Err(FrameError::PixelFormat(9)));
        h.pixel_format = 1;
        h.version = 7;
        assert_eq!(h.validate(44, 10, 10), Err(FrameError::Version(7)));
        h.version = WIRE_VERSION;
        h.height = 0;
        assert!(matches!(
            h.validate(44, 10, 10),
            Err(FrameError::Size { .. })
        ));
        // Huge values do not overflow.
        let h = FrameHeader {
            width: 1 << 30,
            height: u32::MAX,
            stride: u32::MAX,
            ..FrameHeader::new(PixelFormat::Rgb8, 1, 1, 0)
        };
        assert!(h.payload_len() > u32::MAX as u64 * (u32::MAX as u64 - 1));
        assert!(matches!(
            h.validate(1 << 20, u32::MAX, u32::MAX),
            Err(FrameError::Truncated { .. })
        ));
    }

    /// Counters whose field `i` (in declaration order) is `k * i + c`, and those values.
    fn numbered(k: u64, c: u64) -> (Counters, Vec<u64>) {
        let v: Vec<u64> = (0..15).map(|i| k * i + c).collect();
        let counters = Counters {
            frames_in: v[0],
            frames_out: v[1],
            frames_dropped: v[2],
            frames_rejected: v[3],
            loc_events: v[4],
            loc_out_of_order: v[5],
            loc_unknown: v[6],
            loc_lost: v[7],
            loc_rejected: v[8],
            model_hits: v[9],
            model_misses: v[10],
            model_swaps: v[11],
            model_prefetches: v[12],
            model_errors: v[13],
            fallback_frames: v[14],
        };
        (counters, v)
    }

    #[test]
    fn counters_subtract_field_by_field_and_refuse_a_restart() {
        let (before, _) = numbered(1, 0);
        let (after, _) = numbered(3, 1);
        // Field i: (3i + 1) - i = 2i + 1, every field its own value.
        assert_eq!(after.checked_sub(&before), Some(numbered(2, 1).0));
        assert_eq!(before.checked_sub(&before), Some(Counters::default()));
        // Any counter going backwards is a restart.
        let restarted = Counters {
            fallback_frames: 0,
            ..after
        };
        assert_eq!(restarted.checked_sub(&before), None);
        assert_eq!(before.checked_sub(&after), None);
    }

    #[test]
    fn counters_sit_inside_stats_where_the_flat_fields_were() {
        // The byte layout of `Stats` with the counters inline: 32 bytes of header, the 15
        // counters, then the percentiles.
        assert_eq!(std::mem::size_of::<Counters>(), 15 * 8);
        assert_eq!(std::mem::offset_of!(Stats, counters), 32);
        assert_eq!(std::mem::offset_of!(Stats, daemon_p50_ns), 32 + 15 * 8);
        assert_eq!(std::mem::size_of::<Stats>(), 32 + 22 * 8);
    }

    #[test]
    fn boxes_clamps_a_hostile_count() {
        let mut d = Detections {
            n_boxes: u32::MAX,
            ..Detections::default()
        };
        assert_eq!(d.boxes().len(), MAX_BOXES);
        d.n_boxes = 3;
        assert_eq!(d.boxes().len(), 3);
    }
}
