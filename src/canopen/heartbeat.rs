//! Heartbeat (CiA 301 §7.2.8.3.2.1): the console's own producer, a consumer that
//! watches the drives, and the 0x1016 consumer-time encoding.

use super::nmt::NmtState;
use super::{NodeId, node_from_cob};
use crate::can::Frame;
use std::collections::BTreeMap;
use std::fmt;
use std::time::Duration;

/// Heartbeat COB-ID base: 0x700 + node id.
pub const HEARTBEAT_BASE: u16 = 0x700;

/// The 0x1016 sub-n value: `node << 16 | time_ms` (CiA 301 §7.5.2.33).
pub fn consumer_entry(node: NodeId, time_ms: u16) -> u32 {
    (u32::from(node.get()) << 16) | u32::from(time_ms)
}

/// Decodes a 0x1016 sub-n value into (node, time_ms); `None` for an unused entry
/// (node 0 or above 127, or time 0).
pub fn parse_consumer_entry(value: u32) -> Option<(NodeId, u16)> {
    let node = NodeId::new(((value >> 16) & 0xFF) as u8).ok()?;
    let ms = (value & 0xFFFF) as u16;
    (ms != 0).then_some((node, ms))
}

/// The heartbeat frame `700+id#state`.
pub fn heartbeat_frame(node: NodeId, state: NmtState) -> Frame {
    Frame::data(node.cob(HEARTBEAT_BASE), &[state.heartbeat_byte()])
}

/// Why a frame is not a heartbeat.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum HeartbeatError {
    #[error("frame id 0x{0:03X} is not a heartbeat COB-ID (0x701..=0x77F)")]
    NotHeartbeat(u16),
    #[error("heartbeat of node {node} has {len} data bytes (1 expected)")]
    WrongLength { node: NodeId, len: usize },
    #[error("heartbeat of node {node} carries unknown state 0x{byte:02X}")]
    UnknownState { node: NodeId, byte: u8 },
}

/// Decodes a heartbeat (or boot-up) frame.
pub fn parse_heartbeat(frame: &Frame) -> Result<(NodeId, NmtState), HeartbeatError> {
    let node = node_from_cob(frame.id(), HEARTBEAT_BASE)
        .ok_or(HeartbeatError::NotHeartbeat(frame.id()))?;
    let p = frame.payload();
    if p.len() != 1 || frame.is_remote() {
        return Err(HeartbeatError::WrongLength { node, len: p.len() });
    }
    let state = NmtState::from_heartbeat_byte(p[0])
        .ok_or(HeartbeatError::UnknownState { node, byte: p[0] })?;
    Ok((node, state))
}

/// Periodic heartbeat producer (the console's own, or a simulated drive's 0x1017).
#[derive(Clone, Debug)]
pub struct HeartbeatProducer {
    node: NodeId,
    state: NmtState,
    period: Duration,
    next: Option<Duration>,
}

impl HeartbeatProducer {
    /// A producer; a zero period disables it (0x1017 = 0).
    pub fn new(node: NodeId, state: NmtState, period: Duration) -> HeartbeatProducer {
        HeartbeatProducer {
            node,
            state,
            period,
            next: None,
        }
    }

    pub fn set_state(&mut self, state: NmtState) {
        self.state = state;
    }

    /// Changes the period (a write of 0x1017); the next heartbeat goes out at once.
    pub fn set_period(&mut self, period: Duration) {
        self.period = period;
        self.next = None;
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// When the next heartbeat is due (`None` if disabled or not yet started).
    pub fn next_deadline(&self) -> Option<Duration> {
        if self.period.is_zero() {
            None
        } else {
            self.next
        }
    }

    /// The heartbeat to send now, if one is due. The first poll sends at once; later
    /// ones every period without drift; after a stall it resumes without a burst.
    pub fn poll(&mut self, now: Duration) -> Option<Frame> {
        if self.period.is_zero() {
            return None;
        }
        if let Some(next) = self.next
            && now < next
        {
            return None;
        }
        let mut next = self.next.map_or(now, |n| n) + self.period;
        if next <= now {
            next = now + self.period;
        }
        self.next = Some(next);
        Some(heartbeat_frame(self.node, self.state))
    }
}

/// What the consumer noticed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// No heartbeat within the consumer time. Reported once, until heartbeats resume.
    Lost { node: NodeId, after: Duration },
    /// A boot-up message (0x00): the node restarted and lost its configuration.
    Rebooted { node: NodeId },
    /// Heartbeats resumed after a loss.
    Recovered { node: NodeId, state: NmtState },
    /// The reported NMT state changed (not reported for the first heartbeat).
    StateChanged {
        node: NodeId,
        from: NmtState,
        to: NmtState,
    },
}

