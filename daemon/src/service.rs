//! The daemon's loop: iceoryx2 services around the [`Engine`].
//!
//! One worker thread owns everything (node, ports, engine), so model swaps and frames are
//! sequenced without locks. Per wake-up it drains localisation events, takes the newest frame
//! (older ones still queued are released unscored and counted), scores it straight from shared
//! memory, writes the result straight into a loaned shared-memory sample, publishes, and when
//! idle loads models the robot is about to need. Publishing never blocks: a client that does
//! not read loses its oldest results (iceoryx2 safe overflow).

use crate::config::{Config, WaitMode};
use crate::engine::{Engine, EngineError};
use iceoryx2::prelude::*;
use placed_client::{ClientError, ServiceNames, Transport};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why the daemon stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The engine could not start.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] ClientError),
    /// The WaitSet failed.
    #[error("waitset: {0}")]
    WaitSet(String),
    /// Pinning, priority or memory locking failed.
    #[error("runtime: {0}")]
    Runtime(String),
}

/// The services and the engine.
pub struct Daemon {
    transport: Transport,
    frames: placed_client::FrameSubscriber,
    loc: placed_client::Subscriber<placed_client::Localisation>,
    dets: placed_client::Publisher<placed_client::Detections>,
    stats: placed_client::Publisher<placed_client::Stats>,
    engine: Engine,
    stats_seq: u64,
    stats_every: Duration,
    last_stats: Instant,
    wait: WaitMode,
}

impl std::fmt::Debug for Daemon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Daemon")
            .field("engine", &self.engine)
            .finish_non_exhaustive()
    }
}

impl Daemon {
    /// Opens the bank and the services, and warms every buffer up.
    pub fn new(cfg: &Config) -> Result<Daemon, DaemonError> {
        let names = ServiceNames::new(&cfg.service.namespace, &cfg.service.camera)
            .map_err(|e| DaemonError::Runtime(e.to_string()))?;
        let mut engine = Engine::open(cfg)?;
        engine.warm_up()?;
        let transport = Transport::new(&format!("placed-{}", cfg.service.camera))?;
        let frames = transport.frame_subscriber(&names)?;
        let loc = transport.localisation_subscriber(&names)?;
        let dets = transport.detections_publisher(&names)?;
        let stats = transport.stats_publisher(&names)?;
        let mut d = Daemon {
            transport,
            frames,
            loc,
            dets,
            stats,
            engine,
            stats_seq: 0,
            stats_every: Duration::from_millis(cfg.stats.interval_ms),
            last_stats: Instant::now(),
            wait: cfg.runtime.wait,
        };
        // Warm the publish path too (the first loan maps the segment) and announce readiness:
        // the stats service keeps its last message for late subscribers.
        d.publish_stats()?;
        Ok(d)
    }

    /// Stats messages published so far.
    pub fn stats_published(&self) -> u64 {
        self.stats_seq
    }

    /// The engine (counters, for tests and the final report).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    fn publish_stats(&mut self) -> Result<(), DaemonError> {
        self.stats_seq += 1;
        let (e, seq) = (&self.engine, self.stats_seq);
        self.stats.send_with(|s| e.fill_stats(s, seq))?;
        self.last_stats = Instant::now();
        Ok(())
    }

    /// One round of work without waiting: events, the newest frame, stats when due, and one
    /// prefetch when nothing else is pending. Returns whether a frame was processed.
    pub fn poll_once(&mut self) -> Result<bool, DaemonError> {
        self.frames.clear_notifications();
        self.loc.clear_notifications();
        while let Some(ev) = self.loc.try_receive()? {
            self.engine.on_localisation(&ev);
        }
        let mut newest = None;
        while let Some(f) = self.frames.try_receive()? {
            self.engine.note_sequence(f.user_header().sequence);
            if newest.replace(f).is_some() {
                self.engine.count_skipped();
            }
        }
        // Events that arrived while we drained frames may belong before the newest frame.
        while let Some(ev) = self.loc.try_receive()? {
            self.engine.on_localisation(&ev);
        }
        let did = if let Some(f) = newest {
            let received = placed_client::monotonic_ns();
            let hdr = *f.user_header();
            let engine = &mut self.engine;
            let mut published = 0;
            self.dets.send_with(|out| {
                engine.process_frame(&hdr, f.payload(), received, out);
                published = placed_client::monotonic_ns();
                out.published_ns = published;
            })?;
            drop(f);
            self.engine
                .record_published(hdr.timestamp_ns, received, published);
            true
        } else {
            false
        };
        if self.last_stats.elapsed() >= self.stats_every {
            self.publish_stats()?;
        }
        if !self.frames.has_samples() {
            while self.engine.prefetch_one() {
                if self.frames.has_samples() || self.loc.has_samples() {
                    break;
                }
            }
        }
        Ok(did)
    }

    /// Runs until SIGTERM/SIGINT; finishes the frame in flight, publishes final stats, and
    /// releases the services when dropped.
    pub fn run(&mut self) -> Result<(), DaemonError> {
        self.run_until(&AtomicBool::new(false))
    }

    /// As [`Daemon::run`], also stopping when `stop` becomes true (checked at least once per
    /// stats interval): for running the daemon inside another program (the demo, tests).
    pub fn run_until(&mut self, stop: &AtomicBool) -> Result<(), DaemonError> {
        match self.wait {
            WaitMode::Event => self.run_event(stop),
            WaitMode::Poll => self.run_poll(stop),
        }?;
        self.publish_stats()?;
        Ok(())
    }

    fn run_event(&mut self, stop: &AtomicBool) -> Result<(), DaemonError> {
        let ws = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<placed_client::Ipc>()
            .map_err(|e| DaemonError::WaitSet(format!("{e:?}")))?;
        // SAFETY-free borrow juggling: the guards borrow the listeners, which live in `self`,
        // and the callback needs `&mut self`; so attach listeners owned by a second handle.
        let frames_l = self.frames.listener() as *const _;
        let loc_l = self.loc.listener() as *const _;
        // SAFETY: the listeners live in `self.frames`/`self.loc`, which are neither moved nor
        // dropped while `ws` and its guards (dropped at the end of this function) exist; the
        // callback only calls `&self` methods on them (try_wait/receive) through `poll_once`.
        let (fl, ll) = unsafe { (&*frames_l, &*loc_l) };
        let _g1 = ws
            .attach_notification(fl)
            .map_err(|e| DaemonError::WaitSet(format!("{e:?}")))?;
        let _g2 = ws
            .attach_notification(ll)
            .map_err(|e| DaemonError::WaitSet(format!("{e:?}")))?;
        let _g3 = ws
            .attach_interval(self.stats_every)
            .map_err(|e| DaemonError::WaitSet(format!("{e:?}")))?;
        let mut failure = None;
        ws.wait_and_process(|_| match self.poll_once() {
            Ok(_) if stop.load(Ordering::Relaxed) => CallbackProgression::Stop,
            Ok(_) => CallbackProgression::Continue,
            Err(e) => {
                failure = Some(e);
                CallbackProgression::Stop
            }
        })
        .map_err(|e| DaemonError::WaitSet(format!("{e:?}")))?;
        match failure {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn run_poll(&mut self, stop: &AtomicBool) -> Result<(), DaemonError> {
        loop {
            if !self.poll_once()? {
                std::hint::spin_loop();
            }
            // The signal flag is a relaxed atomic load; check it every round.
            if iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
                || stop.load(Ordering::Relaxed)
            {
                return Ok(());
            }
        }
    }

    /// The transport (for tests that publish from the same process).
    pub fn transport(&self) -> &Transport {
        &self.transport
    }
}
