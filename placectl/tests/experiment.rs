//! `placectl experiment` end to end at a tiny scale: a short synthetic route, small N, few mining
//! rounds, a model every few map frames. Checks the report's structure and that every number it
//! reports is what the evaluator computes, run separately here, on the detection files it wrote;
//! then that a rerun with one more N builds only the new banks.

mod common;
use common::{placectl_ok, tmpdir};
use placed_eval::{EvalOptions, FrameRange, FrameSelection, evaluate, read_dets, read_gt};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Re-evaluates one row of the report from its files, as `placectl eval` would.
fn reevaluate(e: &Value) -> placed_eval::EvalResult {
    let gt = read_gt(e["gt"].as_str().unwrap()).unwrap();
    let dets = read_dets(e["dets"].as_str().unwrap()).unwrap();
    let frames = match e["frames"].as_str() {
        Some(r) => FrameSelection::Range(r.parse::<FrameRange>().unwrap()),
        None => FrameSelection::Present,
    };
    evaluate(
        &gt,
        &dets,
        &EvalOptions {
            frames,
            ..EvalOptions::default()
        },
    )
    .unwrap()
}

/// Every file under `dir`, recursively.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

fn by_name<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["evaluations"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["name"] == name)
        .unwrap_or_else(|| panic!("no evaluation {name}"))
}

