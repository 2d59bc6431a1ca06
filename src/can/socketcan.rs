//! SocketCAN backend (Linux `can0`, `vcan0`...) through the `socketcan` crate.
//! Error frames are enabled and decoded into [`CanError`]; extended-id frames
//! are skipped (pkmctl is 11-bit only). Received frames carry the kernel's receive
//! timestamp (SO_TIMESTAMPNS) where the socket gives one, else the reader's monotonic
//! clock; the stop thread writes to a duplicate of the socket, outside the runtime.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use socketcan::{EmbeddedFrame, Id, SocketOptions, StandardId};
use tokio::time::Instant;

use super::transport::{BoxFuture, CanTransport, DirectSend, Received, TransportError};
use super::{CanError, Frame, FrameKind, OpenError};

// Error classes in the id of an error frame and controller status bits in its
// data[1], from linux/can/error.h.
const CAN_ERR_CRTL: u32 = 0x0004;
const CAN_ERR_ACK: u32 = 0x0020;
const CAN_ERR_BUSOFF: u32 = 0x0040;
const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;

/// Decode a SocketCAN error frame (class bits, data bytes) into the one
/// [`CanError`] that matters most to the rig: bus-off, then error passive,
/// then missing ack, then warning; anything else keeps its class bits.
pub fn decode_error_frame(class_bits: u32, data: &[u8]) -> CanError {
    let ctrl = if class_bits & CAN_ERR_CRTL != 0 {
        data.get(1).copied().unwrap_or(0)
    } else {
        0
    };
    if class_bits & CAN_ERR_BUSOFF != 0 {
        CanError::BusOff
    } else if ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 {
        CanError::ErrorPassive
    } else if class_bits & CAN_ERR_ACK != 0 {
        CanError::NoAck
    } else if ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING) != 0 {
        CanError::ErrorWarning
    } else {
        CanError::Other(class_bits)
    }
}

/// A SocketCAN raw socket bound to one interface.
pub struct SocketCanTransport {
    uri: String,
    socket: socketcan::tokio::CanSocket,
    /// Whether the kernel stamps received frames (SO_TIMESTAMPNS accepted).
    kernel_stamps: bool,
}

impl std::fmt::Debug for SocketCanTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanTransport")
            .field("uri", &self.uri)
            .finish()
    }
}

impl SocketCanTransport {
    /// Needs a tokio runtime (the socket registers with its reactor).
    pub fn open(uri: &str, iface: &str) -> Result<SocketCanTransport, OpenError> {
        let err = |source| OpenError::SocketCan {
            uri: uri.to_owned(),
            iface: iface.to_owned(),
            source,
        };
        let socket = socketcan::tokio::CanSocket::open(iface).map_err(err)?;
        socket.set_error_filter_accept_all().map_err(err)?;
        let kernel_stamps = socket.set_recv_timestamp(true).is_ok();
        if !kernel_stamps {
            tracing::warn!(%uri, "no kernel receive timestamps (SO_TIMESTAMPNS refused): frames are stamped when read");
        }
        Ok(SocketCanTransport {
            uri: uri.to_owned(),
            socket,
            kernel_stamps,
        })
    }
}

/// pkmctl frame → SocketCAN frame; `None` for error frames, which cannot be sent.
pub fn to_socketcan(frame: &Frame) -> Option<socketcan::CanFrame> {
    let id = StandardId::new(frame.id())?;
    match frame.kind() {
        FrameKind::Data => socketcan::CanFrame::new(id, frame.payload()),
        FrameKind::Remote => socketcan::CanFrame::new_remote(id, frame.len()),
        FrameKind::Error(_) => None,
    }
}

/// SocketCAN frame → pkmctl frame; `None` for extended-id frames (not ours).
pub fn from_socketcan(frame: &socketcan::CanFrame) -> Option<Frame> {
    if let socketcan::CanFrame::Error(e) = frame {
        return Some(Frame::error(decode_error_frame(e.error_bits(), e.data())));
    }
    let Id::Standard(id) = frame.id() else {
        return None;
    };
    let id = u32::from(id.as_raw());
    if frame.is_remote_frame() {
        Frame::remote(id, frame.dlc().min(8) as u8).ok()
    } else {
        Frame::new(id, frame.data()).ok()
    }
}

