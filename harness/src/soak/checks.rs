//! The soak's verdict: from what was observed, the checks and which of them failed.

use super::SoakConfig;
use super::procs::Mem;
use super::report::{Check, CleanClient, Driven, PersistentClient, Sample, Steady};
use placed_client::Counters;
use std::path::PathBuf;
use std::process::ExitStatus;

/// Everything the checks look at.
#[derive(Clone, Debug)]
pub(crate) struct Observed<'a> {
    /// Why the load stopped early, if it did.
    pub driver_error: Option<String>,
    /// Seconds the load ran.
    pub soak_s: f64,
    /// The daemon's final counters.
    pub counters: Counters,
    /// What the driver sent.
    pub driven: Driven,
    /// What the client that never restarts received.
    pub seen: PersistentClient,
    /// The clean clients.
    pub clean_runs: &'a [CleanClient],
    /// Results each clean client reads.
    pub per_cycle: u64,
    /// Clients killed.
    pub kills: u64,
    /// Frames of the lap.
    pub lap_frames: usize,
    /// The time series.
    pub samples: &'a [Sample],
    /// The daemon's memory at the end.
    pub final_mem: Mem,
    /// What the daemon mapped at each cycle.
    pub steady: &'a [Steady],
    /// Segments still in /dev/shm after everyone left.
    pub left_over: &'a [PathBuf],
    /// Segments this run's processes mapped.
    pub segments: usize,
    /// iceoryx2 files in /dev/shm before and after: (count, bytes).
    pub shm_baseline: (u64, u64),
    /// ... after.
    pub shm_end: (u64, u64),
    /// The daemon's exit on SIGTERM.
    pub exit: Option<ExitStatus>,
}

/// The warm-up (one lap of the route and 10% of the run, at most half of it, so the bank's
/// pages and every connection exist), seconds.
pub(crate) fn warm_up_s(cfg: &SoakConfig, lap_frames: usize) -> f64 {
    let lap_s = lap_frames as f64 / cfg.rate;
    lap_s.max(cfg.duration * 0.1).min(cfg.duration * 0.5)
}

