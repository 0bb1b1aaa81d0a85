//! The latency report (`latency.json`): every number of every run.

use super::WaitMode;
use super::stats::{LatencyStats, StageStats};
use placed_client::Counters;
use serde::Serialize;
use std::path::PathBuf;

/// The machine a report was measured on.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Machine {
    /// CPU model name (`/proc/cpuinfo`).
    pub cpu: String,
    /// Online cores.
    pub cores: usize,
    /// cpufreq governor of core 0, or why it is unknown.
    pub governor: String,
    /// The 1-, 5- and 15-minute load averages when the run started.
    pub loadavg_at_start: String,
    /// Kernel release.
    pub kernel: String,
    /// Where the latency runs put their threads.
    pub pinning: String,
}

/// Everything `bench latency` measured.
#[derive(Clone, Debug, Serialize)]
pub struct LatencyReport {
    /// The machine.
    pub machine: Machine,
    /// Frame size, `WxH`.
    pub resolution: String,
    /// Seconds per run.
    pub duration_s: f64,
    /// The bank the daemon ran on (none: attached without `bank`).
    pub bank: Option<PathBuf>,
    /// Which daemon was measured and where it ran.
    pub daemon: String,
    /// A localisation event every this many frames.
    pub swap_every: u64,
    /// One per configuration (wait mode x rate x clients).
    pub runs: Vec<RunReport>,
    /// The swap and route passes, unless skipped.
    pub swap: Option<SwapReport>,
}

/// One configuration: the raw baseline, the daemon, the verdict.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Wait mode.
    pub mode: WaitMode,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Clients.
    pub clients: usize,
    /// Where the threads ran.
    pub cores: RunCores,
    /// The raw iceoryx2 echo, unless skipped.
    pub raw: Option<RawRun>,
    /// The daemon.
    pub placed: PlacedRun,
    /// The comparison, or why there is none.
    pub verdict: String,
}

/// The cores of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct RunCores {
    /// The core of the publisher and the clients.
    pub publisher_and_clients: usize,
    /// The core of the daemon's worker, or of the echo.
    pub daemon_and_echo: usize,
    /// The machine's online cores.
    pub machine: usize,
}

/// The raw iceoryx2 run: frames → echo → clients.
#[derive(Clone, Debug, Serialize)]
pub struct RawRun {
    /// Frames published.
    pub sent: u64,
    /// Frames published more than half a period late.
    pub late: u64,
    /// Frames the echo took and answered.
    pub echoed: u64,
    /// `sent - echoed`.
    pub lost_before_echo: u64,
    /// No client received more than was echoed, nothing echoed that was not sent.
    pub accounted: bool,
    /// CPU time of this process over the run's wall time.
    pub cpu_cores_used: f64,
    /// Per client.
    pub clients: Vec<ClientReport>,
}

/// What one client received.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ClientReport {
    /// Results received.
    pub received: u64,
    /// Results published (or echoed) that it did not receive.
    pub missed: u64,
    /// Capture to received.
    pub e2e: LatencyStats,
    /// Samples in its histogram.
    pub histogram_count: u64,
}

/// The daemon's run.
#[derive(Clone, Debug, Serialize)]
pub struct PlacedRun {
    /// Frames published.
    pub sent: u64,
    /// Frames published more than half a period late.
    pub late: u64,
    /// The daemon's counters over the run.
    pub daemon: DaemonCounts,
    /// Every frame sent was scored, dropped or rejected.
    pub accounted: bool,
    /// CPU time of this process over the run's wall time.
    pub cpu_cores_used: f64,
    /// Per client.
    pub clients: Vec<ClientReport>,
    /// The daemon's stages, from the first client's results.
    pub stages: StageStats,
}

/// The daemon's counters of a run, as the report names them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DaemonCounts {
    /// Frames taken from shared memory.
    pub frames_in: u64,
    /// Results published.
    pub scored: u64,
    /// Frames never scored.
    pub dropped: u64,
    /// Malformed frames.
    pub rejected: u64,
    /// LRU hits.
    pub model_hits: u64,
    /// LRU misses.
    pub model_misses: u64,
    /// Model changes.
    pub model_swaps: u64,
    /// Models loaded ahead.
    pub prefetches: u64,
}

impl DaemonCounts {
    /// The report's view of the daemon's counters.
    pub fn of(c: &Counters) -> DaemonCounts {
        DaemonCounts {
            frames_in: c.frames_in,
            scored: c.frames_out,
            dropped: c.frames_dropped,
            rejected: c.frames_rejected,
            model_hits: c.model_hits,
            model_misses: c.model_misses,
            model_swaps: c.model_swaps,
            prefetches: c.model_prefetches,
        }
    }
}

/// The swap pass (cold misses, LRU hits) and the route pass (prefetch on and off).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SwapReport {
    /// Lookup + swap of a model not in the LRU, page cache dropped first.
    pub lookup_miss_cold: LatencyStats,
    /// Lookup + swap of a model in the LRU.
    pub lookup_hit: LatencyStats,
    /// Frames of the route pass.
    pub route_frames: usize,
    /// Misses per frame with prefetch.
    pub route_miss_rate_prefetch_on: f64,
    /// Misses per frame without prefetch.
    pub route_miss_rate_prefetch_off: f64,
    /// Distinct places of the route pass. Without prefetch every place is a miss (each is new
    /// to the LRU), so the run without records what prefetching has to remove.
    pub route_places: usize,
    /// Misses with prefetch.
    pub route_misses_prefetch_on: u64,
    /// Misses without prefetch.
    pub route_misses_prefetch_off: u64,
    /// Models prefetched in the run with prefetch.
    pub route_prefetches: u64,
}