#[test]
fn tiny_experiment_reports_what_the_evaluator_says() {
    let d = tmpdir("tiny");
    let route = d.join("route");
    let rep = d.join("report");
    let (r, o) = (route.to_str().unwrap(), rep.to_str().unwrap());
    placectl_ok(&["dataset", "synth", "--out", r, "--frames-per-lap", "60"]);
    let common = [
        "experiment",
        "--data",
        r,
        "--out",
        o,
        "--place",
        "time,gist",
        "--rounds",
        "2",
        "--stride",
        "10",
        "--generic-frames-per-lap",
        "60",
        "--generic-rounds",
        "2",
    ];
    let mut args = common.to_vec();
    args.extend([
        "--n",
        "1,10,lap",
        "--target",
        "ap=0.99,lamr=0.01",
        "--target",
        "f1=0.99",
    ]);
    let stdout = placectl_ok(&args);
    let summary: Value = serde_json::from_str(&stdout).expect("JSON summary on stdout");
    assert!(summary["report"].as_str().unwrap().ends_with("report.md"));

    let report = read_json(&rep.join("report.json"));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("Table I") && md.contains("Table II"), "{md}");
    assert_eq!(report["localisation"]["method"], "pose");

    // Every detection file the report documents (docs/experiments.md), for both directions.
    for lap in [1, 2] {
        for name in [
            format!("generic-lap{lap}"),
            format!("time-n1-lap{lap}"),
            format!("time-n10-lap{lap}"),
            format!("gist-n10-lap{lap}"),
            format!("time-nlap-lap{lap}"),
            format!("capacity-time-n10-lap{lap}"),
            format!("capacity-gist-nlap-lap{lap}"),
            format!("generic-capacity-lap{lap}"),
        ] {
            let p = rep.join("dets").join(format!("{name}.csv"));
            let csv = std::fs::read_to_string(&p).unwrap_or_else(|_| panic!("{}", p.display()));
            assert!(csv.starts_with("frame,x,y,w,h,score\n"));
            // The test lap's files cover every frame of the lap; capacity only the built frames.
            let frames: std::collections::BTreeSet<u64> =
                read_dets(&p).unwrap().iter().map(|d| d.frame).collect();
            let e = by_name(&report, &name);
            assert_eq!(
                e["dets"].as_str().unwrap(),
                p.to_str().unwrap(),
                "{name}: report points at its file"
            );
            assert!(frames.len() <= e["frames_scored"].as_u64().unwrap() as usize);
            if name.contains("capacity") {
                assert_eq!(e["frames_scored"], 6, "{name}: 60 frames, stride 10");
                assert!(e["frames"].is_null());
            } else {
                assert_eq!(e["frames_scored"], 60, "{name}");
                let want = if lap == 1 { "1-60" } else { "61-120" };
                assert_eq!(e["frames"], want, "{name}");
            }
        }
    }

    // The route's decoys (a synthetic route writes decoys.csv: frame,x,y,w,h,ignore,track,kind).
    let decoys: Vec<placed_eval::Object> = std::fs::read_to_string(route.join("decoys.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            placed_eval::Object {
                frame: f[0].parse().unwrap(),
                bbox: [n(1), n(2), n(3), n(4)],
                label: f[7].to_string(),
            }
        })
        .collect();
    assert!(!decoys.is_empty());
    // Every number of the JSON and of the markdown tables is the evaluator's on the files.
    let evals = report["evaluations"].as_array().unwrap();
    assert_eq!(
        evals.len(),
        2 * (2 + 2 * 3 * 2),
        "generic + generic on the capacity frames + (place + capacity) x N x place"
    );
    for e in evals {
        let r = reevaluate(e);
        let s = &e["summary"];
        for (k, want) in [("ap", r.ap), ("lamr", r.lamr), ("max_f1", r.max_f1)] {
            // Equal up to serde_json's float parsing (it may be one ulp off the printed value).
            let got = s[k].as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-12,
                "{} {k}: {got} vs {want}",
                e["name"]
            );
        }
        assert_eq!(s["n_frames"].as_u64().unwrap(), r.n_frames, "{}", e["name"]);
        // What limits it, as the evaluator's diagnosis of the same files says.
        let want = placed_eval::diagnose(&r);
        let mut got: placed_eval::Diagnosis =
            serde_json::from_value(e["diagnosis"].clone()).unwrap();
        for (g, w) in [
            (&mut got.max_recall, want.max_recall),
            (&mut got.ap_ceiling, want.ap_ceiling),
        ] {
            // Up to serde_json's float parsing, as above.
            assert!((*g - w).abs() <= 1e-12, "{}: {g} vs {w}", e["name"]);
            *g = w;
        }
        assert_eq!(got, want, "{}", e["name"]);
        // Its background false positives on the route's decoys, as the evaluator attributes
        // them with the route's decoys.csv.
        let on: std::collections::BTreeMap<String, usize> =
            serde_json::from_value(e["background_on_decoys"].clone()).unwrap();
        assert_eq!(
            on,
            placed_eval::background_on_objects(&r, &decoys),
            "{}",
            e["name"]
        );
        assert_eq!(on.values().sum::<usize>(), want.top_false.background);
        assert_eq!(
            s["counts"]["dt_total"].as_u64().unwrap() as usize,
            r.counts.dt_total
        );
        // The test-lap rows appear in Table I/II with these numbers (3 decimals).
        if e["kind"] == "place" || e["kind"] == "generic" {
            let row = format!("| {:.3} | {:.3} | {:.3} |", r.ap, r.lamr, r.max_f1);
            assert!(md.contains(&row), "{}: {row} not in the report", e["name"]);
        }
        // Curves written for every row.
        let name = e["name"].as_str().unwrap();
        let pr =
            std::fs::read_to_string(rep.join("curves").join(format!("{name}.pr.csv"))).unwrap();
        assert_eq!(pr.lines().count(), r.pr.len() + 1, "{name}: PR curve rows");
        assert!(rep.join("curves").join(format!("{name}.roc.csv")).is_file());
    }
    // N=1 and the whole lap are one model for every place definition: identical files.
    for lap in [1, 2] {
        for n in ["1", "lap"] {
            let a = std::fs::read(rep.join(format!("dets/time-n{n}-lap{lap}.csv"))).unwrap();
            let b = std::fs::read(rep.join(format!("dets/gist-n{n}-lap{lap}.csv"))).unwrap();
            assert_eq!(a, b, "N={n} lap {lap}");
        }
    }
    // HNM convergence per bank, and wall time per stage.
    let banks = report["banks"].as_array().unwrap();
    assert_eq!(banks.len(), 2 * 4, "per lap: n1, time-n10, gist-n10, lap");
    for b in banks {
        let (m, c, h) = (
            b["models"].as_u64().unwrap(),
            b["converged"].as_u64().unwrap(),
            b["hit_round_cap"].as_u64().unwrap(),
        );
        assert_eq!(c + h, m);
        assert_eq!(m, if b["n"] == "lap" { 1 } else { 6 });
        // Every freshly built model records whether it separates its training set.
        let (s, ns) = (
            b["separable"].as_u64().unwrap(),
            b["not_separable"].as_u64().unwrap(),
        );
        assert_eq!(s + ns, m, "{}", b["bank"]);
        // Stalled models converged (the miner's way) but did not separate their negatives.
        let st = b["stalled"].as_u64().unwrap();
        assert!(st <= c.min(ns), "{}", b["bank"]);
        let (paper, cap_fp) = (
            b["converged_as_paper"].as_u64().unwrap(),
            b["hit_cap_with_false_positives"].as_u64().unwrap(),
        );
        assert_eq!(
            paper + st + cap_fp,
            m,
            "{}: every model recorded",
            b["bank"]
        );
        assert!(cap_fp <= h);
        assert_eq!(b["not_converged_as_paper"].as_u64().unwrap(), st + cap_fp);
        assert_eq!(b["false_positives_unrecorded"], 0, "{}", b["bank"]);
        assert_eq!(b["train_errors_unrecorded"], 0, "{}", b["bank"]);
        let errs = &b["mean_train_errors"];
        assert!(errs["positives"].as_f64().unwrap() >= 0.0);
        assert_eq!(
            ns == 0,
            errs["positives"].as_f64().unwrap() + errs["negatives"].as_f64().unwrap() == 0.0,
            "{}: separable iff no error",
            b["bank"]
        );
        assert!(
            b["built_now"].as_u64().unwrap() == m,
            "first run builds all"
        );
    }
    // The paper's shape, per test lap, from the same numbers: JSON and markdown.
    let shapes = report["shape"].as_array().unwrap();
    assert_eq!(shapes.len(), 2);
    let close = |a: &Value, b: f64| (a.as_f64().unwrap() - b).abs() <= 1e-12;
    for sh in shapes {
        let (tl, ml) = (
            sh["test_lap"].as_u64().unwrap(),
            sh["map_lap"].as_u64().unwrap(),
        );
        assert_eq!(tl + ml, 3);
        assert_eq!(sh["place"], "time");
        let ap = |name: String| by_name(&report, &name)["summary"]["ap"].as_f64().unwrap();
        let g = ap(format!("generic-lap{tl}"));
        let (n1, n10, w) = (
            ap(format!("time-n1-lap{tl}")),
            ap(format!("time-n10-lap{tl}")),
            ap(format!("time-nlap-lap{tl}")),
        );
        assert!(close(&sh["generic_ap"], g));
        let gains = sh["gains"].as_array().unwrap();
        assert_eq!(gains.len(), 1, "only N=10 is in 10-100: {sh}");
        assert_eq!(gains[0]["n"], "10");
        assert!(close(&gains[0]["gain"], n10 - g));
        assert_eq!(gains[0]["met"], n10 - g >= 0.20);
        assert_eq!(sh["gain_met"], n10 - g >= 0.20);
        assert_eq!(sh["best_mid"]["n"], "10");
        assert_eq!(sh["n1_below"], n1 < n10);
        assert!(close(&sh["whole_lap_vs_best_mid"], w - n10));
        assert_eq!(sh["whole_lap_falls"], w < n10);
        assert_eq!(sh["whole_lap_below_generic"], w < g);
        // Mining per N, as the banks table counts it.
        let nc = sh["not_converged"].as_array().unwrap();
        let ns: Vec<&str> = nc.iter().map(|m| m["n"].as_str().unwrap()).collect();
        assert_eq!(ns, ["1", "10", "lap"]);
        let mut shares = Vec::new();
        for m in nc {
            let b = banks
                .iter()
                .find(|b| {
                    b["map_lap"] == ml
                        && b["n"] == m["n"]
                        && (b["place"] == "time" || b["place"] == "any")
                })
                .unwrap();
            assert_eq!(m["models"], b["models"]);
            assert_eq!(m["stalled"], b["stalled"]);
            assert_eq!(m["hit_cap"], b["hit_cap_with_false_positives"]);
            let share =
                b["not_converged_as_paper"].as_f64().unwrap() / b["models"].as_f64().unwrap();
            assert!(close(&m["share"], share));
            shares.push(share);
        }
        let rises = shares.windows(2).all(|w| w[1] >= w[0]) && shares[2] > shares[0];
        assert_eq!(sh["not_converged_rises"], rises, "{sh}");
        let line = format!(
            "- N=10: AP {n10:.3} vs generic {g:.3} ({:+.3}; target >= +0.20: {})",
            n10 - g,
            if n10 - g >= 0.20 { "met" } else { "NOT met" }
        );
        assert!(md.contains(&line), "{line} not in the report");
    }
    // How far each bank's places reach from their map frames (poses in metres): N=1 is its
    // own frame, N=10 by time a few frames either side, the whole lap farther.
    for b in banks {
        let sp = &b["place_spread_m"];
        let (m, f, x) = (
            sp["mean"].as_f64().unwrap(),
            sp["mean_farthest"].as_f64().unwrap(),
            sp["max"].as_f64().unwrap(),
        );
        assert!(x >= f && f >= m && m >= 0.0, "{}", b["bank"]);
        let whole = banks
            .iter()
            .find(|w| w["n"] == "lap" && w["map_lap"] == b["map_lap"])
            .unwrap();
        let whole_mean = whole["place_spread_m"]["mean"].as_f64().unwrap();
        match (b["place"].as_str().unwrap(), b["n"].as_str().unwrap()) {
            (_, "1") => assert_eq!((m, f, x), (0.0, 0.0, 0.0), "{}", b["bank"]),
            // 10 frames of a 60-frame lap, by time or GIST: some way, not the whole lap's.
            (_, "10") => assert!(m > 0.0 && m < whole_mean, "{b}"),
            // The whole lap: every frame of the lap, from each built map frame.
            (_, "lap") => assert!(m > 0.0, "{b}"),
            (p, n) => panic!("unexpected bank {p} N={n}"),
        }
    }
    assert!(
        md.contains("place spread, mean / mean farthest / farthest (m)"),
        "{md}"
    );
    // Table II's numbers: only N=10 depends on the place definition (N=1 and the whole lap are
    // one model for every definition).
    let defs = report["place_definitions"].as_array().unwrap();
    assert_eq!(defs.len(), 2);
    for d in defs {
        let tl = d["test_lap"].as_u64().unwrap();
        let rows = d["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 1, "{d}");
        assert_eq!(rows[0]["n"], "10");
        let ap = |name: String| by_name(&report, &name)["summary"]["ap"].as_f64().unwrap();
        let (t, g) = (
            ap(format!("time-n10-lap{tl}")),
            ap(format!("gist-n10-lap{tl}")),
        );
        assert!(close(&rows[0]["ap"]["time"], t) && close(&rows[0]["ap"]["gist"], g));
        assert!(close(&rows[0]["vs_time"]["gist"], g - t));
        assert!(rows[0]["mi_lowest"].is_null());
        assert_eq!(rows[0]["best"], if g > t { "gist" } else { "time" });
        assert_eq!(
            rows[0]["all_above_generic"],
            t.min(g) > ap(format!("generic-lap{tl}"))
        );
        let line = format!("- N=10: time {t:.3}, gist {g:.3} ({:+.3}); best ", g - t);
        assert!(md.contains(&line), "{line} not in the report");
    }
    let stages: Vec<&str> = report["stages_seconds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    for s in ["generic model", "banks", "detection", "evaluation"] {
        assert!(stages.contains(&s), "{stages:?}");
    }
    assert!(md.contains("converged / stalled / hit cap") && md.contains("Wall time per stage"));
    assert!(md.contains("HNM not converged the paper's way"), "{md}");
    assert!(md.contains("training set separated / not"), "{md}");
    // The targets are reported against, every model, per test lap, with the reasons.
    assert_eq!(
        md.matches("### Against the targets (AP >= 0.990, LAMR <= 0.010, max F1 >= 0.990)")
            .count(),
        2,
        "{md}"
    );
    assert!(
        md.contains("missed by") && md.contains("Why the best place model"),
        "{md}"
    );
    assert_eq!(md.matches("### What limits the numbers").count(), 2);
    assert_eq!(
        md.matches("### Background false positives on the route's decoys")
            .count(),
        2
    );
    assert_eq!(report["config"]["targets"]["lamr"], 0.01);
    // A typo in a target is a clear error before any work.
    let typo = Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args(["experiment", "--data", r, "--out", o, "--target", "apx=0.9"])
        .output()
        .unwrap();
    assert_eq!(typo.status.code(), Some(2));
    let e = String::from_utf8_lossy(&typo.stderr);
    assert!(e.contains("unknown metric \"apx\""), "{e}");
    for f in [
        "lap2-all-pr.png",
        "lap2-all-roc.svg",
        "lap1-time-pr.svg",
        "lap1-gist-roc.png",
    ] {
        assert!(rep.join("plots").join(f).is_file(), "{f}");
    }
    // Capacity is drawn dotted on the figures.
    let svg = std::fs::read_to_string(rep.join("plots/lap2-time-pr.svg")).unwrap();
    assert!(svg.contains("capacity time N=10"));

    // The generic model trained here is cached with the options it was trained with.
    let gmodel = rep.join("generic/generic.model");
    let recipe = std::fs::read_to_string(rep.join("generic/recipe.txt")).unwrap();
    assert_eq!(
        recipe,
        "frames-per-lap=60 rounds=2 seed=1 places=facade,shopfront,colonnade,park,fence c=100 avoid-iou=0.1\n"
    );
    let mtime = |p: &std::path::Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let trained_at = mtime(&gmodel);
    // A rerun with one more N (and a baseline) builds only the new banks.
    let generic_dets = rep.join("dets/generic-lap2.csv");
    let base = format!("copy={}", generic_dets.display());
    let mut args = common.to_vec();
    args.extend(["--n", "1,3,10,lap", "--baseline", &base, "--map-laps", "1"]);
    placectl_ok(&args);
    let report2 = read_json(&rep.join("report.json"));
    for b in report2["banks"].as_array().unwrap() {
        let new = b["n"] == "3";
        assert_eq!(
            b["built_now"].as_u64().unwrap() > 0,
            new,
            "{}: only N=3 is new",
            b["bank"]
        );
    }
    assert_eq!(mtime(&gmodel), trained_at, "the generic model is reused");
    // Cached banks give the same detections as before.
    assert_eq!(
        by_name(&report2, "time-n10-lap2")["summary"],
        by_name(&report, "time-n10-lap2")["summary"]
    );
    // Their place spread is read from its cache beside the bank, the same numbers.
    let bank_named = |r: &Value, stem: &str| {
        r["banks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|b| b["bank"] == stem)
            .unwrap()
            .clone()
    };
    let b1 = bank_named(&report, "time-n10-lap1");
    let spread_cache = format!("{}.spread.json", b1["path"].as_str().unwrap());
    assert!(Path::new(&spread_cache).is_file(), "{spread_cache}");
    let s1 = &b1["place_spread_m"];
    let s2 = &bank_named(&report2, "time-n10-lap1")["place_spread_m"];
    for k in ["mean", "mean_farthest", "max"] {
        assert!(close(&s2[k], s1[k].as_f64().unwrap()), "{k}: {s1} vs {s2}");
    }
    // The cache is what the report reads (a marked value comes back), and only for the map
    // frames it was measured for (other positions: measured again).
    let mut c: Value = read_json(Path::new(&spread_cache));
    c["spread"]["mean"] = 123.0.into();
    std::fs::write(&spread_cache, c.to_string()).unwrap();
    placectl_ok(&args);
    let marked = read_json(&rep.join("report.json"));
    assert_eq!(
        bank_named(&marked, "time-n10-lap1")["place_spread_m"]["mean"],
        123.0
    );
    c["positions"] = serde_json::json!([0]);
    std::fs::write(&spread_cache, c.to_string()).unwrap();
    placectl_ok(&args);
    let remeasured = read_json(&rep.join("report.json"));
    let s3 = &bank_named(&remeasured, "time-n10-lap1")["place_spread_m"];
    assert!(close(&s3["mean"], s1["mean"].as_f64().unwrap()), "{s3}");
    // The baseline is evaluated on the test lap like the generic model it copies.
    assert_eq!(
        by_name(&report2, "copy-lap2")["summary"],
        by_name(&report2, "generic-lap2")["summary"]
    );
    let md2 = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md2.contains("Baseline: copy"), "{md2}");
    // Cached banks of an older format (a cache from an older placectl) are rewritten from
    // their work folders, not refused and not rebuilt.
    let mut stale = 0;
    for e in walk(&rep.join("banks")) {
        if e.extension().is_some_and(|x| x == "bank") {
            let mut b = std::fs::read(&e).unwrap();
            b[8..12].copy_from_slice(&2u32.to_le_bytes());
            std::fs::write(&e, b).unwrap();
            stale += 1;
        }
    }
    assert!(stale > 0);
    placectl_ok(&args);
    let report2b = read_json(&rep.join("report.json"));
    for b in report2b["banks"].as_array().unwrap() {
        assert_eq!(b["built_now"], 0, "{}: rewritten, not rebuilt", b["bank"]);
        assert_eq!(b["train_errors_unrecorded"], 0, "{}", b["bank"]);
        assert_eq!(b["false_positives_unrecorded"], 0, "{}", b["bank"]);
    }
    assert_eq!(
        by_name(&report2b, "time-n10-lap2")["summary"],
        by_name(&report2, "time-n10-lap2")["summary"]
    );
    // Other training options are other banks: N=1 with another C is built again, not taken
    // from the cache of the default-trained one.
    let mut args = common.to_vec();
    args.extend(["--n", "1", "--map-laps", "1", "--c", "1"]);
    placectl_ok(&args);
    let report3 = read_json(&rep.join("report.json"));
    let b3 = report3["banks"].as_array().unwrap();
    assert_eq!(b3.len(), 1);
    assert!(b3[0]["built_now"].as_u64().unwrap() > 0, "{}", b3[0]);
    assert_ne!(
        by_name(&report3, "time-n1-lap2")["summary"],
        by_name(&report2, "time-n1-lap2")["summary"]
    );
    assert_eq!(
        mtime(&gmodel),
        trained_at,
        "the generic model is still reused"
    );
    // Another training world and recipe for the generic model retrain it (never a stale
    // cache), and its banks are new; a typo in a kind of place is refused.
    let mut args = common.to_vec();
    args.extend([
        "--n",
        "1",
        "--map-laps",
        "1",
        "--generic-places",
        "park,fence",
        "--generic-c",
        "0.01",
        "--generic-avoid-iou",
        "0.4",
    ]);
    placectl_ok(&args);
    assert_eq!(
        std::fs::read_to_string(rep.join("generic/recipe.txt")).unwrap(),
        "frames-per-lap=60 rounds=2 seed=1 places=park,fence c=0.01 avoid-iou=0.4\n"
    );
    let report4 = read_json(&rep.join("report.json"));
    assert!(report4["banks"][0]["built_now"].as_u64().unwrap() > 0);
    assert_ne!(
        by_name(&report4, "generic-lap2")["summary"],
        by_name(&report, "generic-lap2")["summary"]
    );
    let mut args = common.to_vec();
    args.extend(["--n", "1", "--generic-places", "park,lake"]);
    let bad = Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args(&args)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(
        e.contains("--generic-places") && e.contains("\"lake\""),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
