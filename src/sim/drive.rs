//! One simulated maxon EPOS2 (or EPOS4) drive, sans-I/O: frames in through
//! [`SimDrive::on_frame`], time in through [`SimDrive::step`] and [`SimDrive::publish`],
//! frames out through [`SimDrive::drain_outbox`]. It owns the motor's position loop; the
//! rig moves the manipulator with it and feeds back the current the motion needs.
//!
//! Units inside: positions in qc, velocities in qc/s, accelerations in qc/s^2, all at the
//! motor. `pos` is the physical motor position (0 where the joint is at 0); the reported
//! position 0x6064 is `pos + offset` (homing changes `offset`).

use super::od::{self, DriveFamily, IPM_BUFFER_SIZE, OdParams};
use crate::can::Frame;
use crate::canopen::NodeId;
use crate::canopen::cia402::{DriveStateMachine, State, controlword};
use crate::canopen::emcy::{Emergency, codes, error_register as register};
use crate::canopen::epos::objects as obj;
use crate::canopen::epos::{BufferStatus, PvtRecord};
use crate::canopen::heartbeat::{
    HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer, parse_consumer_entry,
};
use crate::canopen::nmt::{NmtReaction, NmtSlave, NmtState};
use crate::canopen::pdo::{MappingEntry, PdoMapping};
use crate::canopen::sdo::{ObjectDictionary, SdoServer};
use crate::canopen::sync::SYNC_COB_ID;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// What a drive needs to know about its axis.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveConfig {
    pub node: NodeId,
    pub family: DriveFamily,
    /// Quadrature counts per motor revolution.
    pub qc_per_rev: f64,
    /// Physical motor positions (qc) of the mechanical ends of the axis, [min, max]:
    /// the guide ends of a prismatic axis, +-pi of a revolute one. Homing on a current
    /// threshold or a limit switch finds them.
    pub ends_qc: [f64; 2],
    /// Whether the ends are hard stops the motion cannot pass (prismatic guides).
    pub hard_stops: bool,
    /// 0x6065 default, qc.
    pub following_error_window_qc: u32,
    /// Position-loop bandwidth (critically damped second order), Hz.
    pub bandwidth_hz: f64,
    /// Physical position at power-on, qc.
    pub initial_qc: f64,
    /// 0x60C2 default (EPOS4), ms.
    pub sync_period_ms: u8,
    /// 0x6076 (EPOS4), mN.m at the motor.
    pub rated_torque_mnm: u32,
    /// Motor torque constant, N.m/A (for 0x6077).
    pub torque_constant_nm_per_a: f64,
}

impl DriveConfig {
    /// A drive with the defaults of the prototype (4096 qc/rev, 60 Hz loop, no stops).
    pub fn new(node: NodeId, family: DriveFamily) -> DriveConfig {
        DriveConfig {
            node,
            family,
            qc_per_rev: 4096.0,
            ends_qc: [-1e7, 1e7],
            hard_stops: false,
            following_error_window_qc: 2000,
            bandwidth_hz: 60.0,
            initial_qc: 0.0,
            sync_period_ms: 10,
            rated_torque_mnm: 257,
            torque_constant_nm_per_a: 0.0533,
        }
    }
}

/// Faults the test harness or the fault campaign can force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectedFault {
    /// EMCY 0x2310.
    OverCurrent,
    /// EMCY 0xFF06.
    NegativeLimit,
    /// EMCY 0xFF07.
    PositiveLimit,
    /// EMCY 0x8611.
    FollowingError,
    /// Any other EMCY code, with the generic error register bit.
    Code(u16),
}

impl InjectedFault {
    fn code(self) -> u16 {
        match self {
            InjectedFault::OverCurrent => codes::OVER_CURRENT,
            InjectedFault::NegativeLimit => codes::NEGATIVE_LIMIT,
            InjectedFault::PositiveLimit => codes::POSITIVE_LIMIT,
            InjectedFault::FollowingError => codes::FOLLOWING_ERROR,
            InjectedFault::Code(c) => c,
        }
    }
}

/// The set-point the position loop follows (reported frame, qc).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Demand {
    p: f64,
    v: f64,
    a: f64,
}

/// What happens when a deceleration ramp reaches zero speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AfterStop {
    /// Stay enabled, holding (halt, IPM stopped by bit 4).
    Hold,
    /// Quick stop active -> switch on disabled.
    QuickStop,
    /// Fault reaction active -> fault.
    Fault,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum HomingPhase {
    /// Moving towards an end at the switch search speed (sign = direction).
    Search { dir: f64 },
    /// Moving away from the reference by the home offset.
    Offset { target: f64, dir: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// Following a fixed demand (or disabled).
    Hold,
    Ipm,
    Pvm,
    Homing(HomingPhase),
    Csp {
        from: f64,
        to: f64,
        t_ms: f64,
    },
    Ramp {
        decel: f64,
        then: AfterStop,
    },
}

#[derive(Debug, Default)]
struct Ipm {
    buf: VecDeque<PvtRecord>,
    enabled: Arc<AtomicBool>,
    active: bool,
    /// ms into the segment that starts at buf[0].
    seg_ms: f64,
    /// Error bits 8-13 of 0x20C4 sub1.
    errors: u16,
}

#[derive(Debug, Clone, Default)]
struct TpdoRun {
    syncs: u32,
    last: Option<Vec<u8>>,
    last_sent: Option<Duration>,
}

/// One simulated drive. See the module docs.
pub struct SimDrive {
    cfg: DriveConfig,
    od: ObjectDictionary,
    sdo: SdoServer,
    /// An object this drive refuses over SDO, with the abort code it answers.
    sdo_refused: Option<(u16, u32)>,
    nmt: NmtSlave,
    hb: HeartbeatProducer,
    consumer: HeartbeatConsumer,
    dsm: DriveStateMachine,
    ipm: Ipm,
    motion: Motion,
    demand: Demand,
    pos: f64,
    vel: f64,
    acc: f64,
    offset: f64,
    current_ma: f64,
    current_avg_ma: f64,
    current_avg1_ma: f64,
    vel_avg: f64,
    target_reached: bool,
    homing_attained: bool,
    homing_error: bool,
    referenced: bool,
    following_error_flag: bool,
    tpdo: [TpdoRun; 4],
    /// Synchronous RPDOs wait for the next SYNC.
    pending_rpdo: Vec<(usize, Frame)>,
    booted: bool,
    heartbeat_muted: bool,
    stalled: bool,
    outbox: Vec<Frame>,
}

impl std::fmt::Debug for SimDrive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimDrive")
            .field("node", &self.cfg.node)
            .field("state", &self.dsm.state())
            .field("nmt", &self.nmt.state())
            .field("pos", &self.pos)
            .finish_non_exhaustive()
    }
}

