//! The paper's shape, from a clean clone: `placectl experiment` on the 300-frame cut-out route
//! (300 frames per lap, half the decoy groups life-size cut-outs of people, a model every 10
//! map frames; the generic model the demo's, trained by the experiment) shows what Hawke et al.
//! report: place models with N = 10–100 at least 0.20 AP above the generic model, N = 1 below
//! them, the whole-lap model below every one of them, and mining that does not converge (the
//! paper's way: false positives left) more often as N grows.
//!
//! Not in the default suite (the experiment's end-to-end run there is `experiment.rs`); run it
//! with `cargo test --release -p placectl --test paper_shape -- --ignored`.
//!
//! This is the "paper's shape in 4 minutes" run of docs/results/2026-12-synthetic.md, forward
//! direction (map lap 1, test lap 2); about 3 minutes in release on 2 cores (a debug build
//! takes many times longer). The verdicts are read from
//! `report.json`'s `shape`, which the tiny experiment test checks against the evaluator; here
//! the per-N APs are printed so a failure shows what moved.

mod common;
use common::{placectl_ok, tmpdir};
use serde_json::Value;

#[test]
#[ignore = "a long experiment run (about 3 minutes): cargo test --release -p placectl --test paper_shape -- --ignored"]
fn cutout_route_shows_the_papers_shape() {
    let d = tmpdir("shape");
    let route = d.join("route300c");
    let rep = d.join("rep300c");
    let (r, o) = (route.to_str().unwrap(), rep.to_str().unwrap());
    placectl_ok(&[
        "dataset",
        "synth",
        "--out",
        r,
        "--frames-per-lap",
        "300",
        "--decoy-cutouts",
        "0.5",
    ]);
    placectl_ok(&[
        "experiment",
        "--data",
        r,
        "--n",
        "1,10,100,lap",
        "--place",
        "time",
        "--stride",
        "10",
        "--rounds",
        "20",
        "--avoid-iou",
        "0.4",
        "--map-laps",
        "1",
        "--out",
        o,
    ]);
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    let shapes = report["shape"].as_array().unwrap();
    assert_eq!(shapes.len(), 1, "one mapping lap");
    let sh = &shapes[0];
    eprintln!("{}", serde_json::to_string_pretty(sh).unwrap());
    assert_eq!(
        (sh["map_lap"].as_u64(), sh["test_lap"].as_u64()),
        (Some(1), Some(2))
    );
    let gains = sh["gains"].as_array().unwrap();
    assert_eq!(gains.len(), 2, "N=10 and N=100: {sh}");
    assert_eq!(sh["gain_met"], true, "N=10-100 >= generic + 0.20 AP: {sh}");
    assert_eq!(sh["n1_below"], true, "N=1 below N=10-100: {sh}");
    assert_eq!(
        sh["whole_lap_falls"], true,
        "the whole lap below N=10-100: {sh}"
    );
    assert_eq!(
        sh["not_converged_rises"], true,
        "non-converged HNM rising with N: {sh}"
    );
    // Not checked: the paper's full-lap model also fell below its generic one. Here the
    // generic model never saw a cut-out and fires on all of them, so no place model falls
    // that far (the table in docs/results/2026-12-synthetic.md; `whole_lap_below_generic` in
    // the report).
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("rising with N, as in the paper"), "{md}");
    let _ = std::fs::remove_dir_all(&d);
}
