//! Property-based fuzzing of the route reader on stable Rust (cargo-fuzz needs a nightly
//! toolchain these machines lack): mutated `route.csv` and `gt.csv` beside real frame images,
//! and arbitrary lap specs. Nothing may panic; an accepted route is sane (laps >= 1, finite
//! times and poses, every frame once, each lap in time order, positive finite boxes on known frames).
//!
//! Longer runs: `PROPTEST_CASES=100000 cargo test --release -p placed-dataset --test fuzz`.

use placed_dataset::{LapSpec, Route};
use proptest::prelude::*;
use std::fs;
use std::path::Path;

#[path = "../../tests/shared/mutate.rs"]
mod mutate;
use mutate::{alphabet, mutate};

const ROUTE: &str =
    "frame,lap,t,x,y,yaw\n1,1,0,0,0,0\n2,1,0.5,0.5,0,0.1\n3,2,10,0.1,0.3,0.2\n4,2,9.5,,,\n";
const GT: &str = "frame,x,y,w,h,ignore,track\n1,1,2,3.5,8,0,7\n1,0,0,2,4,1,8\n3,2,2,2,5,0,7\n";

/// A temporary dataset with four 8x6 frames.
fn dataset() -> tempfile::TempDir {
    let d = tempfile::TempDir::new().unwrap();
    let f = d.path().join("frames");
    fs::create_dir_all(&f).unwrap();
    for i in 1..=4u8 {
        image::RgbImage::from_pixel(8, 6, image::Rgb([i * 10; 3]))
            .save(f.join(format!("{i:06}.png")))
            .unwrap();
    }
    d
}

fn check(dir: &Path, laps: Option<&LapSpec>) -> Result<(), TestCaseError> {
    let Ok(r) = Route::open(dir, laps) else {
        return Ok(());
    };
    let mut total = 0;
    for lap in r.laps() {
        prop_assert!(lap >= 1);
        let frames = r.frames_of_lap(lap);
        total += frames.len();
        // In time order (ties by frame number), as documented.
        prop_assert!(
            frames
                .windows(2)
                .all(|w| (w[0].t, w[0].frame) < (w[1].t, w[1].frame))
        );
        for f in frames {
            prop_assert!(f.t.is_finite() && f.lap == lap);
            if let Some(p) = f.pose {
                prop_assert!(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite());
            }
        }
    }
    // Every image is a frame of exactly one lap.
    prop_assert_eq!(total, 4);
    for n in 1..=4 {
        prop_assert!(
            r.frame(n).is_some(),
            "frame {n} missing from an accepted route"
        );
        for b in r.boxes(n) {
            prop_assert!(b.x.is_finite() && b.y.is_finite());
            prop_assert!(b.w.is_finite() && b.h.is_finite() && b.w > 0.0 && b.h > 0.0);
        }
    }
    prop_assert!(r.boxes(5).is_empty() && r.boxes(0).is_empty());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

    #[test]
    fn mutated_route_and_gt_files_are_read_or_refused(
        route_edits in prop::collection::vec((any::<usize>(), any::<u8>(), alphabet()), 0..8),
        gt_edits in prop::collection::vec((any::<usize>(), any::<u8>(), alphabet()), 0..8),
    ) {
        let d = dataset();
        fs::write(d.path().join("route.csv"), mutate(ROUTE, &route_edits)).unwrap();
        fs::write(d.path().join("gt.csv"), mutate(GT, &gt_edits)).unwrap();
        check(d.path(), None)?;
    }

    #[test]
    fn arbitrary_route_text_never_panics(route in "\\PC{0,200}", gt in "\\PC{0,200}") {
        let d = dataset();
        fs::write(d.path().join("route.csv"), &route).unwrap();
        fs::write(d.path().join("gt.csv"), &gt).unwrap();
        check(d.path(), None)?;
    }

    #[test]
    fn lap_specs_are_parsed_or_refused(spec in "[0-9, \\-]{0,24}|\\PC{0,24}") {
        if let Ok(s) = LapSpec::parse(&spec) {
            // Accepted: ranges run forwards, do not overlap, and say which lap a frame is in.
            for (i, &(a, b)) in s.ranges.iter().enumerate() {
                prop_assert!(a <= b);
                prop_assert_eq!(s.lap_of(a), Some(i as u32 + 1));
                prop_assert_eq!(s.lap_of(b), Some(i as u32 + 1));
            }
            // Without route.csv, the spec alone assigns the laps.
            let d = dataset();
            check(d.path(), Some(&s))?;
        }
    }
}
