//! SDO (CiA 301 §7.2.4): the client used by the console, the server used by the
//! simulated drives, the object dictionary the server serves, and abort codes.
//!
//! Only expedited and segmented transfers; block transfer is answered with abort
//! 0x05040001 by the server and never started by the client.

mod abort;
mod client;
mod od;
mod server;

pub use abort::AbortCode;
pub use client::{
    AbortOrigin, DEFAULT_SDO_TIMEOUT, SdoAbort, SdoClient, SdoClientError, SdoDone, SdoEvent,
};
pub use od::{
    Access, DataType, Entry, ObjectDictionary, OdError, WriteHook, i24_from_le, i24_to_le,
};
pub use server::{SdoServer, ServerOutput};

use super::NodeId;
use crate::can::Frame;

/// Client-to-server (request) COB-ID base: 0x600 + node id (CiA 301 §7.3.3).
pub const SDO_REQUEST_BASE: u16 = 0x600;
/// Server-to-client (response) COB-ID base: 0x580 + node id.
pub const SDO_RESPONSE_BASE: u16 = 0x580;

/// Request COB-ID of `node`'s default SDO server.
pub fn request_cob(node: NodeId) -> u16 {
    node.cob(SDO_REQUEST_BASE)
}

/// Response COB-ID of `node`'s default SDO server.
pub fn response_cob(node: NodeId) -> u16 {
    node.cob(SDO_RESPONSE_BASE)
}

/// Bytes 1-3 of an SDO frame: index (LE) and subindex.
pub(crate) fn multiplexer(p: &[u8]) -> (u16, u8) {
    (u16::from_le_bytes([p[1], p[2]]), p[3])
}

/// An 8-byte SDO frame `[cmd, index LE, sub, data...]`, data zero-padded.
pub(crate) fn sdo_frame(cob: u16, cmd: u8, index: u16, sub: u8, data: &[u8]) -> Frame {
    let mut b = [0u8; 8];
    b[0] = cmd;
    b[1..3].copy_from_slice(&index.to_le_bytes());
    b[3] = sub;
    let n = data.len().min(4);
    b[4..4 + n].copy_from_slice(&data[..n]);
    Frame::data(cob, &b)
}

/// An abort transfer frame `80 index sub code(LE u32)` (CiA 301 §7.2.4.3.17).
pub fn abort_frame(cob: u16, index: u16, sub: u8, code: AbortCode) -> Frame {
    sdo_frame(cob, 0x80, index, sub, &code.0.to_le_bytes())
}

/// A segment frame `[cmd, up to 7 bytes]`, zero-padded to 8.
pub(crate) fn segment_frame(cob: u16, cmd: u8, data: &[u8]) -> Frame {
    let mut b = [0u8; 8];
    b[0] = cmd;
    let n = data.len().min(7);
    b[1..1 + n].copy_from_slice(&data[..n]);
    Frame::data(cob, &b)
}

#[cfg(test)]
mod tests;
