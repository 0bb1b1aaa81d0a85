//! Process faults, with real processes: the camera driver killed (-9) mid-stream and restarted,
//! a client killed, the daemon killed (-9) and restarted ten times under a client that never
//! restarts, and no shared-memory leak over those cycles.

use placed_client::{ServiceNames, Transport};
use placed_e2e::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const FRAMES: u32 = 20;

/// The tests here count files in /dev/shm: run them one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn setup(dir: &Path) -> (PathBuf, PathBuf) {
    synth_route_and_bank(dir, FRAMES)
}

fn config(dir: &Path, ns: &str) -> PathBuf {
    let p = dir.join("placed.toml");
    std::fs::write(
        &p,
        format!("[service]\nnamespace = \"{ns}\"\n[bank]\npath = \"route.bank\"\n[detector]\nmax_width = 640\nmax_height = 480\n[stats]\ninterval_ms = 100\n"),
    )
    .unwrap();
    p
}

/// What a client thread collected: (frame id, model frame) per result.
type Collected = Arc<Mutex<Vec<(u64, u64)>>>;

/// A client thread collecting (frame id, model frame) until stopped.
fn client(ns: &str) -> (Arc<AtomicBool>, Collected, std::thread::JoinHandle<()>) {
    let stop = Arc::new(AtomicBool::new(false));
    let got = Arc::new(Mutex::new(Vec::new()));
    let names = ServiceNames::new(ns, "cam0").unwrap();
    let (s, g) = (stop.clone(), got.clone());
    let (tx, rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let tr = Transport::new("fault-client").unwrap();
        let sub = tr.detections_subscriber(&names).unwrap();
        tx.send(()).unwrap();
        while !s.load(Ordering::Relaxed) {
            if let Some(d) = sub.receive_timeout(Duration::from_millis(20)).unwrap() {
                g.lock().unwrap().push((d.frame_id, d.model_frame));
            }
        }
    });
    rx.recv().unwrap();
    (stop, got, h)
}

fn replay(route: &Path, ns: &str, extra: &[&str]) -> Command {
    let mut c = Command::new(bin("placectl"));
    c.args(["replay", "--lap", "2", "--namespace", ns])
        .arg("--data")
        .arg(route)
        .args(extra);
    c
}

fn shm_files() -> usize {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with("iox2_"))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn camera_driver_and_client_killed_then_restarted() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (route, _bank) = setup(d.path());
    let ns = format!("placed-fault-a-{}", std::process::id());
    let cfg = config(d.path(), &ns);
    let mut daemon = start_placed(&cfg, &d.path().join("placed"));
    let (stop, got, h) = client(&ns);
    // Another client, killed mid-stream: no one else notices.
    let mut other = Proc::spawn(
        "watch",
        Command::new(bin("placectl")).args(["watch", "--quiet", "--namespace", &ns]),
        &d.path().join("watch"),
    );
    // The driver at 10 Hz, killed -9 after ~0.8 s.
    let mut driver = Proc::spawn(
        "replay",
        &mut replay(&route, &ns, &["--rate", "10"]),
        &d.path().join("replay1"),
    );
    std::thread::sleep(Duration::from_millis(800));
    driver.signal(libc::SIGKILL);
    other.signal(libc::SIGKILL);
    assert!(driver.wait_for(Duration::from_secs(5)).is_some());
    assert!(other.wait_for(Duration::from_secs(5)).is_some());
    let before = got.lock().unwrap().len();
    assert!(
        before > 0 && before < FRAMES as usize,
        "{before} results before the kill"
    );
    // Restarted: every frame of the new run is scored and reaches the client.
    let o = run_ok(&mut replay(&route, &ns, &["--rate", "0", "--lockstep"]));
    let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sent["results"], FRAMES);
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let all = got.lock().unwrap().clone();
    let after: Vec<u64> = all[before..].iter().map(|r| r.0).collect();
    let want: Vec<u64> = (FRAMES as u64 + 1..=2 * FRAMES as u64).collect();
    assert_eq!(
        after, want,
        "the restarted driver's frames, all of them, in order"
    );
    daemon.terminate_ok();
}

#[test]
fn daemon_killed_and_restarted_ten_times_clients_resume_nothing_leaks() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (route, _bank) = setup(d.path());
    let ns = format!("placed-fault-b-{}", std::process::id());
    let cfg = config(d.path(), &ns);
    let shm_before = shm_files();
    let (stop, got, h) = client(&ns);
    for cycle in 0..10 {
        let mut daemon = start_placed(&cfg, &d.path().join(format!("placed{cycle}")));
        let n0 = got.lock().unwrap().len();
        let o = run_ok(&mut replay(
            &route,
            &ns,
            &["--rate", "0", "--lockstep", "--limit", "3"],
        ));
        let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(sent["results"], 3, "cycle {cycle}");
        // The client, never restarted, gets every result of this daemon too.
        let t = Instant::now();
        while got.lock().unwrap().len() < n0 + 3 {
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "cycle {cycle}: client did not resume"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        daemon.signal(libc::SIGKILL);
        assert!(daemon.wait_for(Duration::from_secs(5)).is_some());
    }
    // One more start cleans the last dead daemon's resources; then everyone leaves cleanly.
    let mut daemon = start_placed(&cfg, &d.path().join("placed-last"));
    daemon.terminate_ok();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    // Ten kill -9s later, nothing of them is left in /dev/shm.
    let shm_end = shm_files();
    assert!(
        shm_end <= shm_before,
        "/dev/shm iox2 files: {shm_before} before, {shm_end} after 10 kill -9 cycles"
    );
}