/// Time constant of each of the two stages of the averaged current 0x2027.
pub const CURRENT_AVG_STAGE_S: f64 = 0.005;

const TPDOS: usize = 4;
const RPDOS: usize = 4;

impl SimDrive {
    /// A powered drive, not yet booted: the first [`publish`](Self::publish) sends its
    /// boot-up message.
    pub fn new(cfg: DriveConfig) -> SimDrive {
        let enabled = Arc::new(AtomicBool::new(false));
        let od = od::build(&Self::od_params(&cfg), enabled.clone());
        let node = cfg.node;
        let pos = cfg.initial_qc;
        SimDrive {
            od,
            sdo: SdoServer::new(node),
            sdo_refused: None,
            nmt: NmtSlave::new(node),
            hb: HeartbeatProducer::new(node, NmtState::PreOperational, Duration::ZERO),
            consumer: HeartbeatConsumer::new(),
            dsm: DriveStateMachine::new(),
            ipm: Ipm {
                enabled,
                ..Ipm::default()
            },
            motion: Motion::Hold,
            demand: Demand {
                p: pos,
                ..Demand::default()
            },
            pos,
            vel: 0.0,
            acc: 0.0,
            offset: 0.0,
            current_ma: 0.0,
            current_avg_ma: 0.0,
            current_avg1_ma: 0.0,
            vel_avg: 0.0,
            target_reached: false,
            homing_attained: false,
            homing_error: false,
            referenced: false,
            following_error_flag: false,
            tpdo: Default::default(),
            pending_rpdo: Vec::new(),
            booted: false,
            heartbeat_muted: false,
            stalled: false,
            outbox: Vec::new(),
            cfg,
        }
    }

    fn od_params(cfg: &DriveConfig) -> OdParams {
        OdParams {
            node: cfg.node,
            family: cfg.family,
            encoder_pulses: (cfg.qc_per_rev / 4.0).round() as u32,
            following_error_window_qc: cfg.following_error_window_qc,
            sync_period_ms: cfg.sync_period_ms,
            rated_torque_mnm: cfg.rated_torque_mnm,
        }
    }

    // ----- observation -------------------------------------------------------------

    pub fn node(&self) -> NodeId {
        self.cfg.node
    }
    pub fn family(&self) -> DriveFamily {
        self.cfg.family
    }
    pub fn config(&self) -> &DriveConfig {
        &self.cfg
    }
    pub fn state(&self) -> State {
        self.dsm.state()
    }
    pub fn nmt_state(&self) -> NmtState {
        self.nmt.state()
    }
    /// Physical motor position, velocity, acceleration (qc, qc/s, qc/s^2).
    pub fn motor_state(&self) -> (f64, f64, f64) {
        (self.pos, self.vel, self.acc)
    }
    /// Reported position 0x6064 (qc, before rounding).
    pub fn position_qc(&self) -> f64 {
        self.pos + self.offset
    }
    pub fn demand_qc(&self) -> f64 {
        self.demand.p
    }
    /// The object dictionary (for tests and the console's inspector).
    pub fn od(&self) -> &ObjectDictionary {
        &self.od
    }
    /// The averaged current 0x2027 before rounding, mA.
    pub fn current_averaged_ma(&self) -> f64 {
        self.current_avg_ma
    }
    pub fn statusword(&self) -> u16 {
        self.compose_statusword()
    }
    pub fn is_power_enabled(&self) -> bool {
        self.dsm.is_power_enabled()
    }
    /// Frames produced since the last drain, in order.
    pub fn drain_outbox(&mut self) -> Vec<Frame> {
        std::mem::take(&mut self.outbox)
    }

    // ----- inputs from the rig -----------------------------------------------------

    /// The motor current the motion takes (mA), from the manipulator's dynamics. A
    /// disabled power stage reads 0.
    pub fn set_current_ma(&mut self, ma: f64) {
        self.current_ma = if self.dsm.is_power_enabled() && ma.is_finite() {
            ma
        } else {
            0.0
        };
    }

    // ----- fault injection ---------------------------------------------------------

    /// Forces a drive fault now: EMCY, fault reaction (quick stop ramp), fault.
    pub fn inject_fault(&mut self, fault: InjectedFault) {
        let reg = match fault {
            InjectedFault::OverCurrent => register::CURRENT,
            InjectedFault::FollowingError => register::DEVICE_PROFILE,
            _ => register::MANUFACTURER,
        };
        self.raise_fault(fault.code(), reg);
    }
    /// Stops (or resumes) producing heartbeats, as a drive whose CAN link died would.
    /// Answers every SDO request on `index` with abort `code` (None: answer normally), as a
    /// drive whose firmware lacks the object or refuses the value.
    pub fn refuse_sdo(&mut self, refused: Option<(u16, u32)>) {
        self.sdo_refused = refused;
    }

