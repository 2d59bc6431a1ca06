//! One simulated maxon EPOS2 (or EPOS4) drive, sans-I/O: frames in through
//! [`SimDrive::on_frame`], time in through [`SimDrive::step`] and [`SimDrive::publish`],
//! frames out through [`SimDrive::drain_outbox`]. It owns the motor's position loop; the
//! rig moves the manipulator with it and feeds back the current the motion needs.
//!
//! Units inside: positions in qc, velocities in qc/s, accelerations in qc/s^2, all at the
//! motor. `pos` is the physical motor position (0 where the joint is at 0); the reported
//! position 0x6064 is `pos + offset` (homing changes `offset`).

mod bus;
mod csp;
mod homing;
mod ipm;
mod position_loop;
mod pvm;

use crate::can::Frame;
use crate::canopen::NodeId;
use crate::canopen::cia402::{DriveStateMachine, State, controlword};
use crate::canopen::emcy::{Emergency, codes, error_register as register};
use crate::canopen::epos::PvtRecord;
use crate::canopen::epos::objects as obj;
use crate::canopen::heartbeat::{
    HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer, parse_consumer_entry,
};
use crate::canopen::nmt::{NmtSlave, NmtState};
use crate::canopen::sdo::{ObjectDictionary, SdoServer};
use crate::sim::od::{self, DriveFamily, OdParams};
use homing::HomingPhase;
use ipm::Ipm;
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
    /// 0x1018 sub1: maxon, unless a test puts another maker's drive on the bus.
    pub vendor_id: u32,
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
            vendor_id: crate::canopen::epos::MAXON_VENDOR_ID,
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
enum Motion {
    /// Following a fixed demand (or disabled).
    Hold,
    Ipm,
    Pvm,
    Homing(HomingPhase),
    /// Cyclic synchronous position: from `from` to `to` over the interpolation period,
    /// `t_ms` into it; `next` the target latched at the last SYNC for the next cycle;
    /// `locked` once a SYNC has set the drive's cycle.
    Csp {
        from: f64,
        to: f64,
        t_ms: f64,
        next: Option<f64>,
        locked: bool,
    },
    Ramp {
        decel: f64,
        then: AfterStop,
    },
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
    /// An object whose value this drive keeps whatever is written (see [`SimDrive::pin_object`]).
    pinned: Option<(u16, u8, Vec<u8>)>,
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
    /// A current the motor draws whatever its load (see [`SimDrive::force_current_ma`]).
    forced_current_ma: Option<f64>,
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
        // An incremental encoder counts from 0 at power-on: the drive reports 0 wherever
        // the axis stands until homing sets the reference (a master that reads positions
        // before the homed ones arrive reads these).
        let offset = -pos;
        SimDrive {
            od,
            sdo: SdoServer::new(node),
            sdo_refused: None,
            pinned: None,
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
                p: pos + offset,
                ..Demand::default()
            },
            pos,
            vel: 0.0,
            acc: 0.0,
            offset,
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
            forced_current_ma: None,
            outbox: Vec::new(),
            cfg,
        }
    }

    fn od_params(cfg: &DriveConfig) -> OdParams {
        OdParams {
            node: cfg.node,
            family: cfg.family,
            vendor_id: cfg.vendor_id,
            encoder_pulses: (cfg.qc_per_rev / 4.0).round() as u32,
            following_error_window_qc: cfg.following_error_window_qc,
            rated_torque_mnm: cfg.rated_torque_mnm,
        }
    }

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

    /// The motor current the motion takes (mA), from the manipulator's dynamics. A
    /// disabled power stage reads 0.
    pub fn set_current_ma(&mut self, ma: f64) {
        let ma = self.forced_current_ma.unwrap_or(ma);
        self.current_ma = if self.dsm.is_power_enabled() && ma.is_finite() {
            ma
        } else {
            0.0
        };
    }

    /// From now on the motor draws `ma` whenever its power stage is on, whatever the load
    /// asks (a load the model does not have: a binding gear, a test weight); `None` gives
    /// the load back its say.
    pub fn force_current_ma(&mut self, ma: Option<f64>) {
        self.forced_current_ma = ma;
    }

    /// Puts another maker's id in 0x1018 sub1 (it survives resets: it is the drive's).
    pub fn set_vendor_id(&mut self, vendor_id: u32) {
        self.cfg.vendor_id = vendor_id;
        let _ = self.od.set_raw(obj::IDENTITY, 1, &vendor_id.to_le_bytes());
    }

    /// Forces a drive fault now: EMCY, fault reaction (quick stop ramp), fault.
    pub fn inject_fault(&mut self, fault: InjectedFault) {
        let reg = match fault {
            InjectedFault::OverCurrent => register::CURRENT,
            InjectedFault::FollowingError => register::DEVICE_PROFILE,
            _ => register::MANUFACTURER,
        };
        self.raise_fault(fault.code(), reg);
    }

    /// Answers every SDO request on `index` with abort `code` (None: answer normally), as a
    /// drive whose firmware lacks the object or refuses the value.
    pub fn refuse_sdo(&mut self, refused: Option<(u16, u32)>) {
        self.sdo_refused = refused;
    }

    /// Keeps `value` in `index:sub` whatever a master writes there, acknowledging the
    /// write, as a drive whose parameter is locked by its commissioning tool would (`None`:
    /// writes are stored again).
    pub fn pin_object(&mut self, pinned: Option<(u16, u8, Vec<u8>)>) {
        if let Some((index, sub, value)) = &pinned {
            let _ = self.od.set_raw(*index, *sub, value);
        }
        self.pinned = pinned;
    }

    /// Stops (or resumes) producing heartbeats, as a drive whose CAN link died would.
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
                    next: None,
                    locked: false,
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
            self.check_software_limits();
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

    /// The set-point of the motion the drive is in, one tick on.
    fn setpoint_step(&mut self, dt: f64) {
        let halt = self.dsm.last_controlword() & controlword::HALT != 0;
        match self.motion {
            Motion::Hold => {
                self.demand.v = 0.0;
                self.demand.a = 0.0;
            }
            Motion::Ipm => self.ipm_setpoint(dt, halt),
            Motion::Pvm => self.pvm_setpoint(dt, halt),
            Motion::Homing(phase) => self.homing_setpoint(phase, dt, halt),
            Motion::Csp { .. } => self.csp_setpoint(dt),
            Motion::Ramp { decel, then } => self.ramp_setpoint(decel, then, dt),
        }
    }

    /// A deceleration to rest, then what the stop leads to.
    fn ramp_setpoint(&mut self, decel: f64, then: AfterStop, dt: f64) {
        self.ramp_velocity(0.0, decel, dt);
        if self.demand.v != 0.0 {
            return;
        }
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

    /// The current actual value the drive reports (its family's object), mA.
    pub fn current_reported_ma(&self) -> f64 {
        self.reported(self.cfg.family.firmware().actual.current)
    }

    /// The averaged current the drive reports (0x2027 on an EPOS2, 0x30D1 sub1 on an
    /// EPOS4), mA.
    pub fn current_averaged_reported_ma(&self) -> f64 {
        self.reported(self.cfg.family.firmware().actual.current_averaged)
    }
}