impl fmt::Display for HeartbeatEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeartbeatEvent::Lost { node, after } => {
                write!(
                    f,
                    "node {node} heartbeat lost after {} ms",
                    after.as_millis()
                )
            }
            HeartbeatEvent::Rebooted { node } => write!(f, "node {node} rebooted"),
            HeartbeatEvent::Recovered { node, state } => {
                write!(f, "node {node} heartbeat back ({state})")
            }
            HeartbeatEvent::StateChanged { node, from, to } => {
                write!(f, "node {node} NMT state {from} -> {to}")
            }
        }
    }
}

#[derive(Clone, Debug)]
struct Watch {
    timeout: Duration,
    last_seen: Duration,
    state: Option<NmtState>,
    lost: bool,
}

/// Heartbeat consumer for several nodes.
///
/// Unlike CiA 301 (monitoring starts with the first heartbeat), monitoring of a node
/// starts when it is [`watch`](Self::watch)ed, so a drive that never answers is
/// reported lost too.
#[derive(Clone, Debug, Default)]
pub struct HeartbeatConsumer {
    watches: BTreeMap<NodeId, Watch>,
}

impl HeartbeatConsumer {
    pub fn new() -> HeartbeatConsumer {
        HeartbeatConsumer::default()
    }

    /// Starts (or restarts) watching `node`, expecting a heartbeat within `timeout`.
    pub fn watch(&mut self, node: NodeId, timeout: Duration, now: Duration) {
        self.watches.insert(
            node,
            Watch {
                timeout,
                last_seen: now,
                state: None,
                lost: false,
            },
        );
    }

    pub fn unwatch(&mut self, node: NodeId) {
        self.watches.remove(&node);
    }

    /// The last NMT state heard from `node`.
    pub fn state(&self, node: NodeId) -> Option<NmtState> {
        self.watches.get(&node).and_then(|w| w.state)
    }

    /// Whether `node` is currently reported lost.
    pub fn is_lost(&self, node: NodeId) -> bool {
        self.watches.get(&node).is_some_and(|w| w.lost)
    }

    /// The earliest time at which [`poll`](Self::poll) may report a loss.
    pub fn next_deadline(&self) -> Option<Duration> {
        self.watches
            .values()
            .filter(|w| !w.lost)
            .map(|w| w.last_seen + w.timeout)
            .min()
    }

    /// Feeds a frame. Frames that are not heartbeats of a watched node give `None`.
    pub fn on_frame(&mut self, frame: &Frame, now: Duration) -> Option<HeartbeatEvent> {
        let (node, state) = parse_heartbeat(frame).ok()?;
        let w = self.watches.get_mut(&node)?;
        w.last_seen = now;
        let prev = w.state.replace(state);
        let was_lost = std::mem::replace(&mut w.lost, false);
        if state == NmtState::BootUp {
            return Some(HeartbeatEvent::Rebooted { node });
        }
        if was_lost {
            return Some(HeartbeatEvent::Recovered { node, state });
        }
        match prev {
            Some(from) if from != state && from != NmtState::BootUp => {
                Some(HeartbeatEvent::StateChanged {
                    node,
                    from,
                    to: state,
                })
            }
            _ => None,
        }
    }

