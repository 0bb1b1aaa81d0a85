//! What limits an evaluation's numbers: how far its recall reaches (which caps the 11-point AP),
//! what its highest-scoring false positives are, and whether the people it misses were seen at
//! all. Computed from an [`EvalResult`]'s per-box flags, with the evaluator's own overlap.
//!
//! The categories are geometric, not semantic: a false positive at IoU 0.3–0.5 of a person is
//! "poorly placed on a person" whether the detector or the ground truth is off.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::boxes::{DetResult, Flag, GtBox, ScoredBox, desc};
use crate::matching::overlap;
use crate::metrics::{EvalResult, ap_11pt_recalls};

/// Best IoU with a person at or above which an unmatched detection is a duplicate (its person
/// was taken by a higher-scoring detection): the evaluator's own default threshold.
const DUPLICATE_IOU: f64 = 0.5;
/// Best IoU at or above which an unmatched detection is a poorly placed box on a person.
const NEAR_IOU: f64 = 0.3;
/// Best IoU below which a false positive touches no person: background.
const BACKGROUND_IOU: f64 = 0.1;

/// The false positives among the `top` highest-scoring (non-ignored) detections, by their best
/// IoU with any non-ignored person of their frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FalsePositives {
    /// Best IoU >= 0.5: a second box on a person another detection already found.
    pub duplicate: usize,
    /// 0.3 <= IoU < 0.5: a box on a person but too far off to count.
    pub near_miss: usize,
    /// 0.1 <= IoU < 0.3: overlapping a person (a part, or a neighbour).
    pub partial: usize,
    /// IoU < 0.1: touching no person.
    pub background: usize,
}

impl FalsePositives {
    /// All of them.
    pub fn total(&self) -> usize {
        self.duplicate + self.near_miss + self.partial + self.background
    }
}

/// The people no detection found (at any score), by whether some detection came close.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Misses {
    /// A detection overlaps the person with IoU >= 0.3 but none was matched to it.
    pub poorly_placed: usize,
    /// No detection overlaps the person by IoU 0.3.
    pub unseen: usize,
}

/// What limits one evaluation ([`diagnose`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// Non-ignored ground-truth boxes.
    pub people: usize,
    /// Recall with every detection kept.
    pub max_recall: f64,
    /// The highest 11-point AP this recall allows: the fraction of the 11 recall points it
    /// reaches (precision 1 at each of them).
    pub ap_ceiling: f64,
    /// How many of the highest-scoring detections [`Diagnosis::top_false`] looks at: as many as
    /// there are people.
    pub top: usize,
    /// The false positives among them.
    pub top_false: FalsePositives,
    /// The people never found.
    pub missed: Misses,
}

/// A labelled object that is not a person (a synthetic route's decoys: `decoys.csv`), where a
/// false positive on background can be attributed ([`background_on_objects`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Frame number.
    pub frame: u64,
    /// Box `[x, y, w, h]`, in the person box convention.
    pub bbox: [f64; 4],
    /// What it is (e.g. `statue`).
    pub label: String,
}

/// IoU with an object at or above which a background false positive is counted on it.
pub const OBJECT_IOU: f64 = 0.5;

/// The *background* false positives among the top boxes, as [`diagnose`] counts them (best IoU
/// with a person < 0.1), attributed to the object of their frame they overlap most when that
/// IoU is >= [`OBJECT_IOU`], counted by its label; the rest under `"other"`. The counts add
/// up to [`FalsePositives::background`].
pub fn background_on_objects(r: &EvalResult, objects: &[Object]) -> BTreeMap<String, usize> {
    let mut of: BTreeMap<u64, Vec<&Object>> = BTreeMap::new();
    for o in objects {
        of.entry(o.frame).or_default().push(o);
    }
    let mut out = BTreeMap::new();
    for d in Ranked::new(r).top_false() {
        if d.1 >= BACKGROUND_IOU {
            continue;
        }
        let b = d.0;
        let best = of.get(&b.frame).and_then(|os| {
            os.iter()
                .map(|o| (overlap([b.x, b.y, b.w, b.h], o.bbox, false), &o.label))
                .max_by(|a, b| a.0.total_cmp(&b.0))
        });
        let label = match best {
            Some((iou, l)) if iou >= OBJECT_IOU => l.clone(),
            _ => "other".to_string(),
        };
        *out.entry(label).or_insert(0) += 1;
    }
    out
}

