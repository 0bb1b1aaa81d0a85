//! `placectl` as a user runs it: real processes, real files.

mod common;
use common::{placectl, tmpdir, write_model};
use placed_detector::params::ModelGeometry;
use std::path::Path;
use std::process::{Command, Output};

/// `placectl detect --model MODEL --images IMAGES --out OUT EXTRA...`.
fn detect(model: &Path, images: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "detect",
        "--model",
        model.to_str().unwrap(),
        "--images",
        images.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    placectl(&args)
}

/// A model that responds to vertical edges in the magnitude channel: a bright upright bar on a
/// dark background scores high where the bar sits in the middle of the window.
fn bar_model(path: &Path) {
    let g = ModelGeometry::inria();
    let (cw, ch) = (g.cells_w(), g.cells_h());
    let mut w = vec![0f32; cw * ch * 10];
    for dy in 4..ch - 4 {
        for dx in 0..cw {
            let v = if (6..10).contains(&dx) { 0.2 } else { -0.1 };
            w[(ch + dy) * cw + dx] = 0.0; // U
            w[dy * cw + dx] = v; // L: bright bar in the middle
        }
    }
    write_model(path, g, w);
}

fn bar_image(path: &Path, x0: u32) {
    let img = image::RgbImage::from_fn(320, 240, |x, y| {
        if (x0..x0 + 24).contains(&x) && (60..200).contains(&y) {
            image::Rgb([230, 230, 230])
        } else {
            image::Rgb([20, 25, 30])
        }
    });
    img.save(path).unwrap();
}

