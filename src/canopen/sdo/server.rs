//! SDO server for simulated nodes: answers expedited and segmented uploads and
//! downloads from an [`ObjectDictionary`] (CiA 301 §7.2.4.3).

use super::{
    AbortCode, ObjectDictionary, abort_frame, multiplexer, request_cob, response_cob, sdo_frame,
    segment_frame,
};
use crate::can::Frame;
use crate::canopen::NodeId;

/// The server's answer to a request.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServerOutput {
    /// The response (or abort) to send; `None` after a client abort.
    pub reply: Option<Frame>,
    /// The (index, sub) whose value a completed download just changed.
    pub written: Option<(u16, u8)>,
}

impl ServerOutput {
    fn reply(f: Frame) -> ServerOutput {
        ServerOutput {
            reply: Some(f),
            written: None,
        }
    }
}

#[derive(Clone, Debug)]
enum State {
    Idle,
    Downloading {
        index: u16,
        sub: u8,
        toggle: bool,
        size: Option<usize>,
        buf: Vec<u8>,
    },
    Uploading {
        index: u16,
        sub: u8,
        toggle: bool,
        data: Vec<u8>,
        sent: usize,
    },
}

/// The default SDO server of one node.
#[derive(Clone, Debug)]
pub struct SdoServer {
    node: NodeId,
    state: State,
}

/// Largest segmented download the server buffers (the drives' largest object is 8 bytes;
/// strings and domains stay far below this).
const MAX_DOWNLOAD: usize = 64 * 1024;

impl SdoServer {
    pub fn new(node: NodeId) -> SdoServer {
        SdoServer {
            node,
            state: State::Idle,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    fn abort(&mut self, index: u16, sub: u8, code: AbortCode) -> ServerOutput {
        self.state = State::Idle;
        ServerOutput::reply(abort_frame(response_cob(self.node), index, sub, code))
    }

    /// Handles one frame; `None` if it is not a request to this server.
    pub fn on_frame(&mut self, frame: &Frame, od: &mut ObjectDictionary) -> Option<ServerOutput> {
        if frame.id() != request_cob(self.node) || frame.is_remote() {
            return None;
        }
        let tx = response_cob(self.node);
        let p = frame.payload();
        if p.len() < 8 {
            let (index, sub) = if p.len() >= 4 { multiplexer(p) } else { (0, 0) };
            return Some(self.abort(index, sub, AbortCode::BAD_COMMAND));
        }
        let cmd = p[0];
        match cmd >> 5 {
            // abort transfer
            4 => {
                self.state = State::Idle;
                Some(ServerOutput {
                    reply: None,
                    written: None,
                })
            }
            // initiate download
            1 => {
                let (index, sub) = multiplexer(p);
                let e = cmd & 0x02 != 0;
                let s = cmd & 0x01 != 0;
                if e {
                    let n = if s {
                        4 - usize::from((cmd >> 2) & 0x03)
                    } else {
                        // size not indicated: the object's size, at most 4
                        od.entry(index, sub)
                            .and_then(|e| e.data_type.size())
                            .unwrap_or(4)
                            .min(4)
                    };
                    self.state = State::Idle;
                    return Some(match od.sdo_write(index, sub, &p[4..4 + n]) {
                        Ok(()) => ServerOutput {
                            reply: Some(sdo_frame(tx, 0x60, index, sub, &[])),
                            written: Some((index, sub)),
                        },
                        Err(code) => self.abort(index, sub, code),
                    });
                }
                let size = s.then(|| u32::from_le_bytes([p[4], p[5], p[6], p[7]]) as usize);
                if let Err(code) = od.sdo_check_write(index, sub, size) {
                    return Some(self.abort(index, sub, code));
                }
                if size.is_some_and(|n| n > MAX_DOWNLOAD) {
                    return Some(self.abort(index, sub, AbortCode::OUT_OF_MEMORY));
                }
                self.state = State::Downloading {
                    index,
                    sub,
                    toggle: false,
                    size,
                    buf: Vec::with_capacity(size.unwrap_or(0)),
                };
                Some(ServerOutput::reply(sdo_frame(tx, 0x60, index, sub, &[])))
            }
            // download segment
            0 => {
                let State::Downloading {
                    index,
                    sub,
                    toggle,
                    size,
                    buf,
                } = &mut self.state
                else {
                    return Some(self.abort(0, 0, AbortCode::BAD_COMMAND));
                };
                let (index, sub) = (*index, *sub);
                if (cmd & 0x10 != 0) != *toggle {
                    return Some(self.abort(index, sub, AbortCode::TOGGLE_BIT));
                }
                let n = 7 - usize::from((cmd >> 1) & 0x07);
                buf.extend_from_slice(&p[1..1 + n]);
                let last = cmd & 0x01 != 0;
                if buf.len() > MAX_DOWNLOAD {
                    return Some(self.abort(index, sub, AbortCode::OUT_OF_MEMORY));
                }
                if size.is_some_and(|s| buf.len() > s || (last && buf.len() != s)) {
                    return Some(self.abort(index, sub, AbortCode::LENGTH_MISMATCH));
                }
                let ack = segment_frame(tx, 0x20 | (u8::from(*toggle) << 4), &[]);
                if !last {
                    *toggle = !*toggle;
                    return Some(ServerOutput::reply(ack));
                }
                let data = std::mem::take(buf);
                self.state = State::Idle;
                Some(match od.sdo_write(index, sub, &data) {
                    Ok(()) => ServerOutput {
                        reply: Some(ack),
                        written: Some((index, sub)),
                    },
                    Err(code) => self.abort(index, sub, code),
                })
            }
            // initiate upload
            2 => {
                let (index, sub) = multiplexer(p);
                let data = match od.sdo_read(index, sub) {
                    Ok(d) => d.to_vec(),
                    Err(code) => return Some(self.abort(index, sub, code)),
                };
                if (1..=4).contains(&data.len()) {
                    self.state = State::Idle;
                    let cmd = 0x43 | (((4 - data.len()) as u8) << 2);
                    return Some(ServerOutput::reply(sdo_frame(tx, cmd, index, sub, &data)));
                }
                let size = (data.len() as u32).to_le_bytes();
                self.state = State::Uploading {
                    index,
                    sub,
                    toggle: false,
                    data,
                    sent: 0,
                };
                Some(ServerOutput::reply(sdo_frame(tx, 0x41, index, sub, &size)))
            }
            // upload segment
            3 => {
                let State::Uploading {
                    index,
                    sub,
                    toggle,
                    data,
                    sent,
                } = &mut self.state
                else {
                    return Some(self.abort(0, 0, AbortCode::BAD_COMMAND));
                };
                let (index, sub) = (*index, *sub);
                if (cmd & 0x10 != 0) != *toggle {
                    return Some(self.abort(index, sub, AbortCode::TOGGLE_BIT));
                }
                let chunk = &data[*sent..(*sent + 7).min(data.len())];
                let last = *sent + chunk.len() == data.len();
                let c =
                    (u8::from(*toggle) << 4) | (((7 - chunk.len()) as u8) << 1) | u8::from(last);
                let frame = segment_frame(tx, c, chunk);
                *sent += chunk.len();
                *toggle = !*toggle;
                if last {
                    self.state = State::Idle;
                }
                Some(ServerOutput::reply(frame))
            }
            // block transfer (5, 6) and reserved (7)
            _ => {
                let (index, sub) = multiplexer(p);
                Some(self.abort(index, sub, AbortCode::BAD_COMMAND))
            }
        }
    }
}
