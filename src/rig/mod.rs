//! The rig as the console sees it: six EPOS drives on one CAN bus behind a cheap,
//! cloneable [`Rig`] handle. One task owns the transport and the sans-I/O state
//! machines (SDO clients, heartbeat producer/consumer, SYNC, CiA 402, trajectory
//! streamers); the handle talks to it over channels. Watchdogs run in that task, so a
//! lost heartbeat, an EMCY, a following error, an IPM buffer error, bus-off or a lost
//! transport quick-stops every axis without waiting for the console.
//!
//! PDO layout (EPOS2 default COB-IDs, installed in pre-operational at connect):
//! - RPDO1 `0x200+id`: mode of operation 0x6060 (8) + controlword 0x6040 (16), event
//!   (mode first: entries apply in mapping order, so each controlword acts in its mode).
//! - RPDO2 `0x300+id`: EPOS2 0x20C1 PVT record (64), event; EPOS4 0x607A target (32), SYNC.
//! - RPDO3 `0x400+id`: target velocity 0x60FF (32), event (jog).
//! - TPDO1 `0x180+id`: statusword 0x6041 (16) + EPOS2 0x20C4 sub1 buffer status (16),
//!   event with 1 ms inhibit time.
//! - TPDO2 `0x280+id`: position actual 0x6064 (32) + EPOS2 current actual 0x6078 (16) /
//!   EPOS4 averaged current 0x30D1 sub1 (32), every SYNC.
//!
//! What differs between the families lives in `canopen::epos::DriveFamily`.
//! - RPDO4, TPDO3, TPDO4 disabled.

mod axis;
mod beat;
mod core;
mod layout;
mod stop;
mod streamed;
mod trajectory;

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{broadcast, mpsc, oneshot, watch};

use crate::can::CanTransport;
/// The frames of [`RigEvent::Frame`].
pub use crate::can::{Frame, FrameKind};
/// A drive's CiA 402 state, as the rig reports it.
pub use crate::canopen::cia402::State as DriveState;
use crate::canopen::sdo::AbortCode;
use crate::model::UnlockSet;
use crate::plan::{CheckedPlan, RigStanding};
use crate::profile::Profile;

pub use axis::{AxisConfig, AxisUnits};
pub use layout::{PdoLayout, configuration_writes};
pub use streamed::{
    StreamedError, StreamedPrediction, streamed_joints, streamed_prediction, streamed_torques,
};
pub use trajectory::{TrajectoryError, plan_trajectories, rest_to_rest_trajectory};

/// A jog that is not repeated within this time is stopped (dead-man).
pub const JOG_TIMEOUT_MS: u64 = 300;
/// How long connect waits for the boot-up message of every drive.
pub const BOOT_TIMEOUT_MS: u64 = 3000;
/// Longest homing run before it is declared failed.
pub const HOMING_TIMEOUT_MS: u64 = 120_000;
/// Quick stop deceleration written to 0x6085 (rpm/s at the motor; 5x the EPOS2 default):
/// 2000 rpm (a carriage at 0.16 m/s) stops in 40 ms, so the drive's own heartbeat watchdog
/// (150 ms) plus this ramp stays within 200 ms when the console cannot reach the drives.
pub const QUICK_STOP_DECELERATION_RPM_S: u32 = 50_000;
/// Profile acceleration and deceleration for jogs and halts (0x6083/0x6084, rpm/s).
pub const PROFILE_ACCELERATION_RPM_S: u32 = 10_000;
/// Capacity of the event broadcast: a console that lags further loses events (`Lagged`).
pub const EVENT_CAPACITY: usize = 8192;

/// What the rig is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RigState {
    Connecting,
    /// Configured and operational, not homed.
    Connected,
    Homing,
    /// Homed and standing still.
    Ready,
    Jogging,
    /// A rest-to-rest move (`move_to`).
    Moving,
    Executing,
    /// Halted by `stop` (homing still valid).
    Stopped,
    /// A watchdog quick-stopped every axis; `fault_reset` to go on.
    Faulted,
    EStopped,
    Disconnected,
}