    pub fn set_heartbeat_muted(&mut self, muted: bool) {
        self.heartbeat_muted = muted;
    }
    /// Freezes the position loop (a blocked axis): the demand runs away from the actual
    /// position until the following error trips.
    pub fn set_stalled(&mut self, stalled: bool) {
        self.stalled = stalled;
    }
    /// Whether the position loop is frozen (see [`set_stalled`](Self::set_stalled)).
    pub fn is_stalled(&self) -> bool {
        self.stalled
    }
    /// Puts the motor at physical position `qc` at rest and stalls it there (a bound
    /// mechanism): the demand is left alone, so the following error grows as it moves on.
    pub fn hold_stalled_at(&mut self, qc: f64) {
        self.pos = qc;
        self.vel = 0.0;
        self.acc = 0.0;
        self.stalled = true;
    }
    /// A power cycle of the drive electronics: the whole object dictionary returns to its
    /// defaults (PDO configuration included), the power stage is off, the boot-up
    /// message goes out and the node is pre-operational. The position counter keeps
    /// counting (documented simplification).
    pub fn reboot(&mut self) {
        self.reset_application();
        let f = self.nmt.boot();
        self.after_boot(f);
    }

    // ----- frames in ---------------------------------------------------------------

    /// Handles one bus frame. Never panics on any frame.
    pub fn on_frame(&mut self, frame: &Frame, now: Duration) {
        if !self.booted || frame.is_remote() {
            return;
        }
        // The master's heartbeat (and anyone's) feeds the consumer.
        if let Some(HeartbeatEvent::Rebooted { .. }) = self.consumer.on_frame(frame, now) {
            // A master that reboots keeps being watched; nothing to do.
        }
        let id = frame.id();
        if id == 0x000 {
            self.on_nmt(frame, now);
            return;
        }
        if self.nmt.state() == NmtState::Stopped {
            // Stopped: NMT and heartbeat only.
            return;
        }
        if id == SYNC_COB_ID {
            self.on_sync(now);
            return;
        }
        if id == 0x600 + u16::from(self.cfg.node.get()) {
            let p = frame.payload();
            if let Some((index, code)) = self.sdo_refused
                && p.len() == 8
                && matches!(p[0] >> 5, 1 | 2)
                && u16::from_le_bytes([p[1], p[2]]) == index
            {
                let mut d = [0x80, p[1], p[2], p[3], 0, 0, 0, 0];
                d[4..].copy_from_slice(&code.to_le_bytes());
                self.outbox
                    .push(Frame::data(0x580 + u16::from(self.cfg.node.get()), &d));
                return;
            }
            self.refresh_od();
            if let Some(out) = self.sdo.on_frame(frame, &mut self.od) {
                if let Some(f) = out.reply {
                    self.outbox.push(f);
                }
                if let Some((index, sub)) = out.written {
                    self.on_written(index, sub, now);
                }
            }
            return;
        }
        if self.nmt.state() == NmtState::Operational {
            for n in 0..RPDOS {
                let comm = 0x1400 + n as u16;
                let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
                if cob & (1 << 31) != 0 || (cob & 0x7FF) as u16 != id {
                    continue;
                }
                let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
                if ttype <= 240 {
                    self.pending_rpdo.push((n, *frame));
                } else {
                    self.apply_rpdo(n, frame, now);
                }
            }
        }
    }

    fn on_nmt(&mut self, frame: &Frame, now: Duration) {
        let Ok(Some(reaction)) = self.nmt.on_frame(frame) else {
            return;
        };
        match reaction {
            NmtReaction::State(s) => {
                self.hb.set_state(s);
                if s != NmtState::Operational {
                    self.pending_rpdo.clear();
                }
            }
            NmtReaction::ResetNode { bootup } => {
                self.reset_application();
                self.after_boot(bootup);
            }
            NmtReaction::ResetCommunication { bootup } => {
                let fresh = od::build(
                    &Self::od_params(&self.cfg),
                    Arc::new(AtomicBool::new(false)),
                );
                od::reset_communication(&mut self.od, &fresh);
                self.after_boot(bootup);
            }
        }
        let _ = now;
    }

    fn reset_application(&mut self) {
        let enabled = self.ipm.enabled.clone();
        enabled.store(false, Ordering::Relaxed);
        self.od = od::build(&Self::od_params(&self.cfg), enabled);
        self.dsm = DriveStateMachine::new();
        self.dsm.init_complete();
        self.ipm.buf.clear();
        self.ipm.active = false;
        self.ipm.errors = 0;
        self.motion = Motion::Hold;
        self.hold_here();
        self.homing_attained = false;
        self.homing_error = false;
        self.target_reached = false;
        self.following_error_flag = false;
        self.tpdo = Default::default();
        self.pending_rpdo.clear();
    }

    fn after_boot(&mut self, bootup: Frame) {
        self.outbox.push(bootup);
        self.hb = HeartbeatProducer::new(self.cfg.node, NmtState::PreOperational, Duration::ZERO);
        self.consumer = HeartbeatConsumer::new();
    }

    fn apply_rpdo(&mut self, n: usize, frame: &Frame, now: Duration) {
        let Some(map) = self.mapping(0x1600 + n as u16) else {
            return;
        };
        let values = match map.decode(frame) {
            Ok(v) => v,
            Err(_) => {
                // CiA 301: a PDO shorter than its mapping is a PDO length error.
                let reg = self.error_register() | register::GENERIC | register::COMMUNICATION;
                self.emcy(codes::PDO_LENGTH, reg);
                return;
            }
        };
        for (m, v) in map.entries().iter().zip(values) {
            let n_bytes = usize::from(m.bits).div_ceil(8);
            let bytes = v.to_le_bytes();
            if self.od.set_raw(m.index, m.sub, &bytes[..n_bytes]).is_ok() {
                self.on_written(m.index, m.sub, now);
            }
        }
    }

    fn mapping(&self, index: u16) -> Option<PdoMapping> {
        let count = self.od.get_u8(index, 0).ok()?;
        let entries: Vec<MappingEntry> = (1..=count.min(8))
            .filter_map(|s| self.od.get_u32(index, s).ok())
            .map(MappingEntry::from_u32)
            .collect();
        PdoMapping::new(entries).ok()
    }