/// A kernel (wall-clock) receive stamp on the monotonic clock: now minus the frame's age.
/// A stamp in the future (the wall clock stepped) counts as now.
fn stamp_from_wall(stamp: SystemTime, wall_now: SystemTime, mono_now: Instant) -> Instant {
    let age = wall_now.duration_since(stamp).unwrap_or(Duration::ZERO);
    mono_now.checked_sub(age).unwrap_or(mono_now)
}

/// The kernel's `struct can_frame` (linux/can.h): id with flags, length, three pad
/// bytes, eight data bytes; native byte order as the kernel reads it.
pub fn raw_can_frame(frame: &Frame) -> Option<[u8; 16]> {
    const CAN_RTR_FLAG: u32 = 0x4000_0000;
    let id = match frame.kind() {
        FrameKind::Data => u32::from(frame.id()),
        FrameKind::Remote => u32::from(frame.id()) | CAN_RTR_FLAG,
        FrameKind::Error(_) => return None,
    };
    let mut raw = [0u8; 16];
    raw[..4].copy_from_slice(&id.to_ne_bytes());
    raw[4] = frame.len() as u8;
    raw[8..8 + frame.payload().len()].copy_from_slice(frame.payload());
    Some(raw)
}

/// The stop thread's write path: a duplicate of the socket, written with `write(2)`.
struct SocketCanDirect {
    uri: String,
    fd: OwnedFd,
}

impl DirectSend for SocketCanDirect {
    fn send_direct(&self, frame: Frame) -> Result<(), TransportError> {
        let Some(raw) = raw_can_frame(&frame) else {
            return Err(TransportError::Unsendable {
                uri: self.uri.clone(),
                frame,
                reason: "error frames are generated by controllers, not sent",
            });
        };
        // The socket is non-blocking (shared with the runtime): a full TX queue gets a
        // few immediate retries, never a wait on anything else.
        let mut last = std::io::Error::from_raw_os_error(libc::EAGAIN);
        for _ in 0..100 {
            // SAFETY: `raw` is a valid 16-byte buffer and `fd` an open CAN_RAW socket.
            let n = unsafe { libc::write(self.fd.as_raw_fd(), raw.as_ptr().cast(), raw.len()) };
            if n == raw.len() as isize {
                return Ok(());
            }
            last = std::io::Error::last_os_error();
            match last.raw_os_error() {
                Some(libc::EAGAIN | libc::ENOBUFS | libc::EINTR) => std::hint::spin_loop(),
                _ => break,
            }
        }
        Err(TransportError::Io {
            uri: self.uri.clone(),
            source: last,
        })
    }
}

impl CanTransport for SocketCanTransport {
    fn send(&self, frame: Frame) -> BoxFuture<'_, Result<(), TransportError>> {
        Box::pin(async move {
            let Some(raw) = to_socketcan(&frame) else {
                return Err(TransportError::Unsendable {
                    uri: self.uri.clone(),
                    frame,
                    reason: "error frames are generated by controllers, not sent",
                });
            };
            self.socket
                .write_frame(raw)
                .await
                .map_err(|e| io_error(&self.uri, e))
        })
    }

    fn recv(&self) -> BoxFuture<'_, Result<Received, TransportError>> {
        Box::pin(async move {
            loop {
                let (raw, stamps) = self
                    .socket
                    .read_frame_with_timestamps()
                    .await
                    .map_err(|e| io_error(&self.uri, e))?;
                let mono_now = Instant::now();
                let at = match stamps.socket.filter(|_| self.kernel_stamps) {
                    Some(stamp) => stamp_from_wall(stamp, SystemTime::now(), mono_now),
                    None => mono_now,
                };
                if let Some(frame) = from_socketcan(&raw) {
                    return Ok(Received { frame, at });
                }
            }
        })
    }

    fn uri(&self) -> &str {
        &self.uri
    }

    fn direct_sender(&self) -> Option<Arc<dyn DirectSend>> {
        // SAFETY: dup of an fd we own; the duplicate is owned by the OwnedFd.
        let fd = unsafe { libc::dup(self.socket.as_raw_fd()) };
        if fd < 0 {
            tracing::warn!(uri = %self.uri, "no direct stop path: dup failed: {}", std::io::Error::last_os_error());
            return None;
        }
        Some(Arc::new(SocketCanDirect {
            uri: self.uri.clone(),
            // SAFETY: `fd` is a fresh descriptor nobody else owns.
            fd: unsafe { OwnedFd::from_raw_fd(fd) },
        }))
    }
}

