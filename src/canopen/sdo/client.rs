//! SDO client: one expedited or segmented transfer at a time to one node's default
//! SDO server (CiA 301 §7.2.4.3).

use super::{
    AbortCode, abort_frame, multiplexer, request_cob, response_cob, sdo_frame, segment_frame,
};
use crate::can::Frame;
use crate::canopen::NodeId;
use std::time::Duration;

/// Who aborted a transfer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AbortOrigin {
    /// The server sent an abort frame.
    Server,
    /// This client aborted (timeout, toggle error, bad response) and sent an abort frame.
    Client,
}

/// A transfer that ended in an abort.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdoAbort {
    pub index: u16,
    pub sub: u8,
    pub code: AbortCode,
    pub origin: AbortOrigin,
    /// For client aborts: the abort frame to send to the server.
    pub send: Option<Frame>,
}

impl std::fmt::Display for SdoAbort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let who = match self.origin {
            AbortOrigin::Server => "server",
            AbortOrigin::Client => "client",
        };
        write!(
            f,
            "SDO 0x{:04X}:{} aborted by {who}: {}",
            self.index, self.sub, self.code
        )
    }
}

/// A transfer that completed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SdoDone {
    Uploaded(Vec<u8>),
    Downloaded,
}

/// What the client wants after a frame or a poll.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SdoEvent {
    /// Send this frame; the transfer goes on.
    Send(Frame),
    Done(SdoDone),
    Aborted(SdoAbort),
}

/// Why a transfer cannot start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SdoClientError {
    #[error("an SDO transfer to 0x{index:04X}:{sub} is in progress")]
    Busy { index: u16, sub: u8 },
    #[error("SDO download of zero bytes")]
    EmptyDownload,
    #[error("SDO download of {0} bytes (at most 2^32 - 1)")]
    TooLong(usize),
}

#[derive(Clone, Debug)]
enum Phase {
    UploadInitiate,
    UploadSegment {
        toggle: bool,
        data: Vec<u8>,
        size: Option<usize>,
    },
    DownloadInitiate {
        data: Vec<u8>,
        expedited: bool,
    },
    DownloadSegment {
        toggle: bool,
        data: Vec<u8>,
        sent: usize,
    },
}

#[derive(Clone, Debug)]
struct Transfer {
    index: u16,
    sub: u8,
    deadline: Duration,
    phase: Phase,
}

/// SDO client for one node. Call `start_*`, send the frame, feed every received
/// frame to [`on_frame`](Self::on_frame) and call [`poll`](Self::poll) for timeouts.
#[derive(Clone, Debug)]
pub struct SdoClient {
    node: NodeId,
    timeout: Duration,
    transfer: Option<Transfer>,
}

/// Default per-frame response timeout (python `canopen` uses 0.3 s; EPOS2 answers in < 1 ms).
pub const DEFAULT_SDO_TIMEOUT: Duration = Duration::from_millis(500);

