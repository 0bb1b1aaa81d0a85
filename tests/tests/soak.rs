//! The soak, short: `placectl soak` for 20 s on a synthetic route at 30 Hz, clients restarted
//! every 2 s (one killed with SIGKILL, one exiting cleanly), the daemon a real process. The
//! soak's own checks (every frame accounted for, heap and shared memory flat, clean exit)
//! must all pass; this test also checks its report adds up. The documented ten-minute run is
//! the same command with `--duration 600` (README, RELIABILITY.md).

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
    // The report adds up on its own.
    let sent = report["driver"]["sent"].as_u64().unwrap();
    let published = report["daemon"]["published"].as_u64().unwrap();
    let dropped = report["daemon"]["dropped"].as_u64().unwrap();
    assert!(sent >= 500, "20 s at 30 Hz sent only {sent}");
    assert_eq!(published + dropped, sent);
    assert_eq!(report["persistent_client"]["results"], published);
    // Clients really were restarted: ~9 cycles in 20 s, each with a kill and a clean reader.
    let clean = report["clean_clients"].as_array().unwrap();
    assert!(clean.len() >= 8, "{clean:?}");
    assert_eq!(
        report["killed_clients"].as_u64().unwrap(),
        clean.len() as u64
    );
    // The model swapped along the route, lap after lap.
    assert!(report["driver"]["laps"].as_u64().unwrap() >= 20);
    assert!(report["daemon"]["model_swaps"].as_u64().unwrap() >= sent / 2);
    // One row per sample, and the plot.
    let csv = std::fs::read_to_string(out.join("soak.csv")).unwrap();
    assert_eq!(
        csv.lines().count() as u64 - 1,
        report["samples"].as_u64().unwrap()
    );
    assert!(out.join("soak-memory.png").is_file());
}
