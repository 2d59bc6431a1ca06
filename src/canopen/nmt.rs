//! NMT (CiA 301 §7.2.8.3.1, §7.3.2): master commands on COB-ID 0x000, the node
//! states, and a slave-side NMT state machine for simulated drives.

use super::NodeId;
use crate::can::Frame;

/// COB-ID of NMT module control (CiA 301 §7.3.3, table 71).
pub const NMT_COB_ID: u16 = 0x000;

/// NMT module control command specifiers (CiA 301 §7.2.8.3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    Start,
    Stop,
    EnterPreOperational,
    ResetNode,
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte: 0x01, 0x02, 0x80, 0x81, 0x82.
    pub fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }

    pub fn from_code(code: u8) -> Option<NmtCommand> {
        Some(match code {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return None,
        })
    }
}

/// Whom an NMT command addresses: node id 0 means all nodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NmtTarget {
    All,
    Node(NodeId),
}

impl NmtTarget {
    pub fn byte(self) -> u8 {
        match self {
            NmtTarget::All => 0,
            NmtTarget::Node(n) => n.get(),
        }
    }

    /// Whether a node with id `node` must obey the command.
    pub fn addresses(self, node: NodeId) -> bool {
        match self {
            NmtTarget::All => true,
            NmtTarget::Node(n) => n == node,
        }
    }
}

/// A decoded NMT module control frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct NmtRequest {
    pub command: NmtCommand,
    pub target: NmtTarget,
}

/// Why a frame is not a valid NMT command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NmtError {
    #[error("frame id 0x{0:03X} is not the NMT COB-ID 0x000")]
    WrongId(u16),
    #[error("NMT frame has {0} data bytes (2 expected)")]
    WrongLength(usize),
    #[error("unknown NMT command specifier 0x{0:02X}")]
    UnknownCommand(u8),
    #[error("NMT frame addresses node id {0} (0..=127 allowed)")]
    BadNode(u8),
}

impl NmtRequest {
    pub fn new(command: NmtCommand, target: NmtTarget) -> NmtRequest {
        NmtRequest { command, target }
    }

    /// `000#cs id`.
    pub fn to_frame(self) -> Frame {
        Frame::data(NMT_COB_ID, &[self.command.code(), self.target.byte()])
    }

    /// Decodes an NMT module control frame; any other frame is an error.
    pub fn parse(frame: &Frame) -> Result<NmtRequest, NmtError> {
        if frame.id() != NMT_COB_ID {
            return Err(NmtError::WrongId(frame.id()));
        }
        let p = frame.payload();
        if p.len() != 2 {
            return Err(NmtError::WrongLength(p.len()));
        }
        let command = NmtCommand::from_code(p[0]).ok_or(NmtError::UnknownCommand(p[0]))?;
        let target = match p[1] {
            0 => NmtTarget::All,
            n => NmtTarget::Node(NodeId::new(n).map_err(|_| NmtError::BadNode(n))?),
        };
        Ok(NmtRequest { command, target })
    }
}

/// The NMT command frame `cmd` for `target`.
pub fn nmt_frame(command: NmtCommand, target: NmtTarget) -> Frame {
    NmtRequest::new(command, target).to_frame()
}

/// NMT states as reported in the heartbeat (CiA 301 §7.2.8.3.2.1, table 56).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// Boot-up message (0x00): the node has just finished initialisation.
    BootUp,
    Stopped,
    Operational,
    PreOperational,
}

impl NmtState {
    pub fn heartbeat_byte(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }

