//! The boosted model kind through `placectl` as a user runs it: importing the toolbox's INRIA
//! detector (`../shared/golden/acf-detect/detector_inria.json`), describing it, the MATLAB /
//! Octave exporter (`detector/assets/acf_export_json.m`) round trip, and `placectl detect`
//! with the model file and with a boosted bank's place models, against the engine called
//! directly.

mod common;
use common::{placectl, placectl_ok, tmpdir};
use placed_detector::boosted::{AcfDetector, BoostedModel, TreeArrays, acf_detector_from_json};
use placed_detector::detect::DetectorConfig;
use placed_detector::image::RgbImage;
use placed_detector::model::{AnyDetector, AnyModel};
use placed_model_bank::bank::{BankMeta, PlaceEntry, TrainingSummary, write_boosted_bank_bytes};
use placed_model_bank::{BoostedFile, ModelFile};
use std::path::{Path, PathBuf};
use std::process::Command;

fn golden() -> Option<PathBuf> {
    placed_testkit::shared_with("golden/acf-detect", &["detector_inria.json"])
}

fn import(json: &Path, out: &Path) {
    placectl_ok(&[
        "model",
        "import-acf",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
}

#[test]
fn import_acf_writes_a_boosted_model_that_describes_itself() {
    let Some(g) = golden() else { return };
    let dir = tmpdir("boosted-import");
    let m = dir.join("inria.model");
    import(&g.join("detector_inria.json"), &m);
    let v: serde_json::Value =
        serde_json::from_str(&placectl_ok(&["model", m.to_str().unwrap()])).unwrap();
    assert_eq!(v["kind"], "boosted");
    assert_eq!(v["trees"], 2048);
    assert_eq!(v["depth"], 2);
    assert_eq!(v["full_depth2"], true);
    assert_eq!(v["window_px"], serde_json::json!([64.0, 128.0]));
    assert_eq!(v["object_px"], serde_json::json!([41.0, 100.0]));
    assert_eq!(v["cascade"]["casc_thr"], -1.0);
    assert_eq!(v["pad"], serde_json::json!([16, 12]));
    assert_eq!(v["pyramid"]["n_per_oct"], 8);
    // The file holds exactly the JSON's trees.
    let text = std::fs::read_to_string(g.join("detector_inria.json")).unwrap();
    let want = acf_detector_from_json(&text).unwrap();
    let got = BoostedFile::read(&m).unwrap();
    assert_eq!(got.detector.model.trees(), want.model.trees());
    assert_eq!(got.detector.pyramid, want.pyramid);
    // A linear-only reader says what it found.
    let e = ModelFile::read(&m).unwrap_err().to_string();
    assert!(e.contains("boosted model; linear model needed"), "{e}");
    // A damaged JSON is an error naming the file, not a panic.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, &text[..text.len() / 2]).unwrap();
    let o = placectl(&[
        "model",
        "import-acf",
        bad.to_str().unwrap(),
        "--out",
        dir.join("x.model").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.json") && err.contains("not JSON"),
        "{err}"
    );
    assert!(!dir.join("x.model").exists());
}

/// `acf_export_json.m` run by Octave on the detector rebuilt from the golden JSON (as MATLAB
/// holds it: typed arrays in a struct) writes a file that imports to the same trees.
#[test]
fn the_octave_exporter_round_trips_the_inria_detector() {
    let Some(g) = golden() else { return };
    if !placed_testkit::require(
        placed_testkit::command_succeeds("octave-cli", &["--version"]),
        "octave-cli not found",
        "apt-get install octave",
    ) {
        return;
    }
    let dir = tmpdir("boosted-octave");
    let out = dir.join("exported.json");
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../detector/assets");
    let script = format!(
        "addpath('{}');\n\
         j = jsondecode(fileread('{}'));\n\
         clf = j.clf; names = fieldnames(clf);\n\
         for i = 1:numel(names)\n\
           v = clf.(names{{i}});\n\
           if isstruct(v) && isfield(v, 'data')\n\
             cls = 'double';\n\
             if strncmp(v.dtype, 'uint32', 6), cls = 'uint32'; elseif strncmp(v.dtype, 'single', 6), cls = 'single'; end\n\
             clf.(names{{i}}) = cast(reshape(v.data, v.shape(:)'), cls);\n\
           end\n\
         end\n\
         acf_export_json(struct('clf', clf, 'opts', j.opts, 'info', j.info), '{}');\n",
        assets.display(),
        g.join("detector_inria.json").display(),
        out.display()
    );
    let o = Command::new("octave-cli")
        .args(["--no-gui", "--no-init-file", "--eval", &script])
        .output()
        .unwrap();
    assert!(
        out.exists(),
        "octave wrote nothing: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = dir.join("exported.model");
    import(&out, &m);
    let text = std::fs::read_to_string(g.join("detector_inria.json")).unwrap();
    let want = acf_detector_from_json(&text).unwrap();
    let got = BoostedFile::read(&m).unwrap();
    assert_eq!(got.detector.model.trees(), want.model.trees());
    assert_eq!(got.detector.pyramid, want.pyramid);
    assert_eq!(got.detector.nms_overlap, want.nms_overlap);
}

/// The first `n` trees of `m` (a model the soft cascade scores differently).
fn first_trees(m: &BoostedModel, n: usize) -> BoostedModel {
    let t = m.trees();
    let k = n * t.nodes;
    let trees = TreeArrays {
        nodes: t.nodes,
        fids: t.fids[..k].to_vec(),
        thrs: t.thrs[..k].to_vec(),
        child: t.child[..k].to_vec(),
        hs: t.hs[..k].to_vec(),
        tree_depth: t.tree_depth,
    };
    BoostedModel::new(
        m.geometry().clone(),
        m.channels(),
        m.casc_thr(),
        m.pad(),
        trees,
    )
    .unwrap()
}

fn detect(args: &[&str]) -> String {
    placectl_ok(&[&["detect"], args].concat());
    std::fs::read_to_string(args[args.iter().position(|a| *a == "--out").unwrap() + 1]).unwrap()
}

/// `placectl detect --model` and `--bank --place` with boosted models give what the engine
/// gives, the bank's place model being exactly its own model file.
#[test]
fn detect_runs_boosted_models_and_banks() {
    let Some(g) = golden() else { return };
    let Some(frames) =
        placed_testkit::shared_with("data/pets09-s2l1/frames", &["000398.jpg", "000399.jpg"])
    else {
        return;
    };
    let dir = tmpdir("boosted-detect");
    let images = dir.join("frames");
    std::fs::create_dir_all(&images).unwrap();
    for f in ["000398.jpg", "000399.jpg"] {
        std::fs::copy(frames.join(f), images.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(g.join("detector_inria.json")).unwrap();
    let inria = acf_detector_from_json(&text).unwrap();
    let half = AcfDetector {
        model: first_trees(&inria.model, 512),
        ..inria.clone()
    };
    let half_file = dir.join("half.model");
    BoostedFile {
        detector: half.clone(),
        meta: Default::default(),
    }
    .write(&half_file)
    .unwrap();
    let entry = |frame| PlaceEntry {
        frame,
        lap: 1,
        t: frame as f64,
        pose: None,
        appearance: vec![],
        bias: 0.0,
        summary: TrainingSummary::default(),
        crc: 0,
    };
    let (e1, e2) = (entry(7), entry(9));
    let quarter = first_trees(&inria.model, 256);
    let bank = dir.join("b.bank");
    let bytes = write_boosted_bank_bytes(
        BankMeta::of_boosted(&inria, "time-n10"),
        &inria.model,
        &[(&e1, &half.model), (&e2, &quarter)],
    )
    .unwrap();
    std::fs::write(&bank, bytes).unwrap();
    let info: serde_json::Value =
        serde_json::from_str(&placectl_ok(&["bank", "info", bank.to_str().unwrap()])).unwrap();
    assert_eq!(info["kind"], "boosted");
    assert_eq!(info["models"], 2);
    placectl_ok(&["bank", "verify", bank.to_str().unwrap()]);

    let img = images.to_str().unwrap();
    let csv = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let by_file = detect(&[
        "--model",
        half_file.to_str().unwrap(),
        "--images",
        img,
        "--out",
        &csv("file.csv"),
    ]);
    let by_bank = detect(&[
        "--bank",
        bank.to_str().unwrap(),
        "--place",
        "7",
        "--images",
        img,
        "--out",
        &csv("bank.csv"),
    ]);
    assert_eq!(
        by_file, by_bank,
        "the bank's place model is the model file's"
    );
    let fallback = detect(&[
        "--bank",
        bank.to_str().unwrap(),
        "--place",
        "fallback",
        "--images",
        img,
        "--out",
        &csv("fb.csv"),
    ]);
    assert_ne!(fallback, by_bank, "another model, other boxes");
    // The engine directly: the same boxes (the CSV rounds boxes to 2 decimals, scores to 5).
    let mut det = AnyDetector::new();
    let mut out = Vec::new();
    let model = AnyModel::from(half);
    let im = RgbImage::open(&images.join("000398.jpg")).unwrap();
    det.detect(&im.view(), &model, &DetectorConfig::default(), &mut out)
        .unwrap();
    let rows: Vec<&str> = by_file
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("398,"))
        .collect();
    assert!(!out.is_empty());
    assert_eq!(rows.len(), out.len());
    for (row, d) in rows.iter().zip(&out) {
        let v: Vec<f64> = row.split(',').map(|x| x.parse().unwrap()).collect();
        let near = |a: f64, b: f32, tol: f64| (a - b as f64).abs() <= tol;
        assert!(
            near(v[1], d.x, 0.006)
                && near(v[2], d.y, 0.006)
                && near(v[3], d.w, 0.006)
                && near(v[4], d.h, 0.006)
                && near(v[5], d.score, 6e-6),
            "{row} vs {d:?}"
        );
    }
    // Linear-only options are refused for a boosted model.
    let o = placectl(&[
        "detect",
        "--model",
        half_file.to_str().unwrap(),
        "--images",
        img,
        "--out",
        &csv("x.csv"),
        "--cascade",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("for linear models"));
}

/// `train generic --kind boosted` runs the `acfTrain` protocol and writes a boosted model
/// that `placectl model` describes and `placectl detect` runs.
#[test]
fn train_generic_kind_boosted_writes_a_boosted_model() {
    let Some(pos) = placed_testkit::shared("data/inria-person/train-pos-96x160") else {
        return;
    };
    let Some(neg) = placed_testkit::shared("data/negatives") else {
        return;
    };
    let dir = tmpdir("boosted-train");
    let m = dir.join("b.model");
    placectl_ok(&[
        "train",
        "generic",
        "--kind",
        "boosted",
        "--max-positives",
        "200",
        "--positives",
        pos.to_str().unwrap(),
        "--negatives",
        neg.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&placectl_ok(&["model", m.to_str().unwrap()])).unwrap();
    assert_eq!(v["kind"], "boosted");
    assert_eq!(v["trees"], 2048);
    assert_eq!(v["depth"], 2);
    assert_eq!(v["meta"]["stages"], "[32, 128, 512, 2048]");
    let o = placectl(&[
        "train",
        "generic",
        "--kind",
        "boosted",
        "--geometry",
        "caltech",
        "--out",
        dir.join("x.model").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("INRIA window"));
}
