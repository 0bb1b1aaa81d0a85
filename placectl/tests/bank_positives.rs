//! `bank build --positives DIR`: place models take their positives from a directory of
//! INRIA-style crops instead of the mapping lap's people; a missing directory is a clear error.
//! `--positives-route R` takes them from another route's people (a missing route is named).
//! The other training options (both positive sets, jittered positives, seed negatives from
//! people-free images, mining them too, C, upsampled mining) each change the models, and the
//! defaults reproduce the plain build byte for byte.

mod common;
use common::placectl;
use std::path::Path;

/// A small offline demo (route, generic model) in `dir/demo`, and `n` 96x160 crops (a bright
/// figure on grey, as INRIA's train-pos-96x160 holds) in `dir/crops`.
fn demo_and_crops(dir: &Path, n: u32) -> (std::path::PathBuf, std::path::PathBuf) {
    let demo = dir.join("demo");
    let o = placectl(&[
        "demo",
        "--offline-only",
        "--frames-per-lap",
        "60",
        "--rounds",
        "1",
        "--out",
        demo.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let crops = dir.join("crops");
    std::fs::create_dir_all(&crops).unwrap();
    for k in 0..n {
        let img = image::RgbImage::from_fn(96, 160, |x, y| {
            if (36..60).contains(&x) && (16 + k..150).contains(&y) {
                image::Rgb([200, 60 + 20 * k as u8, 40])
            } else {
                image::Rgb([110, 110, 110])
            }
        });
        img.save(crops.join(format!("{k:03}.png"))).unwrap();
    }
    (demo, crops)
}

#[test]
fn positives_from_a_crop_directory_change_the_models() {
    let d = tempfile::tempdir().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (demo, crops) = demo_and_crops(d.path(), 6);
    let build = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "bank".to_string(),
            "build".into(),
            "--data".into(),
            s(&demo.join("route")),
            "--n".into(),
            "3".into(),
            "--rounds".into(),
            "1".into(),
            "--generic".into(),
            s(&demo.join("generic.model")),
            "--out".into(),
            s(out),
        ];
        a.extend(extra.iter().map(|x| x.to_string()));
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        placectl(&refs)
    };
    let a = d.path().join("lap.bank");
    let b = d.path().join("crops.bank");
    let o = build(&a, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = build(&b, &["--positives", &s(&crops)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(placectl(&["bank", "verify", &s(&b)]).status.success());
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let o = build(
        &d.path().join("x.bank"),
        &["--positives", &s(&d.path().join("nope"))],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope"));
    // Another route's people: a route that is not there is named.
    let o = build(
        &d.path().join("y.bank"),
        &["--positives-route", &s(&d.path().join("no-route"))],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-route"));
}

#[test]
fn training_options_each_change_the_models() {
    let d = tempfile::tempdir().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (demo, crops) = demo_and_crops(d.path(), 4);
    // People-free images: textured noise.
    let negs = d.path().join("negs");
    std::fs::create_dir_all(&negs).unwrap();
    for k in 0..3u32 {
        let img = image::RgbImage::from_fn(160, 120, |x, y| {
            let v = (x * 37 + y * 91 + k * 53).wrapping_mul(2_654_435_761) >> 24;
            image::Rgb([v as u8, (v / 2) as u8, 255 - v as u8])
        });
        img.save(negs.join(format!("{k:03}.png"))).unwrap();
    }
    let build = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "bank".to_string(),
            "build".into(),
            "--data".into(),
            s(&demo.join("route")),
            "--n".into(),
            "3".into(),
            "--rounds".into(),
            "1".into(),
            "--generic".into(),
            s(&demo.join("generic.model")),
            "--limit".into(),
            "4".into(),
            "--out".into(),
            s(out),
        ];
        a.extend(extra.iter().map(|x| x.to_string()));
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        let o = placectl(&refs);
        assert!(
            o.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        // The first map frame's model, as the builder wrote it.
        let work = d.path().join(format!(
            "{}.work",
            out.file_name().unwrap().to_str().unwrap()
        ));
        let mut models: Vec<_> = std::fs::read_dir(&work)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "model"))
            .collect();
        models.sort();
        assert_eq!(models.len(), 4, "{extra:?}");
        models
            .iter()
            .map(|p| std::fs::read(p).unwrap())
            .collect::<Vec<_>>()
    };
    let negs_s = s(&negs);
    let crops_s = s(&crops);
    let world_s = s(&demo.join("training-world"));
    let base = build(&d.path().join("base.bank"), &[]);
    let defaults = build(
        &d.path().join("defaults.bank"),
        &[
            "--c",
            "100",
            "--per-image",
            "25",
            "--seed-windows",
            "10",
            "--jitter",
            "0",
        ],
    );
    assert_eq!(base, defaults, "explicit defaults build the same models");
    let variants: Vec<(&str, Vec<&str>)> = vec![
        ("both", vec!["--positives", &crops_s, "--map-positives"]),
        ("route", vec!["--positives-route", &world_s]),
        (
            "route+map",
            vec!["--positives-route", &world_s, "--map-positives"],
        ),
        ("jitter", vec!["--jitter", "2"]),
        ("seed", vec!["--seed-negatives", &negs_s]),
        (
            "mine",
            vec!["--seed-negatives", &negs_s, "--mine-seed-images"],
        ),
        (
            "seed-step",
            vec!["--seed-negatives", &negs_s, "--seed-frame-step", "2"],
        ),
        // A route recording as seed negatives (its people kept out), every frame or every 3rd.
        ("seed-route", vec!["--seed-negatives", &world_s]),
        (
            "seed-route-step",
            vec!["--seed-negatives", &world_s, "--seed-frame-step", "3"],
        ),
        (
            "mine-route",
            vec![
                "--seed-negatives",
                &world_s,
                "--seed-frame-step",
                "3",
                "--mine-seed-images",
            ],
        ),
        ("c", vec!["--c", "0.5"]),
        ("up", vec!["--mine-min-height", "30"]),
        ("step", vec!["--frame-step", "2"]),
    ];
    let mut seen = vec![base];
    for (name, extra) in &variants {
        let m = build(&d.path().join(format!("{name}.bank")), extra);
        assert!(!seen.contains(&m), "{name} changed nothing");
        seen.push(m);
    }
    // Options that need another option, or a bad value, are refused by name.
    let refused = |extra: &[&str], named: &str| {
        let (route, generic, out) = (
            s(&demo.join("route")),
            s(&demo.join("generic.model")),
            s(&d.path().join("bad.bank")),
        );
        let mut a = vec![
            "bank",
            "build",
            "--data",
            &route,
            "--generic",
            &generic,
            "--out",
            &out,
        ];
        a.extend_from_slice(extra);
        let o = placectl(&a);
        assert!(!o.status.success(), "{extra:?} was accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(named), "{extra:?}: {err}");
    };
    refused(&["--mine-seed-images"], "--seed-negatives");
    refused(
        &["--seed-negatives", &world_s, "--seed-frame-step", "0"],
        "--seed-frame-step",
    );
}