    /// The state in a heartbeat byte (bit 7, the node-guarding toggle, is ignored).
    pub fn from_heartbeat_byte(b: u8) -> Option<NmtState> {
        Some(match b & 0x7F {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            NmtState::BootUp => "boot-up",
            NmtState::Stopped => "stopped",
            NmtState::Operational => "operational",
            NmtState::PreOperational => "pre-operational",
        }
    }
}

impl std::fmt::Display for NmtState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a slave must do after an NMT command it obeyed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtReaction {
    /// The state changed (or stayed) to this one.
    State(NmtState),
    /// Reset application (and communication): restore the whole object dictionary
    /// to power-on values, then send `bootup`; the node is now pre-operational.
    ResetNode { bootup: Frame },
    /// Reset communication: restore the communication objects (0x1000-0x1FFF), then
    /// send `bootup`; the node is now pre-operational.
    ResetCommunication { bootup: Frame },
}

/// Slave-side NMT state machine (CiA 301 §7.3.2.2, figure 48), for simulated nodes.
#[derive(Clone, Debug)]
pub struct NmtSlave {
    node: NodeId,
    state: NmtState,
}

impl NmtSlave {
    /// A node in initialisation (reported as [`NmtState::BootUp`]); call [`boot`](Self::boot).
    pub fn new(node: NodeId) -> NmtSlave {
        NmtSlave {
            node,
            state: NmtState::BootUp,
        }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn state(&self) -> NmtState {
        self.state
    }

    /// Ends initialisation: the node enters pre-operational and returns its boot-up
    /// message `700+id#00`.
    pub fn boot(&mut self) -> Frame {
        self.state = NmtState::PreOperational;
        bootup_frame(self.node)
    }

    /// Applies an NMT frame. `Ok(None)`: a valid command for another node.
    pub fn on_frame(&mut self, frame: &Frame) -> Result<Option<NmtReaction>, NmtError> {
        let req = NmtRequest::parse(frame)?;
        if !req.target.addresses(self.node) {
            return Ok(None);
        }
        Ok(Some(self.apply(req.command)))
    }

    /// Applies one command.
    pub fn apply(&mut self, command: NmtCommand) -> NmtReaction {
        match command {
            NmtCommand::Start => self.state = NmtState::Operational,
            NmtCommand::Stop => self.state = NmtState::Stopped,
            NmtCommand::EnterPreOperational => self.state = NmtState::PreOperational,
            NmtCommand::ResetNode => {
                return NmtReaction::ResetNode {
                    bootup: self.boot(),
                };
            }
            NmtCommand::ResetCommunication => {
                return NmtReaction::ResetCommunication {
                    bootup: self.boot(),
                };
            }
        }
        NmtReaction::State(self.state)
    }
}

/// The boot-up message `700+id#00` (CiA 301 §7.2.8.3.2.1).
pub fn bootup_frame(node: NodeId) -> Frame {
    Frame::data(node.cob(0x700), &[0x00])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::node;

    // Golden bytes: CiA 301 §7.2.8.3.1 (NMT module control: COB-ID 0, [cs, node id]);
    // command specifiers as in CANOPEN.md.
    #[test]
    fn nmt_commands_encode_per_cia301_7_2_8_3_1() {
        let n = NmtTarget::Node(node(3));
        assert_eq!(nmt_frame(NmtCommand::Start, n).payload(), [0x01, 0x03]);
        assert_eq!(nmt_frame(NmtCommand::Stop, n).payload(), [0x02, 0x03]);
        assert_eq!(
            nmt_frame(NmtCommand::EnterPreOperational, n).payload(),
            [0x80, 0x03]
        );
        assert_eq!(nmt_frame(NmtCommand::ResetNode, n).payload(), [0x81, 0x03]);
        let all = nmt_frame(NmtCommand::ResetCommunication, NmtTarget::All);
        assert_eq!(all.id(), 0x000);
        assert_eq!(all.payload(), [0x82, 0x00]);
    }

    #[test]
    fn nmt_parse_round_trips_and_rejects_bad_frames() {
        let req = NmtRequest::new(NmtCommand::Start, NmtTarget::All);
        assert_eq!(NmtRequest::parse(&req.to_frame()), Ok(req));
        assert_eq!(
            NmtRequest::parse(&Frame::data(0x001, &[1, 0])),
            Err(NmtError::WrongId(1))
        );
        assert_eq!(
            NmtRequest::parse(&Frame::data(0, &[1])),
            Err(NmtError::WrongLength(1))
        );
        assert_eq!(
            NmtRequest::parse(&Frame::data(0, &[0x03, 0])),
            Err(NmtError::UnknownCommand(3))
        );
        assert_eq!(
            NmtRequest::parse(&Frame::data(0, &[0x01, 0x80])),
            Err(NmtError::BadNode(0x80))
        );
        assert_eq!(
            NmtRequest::parse(&Frame::remote(0, 2).unwrap()),
            Err(NmtError::WrongLength(0))
        );
    }

    #[test]
    fn heartbeat_state_bytes_per_cia301_table_56() {
        assert_eq!(NmtState::from_heartbeat_byte(0x00), Some(NmtState::BootUp));
        assert_eq!(NmtState::from_heartbeat_byte(0x04), Some(NmtState::Stopped));
        assert_eq!(
            NmtState::from_heartbeat_byte(0x05),
            Some(NmtState::Operational)
        );
        assert_eq!(
            NmtState::from_heartbeat_byte(0x7F),
            Some(NmtState::PreOperational)
        );
        // bit 7 is the node-guarding toggle, not part of the state
        assert_eq!(
            NmtState::from_heartbeat_byte(0x85),
            Some(NmtState::Operational)
        );
        assert_eq!(NmtState::from_heartbeat_byte(0x01), None);
        assert_eq!(NmtState::PreOperational.heartbeat_byte(), 0x7F);
    }

    #[test]
    fn slave_follows_commands_for_itself_and_broadcast_only() {
        let mut s = NmtSlave::new(node(2));
        let boot = s.boot();
        assert_eq!((boot.id(), boot.payload()), (0x702, &[0u8][..]));
        assert_eq!(s.state(), NmtState::PreOperational);
        assert_eq!(
            s.on_frame(&nmt_frame(NmtCommand::Start, NmtTarget::Node(node(3)))),
            Ok(None)
        );
        assert_eq!(s.state(), NmtState::PreOperational);
        assert_eq!(
            s.on_frame(&nmt_frame(NmtCommand::Start, NmtTarget::All)),
            Ok(Some(NmtReaction::State(NmtState::Operational)))
        );
        s.apply(NmtCommand::Stop);
        assert_eq!(s.state(), NmtState::Stopped);
        let r = s
            .on_frame(&nmt_frame(NmtCommand::ResetNode, NmtTarget::Node(node(2))))
            .unwrap();
        assert_eq!(r, Some(NmtReaction::ResetNode { bootup: boot }));
        assert_eq!(s.state(), NmtState::PreOperational);
    }
}
