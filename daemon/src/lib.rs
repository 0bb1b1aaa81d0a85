//! `placed`, the daemon: scores each camera frame with the model of the place the robot is at
//! and publishes the boxes over iceoryx2 shared memory.
//!
//! Owns: the TOML configuration ([`config`]), the hot path without transport ([`engine`]: the
//! event queue, model resolution by frame id or pose ([`localise`]), the LRU of packed models
//! ([`lru`]) with prefetching, fallback, counters and latency histograms), the small-block
//! allocator pool the binary installs ([`pool`]), the service loop
//! ([`service`]: WaitSet or busy-poll, newest-frame-first, stats) and thread placement
//! ([`runtime`]).
//!
//! Does not own: the wire types (`placed-client`), detection (`placed-detector`), the bank file
//! (`placed-model-bank`).
#![warn(missing_docs)]

pub mod config;
pub mod engine;
pub mod localise;
pub mod lru;
pub mod pool;
pub mod runtime;
pub mod service;

pub use config::Config;
pub use engine::{Engine, EngineError};
/// The engine's counters: the wire type the stats service publishes them in.
pub use placed_client::Counters;
pub use service::{Daemon, DaemonError};
