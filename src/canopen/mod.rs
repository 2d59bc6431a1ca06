//! CANopen (CiA 301), the CiA 402 drive profile and the Maxon EPOS specifics, as
//! sans-I/O state machines: they take frames and the time (`now`, a monotonic
//! [`Duration`](std::time::Duration) since an arbitrary start) and return frames and
//! events. No I/O, no async: callers drive them from the bus task, the simulator, or
//! from tests with paused tokio time.
//!
//! Sources: CiA 301 (application layer), CiA 402 (drive profile), the maxon EPOS2
//! Firmware Specification and application note "Interpolated Position Mode", summarised
//! in `/work/shared/CANOPEN.md`.

pub mod cia402;
pub mod emcy;
pub mod epos;
pub mod heartbeat;
pub mod nmt;
pub mod pdo;
pub mod sdo;
pub mod sync;

use std::fmt;

/// A CANopen node id, 1..=127 (CiA 301 §7.2.2.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(u8);

/// A node id outside 1..=127.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("CANopen node id {0} is outside 1..=127")]
pub struct InvalidNodeId(pub u8);

impl NodeId {
    /// A node id; fails outside 1..=127.
    pub fn new(id: u8) -> Result<NodeId, InvalidNodeId> {
        if (1..=127).contains(&id) {
            Ok(NodeId(id))
        } else {
            Err(InvalidNodeId(id))
        }
    }

    pub fn get(self) -> u8 {
        self.0
    }

    /// `base + id`, the COB-ID of a predefined connection (CiA 301 §7.3.3).
    pub(crate) fn cob(self, base: u16) -> u16 {
        base + u16::from(self.0)
    }
}

impl TryFrom<u8> for NodeId {
    type Error = InvalidNodeId;
    fn try_from(id: u8) -> Result<NodeId, InvalidNodeId> {
        NodeId::new(id)
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// The node id encoded in a predefined COB-ID `base + id`, if `cob` is in that range.
pub(crate) fn node_from_cob(cob: u16, base: u16) -> Option<NodeId> {
    let id = cob.checked_sub(base)?;
    u8::try_from(id).ok().and_then(|id| NodeId::new(id).ok())
}

#[cfg(test)]
pub(crate) fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_id_accepts_1_to_127_only() {
        assert_eq!(NodeId::new(0), Err(InvalidNodeId(0)));
        assert_eq!(NodeId::new(128), Err(InvalidNodeId(128)));
        assert_eq!(NodeId::new(127).unwrap().get(), 127);
    }

    #[test]
    fn node_from_cob_rejects_broadcast_and_out_of_range() {
        assert_eq!(node_from_cob(0x585, 0x580), Some(node(5)));
        assert_eq!(node_from_cob(0x580, 0x580), None);
        assert_eq!(node_from_cob(0x57F, 0x580), None);
        assert_eq!(node_from_cob(0x600, 0x580), None);
    }
}
