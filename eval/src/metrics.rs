//! Curves and metrics over all frames: `bbGt('compRoc')`, `acfTest.m`'s log-average miss rate, AP, F1.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::boxes::{DetResult, Flag, GtBox, GtResult, PrPoint, RocPoint, ScoredBox, desc};
use crate::error::EvalError;
use crate::frames::FrameSelection;
use crate::matching::match_frame;

/// The toolbox's default overlap threshold (`thr = .5`).
pub const DEFAULT_IOU: f64 = 0.5;

/// The nine FPPI reference points of the log-average miss rate, `10.^(-2:.25:0)`.
pub fn lamr_fppi_refs() -> [f64; 9] {
    std::array::from_fn(|k| 10f64.powf(-2.0 + 0.25 * k as f64))
}

/// The eleven recall points of the 11-point AP, `0, 0.1, …, 1`, each computed as `k * 0.1` (so the
/// fourth is `0.30000000000000004`, exactly as the reference's sampling used).
pub fn ap_11pt_recalls() -> [f64; 11] {
    std::array::from_fn(|k| k as f64 * 0.1)
}

/// How to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Overlap threshold in `(0, 1]` (IoU for normal boxes, intersection over detection area for ignore
    /// boxes). Default [`DEFAULT_IOU`].
    pub iou: f64,
    /// Which frames to evaluate, and so the FPPI denominator.
    pub frames: FrameSelection,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            iou: DEFAULT_IOU,
            frames: FrameSelection::Present,
        }
    }
}

/// Box counts of one evaluation (over the selected frames).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counts {
    /// Ground-truth boxes, ignore boxes included.
    pub gt_total: usize,
    /// Ignore ground-truth boxes.
    pub gt_ignore: usize,
    /// Non-ignored ground truth that was matched (true positives).
    pub gt_matched_tp: usize,
    /// Non-ignored ground truth that was missed (false negatives).
    pub gt_missed_fn: usize,
    /// Detections.
    pub dt_total: usize,
    /// Detections matched to non-ignored ground truth (true positives).
    pub dt_tp: usize,
    /// Detections matched to nothing (false positives).
    pub dt_fp: usize,
    /// Detections absorbed by ignore boxes, left out of the curves.
    pub dt_ignored: usize,
}

/// The result of one evaluation: metrics, curves and the per-box flags.
///
/// With no non-ignored ground truth the reference divides by zero; here recall is then 0 (so the
/// miss rate is 1, the log-average miss rate 1 and the AP 0). With no (non-ignored) detection the
/// curves are empty and the metrics are the reference's (`compRoc` returns zeros): LAMR 1, AP 0, F1 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Overlap threshold used.
    pub iou: f64,
    /// Frame selection used.
    pub frames: FrameSelection,
    /// Number of frames counted (`nImg`, the FPPI denominator).
    pub n_frames: u64,
    /// Box counts.
    pub counts: Counts,
    /// Log-average miss rate, `acfTest.m`: `exp(mean(log(max(1e-10, 1 - recall_at_ref))))` over
    /// [`lamr_fppi_refs`], where `recall_at_ref(i)` is the recall of the last curve point whose FPPI is
    /// `<= ref(i)` (0 before the first point).
    pub lamr: f64,
    /// 11-point average precision: the mean, over [`ap_11pt_recalls`], of the precision at the first
    /// curve point whose recall is `>= ref` (0 if none), with no running maximum (not interpolated).
    pub ap: f64,
    /// The same AP sampled at the nine recalls `10.^(-2:.25:0)`, as `dbEval.m` does.
    pub ap_dbeval: f64,
    /// Maximum over the PR curve of `2 p r / (p + r)` (0 if the curve is empty).
    pub max_f1: f64,
    /// Score threshold at which [`EvalResult::max_f1`] is reached (keep detections `>=` it).
    pub max_f1_score: Option<f64>,
    /// The FPPI reference points ([`lamr_fppi_refs`]).
    pub roc_ref_fppi: Vec<f64>,
    /// Recall at each FPPI reference point.
    pub roc_recall_at_ref: Vec<f64>,
    /// The 11 recall points of [`EvalResult::ap`].
    pub pr_ref_recall: Vec<f64>,
    /// Precision at each of those recalls.
    pub pr_precision_at_ref: Vec<f64>,
    /// Precision at each recall `10.^(-2:.25:0)` (for [`EvalResult::ap_dbeval`]).
    pub pr_precision_at_log_ref: Vec<f64>,
    /// The PR curve: one point per non-ignored detection, by descending score.
    pub pr: Vec<PrPoint>,
    /// The ROC: one point per non-ignored detection, by descending score.
    pub roc: Vec<RocPoint>,
    /// Per-box ground-truth flags, by frame, in the reference's order within a frame (non-ignored
    /// first); `row` indexes the slice given to [`evaluate`].
    pub gt: Vec<GtResult>,
    /// Per-detection flags, by frame, by descending score within a frame; `row` indexes the slice given
    /// to [`evaluate`].
    pub dets: Vec<DetResult>,
}