impl std::fmt::Display for RigState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            RigState::Connecting => "connecting",
            RigState::Connected => "connected",
            RigState::Homing => "homing",
            RigState::Ready => "ready",
            RigState::Jogging => "jogging",
            RigState::Moving => "moving",
            RigState::Executing => "executing",
            RigState::Stopped => "stopped",
            RigState::Faulted => "faulted",
            RigState::EStopped => "e-stopped",
            RigState::Disconnected => "disconnected",
        };
        f.write_str(s)
    }
}

/// Measured and commanded joint values at one SYNC. Joint units: rad for theta1..3,
/// m for delta1..3; torques in N.m at the joint (screw torque for a prismatic axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample {
    /// Rig clock (s since connect began) of the SYNC these values answer.
    pub t_s: f64,
    pub position: [f64; 6],
    pub velocity: [f64; 6],
    pub current_a: [f64; 6],
    pub torque_nm: [f64; 6],
    /// Where the rig wants each axis at `t_s` (the hold position outside motion).
    pub setpoint: [f64; 6],
    /// The commanded velocity (rad/s or m/s) and acceleration (rad/s^2 or m/s^2): the
    /// derivatives of the records streamed to the drive (0 outside motion).
    pub setpoint_velocity: [f64; 6],
    pub setpoint_acceleration: [f64; 6],
    /// Time on the plan's axis (s since the motion started), during motion.
    pub t_plan_s: Option<f64>,
}

/// Why the rig stopped every axis. `reason` names the drive:
/// `delta1 (node 4): EMCY 0x8611 following error`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RigFault {
    /// 0 for faults of the bus or the transport.
    pub node: u8,
    /// Axis name, or `bus`.
    pub axis: String,
    pub reason: String,
    /// EMCY error code, where there was one.
    pub code: Option<u16>,
    /// The EMCY's error register (0x1001), where there was one.
    pub error_register: Option<u8>,
}

impl std::fmt::Display for RigFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

/// One axis as the status shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisStatus {
    pub name: String,
    pub node: u8,
    /// Moves in this lock pattern (revolute, or an unlocked prismatic axis).
    pub active: bool,
    /// A locked prismatic axis.
    pub locked: bool,
    /// CiA 402 state from the last statusword; `None` before the first.
    pub drive_state: Option<DriveState>,
    pub statusword: u16,
    pub position: f64,
    pub velocity: f64,
    pub current_a: f64,
    pub torque_nm: f64,
    /// Setpoint minus measured position, joint units.
    pub following_error: f64,
}

/// The latest snapshot of the rig.
#[derive(Clone, Debug, PartialEq)]
pub struct RigStatus {
    pub state: RigState,
    pub homed: bool,
    pub axes: [AxisStatus; 6],
    /// Faults since the last fault reset, oldest first.
    pub faults: Vec<RigFault>,
}

/// The outcome of a completed execution.
#[derive(Clone, Debug, PartialEq)]
pub struct ExecutionReport {
    pub duration_s: f64,
    /// Largest |measured torque| per axis (N.m).
    pub peak_measured_torque_nm: [f64; 6],
    /// Largest |setpoint - measured| per axis (joint units).
    pub peak_following_error: [f64; 6],
    /// Sample events emitted during the run.
    pub samples: usize,
    /// The plan's torques and those of the streamed splines, computed before the start.
    pub streamed: Option<StreamedPrediction>,
}

// A joint sample (six axes of measured and commanded values) is the common case at the SYNC
// rate; boxing it would allocate per SYNC.
#[allow(clippy::large_enum_variant)]
/// What the rig reports as it goes.
#[derive(Clone, Debug, PartialEq)]
pub enum RigEvent {
    State(RigState),
    Sample(JointSample),
    Progress {
        t_s: f64,
        total_s: f64,
    },
    Fault(RigFault),
    Stopped {
        reason: String,
    },
    /// Every frame sent (`tx`) and received, with the rig clock.
    Frame {
        tx: bool,
        frame: Frame,
        at_s: f64,
    },
    Log(String),
}

