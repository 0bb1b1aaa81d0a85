//! `placectl bench latency --attach`: the harness measuring a daemon it did not start (here a
//! `placed` process, as systemd would run it), twice in a row against the same daemon, so the
//! second run's counters are the difference of the daemon's stats, not its totals. Checks the
//! accounting, not the timings.

use placed_e2e::*;
use std::process::Command;

#[test]
fn bench_latency_attaches_to_a_running_daemon_and_accounts_per_run() {
    let d = tempfile::tempdir().unwrap();
    let (_route, bank) = synth_route_and_bank(d.path(), 20);
    let ns = format!("placed-attach-{}", std::process::id());
    let cfg = d.path().join("placed.toml");
    std::fs::write(
        &cfg,
        format!("[service]\nnamespace = \"{ns}\"\n[bank]\npath = \"route.bank\"\n[detector]\nmax_width = 640\nmax_height = 480\n[stats]\ninterval_ms = 50\n"),
    )
    .unwrap();
    let mut daemon = start_placed(&cfg, &d.path().join("placed"));
    for run in 0..2 {
        let out = d.path().join(format!("lat{run}"));
        let o = Command::new(bin("placectl"))
            .args([
                "bench",
                "latency",
                "--attach",
                &ns,
                "--rate",
                "20",
                "--duration",
                "2",
            ])
            .args([
                "--wait",
                "event",
                "--clients",
                "2",
                "--resolution",
                "320x240",
                "--no-swap",
            ])
            .arg("--bank")
            .arg(&bank)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap())
                .unwrap();
        assert!(v["daemon"].as_str().unwrap().contains(&ns));
        let p = &v["runs"][0]["placed"];
        assert_eq!(p["sent"], 40, "run {run}");
        let scored = p["daemon"]["scored"].as_u64().unwrap();
        let dropped = p["daemon"]["dropped"].as_u64().unwrap();
        assert_eq!(scored + dropped, 40, "run {run}: {p}");
        // Localisation events walked the bank's route: the model changed along it.
        assert!(p["daemon"]["model_swaps"].as_u64().unwrap() >= 2, "{p}");
        for c in p["clients"].as_array().unwrap() {
            assert_eq!(
                c["received"].as_u64().unwrap() + c["missed"].as_u64().unwrap(),
                scored
            );
            assert_eq!(c["e2e"]["count"], c["received"]);
        }
        assert_eq!(p["stages"]["compute"]["count"], p["clients"][0]["received"]);
        assert_eq!(v["runs"][0]["raw"]["sent"], 40);
        assert!(v["swap"].is_null());
    }
    daemon.terminate_ok();
}

#[test]
fn bench_latency_attach_without_a_daemon_says_so() {
    let d = tempfile::tempdir().unwrap();
    let o = Command::new(bin("placectl"))
        .args([
            "bench",
            "latency",
            "--attach",
            "placed-nobody-here",
            "--rate",
            "20",
        ])
        .args([
            "--duration",
            "1",
            "--wait",
            "event",
            "--no-baseline",
            "--out",
        ])
        .arg(d.path().join("lat"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no daemon publishes stats"), "{err}");
}
