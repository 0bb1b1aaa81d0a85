//! Is the daemon there? Its heartbeat is the stats service: a message every `[stats]
//! interval_ms` (1 s by default), each stamped with CLOCK_MONOTONIC, which every process on
//! the machine shares. [`DaemonWatch`] calls the daemon gone when the newest message is older
//! than [`DaemonWatch::MISSED`] intervals, whether the daemon exited cleanly or was killed
//! with SIGKILL (iceoryx2 itself gives a subscriber no such signal: a dead publisher's
//! resources stay until the next node cleans them up), and notices a restart (another start
//! time). Subscribers keep working across a restart: nothing needs to be re-opened.

use crate::names::ServiceNames;
use crate::ports::{ClientError, Subscriber, Transport};
use crate::wire::{Stats, WIRE_VERSION};
use std::time::Duration;

/// What a [`DaemonWatch`] knows about the daemon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DaemonState {
    /// No stats ever seen: no daemon yet on these services.
    Unknown,
    /// Stats are arriving.
    Alive,
    /// The newest stats are older than [`DaemonWatch::MISSED`] intervals.
    Gone {
        /// Since the newest stats message.
        silent_for: Duration,
    },
}

/// Watches the daemon's stats service; see the module docs.
#[derive(Debug)]
pub struct DaemonWatch {
    sub: Subscriber<Stats>,
    interval: Duration,
    newest: Option<Stats>,
    restarts: u64,
}

impl DaemonWatch {
    /// Intervals without stats after which the daemon counts as gone.
    pub const MISSED: u32 = 3;

    /// Subscribes to the stats on `names`; `interval` is the daemon's `[stats] interval_ms`.
    pub fn new(
        transport: &Transport,
        names: &ServiceNames,
        interval: Duration,
    ) -> Result<DaemonWatch, ClientError> {
        Ok(DaemonWatch {
            sub: transport.stats_subscriber(names)?,
            interval: interval.max(Duration::from_millis(1)),
            newest: None,
            restarts: 0,
        })
    }

    /// Takes every waiting stats message and says what they show now. Never blocks.
    pub fn poll(&mut self) -> Result<DaemonState, ClientError> {
        self.poll_at(crate::monotonic_ns())
    }

    /// [`DaemonWatch::poll`] with the current CLOCK_MONOTONIC time given (for tests).
    pub fn poll_at(&mut self, now_ns: u64) -> Result<DaemonState, ClientError> {
        while let Some(s) = self.sub.try_receive()? {
            let s = *s;
            if s.version != WIRE_VERSION {
                continue;
            }
            if let Some(old) = &self.newest {
                if s.timestamp_ns <= old.timestamp_ns {
                    continue;
                }
                // Each message says when its daemon started (stamp - uptime): another start
                // time is another daemon.
                let started = |x: &Stats| x.timestamp_ns.saturating_sub(x.uptime_ns);
                if started(&s).abs_diff(started(old)) > 1_000_000 {
                    self.restarts += 1;
                }
            }
            self.newest = Some(s);
        }
        Ok(match &self.newest {
            None => DaemonState::Unknown,
            Some(s) => {
                let age = Duration::from_nanos(now_ns.saturating_sub(s.timestamp_ns));
                if age > self.interval * Self::MISSED {
                    DaemonState::Gone { silent_for: age }
                } else {
                    DaemonState::Alive
                }
            }
        })
    }

    /// The newest stats message seen.
    pub fn stats(&self) -> Option<&Stats> {
        self.newest.as_ref()
    }

    /// Restarts seen (stats whose counters started again).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}
