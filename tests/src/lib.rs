//! Helpers for the end-to-end tests in `tests/`: finding (or building) the `placed` and
//! `placectl` binaries, running processes with a deadline, reading detection CSVs.
//!
//! Owns nothing of the product; it only drives it from outside, as a user would.
#![warn(missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The workspace's target profile directory (where `placed` and `placectl` are built).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>
    exe.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf()
}

/// Path of workspace binary `name`, building the binaries once if this test run did not.
pub fn bin(name: &str) -> PathBuf {
    let dir = bin_dir();
    let p = dir.join(name);
    if !p.is_file() {
        static BUILD: std::sync::Once = std::sync::Once::new();
        BUILD.call_once(|| {
            let target = dir.parent().expect("target root");
            let release = dir.file_name().is_some_and(|n| n == "release");
            let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
            c.args([
                "build",
                "--bins",
                "-p",
                "placed-daemon",
                "-p",
                "placectl",
                "--target-dir",
            ])
            .arg(target)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
            if release {
                c.arg("--release");
            }
            let s = c.status().expect("cargo to build the binaries");
            assert!(s.success(), "building placed and placectl failed");
        });
    }
    assert!(p.is_file(), "{} not found", p.display());
    p
}

/// Runs a command to completion; panics with its stderr if it fails.
pub fn run_ok(cmd: &mut Command) -> Output {
    let o = cmd.output().expect("spawn");
    assert!(
        o.status.success(),
        "{:?} failed ({}):\n{}",
        cmd,
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A child process killed when dropped (a failing test leaves no daemon behind).
pub struct Proc {
    /// The process.
    pub child: Child,
    /// What it is, for messages.
    pub name: String,
}

impl Proc {
    /// Spawns `cmd` with stdout/stderr to files `<log>.out`/`<log>.err`.
    pub fn spawn(name: &str, cmd: &mut Command, log: &Path) -> Proc {
        let out = std::fs::File::create(log.with_extension("out")).unwrap();
        let err = std::fs::File::create(log.with_extension("err")).unwrap();
        let child = cmd
            .stdout(Stdio::from(out))
            .stderr(Stdio::from(err))
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        Proc {
            child,
            name: name.into(),
        }
    }

    /// Sends a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: plain syscall on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    /// Waits up to `d` for exit; the exit status, or None on timeout.
    pub fn wait_for(&mut self, d: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        while t.elapsed() < d {
            if let Some(s) = self.child.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// Sends SIGTERM and asserts a clean exit (status 0), waiting at most [`HUNG`].
    pub fn terminate_ok(&mut self) {
        self.signal(libc::SIGTERM);
        let s = self.wait_for(HUNG);
        assert_eq!(
            s.map(|s| s.success()),
            Some(true),
            "{} did not exit cleanly on SIGTERM: {s:?}",
            self.name
        );
    }
}

/// Starts `placed --config cfg` with its output in `<log>.out` / `<log>.err`, and waits (at
/// most [`HUNG`]) until it logs that it is ready (its services are open).
pub fn start_placed(cfg: &Path, log: &Path) -> Proc {
    let mut p = Proc::spawn(
        "placed",
        Command::new(bin("placed")).arg("--config").arg(cfg),
        log,
    );
    let t = Instant::now();
    loop {
        let text = std::fs::read_to_string(log.with_extension("err")).unwrap_or_default();
        if text.contains("ready") {
            return p;
        }
        if let Some(s) = p.child.try_wait().unwrap() {
            panic!("placed exited while starting ({s}):\n{text}");
        }
        assert!(t.elapsed() < HUNG, "placed did not start:\n{text}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One detection row.
pub type Row = (f64, f64, f64, f64, f64);

/// Reads `frame,x,y,w,h,score` CSV into frame -> rows (in file order).
pub fn read_dets(path: &Path) -> BTreeMap<u64, Vec<Row>> {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut m: BTreeMap<u64, Vec<Row>> = BTreeMap::new();
    for line in text.lines().skip(1).filter(|l| !l.is_empty()) {
        let v: Vec<&str> = line.split(',').collect();
        assert_eq!(v.len(), 6, "bad row {line:?} in {}", path.display());
        let f = |i: usize| v[i].parse::<f64>().unwrap();
        m.entry(v[0].parse().unwrap())
            .or_default()
            .push((f(1), f(2), f(3), f(4), f(5)));
    }
    m
}

/// Reads a CSV with a header into rows of named columns.
pub fn read_table(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect();
    lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

/// Whether `python3` can import the iceoryx2 package.
pub fn python_has_iceoryx2() -> bool {
    Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A synthetic route of `frames` frames per lap (`placectl dataset synth`) in `dir/route`, and
/// in `dir/route.bank` a bank of small pseudo-random 32x64 models, one per frame of lap 1 (no
/// training: the tests are about the daemon, not accuracy).
pub fn synth_route_and_bank(dir: &Path, frames: u32) -> (PathBuf, PathBuf) {
    use placed_model_bank::bank::{BankMeta, PlaceEntry, Pose, TrainingSummary, write_bank};
    let route = dir.join("route");
    run_ok(
        Command::new(bin("placectl"))
            .args([
                "dataset",
                "synth",
                "--frames-per-lap",
                &frames.to_string(),
                "--out",
            ])
            .arg(&route),
    );
    let g = placed_detector::params::ModelGeometry::caltech();
    let n = g.cells_w() * g.cells_h() * 10;
    let meta = BankMeta::new(&g, 10, [0.0, 0.11, 0.11], "test", -2.0);
    let places: Vec<(PlaceEntry, Vec<f32>)> = (1..=frames)
        .map(|f| {
            (
                PlaceEntry {
                    frame: f,
                    lap: 1,
                    t: f as f64,
                    pose: Some(Pose {
                        x: f as f64,
                        y: 0.0,
                        yaw: 0.0,
                    }),
                    appearance: vec![],
                    bias: -2.0,
                    summary: TrainingSummary::default(),
                    crc: 0,
                },
                (0..n)
                    .map(|i| ((i * 31 + f as usize) % 17) as f32 * 1e-3 - 8e-3)
                    .collect(),
            )
        })
        .collect();
    let bank = dir.join("route.bank");
    write_bank(&bank, meta, &vec![0.001; n], &places).unwrap();
    (route, bank)
}

/// The upper bound every wait in these tests has: long enough for a machine whose cores are
/// all busy, short enough that a hung process fails the test instead of stalling the suite.
pub const HUNG: Duration = Duration::from_secs(60);

/// Polls `ready` every 10 ms until it returns true; panics with `what` (and the last value
/// `ready` reported) after [`HUNG`].
pub fn wait_until<T: std::fmt::Debug>(what: &str, mut ready: impl FnMut() -> Result<(), T>) {
    let t = Instant::now();
    loop {
        match ready() {
            Ok(()) => return,
            Err(last) => assert!(
                t.elapsed() < HUNG,
                "{what}: still not so after {HUNG:?}: {last:?}"
            ),
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until the results service of `namespace`/`camera` has at least `n` subscribers: the
/// point from which every result the daemon publishes reaches all of them. It reads the
/// service's own registry (iceoryx2's dynamic config), so it works for any client process,
/// whatever it prints.
pub fn wait_for_result_subscribers(namespace: &str, camera: &str, n: usize) {
    use iceoryx2::prelude::*;
    let names = placed_client::ServiceNames::new(namespace, camera).expect("service names");
    let tr = placed_client::Transport::new("e2e-probe").expect("a node");
    let name = ServiceName::new(&names.detections()).expect("service name");
    let mut svc = None;
    wait_until(
        &format!("{n} subscribers on {}", names.detections()),
        || {
            if svc.is_none() {
                svc = tr
                    .node()
                    .service_builder(&name)
                    .publish_subscribe::<placed_client::Detections>()
                    .open()
                    .ok();
            }
            let have = svc
                .as_ref()
                .map_or(0, |s| s.dynamic_config().number_of_subscribers());
            if have >= n { Ok(()) } else { Err(have) }
        },
    );
}
