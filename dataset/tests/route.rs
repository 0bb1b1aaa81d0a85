//! The plain layout: round trip and every malformed-input error.

use placed_dataset::{GtBox, LapSpec, Pose, Route, RouteFrame};
use std::fs;
use std::path::Path;
use tempfile::TempDir;

fn png(p: &Path, v: u8) {
    image::RgbImage::from_pixel(8, 6, image::Rgb([v, v, v]))
        .save(p)
        .unwrap();
}

/// A dataset with the given frame images, route.csv and gt.csv (when `Some`).
fn make(frames: &[&str], route: Option<&str>, gt: Option<&str>) -> TempDir {
    let d = TempDir::new().unwrap();
    let f = d.path().join("frames");
    fs::create_dir_all(&f).unwrap();
    for (i, name) in frames.iter().enumerate() {
        png(&f.join(name), i as u8 * 10);
    }
    if let Some(r) = route {
        fs::write(d.path().join("route.csv"), r).unwrap();
    }
    if let Some(g) = gt {
        fs::write(d.path().join("gt.csv"), g).unwrap();
    }
    d
}

const FRAMES: [&str; 4] = ["000001.png", "000002.png", "000003.png", "000004.png"];
const ROUTE: &str =
    "frame,lap,t,x,y,yaw\n1,1,0,0,0,0\n2,1,0.5,0.5,0,0.1\n3,2,10,0.1,0.3,0.2\n4,2,9.5,,,\n";
const GT: &str = "frame,x,y,w,h,ignore,track\n1,1,2,3.5,8,0,7\n1,0,0,2,4,1,8\n3,2,2,2,5,0,7\n";

/// Opens a dataset and expects an error whose text contains every one of `want`.
fn expect_err(d: &TempDir, laps: Option<&LapSpec>, want: &[&str]) {
    let e = Route::open(d.path(), laps).expect_err("should fail");
    let s = e.to_string();
    for w in want {
        assert!(s.contains(w), "error {s:?} lacks {w:?}");
    }
}

#[test]
fn opens_a_valid_dataset() {
    let d = make(&FRAMES, Some(ROUTE), Some(GT));
    let r = Route::open(d.path(), None).unwrap();
    assert_eq!(r.frames.len(), 4);
    assert_eq!(r.laps(), vec![1, 2]);
    assert_eq!(
        r.frames[1].pose,
        Some(Pose {
            x: 0.5,
            y: 0.0,
            yaw: 0.1
        })
    );
    assert_eq!(r.frames[3].pose, None);
    // Sorted by time within the lap: frame 4 (t 9.5) before frame 3 (t 10).
    let l2: Vec<u32> = r.frames_of_lap(2).iter().map(|f| f.frame).collect();
    assert_eq!(l2, vec![4, 3]);
    assert_eq!(r.boxes(1).len(), 2);
    assert!(r.boxes(1)[1].ignore);
    assert_eq!(r.boxes(2).len(), 0);
    assert_eq!(r.boxes(1)[0].track, Some(7));
    assert_eq!(r.info().people, Some(2));
    assert_eq!(r.n_boxes(), 3);
    let info = r.info();
    assert_eq!(info.frames_with_pose, 3);
    assert_eq!(info.pose, "partial");
    assert_eq!(info.box_height_px, Some([5.0, 8.0, 8.0]));
}

#[test]
fn write_then_open_round_trips() {
    let d = make(&FRAMES, Some(ROUTE), Some(GT));
    let r = Route::open(d.path(), None).unwrap();
    let out = TempDir::new().unwrap();
    let dst = out.path().join("copy");
    r.write(&dst).unwrap();
    let r2 = Route::open(&dst, None).unwrap();
    assert_eq!(r.gt, r2.gt);
    assert_eq!(r.frames.len(), r2.frames.len());
    for (a, b) in r.frames.iter().zip(&r2.frames) {
        assert_eq!((a.frame, a.lap, a.t, a.pose), (b.frame, b.lap, b.t, b.pose));
        assert_eq!(fs::read(&a.path).unwrap(), fs::read(&b.path).unwrap());
        assert!(b.path.starts_with(&dst));
    }
    // Writing again over an existing directory replaces it; no temporary is left behind.
    r2.write(&dst).unwrap();
    assert_eq!(Route::open(&dst, None).unwrap().gt, r.gt);
    let names: Vec<String> = fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["copy".to_string()]);
}

