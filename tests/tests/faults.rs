//! Process faults, with real processes: the camera driver killed (-9) mid-stream and restarted,
//! a client killed, the daemon killed (-9) and restarted ten times under a client that never
//! restarts, and no shared-memory leak over those cycles.

use placed_client::{ServiceNames, Stats, Subscriber, Transport};
use placed_e2e::*;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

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
    replay_lap(route, ns, 2, extra)
}

fn replay_lap(route: &Path, ns: &str, lap: u32, extra: &[&str]) -> Command {
    let mut c = Command::new(bin("placectl"));
    c.args(["replay", "--lap", &lap.to_string(), "--namespace", ns])
        .arg("--data")
        .arg(route)
        .args(extra);
    c
}

/// Waits for a stats message stamped after `after_ns` (CLOCK_MONOTONIC) for which `done`
/// holds, and returns it: the daemon's own word on what it has done by then.
fn stats_until(
    sub: &Subscriber<Stats>,
    what: &str,
    after_ns: u64,
    done: impl Fn(&Stats) -> bool,
) -> Stats {
    let mut newest: Option<Stats> = None;
    wait_until(what, || {
        while let Some(s) = sub.try_receive().unwrap() {
            newest = Some(*s);
        }
        match &newest {
            Some(s) if s.timestamp_ns > after_ns && done(s) => Ok(()),
            other => {
                Err(other.map(|s| (s.timestamp_ns, s.counters.frames_in, s.counters.frames_out)))
            }
        }
    });
    newest.unwrap()
}

/// How many results `got` holds.
fn count(got: &Collected) -> usize {
    got.lock().unwrap().len()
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
    let tr = Transport::new("fault-stats").unwrap();
    let stats = tr
        .stats_subscriber(&ServiceNames::new(&ns, "cam0").unwrap())
        .unwrap();
    let (stop, got, h) = client(&ns);
    // Another client, killed mid-stream: no one else notices.
    let mut other = Proc::spawn(
        "watch",
        Command::new(bin("placectl")).args(["watch", "--quiet", "--namespace", &ns]),
        &d.path().join("watch"),
    );
    wait_for_result_subscribers(&ns, "cam0", 2);
    // The driver replays lap 1 (frames 1..=20) at 2 Hz and is killed -9 as soon as results
    // flow: mid-stream, with most of the lap still to send.
    let mut driver = Proc::spawn(
        "replay",
        &mut replay_lap(&route, &ns, 1, &["--rate", "2"]),
        &d.path().join("replay1"),
    );
    wait_until("a first result from the driver", || match count(&got) {
        0 => Err(0),
        _ => Ok(()),
    });
    driver.signal(libc::SIGKILL);
    other.signal(libc::SIGKILL);
    let status = driver.wait_for(HUNG).expect("the killed driver exits");
    assert_eq!(
        status.signal(),
        Some(libc::SIGKILL),
        "the driver was still streaming when killed: {status:?}"
    );
    assert!(other.wait_for(HUNG).is_some());
    // Whatever the daemon took from the dead driver, it has published and the client has
    // received: its stats, stamped after the kill, count as many results as the client holds.
    let killed_at = placed_client::monotonic_ns();
    stats_until(
        &stats,
        "the killed driver's last frames delivered",
        killed_at,
        |s| s.counters.frames_out == count(&got) as u64,
    );
    // Restarted, on lap 2 (frames 21..=40): every frame of the new run is scored and reaches
    // the client.
    let o = run_ok(&mut replay(&route, &ns, &["--rate", "0", "--lockstep"]));
    let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sent["results"], FRAMES);
    let lap2 = |all: &[(u64, u64)]| -> Vec<u64> {
        all.iter()
            .map(|r| r.0)
            .filter(|&f| f > FRAMES as u64)
            .collect()
    };
    wait_until("the restarted driver's results at the client", || {
        let n = lap2(&got.lock().unwrap()).len();
        if n >= FRAMES as usize { Ok(()) } else { Err(n) }
    });
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let all = got.lock().unwrap().clone();
    let want: Vec<u64> = (FRAMES as u64 + 1..=2 * FRAMES as u64).collect();
    assert_eq!(
        lap2(&all),
        want,
        "the restarted driver's frames, all of them, in order"
    );
    // Before the kill: the first frames of lap 1, in order, not the whole lap.
    let before: Vec<u64> = all
        .iter()
        .map(|r| r.0)
        .filter(|&f| f <= FRAMES as u64)
        .collect();
    let want_before: Vec<u64> = (1..=before.len() as u64).collect();
    assert_eq!(
        before, want_before,
        "lap 1's frames up to the kill, in order"
    );
    assert!(
        !before.is_empty() && before.len() < FRAMES as usize,
        "{} results before the kill",
        before.len()
    );
    assert_eq!(all.len(), before.len() + want.len(), "{all:?}");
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
        let n0 = count(&got);
        let o = run_ok(&mut replay(
            &route,
            &ns,
            &["--rate", "0", "--lockstep", "--limit", "3"],
        ));
        let sent: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(sent["results"], 3, "cycle {cycle}");
        // The client, never restarted, gets every result of this daemon too.
        wait_until(&format!("cycle {cycle}: the client resumes"), || {
            let n = count(&got);
            if n >= n0 + 3 { Ok(()) } else { Err(n) }
        });
        daemon.signal(libc::SIGKILL);
        assert!(daemon.wait_for(HUNG).is_some());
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

