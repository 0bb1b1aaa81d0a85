//! Detection and ground-truth CSVs, and the evaluator on what they parse to: refused with an
//! error, or finite boxes of non-negative size and metrics in [0, 1] (or NaN).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // The input holds a ground-truth file, then (after a form feed) a detection file.
    let (g, d) = text.split_once('\u{c}').unwrap_or((text, text));
    let gt = placed_eval::parse_gt(g, Path::new("gt.csv"));
    let dets = placed_eval::parse_dets(d, Path::new("dets.csv"));
    if let Ok(gt) = &gt {
        assert!(
            gt.iter()
                .all(|b| b.w >= 0.0 && b.h >= 0.0 && b.x.is_finite() && b.y.is_finite())
        );
    }
    if let Ok(dets) = &dets {
        assert!(
            dets.iter()
                .all(|b| b.w >= 0.0 && b.h >= 0.0 && b.score.is_finite())
        );
    }
    if let (Ok(gt), Ok(dets)) = (gt, dets) {
        let r = placed_eval::evaluate(&gt, &dets, &placed_eval::EvalOptions::default())
            .expect("the default options are valid");
        let s = r.summary();
        for v in [s.ap, s.max_f1, s.lamr] {
            assert!(v.is_nan() || (0.0..=1.0).contains(&v), "{s:?}");
        }
        let d = placed_eval::diagnose(&r);
        assert_eq!(
            d.missed.poorly_placed + d.missed.unseen,
            s.counts.gt_missed_fn
        );
        assert!(d.top_false.total() <= d.top && (0.0..=1.0).contains(&d.ap_ceiling));
    }
});