#[test]
fn detect_writes_numbered_frames_and_respects_ranges() {
    let d = tmpdir("detect");
    let model = d.join("bar.model");
    bar_model(&model);
    let imgs = d.join("frames");
    std::fs::create_dir_all(&imgs).unwrap();
    bar_image(&imgs.join("000010.png"), 100);
    bar_image(&imgs.join("000011.png"), 200);
    let out = d.join("dets.csv");
    let o = detect(&model, &imgs, &out, &["--min-height", "100"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(&out).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("frame,x,y,w,h,score"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().any(|r| r[0] == 10.0) && rows.iter().any(|r| r[0] == 11.0));
    // The best box of each frame is centred on its bar.
    for (frame, bar) in [(10.0, 112.0), (11.0, 212.0)] {
        let best = rows
            .iter()
            .filter(|r| r[0] == frame)
            .max_by(|a, b| a[5].total_cmp(&b[5]))
            .unwrap();
        let cx = best[1] + best[3] / 2.0;
        assert!(
            (cx - bar).abs() < 12.0,
            "frame {frame}: best box centre {cx}, bar at {bar}"
        );
    }
    // The 8-bit screen with a wide margin finds the same boxes, with the same scores to
    // rounding.
    let screened = d.join("screened.csv");
    let o = detect(
        &model,
        &imgs,
        &screened,
        &["--min-height", "100", "--quant-margin", "2"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let srows: Vec<Vec<f64>> = std::fs::read_to_string(&screened)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(srows.len(), rows.len());
    for (a, b) in rows.iter().zip(&srows) {
        assert_eq!(a[..5], b[..5], "{a:?} {b:?}");
        assert!(
            (a[5] - b[5]).abs() <= 1e-3 * (1.0 + a[5].abs()),
            "{a:?} {b:?}"
        );
    }
    // --frames keeps only the range.
    let o = detect(&model, &imgs, &out, &["--frames", "11-11"]);
    assert!(o.status.success());
    let csv = std::fs::read_to_string(&out).unwrap();
    assert!(csv.lines().skip(1).all(|l| l.starts_with("11,")), "{csv}");
    // eval reads what detect wrote.
    let gt = d.join("gt.csv");
    std::fs::write(&gt, "frame,x,y,w,h,ignore\n11,190,60,44,140,0\n").unwrap();
    let o = placectl(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        "--dets",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["ap"].as_f64().is_some(), "{v}");
    // --compare evaluates another file the same way and draws both on one figure.
    let plots = d.join("plots");
    let o = placectl(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        "--dets",
        out.to_str().unwrap(),
        "--compare",
        &format!("again={}", out.display()),
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(w["compare"]["again"]["ap"], v["ap"]);
    // The same file finds the same people: none found by one only.
    let people = &w["compare"]["again"]["people"];
    assert_eq!(people["first_only"], 0, "{people}");
    assert_eq!(people["second_only"], 0, "{people}");
    assert_eq!(people["both"], v["counts"]["gt_matched_tp"], "{people}");
    for f in [
        "compare_pr.png",
        "compare_pr.svg",
        "compare_roc.png",
        "pr.png",
        "summary.json",
    ] {
        assert!(plots.join(f).is_file(), "{f} missing");
    }
    let o = placectl(&[
        "eval",
        "--gt",
        gt.to_str().unwrap(),
        "--dets",
        out.to_str().unwrap(),
        "--compare",
        "no-equals-sign",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = placectl(&["model", model.to_str().unwrap()]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["n_weights"], 5120);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_inputs_are_clear_errors_with_exit_2() {
    let d = tmpdir("bad");
    let model = d.join("bar.model");
    bar_model(&model);
    let img = d.join("a.png");
    bar_image(&img, 50);
    let out = d.join("o.csv");
    let run = |m: &Path, i: &Path| detect(m, i, &out, &[]);
    let check = |o: Output, needle: &str| {
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "expected {needle:?} in {e}");
    };
    check(run(&d.join("missing.model"), &img), "missing.model");
    let mut bytes = std::fs::read(&model).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    let corrupt = d.join("corrupt.model");
    std::fs::write(&corrupt, &bytes).unwrap();
    check(run(&corrupt, &img), "checksum");
    std::fs::write(&corrupt, &bytes[..n / 3]).unwrap();
    check(run(&corrupt, &img), "truncated");
    check(run(&img, &img), "not a placed model");
    let bad = d.join("bad.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\n garbage").unwrap();
    check(run(&model, &bad), "bad.png");
    check(run(&model, &d.join("nowhere")), "no such file");
    let o = detect(&model, &img, &out, &["--frames", "9-3"]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn demo_runs_end_to_end_and_its_numbers_match_a_separate_eval() {
    let d = tmpdir("demo");
    let out = d.join("demo");
    let o = placectl(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--frames-per-lap",
        "60",
        "--rounds",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frames_scored"], 60);
    let ap = v["accuracy_lap2"]["ap"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&ap));
    // The emitted detections, evaluated on their own, give the same numbers.
    let frames: Vec<u64> = std::fs::read_to_string(out.join("route/route.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1) == Some("2"))
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    let range = format!(
        "{}-{}",
        frames.iter().min().unwrap(),
        frames.iter().max().unwrap()
    );
    let o = placectl(&[
        "eval",
        "--gt",
        out.join("route/gt.csv").to_str().unwrap(),
        "--dets",
        out.join("dets-generic-lap2.csv").to_str().unwrap(),
        "--frames",
        &range,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(e["ap"].as_f64().unwrap(), ap);
    assert_eq!(e["lamr"], v["accuracy_lap2"]["lamr"]);
    assert!(out.join("generic.model").is_file() && out.join("eval-generic-lap2/pr.png").is_file());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn places_lists_the_nearest_frames_of_the_mapping_lap() {
    let d = tmpdir("places");
    let route = d.join("route");
    let o = placectl(&[
        "dataset",
        "synth",
        "--out",
        route.to_str().unwrap(),
        "--frames-per-lap",
        "60",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = placectl(&[
        "places",
        "--data",
        route.to_str().unwrap(),
        "--frames",
        "10,30",
        "--n",
        "3",
        "--place",
        "time,mi",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["lap_frames"], 60);
    for f in ["10", "30"] {
        let time: Vec<u64> = v["places"][f]["time"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        let n: u64 = f.parse().unwrap();
        assert_eq!(time, vec![n, n - 1, n + 1], "time place of {f}");
        let mi = v["places"][f]["mi"].as_array().unwrap();
        assert_eq!(mi.len(), 3);
        assert_eq!(mi[0].as_u64(), Some(n));
    }
    let o = placectl(&[
        "places",
        "--data",
        route.to_str().unwrap(),
        "--frames",
        "100000",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = placectl(&[
        "places",
        "--data",
        route.to_str().unwrap(),
        "--frames",
        "10",
        "--place",
        "colour",
    ]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bank_info_and_verify_catch_corruption() {
    use placed_model_bank::bank::{BankMeta, PlaceEntry, TrainingSummary, write_bank};
    let d = tmpdir("bank");
    let g = ModelGeometry::caltech();
    let n = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(&g, 10, [0.0, 0.15, 0.15], "time-n10", -1.0);
    let places: Vec<(PlaceEntry, Vec<f32>)> = (0..4)
        .map(|k| {
            let e = PlaceEntry {
                frame: 10 + k,
                lap: 1,
                t: k as f64,
                pose: None,
                appearance: vec![],
                bias: 0.5,
                summary: TrainingSummary {
                    rounds: 2,
                    converged: k % 2 == 0,
                    negatives: 50,
                    train_errors: (k > 0).then_some([0, k - 1]),
                    false_positives: (k == 2).then_some(3),
                    held_out: None,
                },
                crc: 0,
            };
            (e, vec![0.01 * k as f32; n])
        })
        .collect();
    let path = d.join("route.bank");
    write_bank(&path, meta, &vec![0.02; n], &places).unwrap();
    let o = placectl(&["bank", "info", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["models"], 4);
    assert_eq!(v["converged_models"], 2);
    // Training errors: frame 10 unrecorded, 11 separable ([0, 0]), 12 and 13 not.
    assert_eq!(v["separable_models"], 1);
    assert_eq!(v["not_separable_models"], 2);
    assert_eq!(v["training_errors_unrecorded"], 1);
    // Frame 12 converged with false positives left: stalled (11 and 13 hit the cap; 10's were
    // not recorded).
    assert_eq!(v["stalled_models"], 1);
    assert!(
        placectl(&["bank", "verify", path.to_str().unwrap()])
            .status
            .success()
    );
    // `bench detect` times a bank's place model, as `detect --bank` scores with it.
    let bench = |place: &str| {
        placectl(&[
            "bench",
            "detect",
            "--bank",
            path.to_str().unwrap(),
            "--place",
            place,
            "--sizes",
            "160x128",
            "--iters",
            "1",
            "--hog",
            "skip",
        ])
    };
    let o = bench("12");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("place 12, 32x64 window"), "{out}");
    assert!(out.contains("| synthetic 160x128 "), "{out}");
    let o = bench("99");
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("no place model for map frame 99"), "{e}");
    let bytes = std::fs::read(&path).unwrap();
    let check = |b: &[u8], needle: &str| {
        let p = d.join("bad.bank");
        std::fs::write(&p, b).unwrap();
        let o = placectl(&["bank", "verify", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "expected {needle:?} in {e}");
    };
    let mut flipped = bytes.clone();
    let last = flipped.len() - 64 * 2; // inside the last weight block's data
    flipped[last] ^= 0x20;
    check(&flipped, "checksum");
    check(&bytes[..bytes.len() / 2], "truncated");
    // The old format (v1, canonical-order blocks) and a future one are both refused by name.
    for v in [1u8, 99] {
        let mut other = bytes.clone();
        other[8] = v;
        check(&other, "version");
    }
    let mut hdr = bytes.clone();
    hdr[40] ^= 1;
    check(&hdr, "checksum");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bank_build_resumes_after_a_kill_and_shards_merge_to_the_same_bank() {
    let d = tmpdir("build");
    let route = d.join("route");
    let demo = d.join("demo");
    let o = placectl(&[
        "dataset",
        "synth",
        "--out",
        route.to_str().unwrap(),
        "--frames-per-lap",
        "60",
        "--seed",
        "3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A generic model to warm-start from (the demo's, at a tiny scale).
    let o = placectl(&[
        "demo",
        "--out",
        demo.to_str().unwrap(),
        "--frames-per-lap",
        "60",
        "--rounds",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let generic = demo.join("generic.model");
    let build = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "bank",
            "build",
            "--data",
            route.to_str().unwrap(),
            "--n",
            "3",
            "--rounds",
            "2",
            "--generic",
            generic.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = placectl(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    // Uninterrupted.
    let whole = d.join("whole.bank");
    build(&whole, &[]);
    let reference = std::fs::read(&whole).unwrap();
    assert!(
        placectl(&["bank", "verify", whole.to_str().unwrap()])
            .status
            .success()
    );
    // Killed midway, then run again: the finished models are kept, the rest built.
    let killed = d.join("killed.bank");
    let work = d.join("killed.bank.work");
    let mut child = Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args([
            "bank",
            "build",
            "--data",
            route.to_str().unwrap(),
            "--n",
            "3",
            "--rounds",
            "2",
            "--generic",
            generic.to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // The finished models in the work folder: file name -> inode (each is written to a
    // temporary file and renamed, so a rebuilt model is another inode).
    let models = || -> std::collections::BTreeMap<String, u64> {
        use std::os::unix::fs::MetadataExt;
        std::fs::read_dir(&work)
            .map(|r| {
                r.filter_map(|e| e.ok())
                    .filter(|e| e.path().extension().is_some_and(|x| x == "model"))
                    .map(|e| {
                        let ino = e.metadata().map(|m| m.ino()).unwrap_or(0);
                        (e.file_name().to_string_lossy().into_owned(), ino)
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    // Killed as soon as five of the 60 models are done (at most ten minutes, for a hung build).
    let t0 = std::time::Instant::now();
    while models().len() < 5 {
        if let Some(s) = child.try_wait().unwrap() {
            panic!("the build ended before it could be killed: {s:?}");
        }
        assert!(t0.elapsed().as_secs() < 600, "the build made no progress");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    // It really was interrupted: killed (not exited), no bank, part of the models done.
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGKILL), "{status:?}");
    assert!(
        !killed.exists(),
        "a killed build must not have written the bank"
    );
    let kept = models();
    assert!(
        (5..60).contains(&kept.len()),
        "{} of 60 models done when killed",
        kept.len()
    );
    build(&killed, &[]);
    assert_eq!(
        std::fs::read(&killed).unwrap(),
        reference,
        "resumed build differs from an uninterrupted one"
    );
    // It resumed: the models finished before the kill are the same files, not rebuilt.
    let after = models();
    for (name, ino) in &kept {
        assert_eq!(after.get(name), Some(ino), "{name} was rebuilt");
    }
    // Two shards in their own folders, merged.
    let s0 = d.join("s0.bank");
    let s1 = d.join("s1.bank");
    build(&s0, &["--shard", "0/2"]);
    build(&s1, &["--shard", "1/2"]);
    assert!(
        !s0.exists() && !s1.exists(),
        "a shard alone must not write a bank"
    );
    let merged = d.join("merged.bank");
    let o = placectl(&[
        "bank",
        "merge",
        "--data",
        route.to_str().unwrap(),
        "--generic",
        generic.to_str().unwrap(),
        "--place",
        "time-n3",
        "--from",
        d.join("s0.bank.work").to_str().unwrap(),
        "--from",
        d.join("s1.bank.work").to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        reference,
        "merged shards differ from a single build"
    );
    // A pool smaller than one round's mining (3 frames x 25 per frame) is warned about.
    let small = d.join("small.bank");
    let o = placectl(&[
        "bank",
        "build",
        "--data",
        route.to_str().unwrap(),
        "--n",
        "3",
        "--rounds",
        "1",
        "--limit",
        "1",
        "--max-negatives",
        "50",
        "--generic",
        generic.to_str().unwrap(),
        "--out",
        small.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("warning: a mining round can add 75 negatives"),
        "{e}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}