/// An I/O error of the socket: the interface gone (down, removed) is a disconnect.
fn io_error(uri: &str, e: std::io::Error) -> TransportError {
    match e.raw_os_error() {
        Some(libc::ENETDOWN) | Some(libc::ENODEV) | Some(libc::ENXIO) => {
            TransportError::Disconnected {
                uri: uri.to_owned(),
                reason: e.to_string(),
            }
        }
        _ => TransportError::Io {
            uri: uri.to_owned(),
            source: e,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_frames_decode_by_priority_bus_off_passive_ack_warning() {
        // Class bits and data[1] as linux/can/error.h lays them out.
        assert_eq!(
            decode_error_frame(CAN_ERR_BUSOFF | CAN_ERR_CRTL, &[0, 0x20]),
            CanError::BusOff
        );
        assert_eq!(
            decode_error_frame(CAN_ERR_CRTL, &[0, CAN_ERR_CRTL_TX_PASSIVE]),
            CanError::ErrorPassive
        );
        assert_eq!(
            decode_error_frame(CAN_ERR_CRTL, &[0, CAN_ERR_CRTL_RX_PASSIVE]),
            CanError::ErrorPassive
        );
        assert_eq!(decode_error_frame(CAN_ERR_ACK, &[0; 8]), CanError::NoAck);
        assert_eq!(
            decode_error_frame(CAN_ERR_CRTL, &[0, CAN_ERR_CRTL_RX_WARNING]),
            CanError::ErrorWarning
        );
        // Controller status bits only count with the CRTL class; short data is tolerated.
        assert_eq!(
            decode_error_frame(0x0008, &[0, CAN_ERR_CRTL_TX_PASSIVE]),
            CanError::Other(0x0008)
        );
        assert_eq!(
            decode_error_frame(CAN_ERR_CRTL, &[]),
            CanError::Other(CAN_ERR_CRTL)
        );
    }

    #[test]
    fn raw_can_frame_is_the_kernel_layout() {
        // linux/can.h struct can_frame: can_id (u32, RTR flag bit 30), len, 3 pad, data[8].
        let qs = raw_can_frame(&Frame::data(0x201, &[0x02, 0x00, 0x07])).unwrap();
        let mut want = [0u8; 16];
        want[..4].copy_from_slice(&0x201u32.to_ne_bytes());
        want[4] = 3;
        want[8..11].copy_from_slice(&[0x02, 0x00, 0x07]);
        assert_eq!(qs, want);
        let rtr = raw_can_frame(&Frame::remote(0x701, 1).unwrap()).unwrap();
        assert_eq!(rtr[..4], 0x4000_0701u32.to_ne_bytes());
        assert_eq!((rtr[4], &rtr[8..]), (1, &[0u8; 8][..]));
        assert_eq!(raw_can_frame(&Frame::error(CanError::BusOff)), None);
    }

    #[tokio::test(start_paused = true)]
    async fn a_kernel_stamp_becomes_now_minus_its_age() {
        let mono = Instant::now();
        let wall = SystemTime::UNIX_EPOCH + Duration::from_secs(1_000_000);
        let stamp = wall - Duration::from_millis(7);
        assert_eq!(
            stamp_from_wall(stamp, wall, mono),
            mono - Duration::from_millis(7)
        );
        // A stamp ahead of the wall clock (it stepped back) is taken as now.
        assert_eq!(
            stamp_from_wall(wall + Duration::from_secs(1), wall, mono),
            mono
        );
    }

    #[test]
    fn frames_convert_both_ways_and_extended_ids_are_skipped() {
        for frame in [
            Frame::data(0x601, &[0x40, 0x41, 0x60, 0, 0, 0, 0, 0]),
            Frame::data(0x080, &[]),
            Frame::remote(0x701, 1).unwrap(),
        ] {
            let raw = to_socketcan(&frame).unwrap();
            assert_eq!(from_socketcan(&raw), Some(frame));
        }
        assert_eq!(to_socketcan(&Frame::error(CanError::BusOff)), None);
        let ext = socketcan::CanFrame::new(socketcan::ExtendedId::new(0x1234_5678).unwrap(), &[1])
            .unwrap();
        assert_eq!(from_socketcan(&ext), None);
        let bus_off = socketcan::CanErrorFrame::new_error(CAN_ERR_BUSOFF, &[]).unwrap();
        assert_eq!(
            from_socketcan(&socketcan::CanFrame::Error(bus_off)),
            Some(Frame::error(CanError::BusOff))
        );
    }
}
