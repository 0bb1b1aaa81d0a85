//! Small hand-checked cases: empty inputs, frames without boxes, frame ranges, malformed files, the
//! metric formulas, and the CLI entry point.

use std::path::{Path, PathBuf};

use clap::Parser;
use placed_eval::cli::{EvalArgs, run_cli};
use placed_eval::{
    EvalError, EvalOptions, Flag, FrameRange, FrameSelection, GtBox, ScoredBox, evaluate,
    read_dets, read_gt,
};

fn gt(frame: u64, x: f64, ignore: bool) -> GtBox {
    GtBox {
        frame,
        x,
        y: 0.0,
        w: 10.0,
        h: 20.0,
        ignore,
        track: None,
    }
}

fn dt(frame: u64, x: f64, score: f64) -> ScoredBox {
    ScoredBox {
        frame,
        x,
        y: 0.0,
        w: 10.0,
        h: 20.0,
        score,
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn opts(frames: FrameSelection) -> EvalOptions {
    EvalOptions { iou: 0.5, frames }
}

#[test]
fn hand_computed_metrics() {
    // Frame 1: two people; detections TP (.9), FP (.8), TP (.7). One frame.
    let g = [gt(1, 0.0, false), gt(1, 100.0, false)];
    let d = [dt(1, 101.0, 0.7), dt(1, 1.0, 0.9), dt(1, 50.0, 0.8)];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    assert_eq!(r.n_frames, 1);
    let pr: Vec<(f64, f64)> = r.pr.iter().map(|p| (p.recall, p.precision)).collect();
    assert_eq!(pr, [(0.5, 1.0), (0.5, 0.5), (1.0, 2.0 / 3.0)]);
    let roc: Vec<(f64, f64)> = r.roc.iter().map(|p| (p.fppi, p.miss_rate)).collect();
    assert_eq!(roc, [(0.0, 0.5), (1.0, 0.5), (1.0, 0.0)]);
    // 11-point AP: precision of the first point with recall >= ref; no running maximum.
    let ap = (6.0 * 1.0 + 5.0 * (2.0 / 3.0)) / 11.0;
    assert!((r.ap - ap).abs() < 1e-15, "{} vs {ap}", r.ap);
    assert!((r.max_f1 - 0.8).abs() < 1e-15);
    assert_eq!(r.max_f1_score, Some(0.7));
    // Recall 0.5 at the 8 references below 1 FPPI, recall 1 (miss 0, clamped to 1e-10) at 1 FPPI.
    let lamr = ((8.0 * 0.5f64.ln() + 1e-10f64.ln()) / 9.0).exp();
    assert!((r.lamr - lamr).abs() < 1e-15, "{} vs {lamr}", r.lamr);
    assert_eq!(r.counts.dt_tp, 2);
    assert_eq!(r.counts.dt_fp, 1);
    assert_eq!(r.counts.gt_missed_fn, 0);
}

#[test]
fn ignore_boxes_absorb_detections() {
    // An ignore region covering two detections; both are dropped, not counted as false positives.
    let big = GtBox {
        frame: 1,
        x: 0.0,
        y: 0.0,
        w: 100.0,
        h: 100.0,
        ignore: true,
        track: None,
    };
    let g = [big, gt(1, 200.0, false)];
    let d = [
        dt(1, 10.0, 0.9),
        dt(1, 50.0, 0.8),
        dt(1, 200.0, 0.5),
        dt(1, 400.0, 0.4),
    ];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    let flags: Vec<i8> = r.dets.iter().map(|x| x.flag.as_i8()).collect();
    assert_eq!(flags, [-1, -1, 1, 0]);
    assert_eq!(r.counts.dt_ignored, 2);
    assert_eq!(r.counts.gt_ignore, 1);
    assert_eq!(r.pr.len(), 2);
    assert_eq!(r.gt[0].flag, Flag::Matched);
    assert_eq!(r.gt[1].flag, Flag::Ignored);
}

#[test]
fn empty_detections() {
    let dir = tempfile::tempdir().unwrap();
    let d = read_dets(write(dir.path(), "d.csv", "frame,x,y,w,h,score\n")).unwrap();
    assert!(d.is_empty());
    let g = [gt(1, 0.0, false), gt(2, 0.0, false)];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    assert_eq!(r.n_frames, 2);
    assert!(r.pr.is_empty() && r.roc.is_empty());
    // compRoc's empty case: every sample 0, so LAMR 1 and AP 0.
    assert_eq!(r.lamr, 1.0);
    assert_eq!(r.ap, 0.0);
    assert_eq!(r.max_f1, 0.0);
    assert_eq!(r.max_f1_score, None);
    assert_eq!(r.counts.gt_missed_fn, 2);
    assert!(r.gt.iter().all(|x| x.flag == Flag::Unmatched));
    // Both files empty.
    let r = evaluate(&[], &[], &EvalOptions::default()).unwrap();
    assert_eq!(r.n_frames, 0);
    assert_eq!(r.lamr, 1.0);
}

#[test]
fn no_positive_ground_truth() {
    // Only an ignore box: recall is defined as 0 (the reference would divide by zero).
    let g = [gt(1, 0.0, true)];
    let d = [dt(1, 0.0, 0.9), dt(1, 300.0, 0.8)];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    assert_eq!(r.pr.len(), 1);
    assert_eq!(r.pr[0].recall, 0.0);
    assert_eq!(r.roc[0].miss_rate, 1.0);
    assert_eq!(r.lamr, 1.0);
    assert_eq!(r.ap, 0.0);
}

#[test]
fn frames_without_boxes_and_ranges() {
    // Boxes in frames 2, 5 and 20; frame 3 has only a false positive.
    let g = [gt(2, 0.0, false), gt(5, 0.0, false), gt(20, 0.0, false)];
    let d = [
        dt(2, 0.0, 0.9),
        dt(3, 0.0, 0.8),
        dt(5, 0.0, 0.7),
        dt(20, 0.0, 0.6),
    ];
    let present = evaluate(&g, &d, &opts(FrameSelection::Present)).unwrap();
    assert_eq!(present.n_frames, 4);
    let span = evaluate(&g, &d, &opts(FrameSelection::Span)).unwrap();
    assert_eq!(span.n_frames, 19);

    let range = FrameRange::new(1, 10).unwrap();
    let r = evaluate(&g, &d, &opts(FrameSelection::Range(range))).unwrap();
    // Every frame of the range counts; frame 20 is left out of both files.
    assert_eq!(r.n_frames, 10);
    assert_eq!(r.counts.gt_total, 2);
    assert_eq!(r.counts.dt_total, 3);
    assert!(r.gt.iter().chain(r.gt.iter()).all(|x| x.gt.frame <= 10));
    assert!(r.dets.iter().all(|x| x.det.frame <= 10));
    assert_eq!(r.roc.last().unwrap().fppi, 1.0 / 10.0);
    assert_eq!(r.roc.last().unwrap().recall, 1.0);
    // A range with no box at all.
    let empty = FrameRange::new(100, 104).unwrap();
    let r = evaluate(&g, &d, &opts(FrameSelection::Range(empty))).unwrap();
    assert_eq!(
        (r.n_frames, r.counts.gt_total, r.counts.dt_total),
        (5, 0, 0)
    );
    // Rows keep pointing at the caller's slices.
    let r = evaluate(&g, &d, &opts(FrameSelection::Present)).unwrap();
    for x in &r.dets {
        assert_eq!(d[x.row], x.det);
    }
    for x in &r.gt {
        assert_eq!(g[x.row], x.gt);
    }
}

#[test]
fn frame_range_syntax() {
    assert_eq!(
        "398-795".parse::<FrameRange>().unwrap(),
        FrameRange::new(398, 795).unwrap()
    );
    assert_eq!(" 7 - 7 ".parse::<FrameRange>().unwrap().len(), 1);
    for bad in ["", "5", "5-", "-5", "5-3", "a-b", "1-2-3", "-1-4", "1.5-4"] {
        assert!(
            bad.parse::<FrameRange>().is_err(),
            "{bad:?} should not parse"
        );
    }
    assert_eq!(FrameRange::new(3, 9).unwrap().to_string(), "3-9");
}

#[test]
fn malformed_files_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases_gt = [
        (
            "frame,x,y,w,h,ignore\n1,0,0,10,10,0\n2,0,0,10\n",
            3,
            "fields",
        ),
        ("frame,x,y,w,h,ignore\n\n1,0,0,10,-1,0\n", 3, "height"),
        ("frame,x,y,w,h,ignore\n1,0,0,10,10,yes\n", 2, "number"),
        ("frame,x,y,w,h,ignore\n1,0,0,nan,10,0\n", 2, "finite"),
        ("frame,x,y,w,h,ignore\n1,0,0,10,10,0.5\n", 2, "0 or 1"),
        ("frame,x,y,w,h,score\n1,0,0,10,10,0\n", 1, "header"),
        ("", 1, "empty file"),
    ];
    for (i, (text, line, what)) in cases_gt.iter().enumerate() {
        let p = write(dir.path(), &format!("gt{i}.csv"), text);
        let e = read_gt(&p).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(e, EvalError::Parse { line: l, .. } if l == *line),
            "{msg}"
        );
        assert!(msg.contains(&format!("gt{i}.csv")), "{msg}");
        assert!(msg.contains(&format!("line {line}")), "{msg}");
        assert!(msg.contains(what), "{msg} (wanted {what:?})");
    }
    let cases_dt = [
        ("image_id,x,y,w,h,score\n1,0,0,10,10,0.5,7\n", 2, "fields"),
        (
            "frame,x,y,w,h,score\n1,0,0,10,10,0.5\nx,0,0,10,10,0.5\n",
            3,
            "frame",
        ),
        ("frame,x,y,w,h,score\n1,0,0,-10,10,0.5\n", 2, "width"),
        ("frame,x,y,w,h,score\n1,0,0,10,10,-inf\n", 2, "finite"),
        ("frame,x,y,w,h\n", 1, "header"),
    ];
    for (i, (text, line, what)) in cases_dt.iter().enumerate() {
        let p = write(dir.path(), &format!("dt{i}.csv"), text);
        let msg = read_dets(&p).unwrap_err().to_string();
        assert!(msg.contains(&format!("dt{i}.csv")), "{msg}");
        assert!(msg.contains(&format!("line {line}")), "{msg}");
        assert!(msg.contains(what), "{msg} (wanted {what:?})");
    }
    let missing = read_gt(dir.path().join("nope.csv"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("nope.csv"), "{missing}");
}

#[test]
fn invalid_threshold() {
    for iou in [0.0, -0.5, 1.5, f64::NAN] {
        let e = evaluate(
            &[],
            &[],
            &EvalOptions {
                iou,
                frames: FrameSelection::Present,
            },
        );
        assert!(matches!(e, Err(EvalError::Threshold(_))), "{iou}");
    }
}

#[test]
fn result_serialises_with_reference_flags() {
    let g = [gt(1, 0.0, false)];
    let d = [dt(1, 0.0, 0.9)];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["dets"][0]["match"], 1);
    assert_eq!(v["gt"][0]["match"], 1);
    assert_eq!(v["frames"], "present");
    let back: placed_eval::EvalResult = serde_json::from_value(v).unwrap();
    assert_eq!(back, r);
}