/// Why a rig command failed. Every variant names the drive or object involved.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RigError {
    #[error("{axis} (node {node}): SDO {op} 0x{index:04X}:{sub} aborted: {abort}")]
    Sdo {
        axis: String,
        node: u8,
        op: &'static str,
        index: u16,
        sub: u8,
        abort: AbortCode,
    },
    #[error("timeout: {what} (after {timeout_ms} ms)")]
    Timeout { what: String, timeout_ms: u64 },
    #[error("refused: {0}")]
    Refused(String),
    #[error("faulted: {0}")]
    Faulted(RigFault),
    #[error("{axis} (node {node}): identity 0x1018: {reason}")]
    Identity {
        axis: String,
        node: u8,
        reason: String,
    },
    #[error("{axis} (node {node}): homing failed: {reason}")]
    Homing {
        axis: String,
        node: u8,
        reason: String,
    },
    #[error("{axis}: trajectory: {reason}")]
    Trajectory { axis: String, reason: String },
    #[error(
        "{axis} (node {node}): limit 0x{index:04X}:{sub} reads back {read}, {wrote} was written: the drive does not hold the profile's limit"
    )]
    Limit {
        axis: String,
        node: u8,
        index: u16,
        sub: u8,
        wrote: i64,
        read: i64,
    },
    #[error("stopped: {reason}")]
    Stopped { reason: String },
    #[error("transport {uri}: {reason}")]
    Transport { uri: String, reason: String },
    #[error("the rig task has ended (disconnected)")]
    Gone,
}

type Reply<T> = oneshot::Sender<Result<T, RigError>>;

/// Per-axis drive trajectories ready to stream (see [`plan_trajectories`]).
#[derive(Clone, Debug)]
pub struct MotionSpec {
    /// `None` for axes that do not move (locked prismatic axes).
    pub axes: [Option<crate::canopen::epos::DriveTrajectory>; 6],
    pub duration_s: f64,
    pub what: String,
}

enum Cmd {
    Home(Reply<()>),
    Jog {
        axis: usize,
        velocity: f64,
        reply: Reply<()>,
    },
    JogStop(Reply<()>),
    MoveTo {
        target: [f64; 6],
        duration_s: f64,
        reply: Reply<()>,
    },
    Execute {
        spec: Box<MotionSpec>,
        start: [f64; 6],
        reply: Reply<ExecutionReport>,
    },
    Stop(Reply<()>),
    FaultReset(Reply<()>),
    Disconnect(oneshot::Sender<()>),
    /// Test seam: the rig task handles nothing for this long, as if not scheduled.
    Stall(std::time::Duration),
    /// Test seam: the same, starting right after the task's next SYNC has gone out.
    StallAfterSync(std::time::Duration),
}

/// The handle on a connected rig. Cheap to clone; the rig task ends when
/// [`disconnect`](Rig::disconnect) is called or the last handle is dropped (both
/// disable every drive first).
#[derive(Clone)]
pub struct Rig {
    cmd: mpsc::Sender<Cmd>,
    estop: mpsc::UnboundedSender<String>,
    events: broadcast::Sender<RigEvent>,
    status: watch::Receiver<RigStatus>,
    config: Arc<RigConfig>,
    /// The stop thread, where the transport has a direct write path.
    stop: Option<stop::StopPath>,
    stop_frames: Arc<stop::StopFrames>,
    /// The receiver made with the channel, holding every event since the connect began (its
    /// NMT and configuration frames): the first [`subscribe`](Rig::subscribe) gets it.
    first_events: Arc<std::sync::Mutex<Option<broadcast::Receiver<RigEvent>>>>,
    /// Rig time 0 (what `t_s` and `at_s` of its events count from).
    epoch: tokio::time::Instant,
}

