//! `bank build --positives DIR`: place models take their positives from a directory of
//! INRIA-style crops instead of the mapping lap's people; a missing directory is a clear error.

use std::path::Path;
use std::process::Command;

fn placectl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn positives_from_a_crop_directory_change_the_models() {
    let d = tempfile::tempdir().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let demo = d.path().join("demo");
    let o = placectl(&[
        "demo",
        "--offline-only",
        "--frames-per-lap",
        "60",
        "--rounds",
        "1",
        "--out",
        &s(&demo),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A few 96x160 crops (a bright figure on grey), as INRIA's train-pos-96x160 holds.
    let crops = d.path().join("crops");
    std::fs::create_dir_all(&crops).unwrap();
    for k in 0..6u32 {
        let img = image::RgbImage::from_fn(96, 160, |x, y| {
            let inside = (36..60).contains(&x) && (16 + k..150).contains(&y);
            if inside {
                image::Rgb([200, 60 + 20 * k as u8, 40])
            } else {
                image::Rgb([110, 110, 110])
            }
        });
        img.save(crops.join(format!("{k:03}.png"))).unwrap();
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
}