impl SdoClient {
    pub fn new(node: NodeId, timeout: Duration) -> SdoClient {
        SdoClient {
            node,
            timeout,
            transfer: None,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn is_busy(&self) -> bool {
        self.transfer.is_some()
    }

    /// When [`poll`](Self::poll) will report a timeout, if a transfer is running.
    pub fn deadline(&self) -> Option<Duration> {
        self.transfer.as_ref().map(|t| t.deadline)
    }

    fn check_idle(&self) -> Result<(), SdoClientError> {
        match &self.transfer {
            Some(t) => Err(SdoClientError::Busy {
                index: t.index,
                sub: t.sub,
            }),
            None => Ok(()),
        }
    }

    fn tx(&self) -> u16 {
        request_cob(self.node)
    }

    /// Starts reading (index, sub): returns the initiate upload request `40 ii ii ss`.
    pub fn start_upload(
        &mut self,
        index: u16,
        sub: u8,
        now: Duration,
    ) -> Result<Frame, SdoClientError> {
        self.check_idle()?;
        self.transfer = Some(Transfer {
            index,
            sub,
            deadline: now + self.timeout,
            phase: Phase::UploadInitiate,
        });
        Ok(sdo_frame(self.tx(), 0x40, index, sub, &[]))
    }

    /// Starts writing `data` to (index, sub): expedited up to 4 bytes, segmented above.
    pub fn start_download(
        &mut self,
        index: u16,
        sub: u8,
        data: &[u8],
        now: Duration,
    ) -> Result<Frame, SdoClientError> {
        self.check_idle()?;
        if data.is_empty() {
            return Err(SdoClientError::EmptyDownload);
        }
        let size = u32::try_from(data.len()).map_err(|_| SdoClientError::TooLong(data.len()))?;
        let expedited = data.len() <= 4;
        let frame = if expedited {
            // ccs=1, n = 4 - len, e=1, s=1: 0x23 / 0x27 / 0x2B / 0x2F
            let cmd = 0x23 | (((4 - data.len()) as u8) << 2);
            sdo_frame(self.tx(), cmd, index, sub, data)
        } else {
            sdo_frame(self.tx(), 0x21, index, sub, &size.to_le_bytes())
        };
        self.transfer = Some(Transfer {
            index,
            sub,
            deadline: now + self.timeout,
            phase: Phase::DownloadInitiate {
                data: data.to_vec(),
                expedited,
            },
        });
        Ok(frame)
    }

    /// Abandons the running transfer; returns the abort frame to send, if one was running.
    pub fn abort(&mut self, code: AbortCode) -> Option<Frame> {
        let t = self.transfer.take()?;
        Some(abort_frame(self.tx(), t.index, t.sub, code))
    }

    /// Reports a timeout (and the abort 0x05040000 to send) once the deadline passed.
    pub fn poll(&mut self, now: Duration) -> Option<SdoEvent> {
        let t = self.transfer.as_ref()?;
        if now < t.deadline {
            return None;
        }
        Some(self.client_abort(AbortCode::TIMEOUT))
    }

    fn client_abort(&mut self, code: AbortCode) -> SdoEvent {
        let t = self.transfer.take().expect("transfer running");
        SdoEvent::Aborted(SdoAbort {
            index: t.index,
            sub: t.sub,
            code,
            origin: AbortOrigin::Client,
            send: Some(abort_frame(self.tx(), t.index, t.sub, code)),
        })
    }

    /// Feeds one received frame. `None`: not a response of this node's server, or no
    /// transfer is running, or a stale response for another object.
    pub fn on_frame(&mut self, frame: &Frame, now: Duration) -> Option<SdoEvent> {
        if frame.id() != response_cob(self.node) || frame.is_remote() {
            return None;
        }
        let t = self.transfer.as_ref()?;
        let (index, sub) = (t.index, t.sub);
        let p = frame.payload();
        if p.len() < 8 {
            // CiA 301 §7.2.4.3: SDO frames are always 8 bytes.
            return Some(self.client_abort(AbortCode::BAD_COMMAND));
        }
        let cmd = p[0];
        let scs = cmd >> 5;
        let expects_multiplexer = matches!(
            t.phase,
            Phase::UploadInitiate | Phase::DownloadInitiate { .. }
        );
        if scs == 4 {
            // abort from the server: for our object (or, mid-segments, any)
            if expects_multiplexer && multiplexer(p) != (index, sub) {
                return None;
            }
            self.transfer = None;
            return Some(SdoEvent::Aborted(SdoAbort {
                index,
                sub,
                code: AbortCode(u32::from_le_bytes([p[4], p[5], p[6], p[7]])),
                origin: AbortOrigin::Server,
                send: None,
            }));
        }
        if expects_multiplexer && multiplexer(p) != (index, sub) {
            return None;
        }
        let tx = self.tx();
        let deadline = now + self.timeout;
        let t = self.transfer.as_mut().expect("transfer running");
        t.deadline = deadline;
        match &mut t.phase {
            Phase::UploadInitiate => {
                if scs != 2 {
                    return Some(self.client_abort(AbortCode::BAD_COMMAND));
                }
                let e = cmd & 0x02 != 0;
                let s = cmd & 0x01 != 0;
                if e {
                    let n = if s {
                        4 - usize::from((cmd >> 2) & 0x03)
                    } else {
                        4
                    };
                    let data = p[4..4 + n].to_vec();
                    self.transfer = None;
                    return Some(SdoEvent::Done(SdoDone::Uploaded(data)));
                }
                let size = s.then(|| u32::from_le_bytes([p[4], p[5], p[6], p[7]]) as usize);
                t.phase = Phase::UploadSegment {
                    toggle: false,
                    data: Vec::with_capacity(size.unwrap_or(0).min(4096)),
                    size,
                };
                Some(SdoEvent::Send(segment_frame(tx, 0x60, &[])))
            }
            Phase::UploadSegment { toggle, data, size } => {
                if scs != 0 {
                    return Some(self.client_abort(AbortCode::BAD_COMMAND));
                }
                if (cmd & 0x10 != 0) != *toggle {
                    return Some(self.client_abort(AbortCode::TOGGLE_BIT));
                }
                let n = 7 - usize::from((cmd >> 1) & 0x07);
                data.extend_from_slice(&p[1..1 + n]);
                let last = cmd & 0x01 != 0;
                if size.is_some_and(|s| data.len() > s || (last && data.len() != s)) {
                    return Some(self.client_abort(AbortCode::LENGTH_MISMATCH));
                }
                if last {
                    let data = std::mem::take(data);
                    self.transfer = None;
                    return Some(SdoEvent::Done(SdoDone::Uploaded(data)));
                }
                *toggle = !*toggle;
                let req = 0x60 | (u8::from(*toggle) << 4);
                Some(SdoEvent::Send(segment_frame(tx, req, &[])))
            }
            Phase::DownloadInitiate { data, expedited } => {
                if scs != 3 {
                    return Some(self.client_abort(AbortCode::BAD_COMMAND));
                }
                if *expedited {
                    self.transfer = None;
                    return Some(SdoEvent::Done(SdoDone::Downloaded));
                }
                let data = std::mem::take(data);
                let (frame, sent) = download_segment(tx, &data, 0, false);
                t.phase = Phase::DownloadSegment {
                    toggle: false,
                    data,
                    sent,
                };
                Some(SdoEvent::Send(frame))
            }
            Phase::DownloadSegment { toggle, data, sent } => {
                if scs != 1 {
                    return Some(self.client_abort(AbortCode::BAD_COMMAND));
                }
                if (cmd & 0x10 != 0) != *toggle {
                    return Some(self.client_abort(AbortCode::TOGGLE_BIT));
                }
                if *sent == data.len() {
                    self.transfer = None;
                    return Some(SdoEvent::Done(SdoDone::Downloaded));
                }
                *toggle = !*toggle;
                let (frame, n) = download_segment(tx, data, *sent, *toggle);
                *sent += n;
                Some(SdoEvent::Send(frame))
            }
        }
    }
}

/// The download segment starting at `from`: `t<<4 | n<<1 | c` + up to 7 bytes.
fn download_segment(tx: u16, data: &[u8], from: usize, toggle: bool) -> (Frame, usize) {
    let chunk = &data[from..(from + 7).min(data.len())];
    let last = from + chunk.len() == data.len();
    let cmd = (u8::from(toggle) << 4) | (((7 - chunk.len()) as u8) << 1) | u8::from(last);
    (segment_frame(tx, cmd, chunk), chunk.len())
}
