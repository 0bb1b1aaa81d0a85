//! Typed publishers and subscribers over iceoryx2: each pub-sub service has an event service of
//! the same name beside it; a publisher notifies after each send, so a subscriber can sleep in
//! a `WaitSet` (or [`Subscriber::receive_timeout`]) instead of spinning.

use crate::frame_writer::{FrameWriteError, FrameWriter, write_frame};
use crate::names::ServiceNames;
use crate::wire::{Detections, FrameHeader, Localisation, Stats};
use core::fmt::Debug;
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::time::Instant;

/// The iceoryx2 service variant used everywhere (inter-process, shared memory).
pub type Ipc = ipc::Service;

/// Errors from the transport, with what was being done.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {detail}")]
pub struct ClientError {
    /// The operation.
    pub what: String,
    /// iceoryx2's description of the failure.
    pub detail: String,
}

/// Maps an iceoryx2 error; allocates only when there is an error (the hot path's receive and
/// send calls go through this).
fn err<E: Debug>(what: &'static str) -> impl FnOnce(E) -> ClientError {
    move |e| ClientError {
        what: what.to_string(),
        detail: format!("{e:?}"),
    }
}

/// As [`err`], with a description built only when there is an error.
fn err_with<E: Debug>(what: impl FnOnce() -> String) -> impl FnOnce(E) -> ClientError {
    move |e| ClientError {
        what: what(),
        detail: format!("{e:?}"),
    }
}

/// Buffer and port limits of each service. Whoever creates a service first fixes them; the
/// daemon and every Rust client use these, so the first to start does not matter.
pub mod limits {
    /// Frames queued per subscriber (the daemon takes the newest and drops the rest).
    pub const FRAME_BUFFER: usize = 4;
    /// Localisation events queued per subscriber.
    pub const LOCALISATION_BUFFER: usize = 64;
    /// Results queued per client; a client that does not read loses its oldest.
    pub const DETECTIONS_BUFFER: usize = 16;
    /// Stats messages queued per client.
    pub const STATS_BUFFER: usize = 4;
    /// Subscribers per service.
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// Publishers per service.
    pub const MAX_PUBLISHERS: usize = 4;
    /// Nodes per service.
    pub const MAX_NODES: usize = 24;
}

/// A process's connection to the shared-memory transport (an iceoryx2 node).
pub struct Transport {
    node: Node<Ipc>,
}

impl Debug for Transport {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Transport").finish_non_exhaustive()
    }
}