#[derive(Parser)]
struct Cmd {
    #[command(flatten)]
    eval: EvalArgs,
}

#[test]
fn cli_entry_point() {
    let dir = tempfile::tempdir().unwrap();
    let g = write(
        dir.path(),
        "gt.csv",
        "frame,x,y,w,h,ignore,track\n1,0,0,10,20,0,4\n3,0,0,10,20,0,4\n",
    );
    let d = write(
        dir.path(),
        "run.csv",
        "frame,x,y,w,h,score\n1,0,0,10,20,2.5\n2,50,0,10,20,1\n",
    );
    let out = dir.path().join("report");
    let args = [g.as_os_str(), d.as_os_str(), out.as_os_str()];
    let cmd = Cmd::try_parse_from([
        "eval".as_ref(),
        "--gt".as_ref(),
        args[0],
        "--dets".as_ref(),
        args[1],
        "--frames".as_ref(),
        "1-4".as_ref(),
        "--plot".as_ref(),
        args[2],
        "--iou".as_ref(),
        "0.6".as_ref(),
    ])
    .unwrap();
    assert_eq!(cmd.eval.frames, FrameRange::new(1, 4));
    let v = run_cli(&cmd.eval).unwrap();
    assert_eq!(v["n_frames"], 4);
    assert_eq!(v["iou"], 0.6);
    assert_eq!(v["counts"]["dt_tp"], 1);
    assert_eq!(v["counts"]["dt_fp"], 1);
    assert_eq!(v["counts"]["gt_missed_fn"], 1);
    assert_eq!(
        v["files"].as_array().unwrap().len(),
        placed_eval::report::REPORT_FILES.len()
    );
    let roc = std::fs::read_to_string(out.join("roc.csv")).unwrap();
    assert_eq!(
        roc,
        "fppi,miss_rate,recall,score\n0,0.5,0.5,2.5\n0.25,0.5,0.5,1\n"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["lamr"], v["lamr"]);

    // Defaults, and bad arguments.
    let cmd = Cmd::try_parse_from(["eval", "--gt", "a.csv", "--dets", "b.csv"]).unwrap();
    assert_eq!(
        (cmd.eval.iou, cmd.eval.frames, &cmd.eval.plot),
        (0.5, None, &None)
    );
    assert!(Cmd::try_parse_from(["eval", "--gt", "a", "--dets", "b", "--frames", "9-2"]).is_err());
    assert!(Cmd::try_parse_from(["eval", "--gt", "a"]).is_err());
    let bad = write(dir.path(), "bad.csv", "frame,x,y,w,h,score\n1,0,0,10,20\n");
    let mut args = cmd.eval.clone();
    args.gt = g;
    args.dets = bad;
    let e = format!("{:#}", run_cli(&args).unwrap_err());
    assert!(e.contains("bad.csv: line 2"), "{e}");
}