    /// Reports every watched node whose heartbeat is overdue (once per loss).
    pub fn poll(&mut self, now: Duration) -> Vec<HeartbeatEvent> {
        let mut out = Vec::new();
        for (&node, w) in &mut self.watches {
            let after = now.saturating_sub(w.last_seen);
            if !w.lost && after > w.timeout {
                w.lost = true;
                out.push(HeartbeatEvent::Lost { node, after });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::node;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn consumer_entry_is_node_shl_16_or_ms_per_cia301_0x1016() {
        // CANOPEN.md: 0x1016 subN = node_id << 16 | time_ms; console node 127 at 200 ms
        assert_eq!(consumer_entry(node(127), 200), 0x007F_00C8);
        assert_eq!(parse_consumer_entry(0x007F_00C8), Some((node(127), 200)));
        assert_eq!(parse_consumer_entry(0x0000_00C8), None);
        assert_eq!(parse_consumer_entry(0x0005_0000), None);
    }

    #[test]
    fn heartbeat_frame_and_parse_per_cia301() {
        let f = heartbeat_frame(node(5), NmtState::Operational);
        assert_eq!((f.id(), f.payload()), (0x705, &[0x05u8][..]));
        assert_eq!(parse_heartbeat(&f), Ok((node(5), NmtState::Operational)));
        assert_eq!(
            parse_heartbeat(&Frame::data(0x700, &[0])),
            Err(HeartbeatError::NotHeartbeat(0x700))
        );
        assert_eq!(
            parse_heartbeat(&Frame::data(0x705, &[])),
            Err(HeartbeatError::WrongLength {
                node: node(5),
                len: 0
            })
        );
        assert_eq!(
            parse_heartbeat(&Frame::data(0x705, &[0x12])),
            Err(HeartbeatError::UnknownState {
                node: node(5),
                byte: 0x12
            })
        );
        assert!(parse_heartbeat(&Frame::remote(0x705, 1).unwrap()).is_err());
    }

    #[test]
    fn producer_sends_at_once_then_every_period_without_drift() {
        let mut p = HeartbeatProducer::new(node(127), NmtState::Operational, ms(100));
        let f = p.poll(ms(0)).unwrap();
        assert_eq!((f.id(), f.payload()), (0x77F, &[0x05u8][..]));
        assert_eq!(p.poll(ms(99)), None);
        assert!(p.poll(ms(103)).is_some()); // late wake-up...
        assert_eq!(p.next_deadline(), Some(ms(200))); // ...does not shift the schedule
        assert_eq!(p.poll(ms(150)), None);
        // stalled for a second: one heartbeat, no burst
        assert!(p.poll(ms(1200)).is_some());
        assert_eq!(p.poll(ms(1201)), None);
        assert_eq!(p.next_deadline(), Some(ms(1300)));
    }

    #[test]
    fn producer_with_zero_period_is_silent() {
        let mut p = HeartbeatProducer::new(node(1), NmtState::PreOperational, Duration::ZERO);
        assert_eq!(p.poll(ms(0)), None);
        p.set_period(ms(50));
        p.set_state(NmtState::Stopped);
        assert_eq!(p.poll(ms(10)).unwrap().payload(), [0x04]);
    }

    #[test]
    fn consumer_reports_loss_once_with_elapsed_ms_then_recovery() {
        let mut c = HeartbeatConsumer::new();
        c.watch(node(3), ms(150), ms(0));
        assert_eq!(
            c.on_frame(&heartbeat_frame(node(3), NmtState::Operational), ms(100)),
            None
        );
        assert!(c.poll(ms(250)).is_empty());
        let ev = c.poll(ms(260));
        assert_eq!(
            ev,
            vec![HeartbeatEvent::Lost {
                node: node(3),
                after: ms(160)
            }]
        );
        assert_eq!(ev[0].to_string(), "node 3 heartbeat lost after 160 ms");
        assert!(c.is_lost(node(3)));
        assert!(c.poll(ms(500)).is_empty(), "reported once");
        assert_eq!(
            c.on_frame(&heartbeat_frame(node(3), NmtState::Operational), ms(600)),
            Some(HeartbeatEvent::Recovered {
                node: node(3),
                state: NmtState::Operational
            })
        );
        assert!(!c.is_lost(node(3)));
    }

    #[test]
    fn consumer_reports_silent_node_from_watch_time() {
        let mut c = HeartbeatConsumer::new();
        c.watch(node(4), ms(100), ms(1000));
        assert_eq!(c.next_deadline(), Some(ms(1100)));
        assert_eq!(
            c.poll(ms(1101)),
            vec![HeartbeatEvent::Lost {
                node: node(4),
                after: ms(101)
            }]
        );
    }

    #[test]
    fn consumer_detects_bootup_as_reboot_and_state_changes() {
        let mut c = HeartbeatConsumer::new();
        c.watch(node(2), ms(100), ms(0));
        assert_eq!(
            c.on_frame(&heartbeat_frame(node(2), NmtState::PreOperational), ms(10)),
            None
        );
        assert_eq!(
            c.on_frame(&heartbeat_frame(node(2), NmtState::Operational), ms(20)),
            Some(HeartbeatEvent::StateChanged {
                node: node(2),
                from: NmtState::PreOperational,
                to: NmtState::Operational
            })
        );
        let ev = c.on_frame(&Frame::data(0x702, &[0x00]), ms(30)).unwrap();
        assert_eq!(ev, HeartbeatEvent::Rebooted { node: node(2) });
        assert_eq!(ev.to_string(), "node 2 rebooted");
        // pre-op after the boot-up is the expected consequence, not a change to report
        assert_eq!(
            c.on_frame(&heartbeat_frame(node(2), NmtState::PreOperational), ms(40)),
            None
        );
    }

    #[test]
    fn consumer_ignores_unwatched_nodes_and_garbage() {
        let mut c = HeartbeatConsumer::new();
        c.watch(node(2), ms(100), ms(0));
        assert_eq!(c.on_frame(&Frame::data(0x709, &[0x00]), ms(1)), None);
        assert_eq!(c.on_frame(&Frame::data(0x702, &[0x00, 0x01]), ms(1)), None);
        assert_eq!(c.on_frame(&Frame::data(0x181, &[0x00]), ms(1)), None);
        assert_eq!(c.state(node(2)), None);
    }
}