#[test]
fn write_of_an_in_memory_route_round_trips_exact_floats() {
    let src = make(&["000007.png", "000009.png"], None, None);
    let mut r = Route::default();
    for (n, lap, t, pose) in [
        (
            7u32,
            1u32,
            0.1f64,
            Some(Pose {
                x: 1.0 / 3.0,
                y: -2e-7,
                yaw: -3.1,
            }),
        ),
        (9, 2, 1e6 + 0.25, None),
    ] {
        r.frames.push(RouteFrame {
            frame: n,
            lap,
            t,
            pose,
            path: src.path().join(format!("frames/{n:06}.png")),
        });
    }
    r.gt.insert(
        9,
        vec![GtBox {
            frame: 9,
            x: 0.1,
            y: 0.2,
            w: 41.0 / 3.0,
            h: 100.0 / 3.0,
            ignore: false,
            track: Some(3),
        }],
    );
    let out = TempDir::new().unwrap();
    r.write(out.path()).unwrap();
    let r2 = Route::open(out.path(), None).unwrap();
    assert_eq!(r2.gt, r.gt);
    assert_eq!(r2.frames[0].pose, r.frames[0].pose);
    assert_eq!(r2.frames[1].t, r.frames[1].t);
}

#[test]
fn write_rejects_duplicate_frames() {
    let src = make(&["000001.png"], None, None);
    let f = RouteFrame {
        frame: 1,
        lap: 1,
        t: 0.0,
        pose: None,
        path: src.path().join("frames/000001.png"),
    };
    let r = Route {
        frames: vec![f.clone(), f],
        gt: Default::default(),
    };
    let out = TempDir::new().unwrap();
    assert!(
        r.write(&out.path().join("x"))
            .unwrap_err()
            .to_string()
            .contains("duplicate")
    );
}

#[test]
fn missing_frames_directory_or_images() {
    let d = TempDir::new().unwrap();
    fs::write(d.path().join("route.csv"), ROUTE).unwrap();
    expect_err(&d, None, &["frames", "missing frames directory"]);
    fs::create_dir(d.path().join("frames")).unwrap();
    expect_err(&d, None, &["no frame images"]);
}

#[test]
fn duplicate_frame_numbers_in_images() {
    let d = make(&["000001.png", "1.jpg"], Some(ROUTE), None);
    expect_err(&d, None, &["duplicate frame number 1"]);
}

#[test]
fn image_name_that_is_not_a_number() {
    let d = make(&["000001.png", "frame2.png"], Some(ROUTE), None);
    expect_err(&d, None, &["frame2.png", "not a frame number"]);
}

#[test]
fn row_without_image() {
    let d = make(&FRAMES[..3], Some(ROUTE), None);
    expect_err(&d, None, &["route.csv:5:", "frame 4 has no image"]);
}

#[test]
fn image_without_row() {
    let d = make(
        &[
            "000001.png",
            "000002.png",
            "000003.png",
            "000004.png",
            "000005.png",
        ],
        Some(ROUTE),
        None,
    );
    expect_err(&d, None, &["route.csv", "frame 5", "has no row"]);
}

#[test]
fn duplicate_row() {
    let r = format!("{ROUTE}2,1,3,0,0,0\n");
    let d = make(&FRAMES, Some(&r), None);
    expect_err(
        &d,
        None,
        &["route.csv:6:", "duplicate frame 2 (first on line 3)"],
    );
}

#[test]
fn malformed_route_rows() {
    let cases: [(&str, &[&str]); 10] = [
        (
            "frame,lap,t,x,y\n1,1,0,0,0\n",
            &["route.csv:1:", "lacks column \"yaw\""],
        ),
        ("", &["route.csv:1:", "empty file"]),
        (
            "frame,lap,t,x,y,yaw\n1,1,0,0,0\n",
            &["route.csv:2:", "5 fields, the header has 6"],
        ),
        (
            "frame,lap,t,x,y,yaw\nx,1,0,0,0,0\n",
            &["route.csv:2:", "frame \"x\""],
        ),
        (
            "frame,lap,t,x,y,yaw\n1,0,0,0,0,0\n",
            &["route.csv:2:", "lap must be >= 1"],
        ),
        (
            "frame,lap,t,x,y,yaw\n1,-1,0,0,0,0\n",
            &["route.csv:2:", "lap \"-1\""],
        ),
        (
            "frame,lap,t,x,y,yaw\n\n1,1,NaN,0,0,0\n",
            &["route.csv:3:", "t \"NaN\" is not finite"],
        ),
        (
            "frame,lap,t,x,y,yaw\n1,1,0,inf,0,0\n",
            &["route.csv:2:", "x \"inf\" is not finite"],
        ),
        (
            "frame,lap,t,x,y,yaw\n1,1,0,0,0,nan\n",
            &["route.csv:2:", "yaw \"nan\" is not finite"],
        ),
        (
            "frame,lap,t,x,y,yaw\n1,1,0,1,2,\n",
            &["route.csv:2:", "all of x,y,yaw or none"],
        ),
    ];
    for (route, want) in cases {
        let d = make(&["000001.png"], Some(route), None);
        expect_err(&d, None, want);
    }
}

