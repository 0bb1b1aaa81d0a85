//! The soak, short: `placectl soak` for 20 s on a synthetic route at 30 Hz, clients restarted
//! every 2 s (one killed with SIGKILL, one exiting cleanly), the daemon a real process. The
//! soak's own checks (every frame accounted for, heap and shared memory flat, clean exit)
//! must all pass; this test also checks its report adds up. The documented ten-minute run is
//! the same command with `--duration 600` (docs/benchmarks.md, "Soak"; RELIABILITY.md).

use placed_e2e::*;
use std::process::Command;

#[test]
fn a_short_soak_accounts_for_every_frame_and_stays_flat() {
    let d = tempfile::tempdir().unwrap();
    let (route, bank) = synth_route_and_bank(d.path(), 20);
    let out = d.path().join("soak");
    let o = Command::new(bin("placectl"))
        .args(["soak", "--duration", "20", "--client-restart-every", "2"])
        .arg("--data")
        .arg(&route)
        .arg("--bank")
        .arg(&bank)
        .arg("--placed")
        .arg(bin("placed"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("soak.json")).unwrap()).unwrap();
    assert!(
        o.status.success(),
        "soak failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        serde_json::to_string_pretty(&report["checks"]).unwrap()
    );
    let checks = report["checks"].as_array().unwrap();
    assert_eq!(checks.len(), 8, "{checks:?}");
    assert!(checks.iter().all(|c| c["pass"] == true));
    // The report adds up on its own. What it asserts is accounting, never throughput: how
    // many frames a loaded machine manages to send, score or skip is not the point.
    let sent = report["driver"]["sent"].as_u64().unwrap();
    let published = report["daemon"]["published"].as_u64().unwrap();
    let dropped = report["daemon"]["dropped"].as_u64().unwrap();
    assert!(sent > 0 && published > 0, "{}", report["driver"]);
    assert_eq!(published + dropped, sent);
    assert_eq!(report["persistent_client"]["results"], published);
    assert_eq!(report["persistent_client"]["gaps"], dropped);
    // The driver's laps are its frames, lap after lap (the last one possibly cut short).
    let lap_frames = report["lap_frames"].as_u64().unwrap();
    assert_eq!(lap_frames, 20);
    let laps = report["driver"]["laps"].as_u64().unwrap();
    assert!(
        (sent.div_ceil(lap_frames)..=sent / lap_frames + 1).contains(&laps),
        "{laps} laps for {sent} frames of {lap_frames}"
    );
    // Clients really were restarted, each cycle a kill and a clean reader, at most one cycle
    // per 2 s of the 20 s; every clean one read its results and exited 0.
    let clean = report["clean_clients"].as_array().unwrap();
    assert!((1..=10).contains(&clean.len()), "{clean:?}");
    assert_eq!(
        report["killed_clients"].as_u64().unwrap(),
        clean.len() as u64
    );
    for (i, c) in clean.iter().enumerate() {
        assert_eq!(c["cycle"], i as u64, "{c}");
        assert_eq!(c["exited"], true, "{c}");
        // A tenth of a cycle's frames: 30 Hz x 2 s / 10.
        assert_eq!(c["results"], 6, "{c}");
    }
    // The model swapped along the route: every place of the lap has its own model, so every
    // scored frame after the first whose place differs from the previous one's swaps; there
    // is at most one swap per scored frame.
    let swaps = report["daemon"]["model_swaps"].as_u64().unwrap();
    assert!(
        swaps >= 1 && swaps < published,
        "{swaps} swaps in {published} results"
    );
    // One row per sample, and the plot.
    let csv = std::fs::read_to_string(out.join("soak.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64 - 1,
        report["samples"].as_u64().unwrap()
    );
    assert!(out.join("soak-memory.png").is_file());
}