/// An evaluation's non-ignored people by frame and its non-ignored detections by descending
/// score, as the curves rank them (stable: ties keep the evaluation's order).
struct Ranked<'a> {
    people: BTreeMap<u64, Vec<&'a GtBox>>,
    n_people: usize,
    dets: Vec<&'a DetResult>,
    /// How many of the highest-scoring detections are looked at: as many as there are people.
    top: usize,
}

impl<'a> Ranked<'a> {
    fn new(r: &'a EvalResult) -> Ranked<'a> {
        let mut people: BTreeMap<u64, Vec<&GtBox>> = BTreeMap::new();
        for g in r.gt.iter().filter(|g| g.flag != Flag::Ignored) {
            people.entry(g.gt.frame).or_default().push(&g.gt);
        }
        let n_people = people.values().map(Vec::len).sum::<usize>();
        let mut dets: Vec<_> = r.dets.iter().filter(|d| d.flag != Flag::Ignored).collect();
        dets.sort_by(|a, b| desc(a.det.score, b.det.score));
        let top = n_people.min(dets.len());
        Ranked {
            people,
            n_people,
            dets,
            top,
        }
    }

    /// The unmatched detections among the top ones, each with its best IoU with a person of
    /// its frame.
    fn top_false(&self) -> Vec<(&'a ScoredBox, f64)> {
        self.dets[..self.top]
            .iter()
            .filter(|d| d.flag == Flag::Unmatched)
            .map(|d| {
                let db = [d.det.x, d.det.y, d.det.w, d.det.h];
                let iou = self.people.get(&d.det.frame).map_or(0.0, |ps| {
                    ps.iter()
                        .map(|g| overlap(db, [g.x, g.y, g.w, g.h], false))
                        .fold(0.0, f64::max)
                });
                (&d.det, iou)
            })
            .collect()
    }
}

/// Diagnoses `r` (see the module doc). Detections flagged ignored are left out, as in the
/// curves.
pub fn diagnose(r: &EvalResult) -> Diagnosis {
    let rk = Ranked::new(r);
    let (n_people, ranked, top) = (rk.n_people, &rk.dets, rk.top);
    let bx = |x: f64, y: f64, w: f64, h: f64| [x, y, w, h];
    let mut fp = FalsePositives::default();
    for (_, iou) in rk.top_false() {
        if iou >= DUPLICATE_IOU {
            fp.duplicate += 1;
        } else if iou >= NEAR_IOU {
            fp.near_miss += 1;
        } else if iou >= BACKGROUND_IOU {
            fp.partial += 1;
        } else {
            fp.background += 1;
        }
    }
    // Misses: is any detection of the frame within IoU 0.3 of the person?
    let mut dets_of: BTreeMap<u64, Vec<[f64; 4]>> = BTreeMap::new();
    for d in ranked {
        dets_of
            .entry(d.det.frame)
            .or_default()
            .push(bx(d.det.x, d.det.y, d.det.w, d.det.h));
    }
    let mut missed = Misses::default();
    for g in r.gt.iter().filter(|g| g.flag == Flag::Unmatched) {
        let gb = bx(g.gt.x, g.gt.y, g.gt.w, g.gt.h);
        let close = dets_of
            .get(&g.gt.frame)
            .is_some_and(|ds| ds.iter().any(|&d| overlap(d, gb, false) >= NEAR_IOU));
        if close {
            missed.poorly_placed += 1;
        } else {
            missed.unseen += 1;
        }
    }
    // The AP samples the first curve point whose recall is >= each reference recall.
    let max_recall = r.pr.last().map_or(0.0, |p| p.recall);
    let reached = if r.pr.is_empty() {
        0
    } else {
        ap_11pt_recalls()
            .iter()
            .filter(|&&t| t <= max_recall)
            .count()
    };
    Diagnosis {
        people: n_people,
        max_recall,
        ap_ceiling: reached as f64 / 11.0,
        top,
        top_false: fp,
        missed,
    }
}