/// What the rig knows from the profile: axes, units, bus settings.
#[derive(Clone, Debug, PartialEq)]
pub struct RigConfig {
    pub axes: [AxisConfig; 6],
    pub unlocked: UnlockSet,
    pub master_node_id: u8,
    pub heartbeat_period_ms: u16,
    pub heartbeat_timeout_ms: u16,
    pub sdo_timeout_ms: u16,
    pub sync_period_ms: u16,
    pub ipm_record_ms: u8,
    /// SYNCs in a row a drive's feedback may miss during motion before the rig stops.
    pub feedback_timeout_syncs: u16,
    pub reaction_time_s: f64,
    pub start_tolerance: [f64; 6],
    /// 0x60C5 of every drive, rpm/s at the motor.
    pub max_acceleration_rpm_s: u32,
    /// The motors' continuous and output current limits, mA.
    pub continuous_current_ma: u32,
    pub output_current_ma: u32,
    /// The planning model of this lock pattern: what the streamed splines' torques are
    /// predicted with (`streamed_prediction`) and the records chosen by.
    pub manipulator: crate::model::Manipulator,
    /// `limits.streamed_torque_ratio_limit`: the streamed peak torque over the plan's above
    /// which an execution is refused.
    pub streamed_torque_ratio_limit: f64,
    /// `limits.torque_limit_nm`: a streamed excess below 1 % of it, or in a motion whose
    /// streamed peak stays under 5 % of it, is noise, not a reason to refuse (a slow move to
    /// the start whose torques are tiny).
    pub torque_limit_nm: f64,
    /// `motor.position_loop_bandwidth_hz`: the drives' loop the CSP prediction runs.
    pub position_loop_bandwidth_hz: f64,
}

impl RigConfig {
    /// The rig configuration of `profile` for the lock pattern `unlocked`.
    pub fn new(profile: &Profile, unlocked: UnlockSet) -> Result<RigConfig, RigError> {
        let axes = axis::axes_from_profile(profile, unlocked)?;
        let b = &profile.bus;
        let l = &profile.limits;
        let mut start_tolerance = [l.start_tolerance_rad; 6];
        for t in &mut start_tolerance[3..] {
            *t = l.start_tolerance_m;
        }
        let sync_period_ms = b.sync_period_ms.max(1);
        // 0x60C5 bounds the drive's quick stop too: below the rig's quick stop deceleration
        // a stop would take longer than the reaction time is computed for.
        let max_acceleration_rpm_s = l.motor_acceleration_limit_rpm_s.round() as u32;
        if max_acceleration_rpm_s < QUICK_STOP_DECELERATION_RPM_S {
            return Err(RigError::Refused(format!(
                "profile {}: limits.motor_acceleration_limit_rpm_s = {max_acceleration_rpm_s} is below the quick stop deceleration {QUICK_STOP_DECELERATION_RPM_S} rpm/s the drives are given",
                profile.name
            )));
        }
        for a in &axes {
            a.drive
                .configuration_writes(sync_period_ms)
                .map_err(|e| RigError::Refused(format!("{}: {e}", a.label())))?;
        }
        Ok(RigConfig {
            manipulator: crate::model::Manipulator::new(profile, unlocked),
            streamed_torque_ratio_limit: l.streamed_torque_ratio_limit,
            torque_limit_nm: l.torque_limit_nm,
            position_loop_bandwidth_hz: profile.motor.position_loop_bandwidth_hz,
            axes,
            unlocked,
            master_node_id: b.master_node_id,
            heartbeat_period_ms: b.heartbeat_period_ms,
            heartbeat_timeout_ms: b.heartbeat_timeout_ms,
            sdo_timeout_ms: b.sdo_timeout_ms,
            sync_period_ms,
            // 1..=255 checked when the profile loaded.
            ipm_record_ms: u8::try_from(b.ipm_record_ms.clamp(1, 255)).unwrap_or(u8::MAX),
            feedback_timeout_syncs: b.feedback_timeout_syncs.max(1),
            reaction_time_s: l.reaction_time_s,
            start_tolerance,
            max_acceleration_rpm_s,
            continuous_current_ma: (profile.motor.continuous_current_limit_a() * 1000.0).round()
                as u32,
            output_current_ma: (profile.motor.peak_current_limit_a() * 1000.0).round() as u32,
        })
    }
}