#[test]
fn sigterm_during_start_up_is_a_clean_exit() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (_route, _bank) = setup(d.path());
    let ns = format!("placed-fault-c-{}", std::process::id());
    let cfg = config(d.path(), &ns);
    let mut p = Proc::spawn(
        "placed",
        Command::new(bin("placed")).arg("--config").arg(&cfg),
        &d.path().join("placed"),
    );
    // While it opens the bank and warms its buffers up.
    std::thread::sleep(Duration::from_millis(100));
    p.signal(libc::SIGTERM);
    assert_eq!(
        p.wait_for(Duration::from_secs(20)).map(|s| s.success()),
        Some(true),
        "{}",
        std::fs::read_to_string(d.path().join("placed.err")).unwrap_or_default()
    );
}

/// Least privilege: every shared-memory file, event socket and service file the daemon and a
/// client create is owner-only (iceoryx2 0.10 creates them so, whatever the umask), so another
/// user can neither read frames and boxes nor inject them.
#[test]
fn shared_memory_and_sockets_are_owner_only() {
    use std::collections::BTreeSet;
    use std::os::unix::fs::PermissionsExt;
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let list = || -> BTreeSet<PathBuf> {
        ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/services"]
            .iter()
            .filter_map(|d| std::fs::read_dir(d).ok())
            .flat_map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("iox2_"))
            })
            .collect()
    };
    let d = tempfile::tempdir().unwrap();
    let (route, _bank) = setup(d.path());
    let before = list();
    let ns = format!("placed-fault-d-{}", std::process::id());
    let cfg = config(d.path(), &ns);
    let mut daemon = start_placed(&cfg, &d.path().join("placed"));
    let (stop, got, h) = client(&ns);
    let o = run_ok(&mut replay(
        &route,
        &ns,
        &["--rate", "0", "--lockstep", "--limit", "2"],
    ));
    let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sent["results"], 2);
    let created: Vec<PathBuf> = list().difference(&before).cloned().collect();
    // The frame, localisation, detections and stats services, their events, the nodes' files.
    assert!(created.len() >= 8, "{created:?}");
    for p in &created {
        if let Ok(m) = std::fs::metadata(p) {
            let mode = m.permissions().mode() & 0o777;
            assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", p.display());
        }
    }
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    assert!(got.lock().unwrap().len() >= 2);
    daemon.terminate_ok();
}

/// Kill -9 the daemon: a client sees it go (its heartbeat, the stats service, falls silent for
/// three intervals), not a hang; restarted, the same client sees it back and counts a restart,
/// with nothing re-opened.
#[test]
fn a_client_sees_the_daemon_go_and_come_back() {
    use placed_client::{DaemonState, DaemonWatch};
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (_route, _bank) = setup(d.path());
    let ns = format!("placed-fault-e-{}", std::process::id());
    let cfg = config(d.path(), &ns); // stats every 100 ms
    let names = ServiceNames::new(&ns, "cam0").unwrap();
    let tr = Transport::new("fault-watch").unwrap();
    let mut w = DaemonWatch::new(&tr, &names, Duration::from_millis(100)).unwrap();
    assert_eq!(w.poll().unwrap(), DaemonState::Unknown);
    let until = |w: &mut DaemonWatch, what: &str, f: &dyn Fn(DaemonState) -> bool| {
        let t = Instant::now();
        loop {
            let s = w.poll().unwrap();
            if f(s) {
                return t.elapsed();
            }
            assert!(t.elapsed() < Duration::from_secs(10), "never {what}: {s:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let mut daemon = start_placed(&cfg, &d.path().join("placed1"));
    until(&mut w, "alive", &|s| s == DaemonState::Alive);
    daemon.signal(libc::SIGKILL);
    assert!(daemon.wait_for(Duration::from_secs(5)).is_some());
    let gone_after = until(&mut w, "gone", &|s| matches!(s, DaemonState::Gone { .. }));
    // Three 100 ms intervals, plus scheduling slack; not a hang.
    assert!(gone_after < Duration::from_secs(2), "{gone_after:?}");
    assert_eq!(w.restarts(), 0);
    let mut daemon = start_placed(&cfg, &d.path().join("placed2"));
    until(&mut w, "back", &|s| s == DaemonState::Alive);
    assert_eq!(w.restarts(), 1);
    daemon.terminate_ok();
}
