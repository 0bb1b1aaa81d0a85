//! `placed` as a real process: a synthetic route and its bank are made with `placectl`, the
//! daemon is started from a config file, `placectl replay` drives lap 2 through it with
//! localisation by map frame, and two clients read every result from shared memory — the Rust
//! `placectl watch` and the Python example subscriber (iceoryx2 from PyPI). Their boxes must
//! equal `placectl detect --bank --place` offline with the same model, and each frame's model
//! must be the one its localisation event named. Then SIGTERM: the daemon exits cleanly.

use placed_e2e::*;
use std::path::Path;
use std::process::Command;

fn placectl() -> Command {
    Command::new(bin("placectl"))
}

#[test]
fn route_through_the_daemon_equals_offline_detection() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // A route and a generic model (the demo at its smallest), then a bank of place models.
    run_ok(
        placectl()
            .args(["demo", "--frames-per-lap", "60", "--rounds", "1", "--out"])
            .arg(dir.join("demo")),
    );
    let route = dir.join("demo/route");
    let bank = dir.join("route.bank");
    run_ok(
        placectl()
            .args(["bank", "build", "--n", "3", "--rounds", "1", "--data"])
            .arg(&route)
            .arg("--generic")
            .arg(dir.join("demo/generic.model"))
            .arg("--out")
            .arg(&bank),
    );
    let ns = format!("placed-e2e-{}", std::process::id());
    let cfg = dir.join("placed.toml");
    std::fs::write(
        &cfg,
        format!(
            "[service]\nnamespace = \"{ns}\"\ncamera = \"cam0\"\n\n[bank]\npath = \"route.bank\"\nverify_on_start = true\n\n[detector]\nmax_width = 640\nmax_height = 480\n\n[models]\nlru_models = 8\nprefetch_ahead = 4\n"
        ),
    )
    .unwrap();
    // --check-config reads the bank and says so.
    let o = run_ok(
        Command::new(bin("placed"))
            .arg("--config")
            .arg(&cfg)
            .arg("--check-config"),
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("60 place models"));

    let mut daemon = Proc::spawn(
        "placed",
        Command::new(bin("placed")).arg("--config").arg(&cfg),
        &dir.join("placed"),
    );
    // Clients first, so they see every result (replay waits for the daemon itself).
    let mut watch = Proc::spawn(
        "watch",
        placectl()
            .args([
                "watch",
                "--quiet",
                "--idle-timeout",
                "20",
                "--count",
                "60",
                "--namespace",
                &ns,
            ])
            .arg("--csv")
            .arg(dir.join("watch.csv"))
            .arg("--models")
            .arg(dir.join("watch-models.csv")),
        &dir.join("watch"),
    );
    // Without iceoryx2's Python package the Python client is skipped, reported (a failure
    // under CI, whose .ci/run installs it).
    let python = placed_testkit::require(
        python_has_iceoryx2(),
        "python3 cannot import iceoryx2, which the Python client needs",
        placed_testkit::PIP_ICEORYX2,
    );
    let mut py = python.then(|| {
        Proc::spawn(
            "python client",
            Command::new("python3")
                .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../client/python/subscribe.py"))
                .args([
                    "--quiet",
                    "--idle-timeout",
                    "20",
                    "--count",
                    "60",
                    "--namespace",
                    &ns,
                ])
                .arg("--csv")
                .arg(dir.join("py.csv"))
                .arg("--models")
                .arg(dir.join("py-models.csv")),
            &dir.join("py"),
        )
    });
    // The first frame only once the clients are subscribed to the results: the service's
    // registry lists them (they are separate processes).
    wait_for_result_subscribers(&ns, "cam0", 1 + usize::from(py.is_some()));
    let o = run_ok(
        placectl()
            .args([
                "replay",
                "--lap",
                "2",
                "--rate",
                "0",
                "--lockstep",
                "--localise",
                "frame",
                "--namespace",
                &ns,
            ])
            .arg("--data")
            .arg(&route),
    );
    let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sent["frames"], 60);
    assert_eq!(sent["results"], 60);
    assert_eq!(
        watch.wait_for(HUNG).map(|s| s.success()),
        Some(true),
        "watch"
    );
    if let Some(p) = py.as_mut() {
        let s = p.wait_for(HUNG);
        assert_eq!(
            s.map(|s| s.success()),
            Some(true),
            "python client: {}",
            std::fs::read_to_string(dir.join("py.err")).unwrap_or_default()
        );
    }

    // The model each frame was scored with is the map frame its event named: the map lap's
    // frame nearest by pose.
    let r = placed_dataset::Route::open(&route, None).unwrap();
    let models = read_table(&dir.join("watch-models.csv"));
    assert_eq!(models.len(), 60);
    let mut by_model: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    for m in &models {
        let frame: u64 = m["frame"].parse().unwrap();
        let f = r.frame(frame as u32).unwrap();
        let want = r
            .nearest_in_lap(1, f.pose.as_ref().unwrap())
            .unwrap()
            .0
            .frame;
        assert_eq!(m["model_frame"], want.to_string(), "frame {frame}");
        assert_eq!(m["status"], "0");
        by_model
            .entry(m["model_frame"].clone())
            .or_default()
            .push(frame);
    }
    // Offline, per model, the same frames: identical boxes and scores.
    let mut offline = std::collections::BTreeMap::new();
    for (model, frames) in &by_model {
        let list: Vec<String> = frames.iter().map(u64::to_string).collect();
        let out = dir.join(format!("offline-{model}.csv"));
        run_ok(
            placectl()
                .args([
                    "detect",
                    "--threads",
                    "1",
                    "--place",
                    model,
                    "--frames",
                    &list.join(","),
                ])
                .arg("--bank")
                .arg(&bank)
                .arg("--images")
                .arg(route.join("frames"))
                .arg("--out")
                .arg(&out),
        );
        offline.extend(read_dets(&out));
    }
    let online = read_dets(&dir.join("watch.csv"));
    assert!(!online.is_empty());
    assert_eq!(
        online, offline,
        "daemon boxes differ from offline detection"
    );
    if python {
        let py = read_dets(&dir.join("py.csv"));
        assert_eq!(
            py.keys().collect::<Vec<_>>(),
            online.keys().collect::<Vec<_>>()
        );
        for (f, rows) in &online {
            assert_eq!(rows.len(), py[f].len(), "frame {f}");
            for (a, b) in rows.iter().zip(&py[f]) {
                let close = |x: f64, y: f64| (x - y).abs() <= 0.011;
                assert!(
                    close(a.0, b.0)
                        && close(a.1, b.1)
                        && close(a.2, b.2)
                        && close(a.3, b.3)
                        && (a.4 - b.4).abs() <= 2e-5,
                    "frame {f}: rust {a:?} python {b:?}"
                );
            }
        }
        let pym = read_table(&dir.join("py-models.csv"));
        assert_eq!(
            pym.len(),
            models.len(),
            "rows of the two clients' model lists"
        );
        for (a, b) in models.iter().zip(&pym) {
            assert_eq!(
                (&a["frame"], &a["model_frame"]),
                (&b["frame"], &b["model_frame"])
            );
        }
    }

    // SIGTERM: finishes, releases its services, exits 0.
    daemon.terminate_ok();
    let log = std::fs::read_to_string(dir.join("placed.err")).unwrap();
    assert!(log.contains("stopped"), "{log}");
}