impl Transport {
    /// A node named `name`. SIGTERM and SIGINT are caught: [`Transport::wait`] and WaitSets
    /// report them instead of the process dying mid-sample.
    pub fn new(name: &str) -> Result<Transport, ClientError> {
        let node_name = NodeName::new(name).map_err(err_with(|| format!("node name {name:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(err("creating the iceoryx2 node"))?;
        Ok(Transport { node })
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// Sleeps `d`; `false` when SIGTERM/SIGINT arrived (time to stop).
    pub fn wait(&self, d: Duration) -> bool {
        self.node.wait(d).is_ok()
    }

    fn service_name(name: &str) -> Result<ServiceName, ClientError> {
        ServiceName::new(name).map_err(err_with(|| format!("service name {name:?}")))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, ClientError> {
        self.node
            .service_builder(&Self::service_name(name)?)
            .event()
            .max_nodes(limits::MAX_NODES)
            .max_listeners(limits::MAX_SUBSCRIBERS)
            .max_notifiers(limits::MAX_PUBLISHERS * 2)
            .open_or_create()
            .map_err(err_with(|| format!("opening event service {name:?}")))
    }

    fn fixed<T: Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
        buffer: usize,
        history: usize,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
        ClientError,
    > {
        self.node
            .service_builder(&Self::service_name(name)?)
            .publish_subscribe::<T>()
            .max_publishers(limits::MAX_PUBLISHERS)
            .max_subscribers(limits::MAX_SUBSCRIBERS)
            .max_nodes(limits::MAX_NODES)
            .subscriber_max_buffer_size(buffer)
            .history_size(history)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(err_with(|| format!("opening service {name:?}")))
    }

    fn frame_service(
        &self,
        names: &ServiceNames,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>,
        ClientError,
    > {
        let name = names.frames();
        self.node
            .service_builder(&Self::service_name(&name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .max_publishers(limits::MAX_PUBLISHERS)
            .max_subscribers(limits::MAX_SUBSCRIBERS)
            .max_nodes(limits::MAX_NODES)
            .subscriber_max_buffer_size(limits::FRAME_BUFFER)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(err_with(|| format!("opening service {name:?}")))
    }

    /// A publisher of fixed-size `T` on `name` (plus its notifier).
    pub fn publisher<T: Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
        buffer: usize,
        history: usize,
    ) -> Result<Publisher<T>, ClientError> {
        let svc = self.fixed::<T>(name, buffer, history)?;
        let publisher = svc
            .publisher_builder()
            .create()
            .map_err(err_with(|| format!("creating a publisher on {name:?}")))?;
        let notifier = self
            .event(name)?
            .notifier_builder()
            .create()
            .map_err(err_with(|| format!("creating a notifier on {name:?}")))?;
        let _ = publisher.update_connections();
        Ok(Publisher {
            publisher,
            notifier,
        })
    }

    /// A subscriber of fixed-size `T` on `name` (plus its listener).
    pub fn subscriber<T: Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
        buffer: usize,
        history: usize,
    ) -> Result<Subscriber<T>, ClientError> {
        let svc = self.fixed::<T>(name, buffer, history)?;
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(err_with(|| format!("creating a subscriber on {name:?}")))?;
        let listener = self
            .event(name)?
            .listener_builder()
            .create()
            .map_err(err_with(|| format!("creating a listener on {name:?}")))?;
        Ok(Subscriber {
            subscriber,
            listener,
        })
    }

    /// The camera driver's side of the frame service; `max_bytes` is the largest frame it will
    /// send (the segment grows by powers of two if a larger one comes).
    pub fn frame_publisher(
        &self,
        names: &ServiceNames,
        max_bytes: usize,
    ) -> Result<FramePublisher, ClientError> {
        let svc = self.frame_service(names)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(max_bytes.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(2)
            .create()
            .map_err(err("creating the frame publisher"))?;
        let notifier = self
            .event(&names.frames())?
            .notifier_builder()
            .create()
            .map_err(err("creating the frame notifier"))?;
        let _ = publisher.update_connections();
        Ok(FramePublisher {
            publisher,
            notifier,
        })
    }

    /// A subscriber of frames (the daemon, or a viewer).
    pub fn frame_subscriber(&self, names: &ServiceNames) -> Result<FrameSubscriber, ClientError> {
        let svc = self.frame_service(names)?;
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(limits::FRAME_BUFFER)
            .create()
            .map_err(err("creating the frame subscriber"))?;
        let listener = self
            .event(&names.frames())?
            .listener_builder()
            .create()
            .map_err(err("creating the frame listener"))?;
        Ok(FrameSubscriber {
            subscriber,
            listener,
        })
    }

    /// Publisher of localisation events (the localiser).
    pub fn localisation_publisher(
        &self,
        names: &ServiceNames,
    ) -> Result<Publisher<Localisation>, ClientError> {
        self.publisher(&names.localisation(), limits::LOCALISATION_BUFFER, 0)
    }

    /// Subscriber of localisation events (the daemon).
    pub fn localisation_subscriber(
        &self,
        names: &ServiceNames,
    ) -> Result<Subscriber<Localisation>, ClientError> {
        self.subscriber(&names.localisation(), limits::LOCALISATION_BUFFER, 0)
    }

    /// Publisher of results (the daemon).
    pub fn detections_publisher(
        &self,
        names: &ServiceNames,
    ) -> Result<Publisher<Detections>, ClientError> {
        self.publisher(&names.detections(), limits::DETECTIONS_BUFFER, 0)
    }

    /// Subscriber of results (a client).
    pub fn detections_subscriber(
        &self,
        names: &ServiceNames,
    ) -> Result<Subscriber<Detections>, ClientError> {
        self.subscriber(&names.detections(), limits::DETECTIONS_BUFFER, 0)
    }

    /// Publisher of counters (the daemon).
    pub fn stats_publisher(&self, names: &ServiceNames) -> Result<Publisher<Stats>, ClientError> {
        self.publisher(&names.stats(), limits::STATS_BUFFER, 1)
    }

    /// Subscriber of counters; gets the latest message at once (history 1).
    pub fn stats_subscriber(&self, names: &ServiceNames) -> Result<Subscriber<Stats>, ClientError> {
        self.subscriber(&names.stats(), limits::STATS_BUFFER, 1)
    }
}

/// Polls `try_receive`, sleeping on `listener` between tries, until a sample comes or
/// `timeout` passes (the blocking receive of every subscriber type).
fn receive_until<S>(
    listener: &Listener<Ipc>,
    timeout: Duration,
    mut try_receive: impl FnMut() -> Result<Option<S>, ClientError>,
) -> Result<Option<S>, ClientError> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(s) = try_receive()? {
            return Ok(Some(s));
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(None);
        }
        listener
            .timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(100)))
            .map_err(err("waiting for a notification"))?;
    }
}

/// Publishes fixed-size `T` and wakes the subscribers.
pub struct Publisher<T: Debug + ZeroCopySend + 'static> {
    publisher: iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Publisher<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Publisher").finish_non_exhaustive()
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Publisher<T> {
    /// Sends a copy of `value` (fine for small payloads).
    pub fn send(&self, value: &T) -> Result<(), ClientError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(err("loaning a sample"))?;
        // `write_payload` initialises the loan with `value` (no `unsafe` here).
        let sample = sample.write_payload(*value);
        sample.send().map_err(err("sending a sample"))?;
        self.notifier.notify().map_err(err("notifying"))?;
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + Default + 'static> Publisher<T> {
    /// Loans a sample in shared memory, initialises it to `T::default()`, lets `fill` change
    /// it in place (no allocation), sends it and notifies.
    ///
    /// The loan is initialised before `fill` sees it, so `fill` gets a valid `&mut T` whatever
    /// `T` is (this needs no `unsafe`: zero bytes are not a valid value of every `ZeroCopySend`
    /// type, e.g. an enum without a zero discriminant, so the loan is not zero-filled).
    pub fn send_with(&self, fill: impl FnOnce(&mut T)) -> Result<(), ClientError> {
        let mut sample = self.publisher.loan().map_err(err("loaning a sample"))?;
        fill(sample.payload_mut());
        sample.send().map_err(err("sending a sample"))?;
        self.notifier.notify().map_err(err("notifying"))?;
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + 'static> Publisher<T> {
    /// Connects subscribers that appeared since the last send (sends do this too).
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
}

/// Receives fixed-size `T`.
pub struct Subscriber<T: Debug + ZeroCopySend + 'static> {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
}

impl<T: Debug + ZeroCopySend + 'static> Debug for Subscriber<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Subscriber").finish_non_exhaustive()
    }
}

/// A received sample: a view into shared memory, released when dropped.
pub type Received<T> = Sample<Ipc, T, ()>;

impl<T: Debug + ZeroCopySend + 'static> Subscriber<T> {
    /// True when a sample is waiting (cheap; does not take it).
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// The next sample if one is waiting (polling; never blocks).
    pub fn try_receive(&self) -> Result<Option<Received<T>>, ClientError> {
        self.subscriber.receive().map_err(err("receiving"))
    }