/// The scalar part of an [`EvalResult`]: what `placectl eval` prints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Overlap threshold used.
    pub iou: f64,
    /// Frame selection used.
    pub frames: FrameSelection,
    /// Number of frames counted.
    pub n_frames: u64,
    /// Box counts.
    pub counts: Counts,
    /// Log-average miss rate.
    pub lamr: f64,
    /// 11-point AP.
    pub ap: f64,
    /// AP at the nine log-spaced recalls.
    pub ap_dbeval: f64,
    /// Maximum F1.
    pub max_f1: f64,
    /// Score threshold of the maximum F1.
    pub max_f1_score: Option<f64>,
}

impl EvalResult {
    /// The scalar summary.
    pub fn summary(&self) -> EvalSummary {
        EvalSummary {
            iou: self.iou,
            frames: self.frames,
            n_frames: self.n_frames,
            counts: self.counts,
            lamr: self.lamr,
            ap: self.ap,
            ap_dbeval: self.ap_dbeval,
            max_f1: self.max_f1,
            max_f1_score: self.max_f1_score,
        }
    }
}

/// Which people two detectors find: of the ground-truth boxes both evaluations scored (the
/// same ground truth and frames), how many each found at any score (a box is found when one of
/// the detector's boxes matched it). Ignore boxes are not counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PeopleOverlap {
    /// Found by both.
    pub both: usize,
    /// Found only by the first.
    pub first_only: usize,
    /// Found only by the second.
    pub second_only: usize,
    /// Found by neither.
    pub neither: usize,
}

/// Compares the people two evaluations of the same ground truth found ([`PeopleOverlap`]).
/// Errors when they did not score the same ground-truth boxes (different files or frames).
pub fn people_overlap(a: &EvalResult, b: &EvalResult) -> Result<PeopleOverlap, String> {
    let flags = |r: &EvalResult| {
        let mut v: Vec<(usize, Flag)> = r.gt.iter().map(|g| (g.row, g.flag)).collect();
        v.sort_unstable_by_key(|x| x.0);
        v
    };
    let (fa, fb) = (flags(a), flags(b));
    if fa.len() != fb.len() || fa.iter().zip(&fb).any(|(x, y)| x.0 != y.0) {
        return Err("the two evaluations scored different ground-truth boxes".into());
    }
    let mut o = PeopleOverlap {
        both: 0,
        first_only: 0,
        second_only: 0,
        neither: 0,
    };
    for ((_, x), (_, y)) in fa.iter().zip(&fb) {
        match (*x == Flag::Matched, *y == Flag::Matched) {
            _ if *x == Flag::Ignored => {}
            (true, true) => o.both += 1,
            (true, false) => o.first_only += 1,
            (false, true) => o.second_only += 1,
            (false, false) => o.neither += 1,
        }
    }
    Ok(o)
}

