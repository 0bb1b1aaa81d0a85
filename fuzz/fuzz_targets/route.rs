//! A route directory's `route.csv` and `gt.csv` (beside four real frames), and lap specs: read
//! into a sane route or refused with an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use placed_dataset::{LapSpec, Route};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // route.csv, gt.csv and a lap spec, separated by form feeds.
    let mut parts = text.splitn(3, '\u{c}');
    let (route, gt, spec) = (parts.next(), parts.next(), parts.next());
    let dir = placed_fuzz::route_dir();
    let write = |name: &str, body: Option<&str>| {
        let p = dir.join(name);
        match body {
            Some(b) => std::fs::write(&p, b).expect("writing"),
            None => {
                let _ = std::fs::remove_file(&p);
            }
        }
    };
    write("route.csv", route);
    write("gt.csv", gt);
    let laps = spec.and_then(|s| LapSpec::parse(s).ok());
    if let Ok(r) = Route::open(dir, laps.as_ref()) {
        let mut total = 0;
        for lap in r.laps() {
            assert!(lap >= 1);
            let frames = r.frames_of_lap(lap);
            total += frames.len();
            for f in frames {
                assert!(f.t.is_finite());
                if let Some(p) = f.pose {
                    assert!(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite());
                }
                for b in r.boxes(f.frame) {
                    assert!(b.w > 0.0 && b.h > 0.0 && b.x.is_finite() && b.y.is_finite());
                }
            }
        }
        assert_eq!(total, 4);
    }
});