    /// The next sample, waiting up to `timeout` for one (sleeps on the event service).
    pub fn receive_timeout(&self, timeout: Duration) -> Result<Option<Received<T>>, ClientError> {
        receive_until(&self.listener, timeout, || self.try_receive())
    }

    /// The listener to attach to a `WaitSet`.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consumes pending notifications without waiting (after a WaitSet wake).
    pub fn clear_notifications(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

/// The camera driver's frame publisher: pixels are written straight into shared memory.
pub struct FramePublisher {
    publisher: iceoryx2::port::publisher::Publisher<Ipc, [u8], FrameHeader>,
    notifier: Notifier<Ipc>,
}

impl Debug for FramePublisher {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FramePublisher").finish_non_exhaustive()
    }
}

/// The error of a frame that `fill` could not write (the frame is not sent).
fn fill_error(len: usize) -> impl FnOnce(FrameWriteError) -> ClientError {
    move |e| ClientError {
        what: format!("writing a {len}-byte frame"),
        detail: e.to_string(),
    }
}

impl FramePublisher {
    /// Loans `len` bytes of shared memory, lets `fill` write the pixels through a
    /// [`FrameWriter`], stamps `header` and sends. This is the zero-copy path: a driver writes
    /// from its capture buffer (or a decoder writes) directly into the sample.
    ///
    /// Bytes `fill` leaves unwritten are sent as zeros (nothing to do when it writes the whole
    /// frame, the normal case). When `fill` returns an error, nothing is sent.
    pub fn send_with(
        &self,
        header: &FrameHeader,
        len: usize,
        fill: impl FnOnce(&mut FrameWriter<'_>) -> Result<(), FrameWriteError>,
    ) -> Result<(), ClientError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(err_with(|| format!("loaning a {len}-byte frame")))?;
        *sample.user_header_mut() = *header;
        write_frame(sample.payload_mut(), fill).map_err(fill_error(len))?;
        // SAFETY: `write_frame` returned `Ok`, so every byte of this payload is initialised
        // (it zero-fills what `fill` left, and refuses a writer swapped for another buffer's).
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(err("sending a frame"))?;
        self.notifier.notify().map_err(err("notifying"))?;
        Ok(())
    }

