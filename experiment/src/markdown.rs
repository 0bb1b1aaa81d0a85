//! report.md: a run's [`Report`] rendered as markdown tables and verdicts.

use crate::files::rel;
use crate::plan::{Size, Targets};
use crate::report::{BankReport, EvaluationReport, Kind, Report, find_bank, find_eval};
use crate::shape::main_place;
use placed_eval::OBJECT_IOU;
use std::fmt::Write as _;
use std::path::Path;

/// report.md of a run: Table I and Table II per test lap, the paper's shape, what limits the
/// numbers (and the targets), the decoys, the banks' mining, the wall time per stage.
pub fn render(r: &Report) -> String {
    let c = &r.config;
    let out = r.summary.report.parent().unwrap_or(Path::new(""));
    let evals = &r.evaluations[..];
    let sizes = c.sizes();
    let places = &c.place[..];
    let other = |l: u32| c.other_lap(l);
    let mut s = String::new();
    let _ = writeln!(s, "# Place-dependent detection: experiment report\n");
    let _ = writeln!(
        s,
        "Command: `placectl {}`\n",
        r.command
            .iter()
            .skip(1)
            .cloned()
            .collect::<Vec<_>>()
            .join(" ")
    );
    let _ = writeln!(
        s,
        "Route `{}`; place sizes {}; place definitions {}; {} mining rounds at most; a model for every {} map frame(s); test frames localised by {}; people down to {} px. Every number below is in `report.json`; every detection file in `dets/`.\n",
        c.data.display(),
        sizes
            .iter()
            .map(|x| x.label.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        places.join(", "),
        c.rounds,
        c.stride,
        c.localise,
        c.min_height
    );
    let find = |kind: Kind, lap: u32, place: &str, n: &str| find_eval(evals, kind, lap, place, n);
    let bank_for =
        |place: &str, n: &Size, ml: u32| find_bank(&r.banks, place, n, ml, c.lap_len(ml));
    // How mining ended: converged / stalled with false positives left / hit the cap.
    let hnm = |b: Option<&BankReport>| match b {
        Some(b) => {
            let [c, st, cap, unknown] = b.mining_ends();
            let mut t = format!("{c} / {st} / {cap}");
            if unknown > 0 {
                let _ = write!(t, " ({unknown} converged, false positives not recorded)");
            }
            t
        }
        None => "-".into(),
    };
    // The paper's loss of class separability: models whose final fit still misclassifies
    // part of its own training set (models trained before this was recorded are counted apart).
    let separated = |b: Option<&BankReport>| match b {
        Some(b) => {
            let unknown = b.train_errors_unrecorded;
            let mut t = format!("{} / {}", b.separable, b.not_separable);
            if unknown > 0 {
                let _ = write!(t, " ({unknown} not recorded)");
            }
            t
        }
        None => "-".into(),
    };
    let main_place = main_place(places);
    for &ml in &c.map_laps {
        let tl = other(ml);
        let _ = writeln!(s, "## Test lap {tl} (models built on lap {ml})\n");
        let _ = writeln!(
            s,
            "### Table I: baselines and place models (place = {main_place})\n"
        );
        let _ = writeln!(
            s,
            "| model | AP | LAMR | max F1 | capacity AP | capacity LAMR | capacity F1 | HNM converged / stalled / hit cap | training set separated / not | detections |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        let gen_cap = evals
            .iter()
            .find(|e| e.lap == ml && e.kind == Kind::GenericCapacity);
        for e in evals
            .iter()
            .filter(|e| e.lap == tl && (e.kind == Kind::Generic || e.kind == Kind::Baseline))
        {
            let gc = gen_cap.filter(|_| e.kind == Kind::Generic);
            let _ = writeln!(
                s,
                "| Baseline: {} | {} | {} | {} | {} | {} | {} | | | `{}` |",
                e.label,
                fmt3(e.summary.ap),
                fmt3(e.summary.lamr),
                fmt3(e.summary.max_f1),
                gc.map_or(String::new(), |c| fmt3(c.summary.ap)),
                gc.map_or(String::new(), |c| fmt3(c.summary.lamr)),
                gc.map_or(String::new(), |c| fmt3(c.summary.max_f1)),
                rel(out, &e.dets)
            );
        }
        for n in &sizes {
            let Some(e) = find(Kind::Place, tl, main_place, &n.label) else {
                continue;
            };
            let cap = find(Kind::Capacity, ml, main_place, &n.label);
            let b = bank_for(main_place, n, ml);
            let whole = b.is_some_and(|b| b.n == "lap");
            let _ = writeln!(
                s,
                "| P.D. model: N={}{} | {} | {} | {} | {} | {} | {} | {} | {} | `dets/{}.csv` |",
                n.label,
                if whole && n.label != "lap" {
                    " (= whole lap)"
                } else {
                    ""
                },
                fmt3(e.summary.ap),
                fmt3(e.summary.lamr),
                fmt3(e.summary.max_f1),
                cap.map_or("-".into(), |c| fmt3(c.summary.ap)),
                cap.map_or("-".into(), |c| fmt3(c.summary.lamr)),
                cap.map_or("-".into(), |c| fmt3(c.summary.max_f1)),
                hnm(b),
                separated(b),
                e.name
            );
        }
        let _ = writeln!(
            s,
            "\nHNM, counted the paper's way: *converged* = the final model finds no false positive on its place's frames (a box after NMS scored above 0, overlapping no person), whether mining stopped or reached the round cap (this miner also takes windows inside the margin, which the paper's, taking only false positives, does not); *stalled* = mining stopped (no new hard negative) with false positives left, all taken before (a fixed point: the next round would retrain on the same set and find the same windows, so a loop that mines until no false positive is left and never takes a window twice would repeat it up to the cap; `--remine-false-positives` takes them again instead); *hit cap* = the round cap with false positives left. The banks table also gives the miner's own round-cap count. Separated = no training error at all (positives scored <= 0 count too)."
        );
        let _ = writeln!(
            s,
            "\n### Table II: place definitions (time vs GIST vs MI)\n"
        );
        let _ = writeln!(
            s,
            "| model | AP | LAMR | max F1 | capacity AP | HNM converged / stalled / hit cap | training set separated / not | place spread, mean / mean farthest / farthest (m) |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        // How far the bank's places reach from their map frames (`place_spread_m`).
        let spread = |b: Option<&BankReport>| match b.and_then(|b| b.place_spread_m) {
            Some(sp) => format!("{:.1} / {:.1} / {:.1}", sp.mean, sp.mean_farthest, sp.max),
            None => "-".into(),
        };
        if let Some(e) = evals
            .iter()
            .find(|e| e.lap == tl && e.kind == Kind::Generic)
        {
            let _ = writeln!(
                s,
                "| Baseline: generic | {} | {} | {} | | | | |",
                fmt3(e.summary.ap),
                fmt3(e.summary.lamr),
                fmt3(e.summary.max_f1)
            );
        }
        for place in places {
            for n in &sizes {
                let Some(e) = find(Kind::Place, tl, place, &n.label) else {
                    continue;
                };
                let cap = find(Kind::Capacity, ml, place, &n.label);
                let b = bank_for(place, n, ml);
                let shared = b.is_some_and(|b| b.place == "any");
                let _ = writeln!(
                    s,
                    "| P.D. {place}: N={}{} | {} | {} | {} | {} | {} | {} | {} |",
                    n.label,
                    if shared {
                        " (same for every place)"
                    } else {
                        ""
                    },
                    fmt3(e.summary.ap),
                    fmt3(e.summary.lamr),
                    fmt3(e.summary.max_f1),
                    cap.map_or("-".into(), |c| fmt3(c.summary.ap)),
                    hnm(b),
                    separated(b),
                    spread(b)
                );
            }
        }
        let _ = writeln!(
            s,
            "\nPlace spread: how far a place reaches, by the pose distance of its training frames from the model's own map frame: the mean over the bank's models of each model's mean distance and of its farthest frame, and the farthest frame of all (the whole lap's one place measured from each built map frame); `-` without poses."
        );
        if let Some(d) = r.place_definitions.iter().find(|x| x.test_lap == tl) {
            d.markdown(&mut s);
        }
        // The paper's shape, measured.
        let _ = writeln!(s, "\n### The paper's shape on this lap ({main_place})\n");
        if let Some(shape) = r.shape.iter().find(|x| x.test_lap == tl) {
            shape.markdown(&mut s);
        }
        // What limits the numbers, and the targets.
        let rows: Vec<&EvaluationReport> = evals
            .iter()
            .filter(|e| e.lap == tl && (e.kind == Kind::Generic || e.kind == Kind::Baseline))
            .chain(
                sizes
                    .iter()
                    .filter_map(|n| find(Kind::Place, tl, main_place, &n.label)),
            )
            .collect();
        if c.targets.any() {
            targets_md(&mut s, &c.targets, &rows);
        }
        diagnosis_md(&mut s, &rows);
        decoys_md(&mut s, &rows, &r.decoy_labels);
        let _ = writeln!(
            s,
            "\nFigures: `plots/lap{tl}-all-pr.png`, `plots/lap{tl}-all-roc.png` (every model; capacity dotted), and one pair per place definition (`plots/lap{tl}-<place>-pr.png`). Curves: `curves/<name>.pr.csv`, `curves/<name>.roc.csv`.\n"
        );
    }
    let _ = writeln!(s, "## Banks (HNM convergence per model)\n");
    let _ = writeln!(
        s,
        "| bank | models | converged (no false positive left) | stalled | at the cap with false positives | mining hit the round cap | separated / not (training set) | mean training errors (positives / negatives) | mean rounds | mean negatives | built in this run | seconds (this run) | build seconds, all runs (models) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for b in &r.banks {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} / {}{} | {:.1} / {:.1} | {:.1} | {:.0} | {} | {:.1} | {:.1} ({}) |",
            b.bank,
            b.models,
            b.converged_as_paper,
            b.stalled,
            b.hit_cap_with_false_positives,
            b.hit_round_cap,
            b.separable,
            b.not_separable,
            match b.train_errors_unrecorded {
                0 => String::new(),
                u => format!(" ({u} not recorded)"),
            },
            b.mean_train_errors.positives,
            b.mean_train_errors.negatives,
            b.mean_rounds,
            b.mean_negatives,
            b.built_now,
            b.build_seconds,
            b.build_seconds_all_runs,
            b.models_built_all_runs
        );
    }
    let _ = writeln!(s, "\n## Wall time per stage\n");
    let _ = writeln!(s, "| stage | seconds |");
    let _ = writeln!(s, "|---|---|");
    for st in &r.stages_seconds {
        let _ = writeln!(s, "| {} | {:.1} |", st.stage, st.seconds);
    }
    let _ = writeln!(s, "| total | {:.1} |", r.total_seconds);
    let _ = writeln!(
        s,
        "\n## Notes\n\n- The capacity columns of the generic row are the generic model on the same map frames the capacity runs score (`dets/generic-capacity-lap<L>.csv`).\n- N=1 is the same model for every place definition (a place of one frame is the frame), and a place of N >= the lap's length is the whole lap (one model, the paper's full-lap model), so each is built once per lap.\n- With a stride K > 1 each test frame uses the model of the nearest *built* map frame, and capacity is measured on the built map frames only (evaluated against `gt/<name>.csv`, which holds just those frames).\n- Re-evaluate any row with `placectl eval --gt <gt> --dets <dets> [--frames <a-b>]` using the `gt` and `frames` recorded for it in `report.json`."
    );
    s
}

/// A number with 3 decimals, as every table shows them.
pub fn fmt3(x: f64) -> String {
    format!("{x:.3}")
}

/// A row's name in the targets and diagnosis tables.
fn row_label(e: &EvaluationReport) -> String {
    match e.kind {
        Kind::Place => format!("P.D. model: N={}", e.n.as_deref().unwrap_or("?")),
        _ => format!("Baseline: {}", e.label),
    }
}

/// `0.857 (missed by 0.033)` or `0.912 (met)`; `higher` = the metric should be at least the
/// target.
fn against(x: f64, target: Option<f64>, higher: bool) -> String {
    match target {
        None => fmt3(x),
        Some(t) => {
            let gap = if higher { t - x } else { x - t };
            if gap <= 0.0 {
                format!("{} (met)", fmt3(x))
            } else {
                format!("{} (missed by {})", fmt3(x), fmt3(gap))
            }
        }
    }
}

/// The targets table and, for the best row by AP, why the missed targets were missed.
fn targets_md(s: &mut String, t: &Targets, rows: &[&EvaluationReport]) {
    let show = |x: Option<f64>| x.map_or("-".to_string(), fmt3);
    let _ = writeln!(
        s,
        "\n### Against the targets (AP >= {}, LAMR <= {}, max F1 >= {})\n",
        show(t.ap),
        show(t.lamr),
        show(t.f1)
    );
    let _ = writeln!(s, "| model | AP | LAMR | max F1 |");
    let _ = writeln!(s, "|---|---|---|---|");
    for e in rows {
        let r = &e.summary;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            row_label(e),
            against(r.ap, t.ap, true),
            against(r.lamr, t.lamr, false),
            against(r.max_f1, t.f1, true)
        );
    }
    let Some(best) = rows
        .iter()
        .filter(|e| e.kind == Kind::Place)
        .max_by(|a, b| a.summary.ap.total_cmp(&b.summary.ap))
    else {
        return;
    };
    let (r, d) = (&best.summary, &best.diagnosis);
    let missed_ap = t.ap.is_some_and(|x| r.ap < x);
    let missed_lamr = t.lamr.is_some_and(|x| r.lamr > x);
    let missed_f1 = t.f1.is_some_and(|x| r.max_f1 < x);
    if !(missed_ap || missed_lamr || missed_f1) {
        let _ = writeln!(
            s,
            "\nThe best place model ({}) meets every target.",
            row_label(best)
        );
        return;
    }
    let _ = writeln!(
        s,
        "\nWhy the best place model by AP ({}) misses:\n",
        row_label(best)
    );
    if missed_ap {
        let samples: Vec<String> = best.precision_at_ref.iter().map(|p| fmt3(*p)).collect();
        let _ = writeln!(
            s,
            "- AP {} < {}: its detections reach recall {}, so the 11-point AP can be at most {}; its precision at recall 0, 0.1, ..., 1 is {}.",
            fmt3(r.ap),
            fmt3(t.ap.unwrap_or(0.0)),
            fmt3(d.max_recall),
            fmt3(d.ap_ceiling),
            samples.join(", ")
        );
    }
    if missed_lamr || missed_f1 {
        let f = &d.top_false;
        let _ = writeln!(
            s,
            "- {}: of its {} highest-scoring boxes (as many as there are people), {} are false: {} near misses (IoU 0.3-0.5 with a person), {} duplicates, {} on parts of people (IoU 0.1-0.3), {} on background.",
            match (missed_lamr, missed_f1) {
                (true, true) => format!("LAMR {} and max F1 {}", fmt3(r.lamr), fmt3(r.max_f1)),
                (true, false) => format!("LAMR {}", fmt3(r.lamr)),
                _ => format!("max F1 {}", fmt3(r.max_f1)),
            },
            d.top,
            f.total(),
            f.near_miss,
            f.duplicate,
            f.partial,
            f.background
        );
        let _ = writeln!(
            s,
            "- {} of the {} people are never found: {} with a box within IoU 0.3 (poorly placed), {} unseen.",
            d.missed.poorly_placed + d.missed.unseen,
            d.people,
            d.missed.poorly_placed,
            d.missed.unseen
        );
    }
}

/// What limits each row: recall reached and the AP it allows, the top false positives by
/// overlap with people, and the missed people.
fn diagnosis_md(s: &mut String, rows: &[&EvaluationReport]) {
    let _ = writeln!(s, "\n### What limits the numbers\n");
    let _ = writeln!(
        s,
        "| model | max recall | AP ceiling | false among the top boxes | duplicate / near miss / part / background | people missed | poorly placed / unseen |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for e in rows {
        let d = &e.diagnosis;
        let f = &d.top_false;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} of {} | {} / {} / {} / {} | {} of {} | {} / {} |",
            row_label(e),
            fmt3(d.max_recall),
            fmt3(d.ap_ceiling),
            f.total(),
            d.top,
            f.duplicate,
            f.near_miss,
            f.partial,
            f.background,
            d.missed.poorly_placed + d.missed.unseen,
            d.people,
            d.missed.poorly_placed,
            d.missed.unseen
        );
    }
    let _ = writeln!(
        s,
        "\nTop boxes: the highest-scoring detections, as many as there are people; a false one is a duplicate (IoU >= 0.5 with a person another box found), a near miss (0.3-0.5), on a part of a person (0.1-0.3) or on background (< 0.1). Missed people: found by no box at any score; poorly placed when some box overlaps them by IoU >= 0.3. The AP ceiling is the 11-point AP's maximum at that recall."
    );
}

/// Where each row's background false positives stand, when the route says where its decoys
/// are (`decoys.csv` of a synthetic route).
fn decoys_md(s: &mut String, rows: &[&EvaluationReport], labels: &[String]) {
    if labels.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n### Background false positives on the route's decoys\n"
    );
    let _ = writeln!(
        s,
        "| model | background among the top boxes | on a decoy: {} | other background |",
        labels.join(" / ")
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for e in rows {
        let c = e.background_on_decoys.clone().unwrap_or_default();
        let on: Vec<String> = labels
            .iter()
            .map(|l| c.get(l).copied().unwrap_or(0).to_string())
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            row_label(e),
            c.values().sum::<usize>(),
            on.join(" / "),
            c.get("other").copied().unwrap_or(0)
        );
    }
    let _ = writeln!(
        s,
        "\nA background false positive (best IoU with a person < 0.1, among the top boxes above) is on a decoy when its IoU with one of the frame's decoys (`decoys.csv`: drawn person-like figures that are not people, standing at the same places in both laps) is >= {OBJECT_IOU}. They are the place's own clutter, where a model fitted to the place could take them as negatives."
    );
}