#[test]
fn people_overlap_counts_who_finds_whom() {
    use placed_eval::{PeopleOverlap, people_overlap};
    // Four people (x = 0, 100, 200, 300) and an ignore box far away.
    let g = vec![
        gt(1, 0.0, false),
        gt(1, 100.0, false),
        gt(1, 200.0, false),
        gt(1, 300.0, false),
        gt(1, 500.0, true),
    ];
    let opts = EvalOptions::default();
    // A finds people 0 and 1 (and the ignore box); B finds 1 and 2, plus a false positive.
    let a = evaluate(
        &g,
        &[dt(1, 0.0, 2.0), dt(1, 100.0, 1.0), dt(1, 500.0, 3.0)],
        &opts,
    )
    .unwrap();
    let b = evaluate(
        &g,
        &[dt(1, 101.0, 0.5), dt(1, 199.0, 0.7), dt(1, 420.0, 9.0)],
        &opts,
    )
    .unwrap();
    let o = people_overlap(&a, &b).unwrap();
    assert_eq!(
        o,
        PeopleOverlap {
            both: 1,
            first_only: 1,
            second_only: 1,
            neither: 1
        }
    );
    let swapped = people_overlap(&b, &a).unwrap();
    assert_eq!((swapped.first_only, swapped.second_only), (1, 1));
    // Evaluations of different ground truth are refused, not miscounted.
    let other = evaluate(&g[..3], &[dt(1, 0.0, 1.0)], &opts).unwrap();
    assert!(people_overlap(&a, &other).is_err());
}