    fn on_sync(&mut self, now: Duration) {
        if self.nmt.state() != NmtState::Operational {
            return;
        }
        for (n, f) in std::mem::take(&mut self.pending_rpdo) {
            self.apply_rpdo(n, &f, now);
        }
        if self.cfg.family == DriveFamily::Epos4 && self.mode() == 8 {
            self.csp_on_sync();
        }
        self.refresh_od();
        for n in 0..TPDOS {
            let comm = 0x1800 + n as u16;
            let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
            if cob & (1 << 31) != 0 {
                continue;
            }
            let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
            let send = match ttype {
                0 => {
                    let data = self.tpdo_data(n);
                    data.is_some() && data != self.tpdo[n].last
                }
                1..=240 => {
                    self.tpdo[n].syncs += 1;
                    if self.tpdo[n].syncs >= u32::from(ttype) {
                        self.tpdo[n].syncs = 0;
                        true
                    } else {
                        false
                    }
                }
                _ => false,
            };
            if send {
                self.send_tpdo(n, cob, now);
            }
        }
    }

    fn tpdo_data(&self, n: usize) -> Option<Vec<u8>> {
        let map = self.mapping(0x1A00 + n as u16)?;
        let values: Vec<u64> = map
            .entries()
            .iter()
            .map(|m| {
                let raw = self.od.get_raw(m.index, m.sub).unwrap_or(&[]);
                let mut b = [0u8; 8];
                let k = raw.len().min(8);
                b[..k].copy_from_slice(&raw[..k]);
                let v = u64::from_le_bytes(b);
                if m.bits >= 64 {
                    v
                } else {
                    v & ((1u64 << m.bits) - 1)
                }
            })
            .collect();
        map.encode(&values).ok()
    }

    fn send_tpdo(&mut self, n: usize, cob: u32, now: Duration) {
        if let Some(data) = self.tpdo_data(n) {
            self.outbox.push(Frame::data((cob & 0x7FF) as u16, &data));
            self.tpdo[n].last = Some(data);
            self.tpdo[n].last_sent = Some(now);
        }
    }

    // ----- writes ------------------------------------------------------------------

    fn mode(&self) -> i8 {
        self.od.get_i8(obj::MODES_OF_OPERATION, 0).unwrap_or(0)
    }

    fn on_written(&mut self, index: u16, sub: u8, now: Duration) {
        match (index, sub) {
            (obj::CONTROLWORD, 0) => {
                let cw = self.od.get_u16(index, 0).unwrap_or(0);
                self.apply_controlword(cw);
            }
            (obj::MODES_OF_OPERATION, 0) => {
                let m = self.mode();
                let _ = self.od.set_i8(obj::MODES_OF_OPERATION_DISPLAY, 0, m);
                // A mode change stops whatever the old mode was doing.
                if !matches!(self.motion, Motion::Ramp { .. }) {
                    self.motion = Motion::Hold;
                    self.demand.v = 0.0;
                    self.demand.a = 0.0;
                }
                self.ipm.active = false;
            }
            (obj::PRODUCER_HEARTBEAT_TIME, 0) => {
                let ms = self.od.get_u16(index, 0).unwrap_or(0);
                self.hb.set_period(Duration::from_millis(u64::from(ms)));
            }
            (obj::CONSUMER_HEARTBEAT_TIME, _) => {
                self.consumer = HeartbeatConsumer::new();
                for s in 1..=4 {
                    let v = self.od.get_u32(index, s).unwrap_or(0);
                    if let Some((node, ms)) = parse_consumer_entry(v)
                        && ms > 0
                    {
                        self.consumer
                            .watch(node, Duration::from_millis(u64::from(ms)), now);
                    }
                }
            }
            (obj::IPM_DATA_RECORD, 0) => {
                let raw = self
                    .od
                    .get_raw(index, 0)
                    .map(|b| b.to_vec())
                    .unwrap_or_default();
                if let Ok(r) = PvtRecord::from_bytes(&raw) {
                    self.push_record(r);
                }
            }
            (obj::INTERPOLATION_DATA_CONFIG, obj::IPM_BUFFER_CLEAR_SUB) => {
                let v = self.od.get_u8(index, sub).unwrap_or(0);
                if v == 0 {
                    self.ipm.buf.clear();
                    self.ipm.errors = 0;
                    self.ipm.enabled.store(false, Ordering::Relaxed);
                    if self.ipm.active {
                        self.ipm.active = false;
                        self.start_ramp(AfterStop::Hold);
                    }
                } else {
                    self.ipm.enabled.store(true, Ordering::Relaxed);
                }
            }
            (0x1800..=0x1803, _) | (0x1A00..=0x1A03, _) => {
                let n = usize::from(index & 0x3);
                self.tpdo[n] = TpdoRun::default();
            }
            _ => {}
        }
    }

    fn push_record(&mut self, r: PvtRecord) {
        if !self.ipm.enabled.load(Ordering::Relaxed) {
            return;
        }
        if self.ipm.buf.len() >= IPM_BUFFER_SIZE {
            self.ipm.errors |= 1 << 9;
            self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
            return;
        }
        self.ipm.buf.push_back(r);
    }

