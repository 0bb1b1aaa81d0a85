//! The lap-spec adapter on the real PETS 2009 S2.L1 sequence in `shared/data` (skips, saying
//! so, when it is absent; fails under CI).

use placed_dataset::{LapSpec, Route};
use std::path::PathBuf;

/// `../shared/data/pets09-s2l1` with its `gt.csv` and `frames/`: `None`, reported as a skip,
/// when missing outside CI; under CI that fails the test (`placed_testkit::shared_with`).
fn pets() -> Option<PathBuf> {
    placed_testkit::shared_with("data/pets09-s2l1", &["gt.csv", "frames"])
}

#[test]
fn pets_with_two_laps() {
    let Some(dir) = pets() else { return };
    let spec = LapSpec::parse("1-397,398-795").unwrap();
    let r = Route::open(&dir, Some(&spec)).unwrap();
    assert_eq!(r.laps(), vec![1, 2]);
    let l1 = r.frames_of_lap(1);
    let l2 = r.frames_of_lap(2);
    assert_eq!((l1.len(), l2.len()), (397, 398));
    assert_eq!((l1[0].frame, l1[396].frame), (1, 397));
    assert_eq!((l2[0].frame, l2[397].frame), (398, 795));
    assert_eq!(l2[0].t, 398.0 / 7.0);
    assert!(r.frames.iter().all(|f| f.pose.is_none()));
    assert_eq!(r.n_boxes(), 4650);
    assert_eq!(r.gt.values().flatten().filter(|b| b.ignore).count(), 174);
    let info = r.info();
    assert_eq!(info.pose, "none");
    assert_eq!(info.people, Some(19));
    assert_eq!(info.laps[0].boxes + info.laps[1].boxes, 4650);
    let [lo, _, hi] = info.box_height_px.unwrap();
    assert!(lo >= 50.0 && hi <= 160.0, "{lo}..{hi}");
}

#[test]
fn pets_without_lap_spec_asks_for_laps() {
    let Some(dir) = pets() else { return };
    let e = Route::open(&dir, None).unwrap_err().to_string();
    assert!(e.contains("--laps") && e.contains("route.csv"), "{e}");
}
