//! The reference outputs of Dollar's toolbox (`shared/golden/acf-toolbox/eval/`): per-box flags of
//! `bbGt('evalRes')`, the curves of `bbGt('compRoc')`, the log-average miss rate of `acfTest.m`, AP.

mod common;

use placed_eval::{
    EvalOptions, EvalResult, Flag, FrameRange, FrameSelection, evaluate, read_dets, read_gt,
};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn golden() -> Option<(std::path::PathBuf, Value, EvalResult)> {
    let dir = common::shared_dir("golden/acf-toolbox/eval")?;
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval_results.json")).unwrap())
            .unwrap();
    let gt = read_gt(dir.join("gt.csv")).unwrap();
    let dt = read_dets(dir.join("dt.csv")).unwrap();
    let n = json["nImg"].as_u64().unwrap();
    let opts = EvalOptions {
        iou: json["thr"].as_f64().unwrap(),
        // The reference counts all 50 images of its ground-truth folder, 3 of which have no box.
        frames: FrameSelection::Range(FrameRange::new(1, n).unwrap()),
    };
    let r = evaluate(&gt, &dt, &opts).unwrap();
    Some((dir, json, r))
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn assert_close(what: &str, ours: &[f64], theirs: &[f64], tol: f64) {
    assert_eq!(ours.len(), theirs.len(), "{what}: length");
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= tol,
            "{what}[{i}]: ours {a} vs reference {b}"
        );
    }
}

#[test]
fn metrics_match_reference() {
    let Some((_, j, r)) = golden() else { return };
    assert_eq!(r.n_frames, j["nImg"].as_u64().unwrap());
    let lamr = j["lamr_acfTest"].as_f64().unwrap();
    assert!((r.lamr - lamr).abs() <= TOL, "LAMR {} vs {lamr}", r.lamr);
    let ap = j["ap_11pt"].as_f64().unwrap();
    assert!((r.ap - ap).abs() <= TOL, "AP {} vs {ap}", r.ap);
    let ap_db = j["ap_dbEval"].as_f64().unwrap();
    assert!(
        (r.ap_dbeval - ap_db).abs() <= TOL,
        "AP(dbEval) {} vs {ap_db}",
        r.ap_dbeval
    );
    eprintln!(
        "golden: LAMR {} (ref {lamr}), AP {} (ref {ap}), AP dbEval {} (ref {ap_db}), max F1 {}",
        r.lamr, r.ap, r.ap_dbeval, r.max_f1
    );

    // Reference points: exactly the same abscissae, the same samples.
    assert_eq!(r.roc_ref_fppi, f64s(&j["roc_ref_fppi"]));
    assert_eq!(r.pr_ref_recall, f64s(&j["pr_ref_recall_11pt"]));
    assert_close(
        "recall@fppi",
        &r.roc_recall_at_ref,
        &f64s(&j["roc_recall_at_ref"]),
        TOL,
    );
    assert_close(
        "precision@recall(11pt)",
        &r.pr_precision_at_ref,
        &f64s(&j["pr_precision_at_ref_11pt"]),
        TOL,
    );
    assert_close(
        "precision@recall(dbEval)",
        &r.pr_precision_at_log_ref,
        &f64s(&j["pr_precision_at_ref_dbEval"]),
        TOL,
    );
}

#[test]
fn counts_match_reference() {
    let Some((_, j, r)) = golden() else { return };
    let ours = serde_json::to_value(r.counts).unwrap();
    assert_eq!(ours, j["counts"], "counts");
}

#[test]
fn curves_match_reference() {
    let Some((_, j, r)) = golden() else { return };
    let roc = &j["roc_curve"];
    assert_close(
        "roc.score",
        &r.roc.iter().map(|p| p.score).collect::<Vec<_>>(),
        &f64s(&roc["score"]),
        0.0,
    );
    assert_close(
        "roc.fppi",
        &r.roc.iter().map(|p| p.fppi).collect::<Vec<_>>(),
        &f64s(&roc["fppi"]),
        1e-12,
    );
    assert_close(
        "roc.recall",
        &r.roc.iter().map(|p| p.recall).collect::<Vec<_>>(),
        &f64s(&roc["recall"]),
        1e-12,
    );
    assert_close(
        "roc.missrate",
        &r.roc.iter().map(|p| p.miss_rate).collect::<Vec<_>>(),
        &f64s(&roc["missrate"]),
        1e-12,
    );
    let pr = &j["pr_curve"];
    assert_close(
        "pr.score",
        &r.pr.iter().map(|p| p.score).collect::<Vec<_>>(),
        &f64s(&pr["score"]),
        0.0,
    );
    assert_close(
        "pr.recall",
        &r.pr.iter().map(|p| p.recall).collect::<Vec<_>>(),
        &f64s(&pr["recall"]),
        1e-12,
    );
    assert_close(
        "pr.precision",
        &r.pr.iter().map(|p| p.precision).collect::<Vec<_>>(),
        &f64s(&pr["precision"]),
        1e-12,
    );
}

#[test]
fn per_box_flags_match_reference() {
    let Some((dir, _, r)) = golden() else { return };
    // evalres_dt.csv: image_id,x,y,w,h,score,match, in the reference's order (by image, by score).
    let rows = common::csv_rows(&dir.join("evalres_dt.csv"));
    assert_eq!(rows.len(), r.dets.len(), "detection count");
    for (i, (row, d)) in rows.iter().zip(&r.dets).enumerate() {
        let v: Vec<f64> = row.iter().map(|s| s.parse().unwrap()).collect();
        let b = &d.det;
        assert_eq!(
            (v[0] as u64, v[1], v[2], v[3], v[4], v[5]),
            (b.frame, b.x, b.y, b.w, b.h, b.score),
            "detection row {i}: order or box differs"
        );
        assert_eq!(
            v[6] as i8,
            d.flag.as_i8(),
            "detection row {i} ({row:?}): match flag"
        );
    }
    // evalres_gt.csv: image_id,x,y,w,h,match (by image, non-ignored first).
    let rows = common::csv_rows(&dir.join("evalres_gt.csv"));
    assert_eq!(rows.len(), r.gt.len(), "gt count");
    for (i, (row, g)) in rows.iter().zip(&r.gt).enumerate() {
        let v: Vec<f64> = row.iter().map(|s| s.parse().unwrap()).collect();
        let b = &g.gt;
        assert_eq!(
            (v[0] as u64, v[1], v[2], v[3], v[4]),
            (b.frame, b.x, b.y, b.w, b.h),
            "gt row {i}: order or box differs"
        );
        assert_eq!(
            v[5] as i8,
            g.flag.as_i8(),
            "gt row {i} ({row:?}): match flag"
        );
        assert_eq!(b.ignore, g.flag == Flag::Ignored);
    }
}

/// What the frame-counting choices give on the golden set: only `Range(1-50)` (or here `Span`) counts
/// the 3 images that have no box at all, as the reference does.
#[test]
fn frame_counting_choices() {
    let Some(dir) = common::shared_dir("golden/acf-toolbox/eval") else {
        return;
    };
    let gt = read_gt(dir.join("gt.csv")).unwrap();
    let dt = read_dets(dir.join("dt.csv")).unwrap();
    let n = |frames| {
        evaluate(&gt, &dt, &EvalOptions { iou: 0.5, frames })
            .unwrap()
            .n_frames
    };
    assert_eq!(n(FrameSelection::Present), 47);
    assert_eq!(n(FrameSelection::Span), 50);
}