#[test]
fn diagnosis_sorts_false_positives_and_misses_by_overlap() {
    use placed_eval::{FalsePositives, Misses, diagnose};
    // Frame 1: people at x = 0 and 100 (10x20 boxes) and an ignore box at 500.
    // Frame 2: a person at x = 0 that no box comes near, and one at 300 that a box half covers.
    let g = vec![
        gt(1, 0.0, false),
        gt(1, 100.0, false),
        gt(1, 500.0, true),
        gt(2, 0.0, false),
        gt(2, 300.0, false),
    ];
    let d = vec![
        dt(1, 0.0, 9.0),   // finds person 0
        dt(1, 1.0, 8.0),   // duplicate on person 0 (IoU 0.82)
        dt(1, 104.0, 7.0), // near miss on person 100: IoU 6/14 = 0.43
        dt(2, 304.0, 6.0), // near miss on person 300 too
        dt(1, 500.0, 5.0), // absorbed by the ignore box: not counted
        dt(1, 108.0, 4.0), // part: IoU 2/18 = 0.11, but below the top 4
        dt(2, 200.0, 3.0), // background, below the top 4
    ];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    let x = diagnose(&r);
    assert_eq!(x.people, 4);
    assert_eq!(x.top, 4, "as many detections as people");
    assert_eq!(
        x.top_false,
        FalsePositives {
            duplicate: 1,
            near_miss: 2,
            partial: 0,
            background: 0
        }
    );
    assert_eq!(
        x.missed,
        Misses {
            poorly_placed: 2,
            unseen: 1
        }
    );
    // One of four people found: recall 0.25 reaches the 11-point samples 0, 0.1 and 0.2.
    assert_eq!(x.max_recall, 0.25);
    assert!((x.ap_ceiling - 3.0 / 11.0).abs() < 1e-12);
    assert!(r.ap <= x.ap_ceiling);
    // The lower-ranked false positives are counted when the top reaches them.
    let g2: Vec<GtBox> = (0..7)
        .map(|k| gt(3, 1000.0 + 50.0 * k as f64, false))
        .collect();
    let r2 = evaluate(&[g.clone(), g2].concat(), &d, &EvalOptions::default()).unwrap();
    let x2 = diagnose(&r2);
    assert_eq!(x2.top, 6, "every counted detection");
    assert_eq!(x2.top_false.partial, 1);
    assert_eq!(x2.top_false.background, 1);
    assert_eq!(x2.missed.unseen, 1 + 7);
    // No detection: nothing reached, nothing to rank.
    let empty = diagnose(&evaluate(&g, &[], &EvalOptions::default()).unwrap());
    assert_eq!(
        (empty.top, empty.ap_ceiling, empty.max_recall),
        (0, 0.0, 0.0)
    );
    assert_eq!(empty.missed.unseen, 4);
}