/// Boot, identify and configure every drive of `profile` on `transport`, start them
/// (NMT operational), then start the console's heartbeat, SYNC and the heartbeat
/// watch of every drive. Fails naming the drive and object that went wrong.
pub async fn connect(
    profile: &Profile,
    unlocked: UnlockSet,
    transport: Box<dyn CanTransport>,
) -> Result<Rig, RigError> {
    let config = Arc::new(RigConfig::new(profile, unlocked)?);
    let (cmd_tx, cmd_rx) = mpsc::channel(64);
    let (estop_tx, estop_rx) = mpsc::unbounded_channel();
    let (events, first_events) = broadcast::channel(EVENT_CAPACITY);
    let (status_tx, status_rx) = watch::channel(core::initial_status(&config));
    let (ready_tx, ready_rx) = oneshot::channel();
    let stop_frames = Arc::new(stop::StopFrames::default());
    let stop = match transport.direct_sender() {
        Some(direct) => match stop::StopPath::spawn(transport.uri(), direct, stop_frames.clone()) {
            Ok(path) => Some(path),
            Err(e) => {
                tracing::warn!(target: "pkmctl::rig", "no e-stop thread ({e}): the stop goes through the rig task");
                None
            }
        },
        None => {
            tracing::warn!(target: "pkmctl::rig", uri = %transport.uri(), "this transport has no direct write path: the stop goes through the rig task");
            None
        }
    };
    // The heartbeat keeper covers for a late rig task (see beat.rs); without a direct
    // write path the rig task alone beats.
    let beat = Arc::new(beat::Beat::new(tokio::time::Instant::now()));
    if let Some(direct) = transport.direct_sender() {
        let poll = beat::keeper_poll(Duration::from_millis(u64::from(
            config.heartbeat_period_ms.max(1),
        )));
        if let Err(e) = beat::Beat::spawn_keeper(&beat, poll, direct) {
            tracing::warn!(target: "pkmctl::rig", "no heartbeat keeper ({e}): a starved rig task can let the drives' heartbeat consumers fire");
        }
    }
    let core = core::Core::new(
        config.clone(),
        transport,
        core::Channels {
            cmd_rx,
            estop_rx,
            events: events.clone(),
            status_tx,
        },
        stop_frames.clone(),
        beat,
    );
    let epoch = core.epoch();
    tokio::spawn(core.run(ready_tx));
    ready_rx.await.map_err(|_| RigError::Gone)??;
    Ok(Rig {
        cmd: cmd_tx,
        estop: estop_tx,
        events,
        status: status_rx,
        config,
        stop,
        stop_frames,
        first_events: Arc::new(std::sync::Mutex::new(Some(first_events))),
        epoch,
    })
}

impl Rig {
    /// The instant of rig time 0, from which the rig's event times count.
    pub fn epoch(&self) -> tokio::time::Instant {
        self.epoch
    }