    fn apply_controlword(&mut self, cw: u16) {
        let prev_cw = self.dsm.last_controlword();
        let applied = self.dsm.apply_controlword(cw);
        let (from, to) = (applied.from, applied.to);
        if from == State::Fault && to == State::SwitchOnDisabled {
            // Fault reset: errors cleared, EMCY "error reset".
            let _ = self.od.set_u8(obj::ERROR_REGISTER, 0, 0);
            self.ipm.errors = 0;
            self.following_error_flag = false;
            self.emcy(codes::RESET, 0);
        }
        if to == State::OperationEnabled && from != State::OperationEnabled {
            self.hold_here();
            self.motion = Motion::Hold;
            self.target_reached = false;
            if self.mode() == 3 {
                self.motion = Motion::Pvm;
            }
        }
        if to == State::QuickStopActive && from != State::QuickStopActive {
            self.ipm.active = false;
            self.start_ramp(AfterStop::QuickStop);
        }
        if !self.dsm.is_power_enabled() {
            self.ipm.active = false;
            self.motion = Motion::Hold;
            self.hold_here();
        }
        if to != State::OperationEnabled {
            return;
        }
        let bit4_rising = applied.rising & 0x0010 != 0;
        let bit4_falling = prev_cw & 0x0010 != 0 && cw & 0x0010 == 0;
        match self.mode() {
            7 if bit4_rising => self.ipm_start(),
            7 if bit4_falling && self.ipm.active => {
                self.ipm.active = false;
                self.start_ramp(AfterStop::Hold);
            }
            6 if bit4_rising => self.homing_start(),
            3 if !matches!(self.motion, Motion::Ramp { .. }) => self.motion = Motion::Pvm,
            8 if from != State::OperationEnabled => {
                let p = self.demand.p;
                let _ = self.od.set_i32(obj::TARGET_POSITION, 0, p.round() as i32);
                self.motion = Motion::Csp {
                    from: p,
                    to: p,
                    t_ms: 0.0,
                };
            }
            _ => {}
        }
    }

    fn hold_here(&mut self) {
        self.demand = Demand {
            p: self.pos + self.offset,
            v: 0.0,
            a: 0.0,
        };
    }

    fn start_ramp(&mut self, then: AfterStop) {
        let decel = match then {
            AfterStop::Hold if self.mode() == 3 => {
                self.rpm_s_to_qc_s2(self.u32_or(obj::PROFILE_DECELERATION, 0, 10_000))
            }
            _ => self.rpm_s_to_qc_s2(self.u32_or(obj::QUICK_STOP_DECELERATION, 0, 10_000)),
        };
        self.motion = Motion::Ramp { decel, then };
    }

    fn u32_or(&self, index: u16, sub: u8, default: u32) -> u32 {
        self.od.get_u32(index, sub).unwrap_or(default)
    }

    fn rpm_to_qc_s(&self, rpm: f64) -> f64 {
        rpm * self.cfg.qc_per_rev / 60.0
    }

    fn rpm_s_to_qc_s2(&self, rpm_s: u32) -> f64 {
        self.rpm_to_qc_s(f64::from(rpm_s.max(1)))
    }

    // ----- faults ------------------------------------------------------------------

    fn error_register(&self) -> u8 {
        self.od.get_u8(obj::ERROR_REGISTER, 0).unwrap_or(0)
    }

    fn emcy(&mut self, code: u16, reg: u8) {
        let _ = self.od.set_u8(obj::ERROR_REGISTER, 0, reg);
        self.outbox
            .push(Emergency::new(self.cfg.node, code, reg).to_frame());
    }

    fn raise_fault(&mut self, code: u16, reg_bits: u8) {
        if matches!(self.dsm.state(), State::Fault | State::FaultReactionActive) {
            return;
        }
        let reg = self.error_register() | register::GENERIC | reg_bits;
        self.emcy(code, reg);
        if code == codes::FOLLOWING_ERROR {
            self.following_error_flag = true;
        }
        let powered = self.dsm.is_power_enabled();
        self.dsm.fault();
        self.ipm.active = false;
        if powered && !self.stalled {
            // Fault reaction: quick stop ramp, then the power stage goes off.
            self.start_ramp(AfterStop::Fault);
        } else {
            self.dsm.fault_reaction_complete();
            self.motion = Motion::Hold;
            self.hold_here();
        }
    }

    // ----- IPM ---------------------------------------------------------------------

    fn ipm_start(&mut self) {
        if self.cfg.family != DriveFamily::Epos2 {
            return;
        }
        if !self.ipm.enabled.load(Ordering::Relaxed) || self.ipm.buf.len() < 2 {
            if self.ipm.buf.first_is_end() {
                self.target_reached = true;
                return;
            }
            self.ipm.errors |= 1 << 8;
            self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
            return;
        }
        self.ipm.active = true;
        self.ipm.seg_ms = 0.0;
        self.target_reached = false;
        self.motion = Motion::Ipm;
    }

    fn ipm_step(&mut self, dt_ms: f64) {
        self.ipm.seg_ms += dt_ms;
        loop {
            let Some(&r0) = self.ipm.buf.front() else {
                self.ipm_underflow();
                return;
            };
            if r0.time_ms() == 0 {
                // The final record: the motion ends here, cleanly.
                self.demand = Demand {
                    p: f64::from(r0.position_qc()),
                    v: 0.0,
                    a: 0.0,
                };
                self.ipm.buf.pop_front();
                self.ipm.active = false;
                self.target_reached = true;
                self.motion = Motion::Hold;
                return;
            }
            let Some(&r1) = self.ipm.buf.get(1) else {
                self.ipm_underflow();
                return;
            };
            let h = f64::from(r0.time_ms());
            if self.ipm.seg_ms >= h {
                self.ipm.seg_ms -= h;
                self.ipm.buf.pop_front();
                continue;
            }
            self.demand = hermite(r0, r1, self.ipm.seg_ms, self.cfg.qc_per_rev);
            return;
        }
    }

    fn ipm_underflow(&mut self) {
        self.ipm.errors |= 1 << 8;
        self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
    }

    fn buffer_status(&self) -> u16 {
        let n = self.ipm.buf.len();
        let under = usize::from(self.od.get_u16(obj::IPM_BUFFER_STATUS, 2).unwrap_or(4));
        let over = usize::from(self.od.get_u16(obj::IPM_BUFFER_STATUS, 3).unwrap_or(60));
        let enabled = self.ipm.enabled.load(Ordering::Relaxed);
        let mut s = self.ipm.errors;
        if enabled && n < under {
            s |= 1 << 0;
        }
        if n > over {
            s |= 1 << 1;
        }
        if enabled {
            s |= 1 << 14;
        }
        if self.ipm.active {
            s |= 1 << 15;
        }
        s
    }