#[test]
fn background_false_positives_are_attributed_to_labelled_objects() {
    use placed_eval::{Object, background_on_objects, diagnose};
    // Frame 1: a person at x = 0. Frame 2: a person at x = 0 too.
    let g = vec![gt(1, 0.0, false), gt(2, 0.0, false), gt(3, 0.0, false)];
    let obj = |frame: u64, x: f64, label: &str| Object {
        frame,
        bbox: [x, 0.0, 10.0, 20.0],
        label: label.into(),
    };
    let objects = vec![
        obj(1, 200.0, "statue"),
        obj(2, 200.0, "statue"),
        obj(2, 400.0, "mannequin"),
        obj(1, 600.0, "mannequin"), // no detection on it
    ];
    let d = vec![
        dt(1, 201.0, 9.0), // on the statue of frame 1 (IoU 0.82)
        dt(2, 400.0, 8.0), // on the mannequin of frame 2
        dt(1, 0.0, 7.0),   // finds the person: not false
        dt(2, 204.0, 6.0), // near the statue of frame 2 but IoU 0.43 < 0.5: other background
        dt(1, 4.0, 5.0),   // a near miss on the person: not background, not counted here
        dt(2, 600.0, 4.0), // on the mannequin of frame 1's place, but in frame 2: other
    ];
    let r = evaluate(&g, &d, &EvalOptions::default()).unwrap();
    // Three people: only the three top boxes are looked at (one is the true positive).
    let c = background_on_objects(&r, &objects);
    assert_eq!(c.get("statue"), Some(&1));
    assert_eq!(c.get("mannequin"), Some(&1));
    assert_eq!(c.get("other"), None);
    assert_eq!(c.values().sum::<usize>(), diagnose(&r).top_false.background);
    // With more people the top reaches the rest: the near one and the wrong frame's are other.
    let more: Vec<GtBox> = (0..3).map(|k| gt(9, 50.0 * k as f64, false)).collect();
    let r2 = evaluate(&[g.clone(), more].concat(), &d, &EvalOptions::default()).unwrap();
    let c2 = background_on_objects(&r2, &objects);
    assert_eq!(
        (c2.get("statue"), c2.get("mannequin"), c2.get("other")),
        (Some(&1), Some(&1), Some(&2))
    );
    assert_eq!(
        c2.values().sum::<usize>(),
        diagnose(&r2).top_false.background
    );
    // No objects: every background false positive is other.
    let none = background_on_objects(&r2, &[]);
    assert_eq!(none.get("other"), Some(&diagnose(&r2).top_false.background));
}