    /// The rig's events from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<RigEvent> {
        self.events.subscribe()
    }

    /// The events from the connect on (its frames, logs and samples, up to
    /// [`EVENT_CAPACITY`]), for the one subscriber that records the whole session, so its
    /// log holds the connect's frames; a second call, or a connect whose early
    /// events were already taken, gets the live events only.
    pub fn subscribe_from_connect(&self) -> broadcast::Receiver<RigEvent> {
        let first = self
            .first_events
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        first.unwrap_or_else(|| self.events.subscribe())
    }

    /// The latest snapshot (never waits).
    pub fn status(&self) -> RigStatus {
        self.status.borrow().clone()
    }

    /// A watch on the status, for consoles that redraw on change.
    pub fn watch_status(&self) -> watch::Receiver<RigStatus> {
        self.status.clone()
    }

    pub fn config(&self) -> &RigConfig {
        &self.config
    }

    /// The rig as a plan's check sees it: the lock pattern it holds and where its axes
    /// stand now (theta1..3 rad, delta1..3 m, from the last feedback).
    pub fn standing(&self) -> RigStanding {
        let status = self.status.borrow();
        RigStanding {
            unlocked: self.config.unlocked,
            position: std::array::from_fn(|i| status.axes.get(i).map_or(0.0, |a| a.position)),
        }
    }

    async fn call<T>(&self, make: impl FnOnce(Reply<T>) -> Cmd) -> Result<T, RigError> {
        let (tx, rx) = oneshot::channel();
        self.cmd.send(make(tx)).await.map_err(|_| RigError::Gone)?;
        rx.await.map_err(|_| RigError::Gone)?
    }

    /// Home every axis that moves in this lock pattern (method from the profile).
    pub async fn home(&self) -> Result<(), RigError> {
        self.call(Cmd::Home).await
    }

    /// Jog `axis` (0..6: theta1..3, delta1..3) at `velocity` joint units/s. Repeat
    /// within [`JOG_TIMEOUT_MS`] or the axis stops (dead-man).
    pub async fn jog(&self, axis: usize, velocity: f64) -> Result<(), RigError> {
        self.call(|reply| Cmd::Jog {
            axis,
            velocity,
            reply,
        })
        .await
    }

    pub async fn jog_stop(&self) -> Result<(), RigError> {
        self.call(Cmd::JogStop).await
    }

    /// Rest-to-rest move of the active axes to `target` (joint units) in `duration_s`.
    pub async fn move_to(&self, target: [f64; 6], duration_s: f64) -> Result<(), RigError> {
        self.call(|reply| Cmd::MoveTo {
            target,
            duration_s,
            reply,
        })
        .await
    }

    /// Stream `plan` to the active axes with a synchronous start; resolves when the
    /// motion is done or failed. Only a checked plan runs, and only on the lock pattern it
    /// was checked against.
    pub async fn execute(&self, plan: &CheckedPlan) -> Result<ExecutionReport, RigError> {
        self.execute_prepared(plan, None).await
    }

    /// [`execute`](Self::execute) with the records `prepared` computed for it, where they
    /// were prepared for this very plan on a rig configured as this one (else computed anew).
    pub async fn execute_prepared(
        &self,
        plan: &CheckedPlan,
        prepared: Option<&PreparedMotion>,
    ) -> Result<ExecutionReport, RigError> {
        if plan.unlocked() != self.config.unlocked {
            let p = plan.plan();
            return Err(RigError::Refused(format!(
                "the plan is for {} ({}) but the rig has {} ({}) unlocked",
                p.machine_name(),
                plan.unlocked(),
                self.config.unlocked.machine_name(),
                self.config.unlocked
            )));
        }
        let (spec, streamed) = match prepared {
            Some(p) if p.serves(plan.plan(), &self.config) => match &p.refusal {
                Some(why) => return Err(RigError::Refused(format!("{}: {why}", p.spec.what))),
                None => (p.spec.clone(), p.prediction),
            },
            _ => self.predict(plan)?,
        };
        let start = plan.plan().start_position();
        let mut report = self
            .call(|reply| Cmd::Execute {
                spec: Box::new(spec),
                start,
                reply,
            })
            .await?;
        report.streamed = Some(streamed);
        Ok(report)
    }

    /// The records `plan` would be streamed as and the torques of the motion they make
    /// beside the plan's: refused where the streamed peak exceeds the plan's by more than
    /// `limits.streamed_torque_ratio_limit` (see `streamed::refusal` for the floors).
    pub fn predict(
        &self,
        plan: &CheckedPlan,
    ) -> Result<(MotionSpec, StreamedPrediction), RigError> {
        let c = &self.config;
        let spec = plan_trajectories(c, plan.plan()).map_err(RigError::from)?;
        let p = streamed_prediction(&c.manipulator, c, plan.plan(), &spec)
            .map_err(|e| RigError::Refused(format!("{}: {e}", spec.what)))?;
        match streamed::refusal(&p, c.streamed_torque_ratio_limit, c.torque_limit_nm) {
            Some(why) => Err(RigError::Refused(format!("{}: {why}", spec.what))),
            None => Ok((spec, p)),
        }
    }

    /// Controlled halt of whatever moves; resolves when the axes stand still.
    pub async fn stop(&self) -> Result<(), RigError> {
        self.call(Cmd::Stop).await
    }

    /// Quick stop on every axis, then disable: handled before anything queued, never
    /// blocks. Nothing but heartbeat and SYNC is sent afterwards until `fault_reset`.
    pub fn estop(&self, reason: &str) {
        // The stop thread writes the quick stops at once; the rig task then records the
        // fault, disables after the ramp and repeats the stop until every drive is off.
        match &self.stop {
            Some(stop) => stop.trigger(),
            None => self.stop_frames.request(),
        }
        let _ = self.estop.send(reason.to_owned());
    }

    /// Test seam: the rig task handles nothing (no frame, timer or command) for `d`, as
    /// if it were not scheduled, while the drives go on.
    #[doc(hidden)]
    pub async fn stall_task_for_test(&self, d: std::time::Duration) {
        let _ = self.cmd.send(Cmd::Stall(d)).await;
    }

    /// Test seam: [`stall_task_for_test`](Self::stall_task_for_test) from right after the
    /// task's next SYNC, where a preemption hurts most: the drives' answers to that SYNC
    /// queue behind the stall while the next SYNC falls due.
    #[doc(hidden)]
    pub async fn stall_task_after_sync_for_test(&self, d: std::time::Duration) {
        let _ = self.cmd.send(Cmd::StallAfterSync(d)).await;
    }

    pub async fn fault_reset(&self) -> Result<(), RigError> {
        self.call(Cmd::FaultReset).await
    }

    /// Disable every drive, stop the bus services and end the rig task.
    pub async fn disconnect(self) {
        let (tx, rx) = oneshot::channel();
        if self.cmd.send(Cmd::Disconnect(tx)).await.is_ok() {
            let _ = rx.await;
        }
    }
}