/// The checks, in the report's order.
pub(crate) fn judge(cfg: &SoakConfig, o: &Observed) -> Vec<Check> {
    let mut checks: Vec<Check> = Vec::new();
    let mut check = |name: &str, pass: bool, detail: String| {
        checks.push(Check {
            name: name.to_string(),
            pass,
            detail,
        });
    };
    let st = &o.counters;
    check(
        "ran the whole duration",
        o.driver_error.is_none() && o.soak_s + 1.0 >= cfg.duration,
        match &o.driver_error {
            Some(e) => e.clone(),
            None => format!("{:.1} s of {:.1} s", o.soak_s, cfg.duration),
        },
    );
    check(
        "every frame accounted for",
        st.frames_out + st.frames_dropped == o.driven.sent,
        format!(
            "sent {}, published {} + dropped {} (of which rejected {}) = {}",
            o.driven.sent,
            st.frames_out,
            st.frames_dropped,
            st.frames_rejected,
            st.frames_out + st.frames_dropped
        ),
    );
    check(
        "the client that never restarts got every result",
        o.seen.results == st.frames_out && o.seen.gaps == st.frames_dropped,
        format!(
            "received {} of {} published; gaps {} (the daemon dropped {})",
            o.seen.results, st.frames_out, o.seen.gaps, st.frames_dropped
        ),
    );
    let per_cycle = o.per_cycle;
    let complete = o
        .clean_runs
        .iter()
        .filter(|r| r.exited == Some(true) && r.results == Some(per_cycle))
        .count();
    check(
        "every restarted client read its results",
        complete == o.clean_runs.len() && !o.clean_runs.is_empty(),
        format!(
            "{complete} of {} clean clients read {per_cycle} results and exited 0; {} clients killed with SIGKILL mid-stream",
            o.clean_runs.len(),
            o.kills
        ),
    );
    let warm_s = warm_up_s(cfg, o.lap_frames);
    let after: Vec<&Sample> = o.samples.iter().filter(|s| s.t_s >= warm_s).collect();
    let final_mem = o.final_mem;
    match after.first() {
        Some(w) => {
            let max_anon = after
                .iter()
                .map(|s| s.mem.anon)
                .chain([final_mem.anon])
                .max()
                .unwrap_or(0);
            let max_rss = after
                .iter()
                .map(|s| s.mem.rss)
                .chain([final_mem.rss])
                .max()
                .unwrap_or(0);
            let growth = max_anon.saturating_sub(w.mem.anon);
            check(
                "daemon heap flat",
                growth <= cfg.max_heap_growth_kib,
                format!(
                    "RssAnon {} KiB at {:.0} s (after warm-up), at most {max_anon} KiB after, at the end {} KiB: +{growth} KiB (allowed {}); VmRSS {} -> max {max_rss} KiB",
                    w.mem.anon, w.t_s, final_mem.anon, cfg.max_heap_growth_kib, w.mem.rss
                ),
            );
        }
        None => check("daemon heap flat", false, "no sample after warm-up".into()),
    }
    // After warm-up, what the daemon maps may not grow from the first half of the run to the
    // second: a segment or connection leaked per client restart raises both the floor and the
    // ceiling of the samples. (A connection to a client just killed lingers until iceoryx2
    // notices, so single samples vary by one file; that moves one of them, not both.)
    let st_after: Vec<&Steady> = o.steady.iter().filter(|s| s.t_s >= warm_s).collect();
    if st_after.len() >= 2 {
        let half = st_after.len() / 2;
        let (first, second) = st_after.split_at(half.max(1));
        let range = |f: fn(&Steady) -> u64, v: &[&Steady]| {
            let it = v.iter().map(|s| f(s));
            (it.clone().min().unwrap_or(0), it.max().unwrap_or(0))
        };
        let (f1, b1) = (range(|s| s.files, first), range(|s| s.bytes, first));
        let (f2, b2) = (range(|s| s.files, second), range(|s| s.bytes, second));
        let grew = |a: (u64, u64), b: (u64, u64)| b.0 > a.0 && b.1 > a.1;
        let mib = |b: u64| b as f64 / 1048576.0;
        check(
            "shared memory flat",
            !grew(f1, f2) && !grew(b1, b2),
            format!(
                "what the daemon maps, sampled at each of {} client cycles after warm-up: {}-{} files / {:.2}-{:.2} MiB in the first half, {}-{} files / {:.2}-{:.2} MiB in the second",
                st_after.len(),
                f1.0,
                f1.1,
                mib(b1.0),
                mib(b1.1),
                f2.0,
                f2.1,
                mib(b2.0),
                mib(b2.1)
            ),
        );
    } else {
        check(
            "shared memory flat",
            false,
            format!(
                "{} client cycles after warm-up ({warm_s:.0} s): too few to compare (run longer or restart clients more often)",
                st_after.len()
            ),
        );
    }
    check(
        "shared memory released",
        o.left_over.is_empty() && o.segments > 0,
        format!(
            "{} of the {} segments this run's processes mapped are left after everyone left{}; all iox2 files in /dev/shm (any application's): {} before, {} after",
            o.left_over.len(),
            o.segments,
            o.left_over
                .first()
                .map(|p| format!(" (e.g. {})", p.display()))
                .unwrap_or_default(),
            o.shm_baseline.0,
            o.shm_end.0
        ),
    );
    let exit = o.exit;
    check(
        "daemon exits 0 on SIGTERM",
        exit.is_some_and(|s| s.success()),
        format!("{exit:?}"),
    );
    checks
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    fn cfg() -> SoakConfig {
        SoakConfig {
            duration: 20.0,
            client_restart_every: 2.0,
            ..SoakConfig::default()
        }
    }

    /// A 20 s soak at 30 Hz of a 20-frame lap where everything held: 600 frames sent, 590
    /// published and 10 dropped, a sample a second with a flat heap, a cycle every 2 s.
    fn samples() -> Vec<Sample> {
        (0..20)
            .map(|t| Sample {
                t_s: t as f64,
                mem: Mem {
                    rss: 50_000 + t,
                    anon: 8_000 + (t % 3) * 100,
                    file: 30_000,
                    shmem: 2_000,
                },
                sent: 30 * t,
                ..Sample::default()
            })
            .collect()
    }

    fn steady() -> Vec<Steady> {
        (1..10)
            .map(|c| Steady {
                t_s: 2.0 * c as f64,
                files: 12 + c % 2,
                bytes: 4 << 20,
            })
            .collect()
    }

    fn clean() -> Vec<CleanClient> {
        (0..9)
            .map(|c| CleanClient {
                cycle: c,
                exited: Some(true),
                results: Some(6),
            })
            .collect()
    }

    fn check<'a>(checks: &'a [Check], name: &str) -> &'a Check {
        checks.iter().find(|c| c.name == name).unwrap()
    }

    #[test]
    fn a_good_run_passes_every_check() {
        let (samples, steady, clean) = (samples(), steady(), clean());
        let o = observed(&samples, &steady, &clean, &[]);
        let checks = judge(&cfg(), &o);
        assert_eq!(checks.len(), 8);
        assert!(checks.iter().all(|c| c.pass), "{checks:#?}");
        assert_eq!(
            check(&checks, "every frame accounted for").detail,
            "sent 600, published 590 + dropped 10 (of which rejected 0) = 600"
        );
        // Warm-up: 10% of 20 s beats one 20-frame lap at 30 Hz.
        assert_eq!(warm_up_s(&cfg(), 20), 2.0);
    }

    fn observed<'a>(
        samples: &'a [Sample],
        steady: &'a [Steady],
        clean: &'a [CleanClient],
        left_over: &'a [PathBuf],
    ) -> Observed<'a> {
        Observed {
            driver_error: None,
            soak_s: 20.0,
            counters: Counters {
                frames_in: 600,
                frames_out: 590,
                frames_dropped: 10,
                ..Counters::default()
            },
            driven: Driven {
                sent: 600,
                late: 0,
                laps: 30,
            },
            seen: PersistentClient {
                results: 590,
                gaps: 10,
                not_ok: 0,
            },
            clean_runs: clean,
            per_cycle: 6,
            kills: 9,
            lap_frames: 20,
            samples,
            final_mem: samples.last().unwrap().mem,
            steady,
            left_over,
            segments: 40,
            shm_baseline: (3, 4096),
            shm_end: (3, 4096),
            exit: Some(ExitStatus::from_raw(0)),
        }
    }

    #[test]
    fn a_lost_frame_fails_the_accounting() {
        let (samples, steady, clean) = (samples(), steady(), clean());
        let mut o = observed(&samples, &steady, &clean, &[]);
        o.driven.sent = 601;
        let checks = judge(&cfg(), &o);
        let failed: Vec<&str> = checks
            .iter()
            .filter(|c| !c.pass)
            .map(|c| c.name.as_str())
            .collect();
        assert_eq!(failed, ["every frame accounted for"]);
        // The persistent client missing a result fails its own check only.
        let mut o = observed(&samples, &steady, &clean, &[]);
        o.seen.results = 589;
        let checks = judge(&cfg(), &o);
        assert!(!check(&checks, "the client that never restarts got every result").pass);
        assert!(check(&checks, "every frame accounted for").pass);
    }

    #[test]
    fn leaks_and_bad_exits_fail_their_checks() {
        // The heap grows by more than allowed after warm-up.
        let mut grown = samples();
        for (i, s) in grown.iter_mut().enumerate() {
            s.mem.anon = 8_000 + 200 * i as u64;
        }
        let (steady, clean) = (steady(), clean());
        let checks = judge(&cfg(), &observed(&grown, &steady, &clean, &[]));
        let heap = check(&checks, "daemon heap flat");
        assert!(
            !heap.pass && heap.detail.contains("+3400 KiB (allowed 1024)"),
            "{heap:?}"
        );
        // What the daemon maps grows, floor and ceiling, from one half to the other.
        let leaking: Vec<Steady> = (1..10)
            .map(|c| Steady {
                t_s: 2.0 * c as f64,
                files: 10 + c,
                bytes: (4 + c) << 20,
            })
            .collect();
        let samples = samples();
        let checks = judge(&cfg(), &observed(&samples, &leaking, &clean, &[]));
        assert!(!check(&checks, "shared memory flat").pass);
        // A segment left behind, a clean client that read too few, a daemon that did not exit.
        let left = [PathBuf::from("/dev/shm/iox2_x")];
        let mut short = clean.clone();
        short[3].results = Some(5);
        let mut o = observed(&samples, &steady, &short, &left);
        o.exit = None;
        let checks = judge(&cfg(), &o);
        let released = check(&checks, "shared memory released");
        assert!(!released.pass && released.detail.contains("(e.g. /dev/shm/iox2_x)"));
        let restarted = check(&checks, "every restarted client read its results");
        assert!(!restarted.pass && restarted.detail.starts_with("8 of 9 clean clients"));
        assert!(!check(&checks, "daemon exits 0 on SIGTERM").pass);
        // Too few cycles after warm-up to compare.
        let checks = judge(&cfg(), &observed(&samples, &steady[..1], &clean, &[]));
        assert!(!check(&checks, "shared memory flat").pass);
    }
}
