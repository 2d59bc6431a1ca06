//! The object-safe transport trait every backend implements, and its errors.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use tokio::time::Instant;

use super::Frame;

/// A frame as it came off the bus, with when it was received: the kernel's timestamp
/// (SocketCAN), the reader's clock at the end of the line (slcan), or the time the
/// simulated bus carried it. Watchdogs judge by `at`, never by when a task got round
/// to the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Received {
    pub frame: Frame,
    pub at: Instant,
}

/// A synchronous write path straight to the bus, for the stop thread: it must not wait
/// for an async runtime that a busy machine may not schedule.
pub trait DirectSend: Send + Sync {
    /// Puts `frame` on the bus now, from any thread.
    fn send_direct(&self, frame: Frame) -> Result<(), TransportError>;
    /// The time on this bus's clock, from any thread (the simulated bus: its runtime's).
    fn now(&self) -> Instant {
        Instant::now()
    }
}

/// A boxed, sendable future: keeps [`CanTransport`] object safe so backends are
/// chosen at run time from a URI.
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// One node's connection to a CAN bus.
///
/// Both methods take `&self` so one transport can be shared (`Arc`) between a
/// task that receives and tasks that send. `recv` is cancel safe on every
/// backend: dropping its future loses no frame.
pub trait CanTransport: Send + Sync {
    /// Queue a data or remote frame for transmission.
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>>;
    /// The next frame from the bus (data, remote, or an error frame the controller
    /// reported) with its receive time.
    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>>;
    /// The URI this transport was opened with (for messages and logs).
    fn uri(&self) -> &str;
    /// The bus time: every frame received before it is already queued for `recv`. A
    /// watchdog that finds the queue empty may judge silence up to this time, no later.
    /// Real buses: now. The simulated bus: the time its simulated nodes have reached.
    fn bus_time(&self) -> Instant {
        Instant::now()
    }
    /// A write path that bypasses the async runtime, where the backend has one.
    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        None
    }
}

impl<T: CanTransport + ?Sized> CanTransport for Arc<T> {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        (**self).send(frame)
    }
    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>> {
        (**self).recv()
    }
    fn uri(&self) -> &str {
        (**self).uri()
    }
    fn bus_time(&self) -> Instant {
        (**self).bus_time()
    }
    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        (**self).direct_sender()
    }
}

impl<T: CanTransport + ?Sized> CanTransport for Box<T> {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        (**self).send(frame)
    }
    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>> {
        (**self).recv()
    }
    fn uri(&self) -> &str {
        (**self).uri()
    }
    fn bus_time(&self) -> Instant {
        (**self).bus_time()
    }
    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        (**self).direct_sender()
    }
}

/// Why a send or receive failed on an open transport.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The controller is bus-off: nothing can be sent until the bus recovers.
    #[error("{uri}: bus-off, frame not sent")]
    BusOff { uri: String },
    /// The other end went away (TCP peer closed, serial device unplugged, bus dropped).
    #[error("{uri}: disconnected: {reason}")]
    Disconnected { uri: String, reason: String },
    #[error("{uri}: I/O error: {source}")]
    Io {
        uri: String,
        #[source]
        source: std::io::Error,
    },
    /// The frame cannot be put on this bus (an error frame, for instance).
    #[error("{uri}: cannot send {frame}: {reason}")]
    Unsendable {
        uri: String,
        frame: Frame,
        reason: &'static str,
    },
}

impl TransportError {
    /// True when the transport will never work again and should be reopened.
    pub fn is_disconnected(&self) -> bool {
        matches!(self, TransportError::Disconnected { .. })
    }
}
