//! Which frames an evaluation covers, and so what FPPI divides by.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::EvalError;

/// An inclusive range of frame numbers, written `a-b` (e.g. `398-795`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameRange {
    /// First frame of the range.
    pub first: u64,
    /// Last frame of the range (inclusive).
    pub last: u64,
}

impl FrameRange {
    /// The range `first..=last`; `None` if `first > last`.
    pub fn new(first: u64, last: u64) -> Option<Self> {
        (first <= last).then_some(FrameRange { first, last })
    }

    /// Whether `frame` lies in the range.
    pub fn contains(&self, frame: u64) -> bool {
        (self.first..=self.last).contains(&frame)
    }

    /// The number of frames in the range.
    pub fn len(&self) -> u64 {
        self.last - self.first + 1
    }

    /// Always `false`: a range holds at least one frame.
    pub fn is_empty(&self) -> bool {
        false
    }
}

impl FromStr for FrameRange {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || EvalError::FrameRange(s.to_string());
        let (a, b) = s.split_once('-').ok_or_else(bad)?;
        let parse = |t: &str| {
            let t = t.trim();
            if t.is_empty() || !t.bytes().all(|c| c.is_ascii_digit()) {
                return Err(bad());
            }
            t.parse::<u64>().map_err(|_| bad())
        };
        FrameRange::new(parse(a)?, parse(b)?).ok_or_else(bad)
    }
}

impl fmt::Display for FrameRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.first, self.last)
    }
}

/// Which frames are evaluated and counted (the FPPI denominator).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameSelection {
    /// Every box is kept; the frames counted are the distinct frames present in the ground truth or in
    /// the detections. A frame with no box in either file is not counted.
    #[default]
    Present,
    /// Every box is kept; the frames counted are all of `min..=max` over the frames present in either
    /// file (none if both files are empty).
    Span,
    /// Only the boxes of frames in the range are kept, from both files; every frame of the range is
    /// counted, with or without boxes.
    Range(FrameRange),
}
