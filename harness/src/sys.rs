//! What the harnesses read about the machine and this process: CPU time, the machine's busy
//! time, online cores, load average, peak memory, and pinning the calling thread to a core.

/// CPU time (user + system) of this process so far, all threads, seconds; NaN if unreadable.
pub fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes one `rusage` into the zeroed struct we own.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// CPU seconds the whole machine has spent busy (`/proc/stat`: all but idle and iowait), NaN
/// when unreadable.
pub fn machine_busy_seconds() -> f64 {
    let Some(line) = std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|t| t.lines().next().map(str::to_string))
    else {
        return f64::NAN;
    };
    busy_seconds_of(&line, clock_ticks())
}

/// The busy seconds of a `/proc/stat` `cpu` line at `hz` ticks per second.
fn busy_seconds_of(line: &str, hz: f64) -> f64 {
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    if v.len() < 8 {
        return f64::NAN;
    }
    // user nice system idle iowait irq softirq steal
    let busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7];
    busy as f64 / hz
}

fn clock_ticks() -> f64 {
    // SAFETY: sysconf reads a system constant.
    unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64
}

/// The machine's online cores, read once. Not `available_parallelism`: that follows this
/// thread's affinity, which the latency runs narrow to one core (and threads spawned later
/// inherit).
pub fn cores() -> usize {
    static N: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *N.get_or_init(|| {
        // SAFETY: sysconf reads a system constant.
        let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        if n >= 1 { n as usize } else { 1 }
    })
}

/// The 1-minute load average (`/proc/loadavg`), as written there; `?` when unreadable.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

/// The 1-, 5- and 15-minute load averages, space-separated; empty when unreadable.
pub fn load_averages() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    load.split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// This process's peak resident memory (`VmHWM`), MiB; NaN when unreadable.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Pins the calling thread to `core` until the returned guard drops.
pub(crate) fn pin(core: usize) -> Pinned {
    // SAFETY: cpu_set_t values on the stack, for the calling thread.
    unsafe {
        let mut before: libc::cpu_set_t = std::mem::zeroed();
        libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut before);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        Pinned(before)
    }
}

/// Restores the thread's previous CPU affinity when dropped: the publisher runs on the
/// harness's calling thread, and threads it spawns later (the next run's daemon) inherit its
/// mask.
pub(crate) struct Pinned(libc::cpu_set_t);

impl Drop for Pinned {
    fn drop(&mut self) {
        // SAFETY: restores a mask read from this same thread.
        unsafe {
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &self.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_time_leaves_out_idle_and_iowait() {
        // user nice system idle iowait irq softirq steal guest guest_nice
        let line = "cpu  100 20 30 1000 500 4 6 40 0 0";
        assert_eq!(busy_seconds_of(line, 100.0), 2.0);
        assert!(busy_seconds_of("cpu 1 2 3", 100.0).is_nan());
    }

    #[test]
    fn pinning_is_undone_on_drop() {
        let mask = || {
            // SAFETY: reads this thread's mask into a zeroed set.
            unsafe {
                let mut s: libc::cpu_set_t = std::mem::zeroed();
                libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut s);
                (0..cores())
                    .map(|c| libc::CPU_ISSET(c, &s))
                    .collect::<Vec<_>>()
            }
        };
        std::thread::spawn(move || {
            let before = mask();
            let first = before.iter().position(|&b| b).unwrap();
            {
                let _p = pin(first);
                assert!(mask()[first]);
                assert_eq!(mask().iter().filter(|&&b| b).count(), 1);
            }
            assert_eq!(mask(), before);
        })
        .join()
        .unwrap();
        assert!(cpu_seconds() >= 0.0);
        assert!(cores() >= 1);
    }
}
