//! The object-safe transport trait every backend implements, and its errors.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use super::Frame;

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
    /// The next frame from the bus: data, remote, or an error frame the controller reported.
    fn recv(&self) -> BoxFuture<'_, Result<Frame, TransportError>>;
    /// The URI this transport was opened with (for messages and logs).
    fn uri(&self) -> &str;
}

impl<T: CanTransport + ?Sized> CanTransport for Arc<T> {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        (**self).send(frame)
    }
    fn recv(&self) -> BoxFuture<'_, Result<Frame, TransportError>> {
        (**self).recv()
    }
    fn uri(&self) -> &str {
        (**self).uri()
    }
}

impl<T: CanTransport + ?Sized> CanTransport for Box<T> {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        (**self).send(frame)
    }
    fn recv(&self) -> BoxFuture<'_, Result<Frame, TransportError>> {
        (**self).recv()
    }
    fn uri(&self) -> &str {
        (**self).uri()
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
