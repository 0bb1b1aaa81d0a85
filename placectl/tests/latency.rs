//! `placectl bench latency` at a low rate for a few seconds: its accounting, not its timings.
//! Every frame sent is scored or counted as dropped by the daemon; every scored frame reaches
//! every client; histogram counts equal the samples received; the raw baseline echoes every
//! frame; the swap pass's misses and the route pass behave (prefetch never makes it worse).

use std::process::Command;

#[test]
fn latency_harness_accounts_for_every_frame() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("lat");
    let o = Command::new(env!("CARGO_BIN_EXE_placectl"))
        .args([
            "bench",
            "latency",
            "--rate",
            "20",
            "--duration",
            "2",
            "--wait",
            "event",
            "--clients",
            "1,2",
            "--resolution",
            "320x240",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = String::from_utf8_lossy(&o.stdout);
    // Too short for a verdict, and it says so.
    assert!(summary.contains("no verdict"), "{summary}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    // Every configuration, not only the first, puts the daemon and the echo on the last core
    // (the runs pin this process's threads, which must not shrink what the next one sees).
    let online = String::from_utf8(Command::new("nproc").arg("--all").output().unwrap().stdout)
        .unwrap()
        .trim()
        .parse::<u64>()
        .unwrap();
    for r in runs {
        assert_eq!(r["cores"]["machine"], online, "{}", r["cores"]);
        assert_eq!(r["cores"]["daemon_and_echo"], online.saturating_sub(1));
    }
    for r in runs {
        let p = &r["placed"];
        let sent = p["sent"].as_u64().unwrap();
        assert_eq!(sent, 40);
        let scored = p["daemon"]["scored"].as_u64().unwrap();
        let dropped = p["daemon"]["dropped"].as_u64().unwrap();
        assert_eq!(scored + dropped, sent, "{p}");
        assert_eq!(p["accounted"], true);
        let clients = p["clients"].as_array().unwrap();
        assert_eq!(clients.len() as u64, r["clients"].as_u64().unwrap());
        for c in clients {
            assert_eq!(
                c["received"].as_u64().unwrap() + c["missed"].as_u64().unwrap(),
                scored
            );
            assert_eq!(c["histogram_count"], c["received"]);
            assert_eq!(c["e2e"]["count"], c["received"]);
        }
        assert_eq!(p["stages"]["compute"]["count"], clients[0]["received"]);
        let raw = &r["raw"];
        assert_eq!(raw["sent"], 40);
        let echoed = raw["echoed"].as_u64().unwrap();
        assert_eq!(echoed + raw["lost_before_echo"].as_u64().unwrap(), 40);
        for c in raw["clients"].as_array().unwrap() {
            assert_eq!(
                c["received"].as_u64().unwrap() + c["missed"].as_u64().unwrap(),
                echoed
            );
            assert_eq!(c["histogram_count"], c["received"]);
        }
    }
    let s = &v["swap"];
    assert!(s["lookup_miss_cold"]["count"].as_u64().unwrap() > 0);
    assert!(s["lookup_hit"]["count"].as_u64().unwrap() > 0);
    // Without prefetch, every place of the route pass is a miss (the count prefetching has to
    // beat); with it, at most a tenth of them remain (on a quiet machine, one: the first).
    let places = s["route_places"].as_u64().unwrap();
    let off = s["route_misses_prefetch_off"].as_u64().unwrap();
    let on = s["route_misses_prefetch_on"].as_u64().unwrap();
    assert!(places >= 10, "{s}");
    assert_eq!(off, places, "{s}");
    assert!(on <= off / 10, "prefetch left {on} of {off} misses: {s}");
    assert!(s["route_prefetches"].as_u64().unwrap() >= off - on, "{s}");
    for f in [
        "latency.csv",
        "summary.md",
        "event-20hz-1c-spectrum.png",
        "event-20hz-2c-timeseries.png",
        "event-20hz-1c-placed-e2e.hgrm",
        "event-20hz-1c-raw-e2e.hgrm",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let hgrm = std::fs::read_to_string(out.join("event-20hz-1c-placed-e2e.hgrm")).unwrap();
    assert!(hgrm.contains("Percentile") && hgrm.contains("Total count"));
}