#[test]
fn malformed_gt_rows() {
    let cases: [(&str, &[&str]); 8] = [
        (
            "frame,x,y,w,h\n1,0,0,1,1\n",
            &["gt.csv:1:", "lacks column \"ignore\""],
        ),
        (
            "frame,x,y,w,h,ignore\n9,0,0,1,1,0\n",
            &["gt.csv:2:", "frame 9 has no image"],
        ),
        (
            "frame,x,y,w,h,ignore\n1,0,0,0,1,0\n",
            &["gt.csv:2:", "not positive"],
        ),
        (
            "frame,x,y,w,h,ignore\n1,0,0,1,-1,0\n",
            &["gt.csv:2:", "not positive"],
        ),
        (
            "frame,x,y,w,h,ignore\n1,0,0,1,1,2\n",
            &["gt.csv:2:", "ignore \"2\""],
        ),
        (
            "frame,x,y,w,h,ignore\n1,0,0,1,1,0\n1,a,0,1,1,0\n",
            &["gt.csv:3:", "x \"a\" is not a number"],
        ),
        (
            "frame,x,y,w,h,ignore\n1,0,0,1,1,0,5\n",
            &["gt.csv:2:", "7 fields, the header has 6"],
        ),
        (
            "frame,x,y,w,h,ignore,track\n1,0,0,1,1,0,z\n",
            &["gt.csv:2:", "track \"z\""],
        ),
    ];
    for (gt, want) in cases {
        let d = make(&FRAMES, Some(ROUTE), Some(gt));
        expect_err(&d, None, want);
    }
}

#[test]
fn no_route_csv_needs_a_lap_spec() {
    let d = make(&FRAMES, None, Some(GT));
    expect_err(&d, None, &["route.csv", "--laps"]);
    let spec = LapSpec::parse("1-2,3-4").unwrap();
    let r = Route::open(d.path(), Some(&spec)).unwrap();
    assert_eq!(r.frames_of_lap(1).len(), 2);
    assert_eq!(r.frames_of_lap(2).len(), 2);
    assert_eq!(r.frames[2].t, 3.0 / 7.0);
    assert!(r.frames.iter().all(|f| f.pose.is_none()));
    // A frame outside every range is an error naming it.
    let spec = LapSpec::parse("1-2,4").unwrap();
    expect_err(&d, Some(&spec), &["000003.png", "frame 3 is in no range"]);
}

#[test]
fn lap_spec_overrides_route_laps() {
    let d = make(&FRAMES, Some(ROUTE), None);
    let spec = LapSpec::parse("1,2-4").unwrap();
    let r = Route::open(d.path(), Some(&spec)).unwrap();
    assert_eq!(r.frames_of_lap(2).len(), 3);
    let spec = LapSpec::parse("1-3").unwrap();
    expect_err(&d, Some(&spec), &["route.csv:5:", "frame 4 is in no range"]);
}

#[test]
fn lap_spec_parsing() {
    let s = LapSpec::parse("1-397, 398-795").unwrap();
    assert_eq!(s.ranges, vec![(1, 397), (398, 795)]);
    assert_eq!(s.lap_of(397), Some(1));
    assert_eq!(s.lap_of(398), Some(2));
    assert_eq!(s.lap_of(796), None);
    for (bad, want) in [
        ("1-5,5-9", "overlap"),
        ("5-1", "backwards"),
        ("1-x", "not a frame number"),
        ("1-3,", "empty range"),
        ("", "empty range"),
    ] {
        let e = LapSpec::parse(bad).unwrap_err().to_string();
        assert!(e.contains(want), "{bad:?}: {e}");
    }
}

#[test]
fn columns_in_any_order_with_extra_ones() {
    let route = "Yaw, t ,note,y,x,LAP,frame\r\n0,0,a,0,0,1,1\r\n0.1,0.5,,0,0.5,1,2\r\n0.2,10,,0.3,0.1,2,3\r\n,9.5,,,,2,4\r\n";
    let gt = "\u{feff}track,ignore,kind,h,w,y,x,image_id\n7,0,x,8,3.5,2,1,1\n8,1,,4,2,0,0,1\n7,0,,5,2,2,2,3\n";
    let a = Route::open(make(&FRAMES, Some(ROUTE), Some(GT)).path(), None).unwrap();
    let d = make(&FRAMES, Some(route), Some(gt));
    let b = Route::open(d.path(), None).unwrap();
    assert_eq!(a.gt, b.gt);
    for (x, y) in a.frames.iter().zip(&b.frames) {
        assert_eq!((x.frame, x.lap, x.t, x.pose), (y.frame, y.lap, y.t, y.pose));
    }
    // Written back in the one layout.
    let out = TempDir::new().unwrap();
    b.write(out.path()).unwrap();
    let text = fs::read_to_string(out.path().join("gt.csv")).unwrap();
    assert_eq!(text, GT);
    let text = fs::read_to_string(out.path().join("route.csv")).unwrap();
    assert_eq!(text, ROUTE);
    // A header alone is no boxes.
    let d = make(&FRAMES, Some(ROUTE), Some("frame,x,y,w,h,ignore\n"));
    assert_eq!(Route::open(d.path(), None).unwrap().n_boxes(), 0);
}