    /// As [`FramePublisher::send_with`], but stamps `timestamp_ns` with CLOCK_MONOTONIC after
    /// `fill`, just before sending: the latency harness's "send time", so that measured
    /// latency is the transport's and the daemon's, not the copy into shared memory.
    pub fn send_with_stamped(
        &self,
        header: &FrameHeader,
        len: usize,
        fill: impl FnOnce(&mut FrameWriter<'_>) -> Result<(), FrameWriteError>,
    ) -> Result<u64, ClientError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(err_with(|| format!("loaning a {len}-byte frame")))?;
        write_frame(sample.payload_mut(), fill).map_err(fill_error(len))?;
        let mut h = *header;
        h.timestamp_ns = crate::monotonic_ns();
        *sample.user_header_mut() = h;
        // SAFETY: as in `send_with`: `write_frame` returned `Ok` for this payload.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(err("sending a frame"))?;
        self.notifier.notify().map_err(err("notifying"))?;
        Ok(h.timestamp_ns)
    }

    /// Sends `pixels` (one copy, into shared memory).
    pub fn send(&self, header: &FrameHeader, pixels: &[u8]) -> Result<(), ClientError> {
        self.send_with(header, pixels.len(), |w| w.extend_from_slice(pixels))
    }

    /// Connects new subscribers now.
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
}

/// A received frame: header and pixels in shared memory, released when dropped.
pub type ReceivedFrame = Sample<Ipc, [u8], FrameHeader>;

/// Receives frames.
pub struct FrameSubscriber {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, [u8], FrameHeader>,
    listener: Listener<Ipc>,
}

impl Debug for FrameSubscriber {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrameSubscriber").finish_non_exhaustive()
    }
}

impl FrameSubscriber {
    /// True when a frame is waiting (cheap; does not take it).
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// The next frame if one is waiting.
    pub fn try_receive(&self) -> Result<Option<ReceivedFrame>, ClientError> {
        self.subscriber.receive().map_err(err("receiving a frame"))
    }

    /// The next frame, waiting up to `timeout`.
    pub fn receive_timeout(&self, timeout: Duration) -> Result<Option<ReceivedFrame>, ClientError> {
        receive_until(&self.listener, timeout, || self.try_receive())
    }

    /// The listener to attach to a `WaitSet`.
    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consumes pending notifications without waiting.
    pub fn clear_notifications(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}