    /// 0x20C4 sub1 as [`BufferStatus`].
    pub fn ipm_buffer_status(&self) -> BufferStatus {
        BufferStatus(self.buffer_status())
    }

    // ----- homing ------------------------------------------------------------------

    fn homing_start(&mut self) {
        self.homing_attained = false;
        self.homing_error = false;
        self.target_reached = false;
        let method = self.od.get_i8(obj::HOMING_METHOD, 0).unwrap_or(0);
        match method {
            35 | 37 => {
                let home = f64::from(self.od.get_i32(obj::HOME_POSITION, 0).unwrap_or(0));
                self.set_reference(home);
            }
            -4 | -2 | 17 | 1 => self.motion = Motion::Homing(HomingPhase::Search { dir: -1.0 }),
            -3 | -1 | 18 | 2 => self.motion = Motion::Homing(HomingPhase::Search { dir: 1.0 }),
            _ => {
                self.homing_error = true;
                self.target_reached = true;
            }
        }
    }

    /// The reported position becomes `home` here; homing attained.
    fn set_reference(&mut self, home: f64) {
        self.offset = home - self.pos;
        self.hold_here();
        self.motion = Motion::Hold;
        self.homing_attained = true;
        self.referenced = true;
        self.target_reached = true;
    }

    fn homing_step(&mut self, phase: HomingPhase, dt: f64) {
        let accel = self.rpm_s_to_qc_s2(self.u32_or(obj::HOMING_ACCELERATION, 0, 1000));
        match phase {
            HomingPhase::Search { dir } => {
                let speed = self.rpm_to_qc_s(f64::from(self.u32_or(obj::HOMING_SPEEDS, 1, 100)));
                self.ramp_velocity(dir * speed, accel, dt);
                let end = if dir < 0.0 {
                    self.cfg.ends_qc[0]
                } else {
                    self.cfg.ends_qc[1]
                };
                // The current threshold (or the switch) is reached at the end.
                if (self.pos - end) * dir >= -0.5 {
                    let off = f64::from(self.od.get_i32(obj::HOME_OFFSET, 0).unwrap_or(0));
                    self.demand.p = self.pos + self.offset;
                    self.demand.v = 0.0;
                    self.demand.a = 0.0;
                    if off == 0.0 {
                        let home = f64::from(self.od.get_i32(obj::HOME_POSITION, 0).unwrap_or(0));
                        self.set_reference(home);
                    } else {
                        // Move away from the end by the home offset.
                        let away = -dir;
                        self.motion = Motion::Homing(HomingPhase::Offset {
                            target: self.pos + away * off.abs(),
                            dir: away,
                        });
                    }
                }
            }
            HomingPhase::Offset { target, dir } => {
                let speed = self.rpm_to_qc_s(f64::from(self.u32_or(obj::HOMING_SPEEDS, 2, 10)));
                let left = (target - (self.demand.p - self.offset)) * dir;
                // Slow down to arrive at rest.
                let v_max = (2.0 * accel * left.max(0.0)).sqrt().min(speed);
                self.ramp_velocity(dir * v_max, accel, dt);
                if left <= 0.5 {
                    self.demand.p = target + self.offset;
                    self.demand.v = 0.0;
                    self.demand.a = 0.0;
                    if (self.pos - target).abs() < 1.0 {
                        let home = f64::from(self.od.get_i32(obj::HOME_POSITION, 0).unwrap_or(0));
                        self.set_reference(home);
                    }
                }
            }
        }
    }

    /// Moves the demand velocity towards `target` (qc/s) at `accel` (qc/s^2).
    fn ramp_velocity(&mut self, target: f64, accel: f64, dt: f64) {
        let dv = (target - self.demand.v).clamp(-accel * dt, accel * dt);
        let v0 = self.demand.v;
        self.demand.v += dv;
        self.demand.a = dv / dt;
        self.demand.p += 0.5 * (v0 + self.demand.v) * dt;
    }

    // ----- CSP (EPOS4) -------------------------------------------------------------

    fn csp_on_sync(&mut self) {
        if self.dsm.state() != State::OperationEnabled {
            return;
        }
        let target = f64::from(self.od.get_i32(obj::TARGET_POSITION, 0).unwrap_or(0));
        self.motion = Motion::Csp {
            from: self.demand.p,
            to: target,
            t_ms: 0.0,
        };
    }

    // ----- time --------------------------------------------------------------------

    /// Advances the drive by `dt` (the rig's tick): heartbeat consumer, the active mode's
    /// set-point, the position loop, the following error check.
    pub fn step(&mut self, now: Duration, dt: Duration) {
        if !self.booted {
            return;
        }
        let dt_s = dt.as_secs_f64();
        for ev in self.consumer.poll(now) {
            if let HeartbeatEvent::Lost { .. } = ev {
                self.on_master_lost();
            }
        }
        if self.dsm.state() == State::FaultReactionActive
            && !matches!(self.motion, Motion::Ramp { .. })
        {
            self.dsm.fault_reaction_complete();
        }
        if self.dsm.is_power_enabled() {
            let start = self.demand;
            self.setpoint_step(dt_s);
            // A jump of the set-point (homing reference, enable) is not interpolated.
            let start = if (start.p - self.demand.p).abs() > 1e6 {
                self.demand
            } else {
                start
            };
            self.loop_step(dt_s, start);
            self.check_following_error();
        } else {
            // Non-backdrivable drivetrain: a disabled axis stays where it is.
            self.vel = 0.0;
            self.acc = 0.0;
            self.hold_here();
        }
        let vel_rpm = self.vel * 60.0 / self.cfg.qc_per_rev;
        // Averaged values: two first-order stages of 5 ms for the current (it also smooths
        // the acceleration steps of PVT splines at their knots), one of 10 ms for velocity.
        let k = (dt_s / CURRENT_AVG_STAGE_S).min(1.0);
        self.current_avg1_ma += k * (self.current_ma - self.current_avg1_ma);
        self.current_avg_ma += k * (self.current_avg1_ma - self.current_avg_ma);
        let k = (dt_s / 0.01).min(1.0);
        self.vel_avg += k * (vel_rpm - self.vel_avg);
    }

