//! Property-based fuzzing of the evaluator's inputs on stable Rust (cargo-fuzz needs a nightly
//! toolchain these machines lack): arbitrary text and mutated valid files into the CSV readers,
//! arbitrary boxes into the evaluator. Nothing may panic; what is accepted must be sane (finite
//! numbers, sizes not negative) and metrics stay in range.
//!
//! Longer runs: `PROPTEST_CASES=100000 cargo test --release -p placed-eval --test fuzz`.

use placed_eval::{EvalOptions, GtBox, ScoredBox, evaluate};
use proptest::prelude::*;
use std::path::Path;

#[path = "../../tests/shared/mutate.rs"]
mod mutate;
use mutate::{alphabet, mutate};

const GT: &str =
    "frame,x,y,w,h,ignore,track\n1,10.5,20,30,60,0,1\n1,100,20,30,60,1,2\n3,5,5,12.25,30,0,\n";
const DETS: &str =
    "frame,x,y,w,h,score\n1,11,21,29,58,2.5\n1,300,40,20,50,-0.25\n2,5,5,10,20,1e-3\n";

fn check_gt(gt: &[GtBox]) -> Result<(), TestCaseError> {
    for g in gt {
        prop_assert!(g.x.is_finite() && g.y.is_finite() && g.w.is_finite() && g.h.is_finite());
        prop_assert!(g.w >= 0.0 && g.h >= 0.0);
    }
    Ok(())
}

fn check_dets(d: &[ScoredBox]) -> Result<(), TestCaseError> {
    for x in d {
        prop_assert!(x.x.is_finite() && x.y.is_finite() && x.w.is_finite() && x.h.is_finite());
        prop_assert!(x.w >= 0.0 && x.h >= 0.0 && x.score.is_finite());
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        let p = Path::new("fuzz.csv");
        if let Ok(g) = placed_eval::parse_gt(&text, p) { check_gt(&g)?; }
        if let Ok(d) = placed_eval::parse_dets(&text, p) { check_dets(&d)?; }
    }

    #[test]
    fn mutated_files_are_parsed_or_refused(
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), alphabet()), 1..12),
    ) {
        let p = Path::new("fuzz.csv");
        if let Ok(g) = placed_eval::parse_gt(&mutate(GT, &edits), p) { check_gt(&g)?; }
        if let Ok(d) = placed_eval::parse_dets(&mutate(DETS, &edits), p) { check_dets(&d)?; }
    }

    #[test]
    fn the_evaluator_never_panics_and_stays_in_range(
        gt in prop::collection::vec((0u64..6, -50.0..700.0f64, -50.0..500.0f64, 0.0..200.0f64, 0.0..300.0f64, any::<bool>()), 0..30),
        dets in prop::collection::vec((0u64..6, -50.0..700.0f64, -50.0..500.0f64, 0.0..200.0f64, 0.0..300.0f64, -5.0..5.0f64), 0..60),
        iou in 0.01..1.0f64,
    ) {
        let gt: Vec<GtBox> = gt.into_iter().map(|(frame, x, y, w, h, ignore)| GtBox { frame, x, y, w, h, ignore, track: None }).collect();
        let dets: Vec<ScoredBox> = dets.into_iter().map(|(frame, x, y, w, h, score)| ScoredBox { frame, x, y, w, h, score }).collect();
        let r = evaluate(&gt, &dets, &EvalOptions { iou, ..EvalOptions::default() }).unwrap();
        let s = r.summary();
        // With no scored person there is no curve: the metrics are NaN, never out of range.
        for v in [s.ap, s.max_f1, s.lamr, s.ap_dbeval] {
            prop_assert!(v.is_nan() || (0.0..=1.0).contains(&v), "{s:?}");
        }
        prop_assert_eq!(s.counts.gt_total, gt.len());
        // The diagnosis accounts for every person and every top false positive, and its AP
        // ceiling bounds the AP.
        let d = placed_eval::diagnose(&r);
        let people = s.counts.gt_matched_tp + s.counts.gt_missed_fn;
        prop_assert_eq!(d.people, people);
        prop_assert_eq!(d.missed.poorly_placed + d.missed.unseen, s.counts.gt_missed_fn);
        prop_assert_eq!(d.top, people.min(s.counts.dt_tp + s.counts.dt_fp));
        prop_assert!(d.top_false.total() <= d.top);
        prop_assert!((0.0..=1.0).contains(&d.ap_ceiling));
        prop_assert!(s.ap.is_nan() || s.ap <= d.ap_ceiling + 1e-12, "{s:?} {d:?}");
    }
}
