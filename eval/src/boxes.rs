//! The records of an evaluation: the boxes it reads ([`GtBox`] from `gt.csv`, [`ScoredBox`] from
//! `dets.csv`), the flag it gives each of them ([`Flag`], [`GtResult`], [`DetResult`]) and the
//! points of its curves ([`PrPoint`], [`RocPoint`]).
//!
//! Plain data: every other module of the crate builds on these, and this module imports none of
//! them.

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

/// One ground-truth box (a row of `gt.csv`): `x, y` is the top-left corner, `w, h` the size, in
/// pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtBox {
    /// Frame (image) number.
    pub frame: u64,
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width (positive in a box read from a file).
    pub w: f64,
    /// Height (positive in a box read from a file).
    pub h: f64,
    /// An "ignore" box: it may absorb detections, but counts neither as a hit nor as a miss.
    pub ignore: bool,
    /// The person's identity across frames, when known (the optional `track` column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<u32>,
}

impl GtBox {
    /// Whether `gt.csv` may hold the box: every coordinate finite, width and height positive.
    /// The readers refuse any other box, and a box that passes is written and read back exactly.
    pub fn is_valid(&self) -> bool {
        [self.x, self.y, self.w, self.h]
            .iter()
            .all(|v| v.is_finite())
            && self.w > 0.0
            && self.h > 0.0
    }
}

/// One detection as the evaluator sees it (a row of `dets.csv`): the frame, the box (`x, y` the
/// top-left corner, `w, h` the size, in pixels) and the detector's score, higher first.
///
/// Not the detector's own [`placed_detector::nms::Detection`]: that one is the scorer's output,
/// in `f32` and with its pyramid level and window position, and knows no frame. This one holds
/// what a detection file holds, in `f64`, so that boxes read from any file (the reference's
/// three-decimal boxes, another detector's) are compared exactly as the reference compares
/// them. Convert with `ScoredBox::from((frame, &detection))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScoredBox {
    /// Frame (image) number.
    pub frame: u64,
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width (not negative in a box read from a file).
    pub w: f64,
    /// Height (not negative in a box read from a file).
    pub h: f64,
    /// Detector confidence.
    pub score: f64,
}

impl From<(u64, &placed_detector::nms::Detection)> for ScoredBox {
    /// The detector's box and score on frame `frame` (every `f32` converted exactly).
    fn from((frame, d): (u64, &placed_detector::nms::Detection)) -> Self {
        ScoredBox {
            frame,
            x: d.x.into(),
            y: d.y.into(),
            w: d.w.into(),
            h: d.h.into(),
            score: d.score.into(),
        }
    }
}

/// The match flag the toolbox writes for each box (`-1 / 0 / 1`).
///
/// For ground truth: [`Flag::Ignored`] = an ignore box, [`Flag::Unmatched`] = missed (false negative),
/// [`Flag::Matched`] = found. For detections: [`Flag::Ignored`] = matched to an ignore box and dropped
/// from the evaluation, [`Flag::Unmatched`] = false positive, [`Flag::Matched`] = true positive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "i8", try_from = "i8")]
pub enum Flag {
    /// `-1`: ignore ground truth, or a detection absorbed by one.
    Ignored,
    /// `0`: a missed ground-truth box, or a false-positive detection.
    Unmatched,
    /// `1`: a matched pair (true positive).
    Matched,
}

impl Flag {
    /// The toolbox's integer: -1, 0 or 1.
    pub fn as_i8(self) -> i8 {
        match self {
            Flag::Ignored => -1,
            Flag::Unmatched => 0,
            Flag::Matched => 1,
        }
    }
}

impl From<Flag> for i8 {
    fn from(f: Flag) -> i8 {
        f.as_i8()
    }
}

impl TryFrom<i8> for Flag {
    type Error = String;
    fn try_from(v: i8) -> Result<Self, String> {
        match v {
            -1 => Ok(Flag::Ignored),
            0 => Ok(Flag::Unmatched),
            1 => Ok(Flag::Matched),
            _ => Err(format!("match flag must be -1, 0 or 1, got {v}")),
        }
    }
}

/// A ground-truth box with its match flag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtResult {
    /// The box as read.
    #[serde(flatten)]
    pub gt: GtBox,
    /// Index of the box in the slice given to [`crate::match_frame`] or [`crate::evaluate`]
    /// (file order).
    pub row: usize,
    /// The match flag.
    #[serde(rename = "match")]
    pub flag: Flag,
}

/// A detection with its match flag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetResult {
    /// The detection as read.
    #[serde(flatten)]
    pub det: ScoredBox,
    /// Index of the detection in the slice given to [`crate::match_frame`] or
    /// [`crate::evaluate`].
    pub row: usize,
    /// The match flag.
    #[serde(rename = "match")]
    pub flag: Flag,
}

/// One point of the precision-recall curve: the operating point when every detection scoring at least
/// `score` is kept.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrPoint {
    /// True positives / non-ignored ground truth.
    pub recall: f64,
    /// True positives / (true + false positives).
    pub precision: f64,
    /// Score of the detection that ends this point.
    pub score: f64,
}

/// One point of the ROC: miss rate against false positives per image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RocPoint {
    /// False positives / number of frames.
    pub fppi: f64,
    /// `1 - recall`.
    pub miss_rate: f64,
    /// True positives / non-ignored ground truth.
    pub recall: f64,
    /// Score of the detection that ends this point.
    pub score: f64,
}

/// Descending order for scores (no NaN reaches here: the readers reject them); equal is equal, so a
/// stable sort keeps ties in their order, as Matlab's `sort(..., 'descend')` does.
pub(crate) fn desc(a: f64, b: f64) -> Ordering {
    b.partial_cmp(&a).unwrap_or(Ordering::Equal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gt_box_validity() {
        let b = GtBox {
            frame: 1,
            x: -3.0,
            y: 0.0,
            w: 1.5,
            h: 2.0,
            ignore: false,
            track: None,
        };
        assert!(b.is_valid());
        for bad in [
            GtBox { w: 0.0, ..b },
            GtBox { h: -1.0, ..b },
            GtBox { x: f64::NAN, ..b },
            GtBox {
                y: f64::INFINITY,
                ..b
            },
            GtBox {
                w: f64::INFINITY,
                ..b
            },
        ] {
            assert!(!bad.is_valid(), "{bad:?}");
        }
    }

    #[test]
    fn scored_box_from_a_detector_box_is_exact() {
        let d = placed_detector::nms::Detection {
            x: 10.1,
            y: -2.5,
            w: 41.3,
            h: 100.7,
            score: 3.3,
            level: 2,
            row: 4,
            col: 5,
        };
        let s = ScoredBox::from((7, &d));
        assert_eq!(s.frame, 7);
        assert_eq!(
            [s.x, s.y, s.w, s.h, s.score],
            [d.x, d.y, d.w, d.h, d.score].map(f64::from)
        );
        assert_eq!(s.x as f32, d.x);
    }

    #[test]
    fn gt_box_json_has_track_only_when_known() {
        let b = GtBox {
            frame: 1,
            x: 0.0,
            y: 0.0,
            w: 1.0,
            h: 1.0,
            ignore: false,
            track: None,
        };
        let v = serde_json::to_value(b).unwrap();
        assert!(v.get("track").is_none(), "{v}");
        let t = GtBox {
            track: Some(4),
            ..b
        };
        let v = serde_json::to_value(t).unwrap();
        assert_eq!(v["track"], 4);
        assert_eq!(serde_json::from_value::<GtBox>(v).unwrap(), t);
    }
}