    fn setpoint_step(&mut self, dt: f64) {
        let halt = self.dsm.last_controlword() & controlword::HALT != 0;
        match self.motion {
            Motion::Hold => {
                self.demand.v = 0.0;
                self.demand.a = 0.0;
            }
            Motion::Ipm => {
                if halt {
                    self.ipm.active = false;
                    self.start_ramp(AfterStop::Hold);
                } else {
                    self.ipm_step(dt * 1000.0);
                }
            }
            Motion::Pvm => {
                let target = if halt {
                    0.0
                } else {
                    let rpm = f64::from(self.od.get_i32(obj::TARGET_VELOCITY, 0).unwrap_or(0));
                    let max = f64::from(self.u32_or(obj::MAX_PROFILE_VELOCITY, 0, 25_000));
                    self.rpm_to_qc_s(rpm.clamp(-max, max))
                };
                let speeding_up = target.abs() > self.demand.v.abs()
                    && target.signum() * self.demand.v.signum() >= 0.0;
                let rate = if speeding_up {
                    self.rpm_s_to_qc_s2(self.u32_or(obj::PROFILE_ACCELERATION, 0, 10_000))
                } else {
                    self.rpm_s_to_qc_s2(self.u32_or(obj::PROFILE_DECELERATION, 0, 10_000))
                };
                self.ramp_velocity(target, rate, dt);
                self.target_reached = (self.demand.v - target).abs() < 1e-9;
            }
            Motion::Homing(phase) => {
                if halt {
                    self.start_ramp(AfterStop::Hold);
                } else {
                    self.homing_step(phase, dt);
                }
            }
            Motion::Csp { from, to, t_ms } => {
                let period = f64::from(
                    self.od
                        .get_u8(obj::INTERPOLATION_TIME_PERIOD, 1)
                        .unwrap_or(1)
                        .max(1),
                );
                let t = (t_ms + dt * 1000.0).min(period);
                let v = (to - from) / (period / 1000.0);
                self.demand = Demand {
                    p: from + (to - from) * t / period,
                    v: if t < period { v } else { 0.0 },
                    a: 0.0,
                };
                self.motion = Motion::Csp { from, to, t_ms: t };
            }
            Motion::Ramp { decel, then } => {
                self.ramp_velocity(0.0, decel, dt);
                if self.demand.v == 0.0 {
                    self.demand.a = 0.0;
                    self.target_reached = true;
                    match then {
                        AfterStop::Hold => {
                            self.motion = if self.mode() == 3 {
                                Motion::Pvm
                            } else {
                                Motion::Hold
                            };
                        }
                        AfterStop::QuickStop => {
                            self.motion = Motion::Hold;
                            self.dsm.quick_stop_complete();
                        }
                        AfterStop::Fault => {
                            self.motion = Motion::Hold;
                            self.dsm.fault_reaction_complete();
                        }
                    }
                }
            }
        }
    }

    /// Critically damped second-order loop with velocity and acceleration feed-forward,
    /// integrated in 4 sub-steps (semi-implicit Euler).
    fn loop_step(&mut self, dt: f64, start: Demand) {
        if self.stalled {
            self.vel = 0.0;
            self.acc = 0.0;
            return;
        }
        let wn = std::f64::consts::TAU * self.cfg.bandwidth_hz;
        let end = self.demand;
        let n = 4;
        let h = dt / f64::from(n);
        let mut acc_sum = 0.0;
        for k in 1..=n {
            // The set-point moves within the tick too (linear between tick ends), so the
            // loop sees no staircase and the acceleration no ripple.
            let f = f64::from(k) / f64::from(n);
            let lerp = |a: f64, b: f64| a + (b - a) * f;
            let (dp, dv, da) = (
                lerp(start.p, end.p) - self.offset,
                lerp(start.v, end.v),
                lerp(start.a, end.a),
            );
            let a = da + wn * wn * (dp - self.pos) + 2.0 * wn * (dv - self.vel);
            self.vel += a * h;
            self.pos += self.vel * h;
            acc_sum += a;
            if self.cfg.hard_stops {
                let [lo, hi] = self.cfg.ends_qc;
                if self.pos < lo || self.pos > hi {
                    self.pos = self.pos.clamp(lo, hi);
                    self.vel = 0.0;
                }
            }
        }
        self.acc = acc_sum / f64::from(n);
    }

    fn check_following_error(&mut self) {
        if self.dsm.state() != State::OperationEnabled {
            return;
        }
        let window = self.u32_or(obj::FOLLOWING_ERROR_WINDOW, 0, 2000);
        let err = (self.demand.p - self.position_qc()).abs();
        if window != 0 && err > f64::from(window) {
            self.raise_fault(codes::FOLLOWING_ERROR, register::DEVICE_PROFILE);
        }
    }

    fn on_master_lost(&mut self) {
        let option = self
            .od
            .get_i16(obj::ABORT_CONNECTION_OPTION, 0)
            .unwrap_or(1);
        if option == 0 {
            return;
        }
        let reg = self.error_register() | register::GENERIC | register::COMMUNICATION;
        if option == 2 {
            // Disable voltage at once, then fault.
            self.dsm.fault();
            self.dsm.fault_reaction_complete();
            self.emcy(codes::HEARTBEAT, reg);
            self.motion = Motion::Hold;
            self.hold_here();
            return;
        }
        // 1 (fault) and 3 (quick stop): decelerate with the quick stop ramp, then fault.
        self.raise_fault(codes::HEARTBEAT, register::COMMUNICATION);
    }

    // ----- frames out --------------------------------------------------------------