/// `placectl eval` finds the columns of both files by name: the same boxes in another column
/// order, with columns it does not read, give the same evaluation and the same files.
#[test]
fn cli_reads_columns_in_any_order() {
    let dir = tempfile::tempdir().unwrap();
    let run = |tag: &str, gt: &str, dets: &str| {
        let g = write(dir.path(), &format!("gt-{tag}.csv"), gt);
        let d = write(dir.path(), &format!("run-{tag}.csv"), dets);
        let out = dir.path().join(format!("report-{tag}"));
        let args = EvalArgs {
            gt: g,
            dets: d,
            frames: None,
            plot: Some(out.clone()),
            iou: 0.5,
            name: Some("run".into()),
            compare: Vec::new(),
        };
        let v = run_cli(&args).unwrap();
        let flags = std::fs::read_to_string(out.join("evalres_dt.csv")).unwrap();
        (v, flags)
    };
    let (a, fa) = run(
        "ordered",
        "frame,x,y,w,h,ignore,track\n1,0,0,10,20,0,4\n1,40,0,10,20,1,\n3,0,0,10,20,0,5\n",
        "frame,x,y,w,h,score\n1,0,0,10,20,2.5\n1,41,1,10,20,2\n2,50,0,10,20,1\n3,1,1,10,20,0.5\n",
    );
    let (b, fb) = run(
        "shuffled",
        "Track, ignore ,kind,h,w,y,x,Frame\r\n4,0,statue,20,10,0,0,1\r\n,1,,20,10,0,40,1\r\n5,0,,20,10,0,0,3\r\n",
        "\u{feff}score,image_id,note,h,w,y,x\n2.5,1,a,20,10,0,0\n2,1,b,20,10,1,41\n1,2,,20,10,0,50\n0.5,3,,20,10,1,1\n",
    );
    assert_eq!(a["counts"]["dt_tp"], 2);
    assert_eq!(a["counts"]["dt_ignored"], 1);
    for k in ["counts", "lamr", "ap", "max_f1", "n_frames", "diagnosis"] {
        assert_eq!(a[k], b[k], "{k}");
    }
    assert_eq!(fa, fb);
    // A refusal in a reordered file still names the file, the line and the field.
    let g = write(
        dir.path(),
        "gt-bad.csv",
        "h,w,y,x,frame,ignore\n20,10,0,0,1,0\n0,10,0,0,2,0\n",
    );
    let d = write(
        dir.path(),
        "run-ok.csv",
        "score,frame,x,y,w,h\n1,1,0,0,10,20\n",
    );
    let args = EvalArgs {
        gt: g,
        dets: d,
        frames: None,
        plot: None,
        iou: 0.5,
        name: None,
        compare: Vec::new(),
    };
    let e = format!("{:#}", run_cli(&args).unwrap_err());
    assert!(
        e.contains("gt-bad.csv: line 3: h \"0\" is not positive"),
        "{e}"
    );
}