/// Evaluates `dets` against `gt` over the frames `opts.frames` selects: per-frame matching
/// ([`match_frame`]), then the curves and metrics over all frames, as `bbGt('compRoc')` and `acfTest.m`
/// compute them. Frames are processed in increasing order (the reference's image order), which fixes
/// the order of detections with equal scores on the curves.
pub fn evaluate(
    gt: &[GtBox],
    dets: &[ScoredBox],
    opts: &EvalOptions,
) -> Result<EvalResult, EvalError> {
    let thr = opts.iou;
    if !(thr > 0.0 && thr <= 1.0) {
        return Err(EvalError::Threshold(thr));
    }
    let keep = |f: u64| match opts.frames {
        FrameSelection::Range(r) => r.contains(f),
        _ => true,
    };
    // frame -> (gt rows, det rows), each in file order.
    let mut by_frame: BTreeMap<u64, (Vec<usize>, Vec<usize>)> = BTreeMap::new();
    for (i, g) in gt.iter().enumerate().filter(|(_, g)| keep(g.frame)) {
        by_frame.entry(g.frame).or_default().0.push(i);
    }
    for (i, d) in dets.iter().enumerate().filter(|(_, d)| keep(d.frame)) {
        by_frame.entry(d.frame).or_default().1.push(i);
    }
    let n_frames = match opts.frames {
        FrameSelection::Present => by_frame.len() as u64,
        FrameSelection::Span => match (by_frame.keys().next(), by_frame.keys().next_back()) {
            (Some(a), Some(b)) => b - a + 1,
            _ => 0,
        },
        FrameSelection::Range(r) => r.len(),
    };

    let mut gres = Vec::new();
    let mut dres = Vec::new();
    for (grows, drows) in by_frame.values() {
        let g: Vec<GtBox> = grows.iter().map(|&i| gt[i]).collect();
        let d: Vec<ScoredBox> = drows.iter().map(|&i| dets[i]).collect();
        let (gr, dr) = match_frame(&g, &d, thr);
        gres.extend(gr.into_iter().map(|mut r| {
            r.row = grows[r.row];
            r
        }));
        dres.extend(dr.into_iter().map(|mut r| {
            r.row = drows[r.row];
            r
        }));
    }

    let count = |it: &mut dyn Iterator<Item = Flag>, f: Flag| it.filter(|&x| x == f).count();
    let counts = Counts {
        gt_total: gres.len(),
        gt_ignore: count(&mut gres.iter().map(|r| r.flag), Flag::Ignored),
        gt_matched_tp: count(&mut gres.iter().map(|r| r.flag), Flag::Matched),
        gt_missed_fn: count(&mut gres.iter().map(|r| r.flag), Flag::Unmatched),
        dt_total: dres.len(),
        dt_tp: count(&mut dres.iter().map(|r| r.flag), Flag::Matched),
        dt_fp: count(&mut dres.iter().map(|r| r.flag), Flag::Unmatched),
        dt_ignored: count(&mut dres.iter().map(|r| r.flag), Flag::Ignored),
    };

    // compRoc: drop ignored boxes, sort detections by score (stable), accumulate.
    let np = (counts.gt_matched_tp + counts.gt_missed_fn) as f64;
    let mut scored: Vec<(f64, bool)> = dres
        .iter()
        .filter(|r| r.flag != Flag::Ignored)
        .map(|r| (r.det.score, r.flag == Flag::Matched))
        .collect();
    scored.sort_by(|a, b| desc(a.0, b.0));
    let nimg = n_frames as f64;
    let (mut tp, mut fp) = (0.0f64, 0.0f64);
    let mut pr = Vec::with_capacity(scored.len());
    let mut roc = Vec::with_capacity(scored.len());
    for &(score, hit) in &scored {
        if hit {
            tp += 1.0;
        } else {
            fp += 1.0;
        }
        let recall = if np > 0.0 { tp / np } else { 0.0 };
        pr.push(PrPoint {
            recall,
            precision: tp / (fp + tp),
            score,
        });
        roc.push(RocPoint {
            fppi: fp / nimg,
            miss_rate: 1.0 - recall,
            recall,
            score,
        });
    }

    let roc_ref_fppi = lamr_fppi_refs().to_vec();
    let roc_recall_at_ref: Vec<f64> = roc_ref_fppi
        .iter()
        .map(|&r| {
            // ys1(last j with xs1(j) <= r), xs1 = [-inf; fppi], ys1 = [0; recall]
            roc.iter()
                .rposition(|p| p.fppi <= r)
                .map_or(0.0, |j| roc[j].recall)
        })
        .collect();
    let lamr = (roc_recall_at_ref
        .iter()
        .map(|&r| (1.0 - r).max(1e-10).ln())
        .sum::<f64>()
        / roc_recall_at_ref.len() as f64)
        .exp();

    let precision_at = |r: f64| {
        // ys1(first j with xs1(j) >= r), xs1 = [recall; inf], ys1 = [precision; 0]
        pr.iter()
            .find(|p| p.recall >= r)
            .map_or(0.0, |p| p.precision)
    };
    let pr_ref_recall = ap_11pt_recalls().to_vec();
    let pr_precision_at_ref: Vec<f64> = pr_ref_recall.iter().map(|&r| precision_at(r)).collect();
    let pr_precision_at_log_ref: Vec<f64> = roc_ref_fppi.iter().map(|&r| precision_at(r)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let ap = mean(&pr_precision_at_ref);
    let ap_dbeval = mean(&pr_precision_at_log_ref);

    let mut max_f1 = 0.0;
    let mut max_f1_score = None;
    for p in &pr {
        let s = p.precision + p.recall;
        let f1 = if s > 0.0 {
            2.0 * p.precision * p.recall / s
        } else {
            0.0
        };
        if f1 > max_f1 {
            max_f1 = f1;
            max_f1_score = Some(p.score);
        }
    }

    Ok(EvalResult {
        iou: thr,
        frames: opts.frames,
        n_frames,
        counts,
        lamr,
        ap,
        ap_dbeval,
        max_f1,
        max_f1_score,
        roc_ref_fppi,
        roc_recall_at_ref,
        pr_ref_recall,
        pr_precision_at_ref,
        pr_precision_at_log_ref,
        pr,
        roc,
        gt: gres,
        dets: dres,
    })
}