/// A plan's motion computed once, before connecting: the records `plan` will be streamed as
/// on a rig of the profile it was prepared with, the torques of the motion they make beside
/// the plan's, and the refusal it will meet. The records depend only on the plan and the
/// rig's configuration, so the preflight is the prediction the run gets, and
/// [`Rig::execute_prepared`] streams these very records instead of computing them again.
#[derive(Debug, Clone)]
pub struct PreparedMotion {
    config: RigConfig,
    plan: crate::plan::Plan,
    spec: MotionSpec,
    prediction: StreamedPrediction,
    refusal: Option<String>,
}

impl PreparedMotion {
    /// What `Rig::predict` will find for `plan` on a rig of `profile`.
    pub fn new(profile: &Profile, plan: &crate::plan::Plan) -> Result<PreparedMotion, String> {
        let config = RigConfig::new(profile, plan.unlocked).map_err(|e| e.to_string())?;
        let spec = plan_trajectories(&config, plan).map_err(|e| RigError::from(e).to_string())?;
        let prediction = streamed_prediction(&config.manipulator, &config, plan, &spec)
            .map_err(|e| e.to_string())?;
        let refusal = streamed::refusal(
            &prediction,
            config.streamed_torque_ratio_limit,
            config.torque_limit_nm,
        );
        Ok(PreparedMotion {
            config,
            plan: plan.clone(),
            spec,
            prediction,
            refusal,
        })
    }

    pub fn prediction(&self) -> &StreamedPrediction {
        &self.prediction
    }

    /// The rig will refuse it: why.
    pub fn refusal(&self) -> Option<&str> {
        self.refusal.as_deref()
    }

    /// `limits.streamed_torque_ratio_limit` it was judged by.
    pub fn ratio_limit(&self) -> f64 {
        self.config.streamed_torque_ratio_limit
    }

    /// Prepared for this plan on a rig configured as `config`.
    fn serves(&self, plan: &crate::plan::Plan, config: &RigConfig) -> bool {
        self.plan == *plan && self.config == *config
    }
}
