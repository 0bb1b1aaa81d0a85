//! The real data: MOTChallenge's public ACF detections on PETS 2009 S2.L1, frames 398-795, through
//! the `placectl eval` entry point.

mod common;

use clap::Parser;
use placed_eval::cli::{EvalArgs, run_cli};

#[derive(Parser)]
struct Cmd {
    #[command(flatten)]
    eval: EvalArgs,
}

#[test]
fn pets09_public_acf_detections() {
    let Some(dir) = common::shared_dir("data/pets09-s2l1") else {
        return;
    };
    // Set PLACED_EVAL_OUT=DIR to keep the report (plots, CSV) for a look.
    let tmp = tempfile::tempdir().unwrap();
    let out = std::env::var_os("PLACED_EVAL_OUT").map_or(tmp.path().to_path_buf(), Into::into);
    let gt = dir.join("gt.csv");
    let dets = dir.join("acf-public-dets.csv");
    let cmd = Cmd::parse_from([
        "eval".as_ref(),
        "--gt".as_ref(),
        gt.as_os_str(),
        "--dets".as_ref(),
        dets.as_os_str(),
        "--frames".as_ref(),
        "398-795".as_ref(),
        "--plot".as_ref(),
        out.as_os_str(),
    ]);
    let v = run_cli(&cmd.eval).unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&v).unwrap());
    let get = |k: &str| v[k].as_f64().unwrap();
    assert_eq!(v["n_frames"], 398);
    // The expected metrics of these public detections on these frames (3 decimals).
    let near = |k: &str, want: f64| {
        let got = get(k);
        assert!(
            (got - want).abs() < 5e-4,
            "{k}: {got} vs expected about {want}"
        );
    };
    near("lamr", 0.380);
    near("max_f1", 0.899);
    near("ap", 0.868);
    near("ap_dbeval", 0.868);
    assert_eq!(v["counts"]["gt_total"], 2263);
    assert_eq!(v["counts"]["dt_total"], 2684);
    for f in placed_eval::report::REPORT_FILES {
        let p = out.join(f);
        assert!(std::fs::metadata(&p).unwrap().len() > 0, "{f} is empty");
    }
}