    /// After [`step`](Self::step) and the rig's current update: boot-up, heartbeat,
    /// event-driven TPDOs (on change, respecting inhibit time; event timer).
    pub fn publish(&mut self, now: Duration) {
        if !self.booted {
            self.booted = true;
            self.dsm.init_complete();
            let f = self.nmt.boot();
            self.after_boot(f);
        }
        if !self.heartbeat_muted
            && let Some(f) = self.hb.poll(now)
        {
            self.outbox.push(f);
        }
        self.refresh_od();
        if self.nmt.state() != NmtState::Operational {
            return;
        }
        for n in 0..TPDOS {
            let comm = 0x1800 + n as u16;
            let cob = self.od.get_u32(comm, 1).unwrap_or(1 << 31);
            let ttype = self.od.get_u8(comm, 2).unwrap_or(255);
            if cob & (1 << 31) != 0 || ttype < 254 {
                continue;
            }
            let inhibit =
                Duration::from_micros(100 * u64::from(self.od.get_u16(comm, 3).unwrap_or(0)));
            let timer = Duration::from_millis(u64::from(self.od.get_u16(comm, 5).unwrap_or(0)));
            let run = &self.tpdo[n];
            if run.last_sent.is_some_and(|t| now < t + inhibit) {
                continue;
            }
            let data = self.tpdo_data(n);
            let changed = data.is_some() && data != run.last;
            let timer_due = !timer.is_zero() && run.last_sent.is_none_or(|t| now >= t + timer);
            if changed || timer_due {
                self.send_tpdo(n, cob, now);
            }
        }
    }

    fn compose_statusword(&self) -> u16 {
        let mut extra = 0u16;
        if self.dsm.is_power_enabled() {
            extra |= 1 << 4; // voltage enabled
        }
        extra |= 1 << 9; // remote
        if self.target_reached {
            extra |= 1 << 10;
        }
        let mode = self.mode();
        match mode {
            7 if self.ipm.active => extra |= 1 << 12,
            6 => {
                if self.homing_attained {
                    extra |= 1 << 12;
                }
                if self.homing_error {
                    extra |= 1 << 13;
                }
            }
            // PVM bit 12: speed is zero.
            3 if self.vel.abs() < 1.0 => extra |= 1 << 12,
            // CSP bit 12: the drive follows the target.
            8 if self.dsm.state() == State::OperationEnabled => extra |= 1 << 12,
            _ => {}
        }
        if matches!(mode, 7 | 8) && self.following_error_flag {
            extra |= 1 << 13;
        }
        if self.referenced {
            extra |= 1 << 15;
        }
        self.dsm.statusword(extra)
    }

    fn refresh_od(&mut self) {
        let sw = self.compose_statusword();
        let od = &mut self.od;
        let _ = od.set_u16(obj::STATUSWORD, 0, sw);
        let clamp32 = |v: f64| v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let clamp16 = |v: f64| v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        let pos = self.pos + self.offset;
        let _ = od.set_i32(obj::POSITION_ACTUAL, 0, clamp32(pos));
        let rpm = self.vel * 60.0 / self.cfg.qc_per_rev;
        let _ = od.set_i32(obj::VELOCITY_ACTUAL, 0, clamp32(rpm));
        let _ = od.set_i32(obj::VELOCITY_ACTUAL_AVERAGED, 0, clamp32(self.vel_avg));
        let _ = od.set_i16(obj::CURRENT_ACTUAL, 0, clamp16(self.current_ma));
        let _ = od.set_i16(
            obj::CURRENT_ACTUAL_AVERAGED,
            0,
            clamp16(self.current_avg_ma),
        );
        let _ = od.set_i16(obj::FOLLOWING_ERROR_ACTUAL, 0, clamp16(self.demand.p - pos));
        if self.cfg.family == DriveFamily::Epos2 {
            let bs = self.buffer_status();
            let used = self.ipm.buf.len() as u16;
            let od = &mut self.od;
            let _ = od.set_u16(obj::IPM_BUFFER_STATUS, 1, bs);
            let _ = od.set_u16(
                obj::INTERPOLATION_DATA_CONFIG,
                obj::IPM_USED_ENTRIES_SUB,
                used,
            );
        } else {
            let rated = f64::from(self.od.get_u32(0x6076, 0).unwrap_or(257).max(1));
            let torque_mnm = self.current_ma * self.cfg.torque_constant_nm_per_a;
            let _ = self.od.set_i16(
                obj::TORQUE_ACTUAL_EPOS4,
                0,
                clamp16(torque_mnm / rated * 1000.0),
            );
        }
    }
}

trait FirstIsEnd {
    fn first_is_end(&self) -> bool;
}

impl FirstIsEnd for VecDeque<PvtRecord> {
    fn first_is_end(&self) -> bool {
        self.front().is_some_and(|r| r.time_ms() == 0)
    }
}

/// The PVT cubic Hermite segment from r0 to r1 at `t_ms` into it: position (qc), velocity
/// (qc/s), acceleration (qc/s^2).
fn hermite(r0: PvtRecord, r1: PvtRecord, t_ms: f64, qc_per_rev: f64) -> Demand {
    let h = f64::from(r0.time_ms()) / 1000.0;
    let s = (t_ms / 1000.0 / h).clamp(0.0, 1.0);
    let to_qc_s = qc_per_rev / 60.0;
    let (p0, p1) = (f64::from(r0.position_qc()), f64::from(r1.position_qc()));
    let (m0, m1) = (
        f64::from(r0.velocity_rpm()) * to_qc_s * h,
        f64::from(r1.velocity_rpm()) * to_qc_s * h,
    );
    let (s2, s3) = (s * s, s * s * s);
    let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * m1;
    let dp = (6.0 * s2 - 6.0 * s) * p0
        + (3.0 * s2 - 4.0 * s + 1.0) * m0
        + (-6.0 * s2 + 6.0 * s) * p1
        + (3.0 * s2 - 2.0 * s) * m1;
    let ddp = (12.0 * s - 6.0) * p0
        + (6.0 * s - 4.0) * m0
        + (-12.0 * s + 6.0) * p1
        + (6.0 * s - 2.0) * m1;
    Demand {
        p,
        v: dp / h,
        a: ddp / (h * h),
    }
}