/// The route reader refuses a ground-truth file exactly when `placectl eval`'s reader does
/// (their boxes on frames the route has): one reader, one set of rules.
#[test]
fn gt_rules_are_the_evaluators() {
    for gt in [
        GT,
        "frame,x,y,w,h,ignore\n1,0,0,0,1,0\n",
        "frame,x,y,w,h,ignore\n1,0,0,1,0,0\n",
        "frame,x,y,w,h,ignore\n1,0,0,1,1,1.0\n",
        "frame,x,y,w,h,ignore\n1,0,0,1,1,0.5\n",
        "frame,x,y,w,h,ignore\n1,0,0,1e-3,1,0\n",
        "frame,x,y,w,h,ignore\n1,-5,-5,1,1,0\n",
        "frame,x,y,w,h,ignore\n+1,0,0,1,1,0\n",
        "frame,x,y,w,h,ignore,track\n1,0,0,1,1,0,\n",
        "frame,x,y,w,h,ignore,track\n1,0,0,1,1,0,-1\n",
        "image_id,x,y,w,h,ignore\n1,0,0,1,1,0\n",
        "frame,image_id,x,y,w,h,ignore\n1,1,0,0,1,1,0\n",
        "frame,x,y,w,h,ignore,,\n1,0,0,1,1,0,,\n",
        "frame,x,y,w,h,ignore\n1,0,0,1,1,0\n1,0,0,1,1\n",
        "",
        "frame,x,y,w,h,ignore\n",
    ] {
        let d = make(&FRAMES, Some(ROUTE), Some(gt));
        let route = Route::open(d.path(), None);
        let eval = placed_eval::read_gt(d.path().join("gt.csv"));
        assert_eq!(route.is_ok(), eval.is_ok(), "{gt:?}: {route:?} vs {eval:?}");
        if let (Ok(r), Ok(e)) = (route, eval) {
            let boxes: Vec<placed_dataset::GtBox> = r.gt.values().flatten().copied().collect();
            assert_eq!(boxes, e, "{gt:?}");
        }
    }
}

#[test]
fn malformed_headers_and_frames() {
    let cases: [(Option<&str>, Option<&str>, &[&str]); 6] = [
        (
            Some("frame,lap,t,x,y,yaw,LAP\n1,1,0,0,0,0,1\n"),
            None,
            &[
                "route.csv:1:",
                "column \"lap\" twice",
                "column 2",
                "column 7",
            ],
        ),
        (
            Some("frame,lap,t,x,y,yaw\n99999999999,1,0,0,0,0\n"),
            None,
            &["route.csv:2:", "frame \"99999999999\" is out of range"],
        ),
        (
            None,
            Some("frame,x,y,w,h,ignore,w\n"),
            &["gt.csv:1:", "column \"w\" twice"],
        ),
        (
            None,
            Some("frame,x,y,w,h,ignore\n\n4294967297,0,0,1,1,0\n"),
            &["gt.csv:3:", "frame 4294967297 has no image"],
        ),
        (
            None,
            Some("frame,x,y,w,h,ignore\n1,0,0,1,1,0\n1,0,0,1,inf,0\n"),
            &["gt.csv:3:", "h \"inf\" is not finite"],
        ),
        (None, Some("\n\n"), &["gt.csv:1:", "empty file"]),
    ];
    for (route, gt, want) in cases {
        let d = make(&FRAMES, Some(route.unwrap_or(ROUTE)), gt);
        expect_err(&d, None, want);
    }
}

#[test]
fn write_refuses_boxes_it_could_not_read_back() {
    let src = make(&["000001.png"], None, None);
    let frame = RouteFrame {
        frame: 1,
        lap: 1,
        t: 0.0,
        pose: None,
        path: src.path().join("frames/000001.png"),
    };
    let b = GtBox {
        frame: 1,
        x: 0.0,
        y: 0.0,
        w: 1.0,
        h: 2.0,
        ignore: false,
        track: None,
    };
    for (bad, want) in [
        (GtBox { w: 0.0, ..b }, "positive size"),
        (GtBox { x: f64::NAN, ..b }, "positive size"),
        (GtBox { frame: 2, ..b }, "filed under frame 1"),
    ] {
        let r = Route {
            frames: vec![frame.clone()],
            gt: [(1, vec![b, bad])].into_iter().collect(),
        };
        let out = TempDir::new().unwrap();
        let e = r.write(&out.path().join("x")).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
}
