//! The wire contract of `placed`, shared by the daemon, the camera driver, the localiser and
//! every client.
//!
//! Owns: service names ([`ServiceNames`]), the plain-data `#[repr(C)]` payloads ([`wire`]:
//! frames, localisation events, detections, stats, each with a version, sequence numbers and
//! CLOCK_MONOTONIC timestamps), typed publishers/subscribers over iceoryx2 0.10 with blocking
//! and polling receive ([`ports`]), frames written into shared memory without exposing
//! uninitialised bytes ([`frame_writer`]), and whether the daemon is there ([`liveness`]).
//! The same structs are described for C/C++ in `include/placed.h` and for Python in
//! `python/placed_client.py`; a test checks that the layouts agree byte for byte.
//!
//! Does not own: detection, models, or the daemon's policies (dropping, model choice).
#![warn(missing_docs)]

pub mod frame_writer;
pub mod liveness;
pub mod names;
pub mod ports;
pub mod wire;

pub use frame_writer::{FrameWriteError, FrameWriter, write_frame};
pub use liveness::{DaemonState, DaemonWatch};
pub use names::{NameError, ServiceNames};
pub use ports::{
    ClientError, FramePublisher, FrameSubscriber, Ipc, Publisher, Received, ReceivedFrame,
    Subscriber, Transport, limits,
};
pub use wire::{
    Counters, DetBox, Detections, FrameError, FrameHeader, Localisation, MAX_BOXES, NO_ID,
    PixelFormat, Stats, WIRE_VERSION, flags, loc_state, status,
};

/// CLOCK_MONOTONIC now, in nanoseconds: the clock of every timestamp on the wire (the same in
/// every process on the machine, unlike `Instant`'s opaque values).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sets iceoryx2's own log level from `IOX2_LOG_LEVEL` (e.g. `Info`), or to errors only: its
/// start-up warning that no iceoryx2 config file was loaded is noise for our tools (we pass
/// every setting in code). Call once at the start of a program.
pub fn quiet_transport_logs() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}