/// SIGTERM while the daemon starts: it is kept, and the daemon finishes starting, stops at
/// once and exits 0. Deterministically during start-up: the configuration file is a FIFO, so
/// the daemon sits in its first read of it (its signal handlers already installed) until the
/// test, having sent the signal, writes the configuration.
#[test]
fn sigterm_during_start_up_is_a_clean_exit() {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = tempfile::tempdir().unwrap();
    let (_route, _bank) = setup(d.path());
    let ns = format!("placed-fault-c-{}", std::process::id());
    let text = std::fs::read(config(d.path(), &ns)).unwrap();
    let fifo = d.path().join("placed-fifo.toml");
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a NUL-terminated path; mkfifo only creates the file.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo");
    let mut p = Proc::spawn(
        "placed",
        Command::new(bin("placed")).arg("--config").arg(&fifo),
        &d.path().join("placed"),
    );
    // A non-blocking open for writing succeeds once the daemon has the FIFO open for reading.
    let mut w = None;
    wait_until("the daemon reading its configuration", || {
        if let Some(s) = p.child.try_wait().unwrap() {
            panic!("placed exited before reading its configuration: {s:?}");
        }
        match std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo)
        {
            Ok(f) => {
                w = Some(f);
                Ok(())
            }
            Err(e) => Err(e.kind()),
        }
    });
    p.signal(libc::SIGTERM);
    let mut w = w.unwrap();
    w.write_all(&text).unwrap();
    drop(w);
    let status = p.wait_for(HUNG);
    let log = std::fs::read_to_string(d.path().join("placed.err")).unwrap_or_default();
    assert_eq!(status.map(|s| s.success()), Some(true), "{status:?}: {log}");
    assert!(log.contains("stopped"), "{log}");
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
        wait_until(what, || {
            let s = w.poll().unwrap();
            if f(s) { Ok(()) } else { Err(s) }
        })
    };
    let mut daemon = start_placed(&cfg, &d.path().join("placed1"));
    until(&mut w, "alive", &|s| s == DaemonState::Alive);
    daemon.signal(libc::SIGKILL);
    assert!(daemon.wait_for(HUNG).is_some());
    // Not a hang: it is called gone (within the wait's bound).
    until(&mut w, "gone", &|s| matches!(s, DaemonState::Gone { .. }));
    // Exactly when three intervals passed without stats, counted from the newest one.
    let newest = w.stats().unwrap().timestamp_ns;
    let limit = newest + u64::from(DaemonWatch::MISSED) * 100_000_000;
    assert_eq!(w.poll_at(limit).unwrap(), DaemonState::Alive);
    assert!(matches!(
        w.poll_at(limit + 1).unwrap(),
        DaemonState::Gone { silent_for } if silent_for > Duration::from_millis(300)
    ));
    assert_eq!(w.restarts(), 0);
    let mut daemon = start_placed(&cfg, &d.path().join("placed2"));
    until(&mut w, "back", &|s| s == DaemonState::Alive);
    assert_eq!(w.restarts(), 1);
    daemon.terminate_ok();
}
