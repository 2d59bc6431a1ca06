//! The rig task: owns the transport and every sans-I/O state machine. Operations
//! (connect, home, execute, ...) are written as sequential async code that waits
//! through [`Core::step`], which handles every frame, timer, e-stop and command in
//! the meantime — so watchdogs run whatever the rig is doing.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::Instant;

use super::axis::AxisConfig;
use super::layout::{PdoLayout, configuration_writes};
use super::trajectory::rest_to_rest_trajectory;
use super::{
    AxisStatus, BOOT_TIMEOUT_MS, Cmd, ExecutionReport, HOMING_TIMEOUT_MS, JOG_TIMEOUT_MS,
    JointSample, MotionSpec, PROFILE_ACCELERATION_RPM_S, QUICK_STOP_DECELERATION_RPM_S, Reply,
    RigConfig, RigError, RigEvent, RigFault, RigState, RigStatus,
};
use crate::can::{CanError, CanTransport, Frame, FrameKind};
use crate::canopen::NodeId;
use crate::canopen::cia402::{Mode, State, Statusword, Step, Target, controlword as cw, next_step};
use crate::canopen::emcy::{Emergency, error_name};
use crate::canopen::epos::objects as obj;
use crate::canopen::epos::{
    BufferStatus, CspStreamer, DrivePoint, DriveTrajectory, IpmLevels, IpmStreamer,
    MAXON_VENDOR_ID, StreamInput, TrajectoryStreamer,
};
use crate::canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use crate::canopen::nmt::{NmtCommand, NmtState, NmtTarget, nmt_frame};
use crate::canopen::sdo::{AbortCode, AbortOrigin, SdoAbort, SdoClient, SdoDone, SdoEvent};
use crate::canopen::sync::SyncProducer;
use crate::profile::{AxisKind, DriveModel};
use std::f64::consts::TAU;

/// How long a drive may take to answer a controlword with a new statusword.
const ENABLE_TIMEOUT: Duration = Duration::from_millis(1000);
/// Resend a state-machine controlword if the statusword has not changed after this.
const CONTROLWORD_RETRY: Duration = Duration::from_millis(100);
/// Margin added to the computed quick-stop ramp before the disable controlword.
const DISABLE_MARGIN: Duration = Duration::from_millis(20);
/// A statusword younger than this after a command may predate it.
const STATUS_SETTLE: Duration = Duration::from_millis(2);
/// After a trip, stop commands are repeated this often to drives still powered...
const STOP_RESEND: Duration = Duration::from_millis(10);
/// ... for at most this long (the drives' own heartbeat watchdog takes over after it).
const STOP_ENFORCE_FOR: Duration = Duration::from_secs(2);
/// A halted axis counts as standing still below this motor speed.
const STANDSTILL_RPM: f64 = 1.0;
/// Longest controlled halt before `stop` gives up waiting and disables.
const HALT_TIMEOUT: Duration = Duration::from_millis(2000);

/// Which frames may still go out once the rig has tripped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Class {
    /// Quick stop and disable: always.
    Safety,
    /// Heartbeat and SYNC: the drives keep seeing the master and reporting.
    Service,
    /// Everything else: refused after a trip until fault reset.
    Normal,
}

enum Wake {
    Estop(Option<String>),
    Frame(Result<Frame, crate::can::TransportError>),
    Timer,
    Cmd(Option<Cmd>),
}

struct AxisRt {
    sdo: SdoClient,
    sdo_result: Option<Result<SdoDone, SdoAbort>>,
    booted: bool,
    rebooted: bool,
    statusword: Option<u16>,
    /// Counts TPDO1s, so an operation can wait for a statusword newer than its command.
    status_seq: u64,
    /// When the last statusword arrived (the rig's clock).
    status_at: Duration,
    buffer: Option<BufferStatus>,
    mode: Mode,
    last_cw: u16,
    position: f64,
    velocity: f64,
    current_a: f64,
    torque_nm: f64,
    prev: Option<(f64, Duration)>,
    /// Where the axis should stand outside motion (`None`: wherever it is).
    hold: Option<f64>,
    setpoint: f64,
}

struct Jog {
    axis: usize,
    deadline: Duration,
}

struct Motion {
    trajectories: [Option<DriveTrajectory>; 6],
    streamers: [Option<Box<dyn TrajectoryStreamer + Send>>; 6],
    start: Option<Duration>,
    duration_s: f64,
    peak_torque: [f64; 6],
    peak_fe: [f64; 6],
    samples: usize,
    /// Buffer statuses from before the start (IP not yet active) are stale: they
    /// describe a half-primed buffer and would trigger a refill into a full one.
    ip_seen: [bool; 6],
}

pub(super) struct Core {
    cfg: Arc<RigConfig>,
    layouts: [PdoLayout; 6],
    transport: Box<dyn CanTransport>,
    uri: String,
    cmd_rx: mpsc::Receiver<Cmd>,
    estop_rx: mpsc::UnboundedReceiver<String>,
    events: broadcast::Sender<RigEvent>,
    status_tx: watch::Sender<RigStatus>,
    clock: Instant,
    master: NodeId,
    axes: [AxisRt; 6],
    hb_producer: Option<HeartbeatProducer>,
    hb_consumer: HeartbeatConsumer,
    watching: bool,
    sync: Option<SyncProducer>,
    last_sync: Duration,
    tpdo2_seen: [bool; 6],
    sample_pending: bool,
    state: RigState,
    homed: bool,
    faults: Vec<RigFault>,
    tripped: bool,
    pending_trip: Option<RigFault>,
    pending_disable: Option<Duration>,
    /// After a trip: (next resend, give up at). Until every drive reports its power stage
    /// off, the stop commands are sent again, so a lost frame cannot leave an axis moving.
    stop_enforce: Option<(Duration, Duration)>,
    transport_dead: bool,
    estop_closed: bool,
    cmd_closed: bool,
    busy: bool,
    stop_req: Vec<Reply<()>>,
    disconnect_req: Option<oneshot::Sender<()>>,
    op_deadline: Option<Duration>,
    jog: Option<Jog>,
    motion: Option<Motion>,
}

pub(super) fn initial_status(cfg: &RigConfig) -> RigStatus {
    RigStatus {
        state: RigState::Connecting,
        homed: false,
        axes: std::array::from_fn(|i| {
            let a = &cfg.axes[i];
            AxisStatus {
                name: a.name.clone(),
                node: a.node.get(),
                active: a.active,
                locked: a.locked(),
                drive_state: None,
                statusword: 0,
                position: 0.0,
                velocity: 0.0,
                current_a: 0.0,
                torque_nm: 0.0,
                following_error: 0.0,
            }
        }),
        faults: Vec::new(),
    }
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The motion mode of a drive family: IPM on EPOS2, CSP on EPOS4.
fn motion_mode(drive: DriveModel) -> Mode {
    match drive {
        DriveModel::Epos2 => Mode::InterpolatedPosition,
        DriveModel::Epos4 => Mode::CyclicSyncPosition,
    }
}

fn drive_state(sw: Option<u16>) -> Option<State> {
    sw.and_then(|s| State::from_statusword(s).ok())
}

impl Core {
    pub(super) fn new(
        cfg: Arc<RigConfig>,
        transport: Box<dyn CanTransport>,
        cmd_rx: mpsc::Receiver<Cmd>,
        estop_rx: mpsc::UnboundedReceiver<String>,
        events: broadcast::Sender<RigEvent>,
        status_tx: watch::Sender<RigStatus>,
    ) -> Core {
        let sdo_timeout = Duration::from_millis(u64::from(cfg.sdo_timeout_ms.max(1)));
        let layouts = std::array::from_fn(|i| PdoLayout::new(cfg.axes[i].node, cfg.axes[i].drive));
        let axes = std::array::from_fn(|i| AxisRt {
            sdo: SdoClient::new(cfg.axes[i].node, sdo_timeout),
            sdo_result: None,
            booted: false,
            rebooted: false,
            statusword: None,
            status_seq: 0,
            status_at: Duration::ZERO,
            buffer: None,
            mode: Mode::ProfilePosition,
            last_cw: 0,
            position: 0.0,
            velocity: 0.0,
            current_a: 0.0,
            torque_nm: 0.0,
            prev: None,
            hold: None,
            setpoint: 0.0,
        });
        let master = NodeId::new(cfg.master_node_id)
            .unwrap_or_else(|_| NodeId::new(127).expect("127 is a node id"));
        Core {
            uri: transport.uri().to_owned(),
            cfg,
            layouts,
            transport,
            cmd_rx,
            estop_rx,
            events,
            status_tx,
            clock: Instant::now(),
            master,
            axes,
            hb_producer: None,
            hb_consumer: HeartbeatConsumer::new(),
            watching: false,
            sync: None,
            last_sync: Duration::ZERO,
            tpdo2_seen: [false; 6],
            sample_pending: false,
            state: RigState::Connecting,
            homed: false,
            faults: Vec::new(),
            tripped: false,
            pending_trip: None,
            pending_disable: None,
            stop_enforce: None,
            transport_dead: false,
            estop_closed: false,
            cmd_closed: false,
            busy: false,
            stop_req: Vec::new(),
            disconnect_req: None,
            op_deadline: None,
            jog: None,
            motion: None,
        }
    }

    fn now(&self) -> Duration {
        self.clock.elapsed()
    }

    fn axis(&self, i: usize) -> &AxisConfig {
        &self.cfg.axes[i]
    }

    fn axis_of_node(&self, node: u8) -> Option<usize> {
        self.cfg.axes.iter().position(|a| a.node.get() == node)
    }

    fn emit(&self, e: RigEvent) {
        let _ = self.events.send(e);
    }

    fn log(&self, msg: String) {
        tracing::info!(target: "pkmctl::rig", "{msg}");
        self.emit(RigEvent::Log(msg));
    }

    fn set_state(&mut self, s: RigState) {
        if self.state != s {
            self.state = s;
            self.emit(RigEvent::State(s));
        }
        self.publish();
    }

    /// The resting state after an operation.
    fn idle_state(&self) -> RigState {
        if self.homed {
            RigState::Ready
        } else {
            RigState::Connected
        }
    }

    fn publish(&self) {
        let axes = std::array::from_fn(|i| {
            let a = &self.cfg.axes[i];
            let r = &self.axes[i];
            AxisStatus {
                name: a.name.clone(),
                node: a.node.get(),
                active: a.active,
                locked: a.locked(),
                drive_state: drive_state(r.statusword),
                statusword: r.statusword.unwrap_or(0),
                position: r.position,
                velocity: r.velocity,
                current_a: r.current_a,
                torque_nm: r.torque_nm,
                following_error: r.setpoint - r.position,
            }
        });
        self.status_tx.send_replace(RigStatus {
            state: self.state,
            homed: self.homed,
            axes,
            faults: self.faults.clone(),
        });
    }

    fn axis_fault(&self, i: usize, reason: String, code: Option<u16>) -> RigFault {
        let a = self.axis(i);
        RigFault {
            node: a.node.get(),
            axis: a.name.clone(),
            reason: format!("{}: {reason}", a.label()),
            code,
        }
    }

    fn bus_fault(&self, reason: String) -> RigFault {
        RigFault {
            node: 0,
            axis: "bus".into(),
            reason: format!("bus {}: {reason}", self.uri),
            code: None,
        }
    }

    /// Queues a fault for the next step (used where a trip cannot run inline).
    fn raise(&mut self, f: RigFault) {
        if self.pending_trip.is_none() {
            self.pending_trip = Some(f);
        }
    }

    // ---- sending -------------------------------------------------------------

    async fn send(&mut self, frame: Frame, class: Class) -> Result<(), RigError> {
        if self.tripped && class == Class::Normal {
            return Err(RigError::Refused(format!(
                "rig is {}: nothing is sent until fault_reset",
                self.state
            )));
        }
        if self.transport_dead {
            return Err(RigError::Transport {
                uri: self.uri.clone(),
                reason: "disconnected".into(),
            });
        }
        match self.transport.send(frame).await {
            Ok(()) => {
                self.emit(RigEvent::Frame {
                    tx: true,
                    frame,
                    at_s: secs(self.now()),
                });
                Ok(())
            }
            Err(e) => {
                let reason = e.to_string();
                if e.is_disconnected() {
                    self.transport_dead = true;
                }
                let f = self.bus_fault(format!("send failed: {reason}"));
                if class != Class::Safety {
                    self.raise(f.clone());
                }
                Err(RigError::Transport {
                    uri: self.uri.clone(),
                    reason,
                })
            }
        }
    }

    async fn controlword(&mut self, i: usize, word: u16, mode: Mode) -> Result<(), RigError> {
        let f = self.layouts[i].controlword_frame(word, mode);
        self.send(f, Class::Normal).await?;
        self.axes[i].last_cw = word;
        self.axes[i].mode = mode;
        Ok(())
    }

    // ---- the trip: quick stop everything ---------------------------------------

    /// Quick stop on every axis back to back, disable after the ramp, record the fault.
    async fn trip(&mut self, fault: RigFault, estop: bool) -> RigError {
        let first = !self.tripped;
        self.tripped = true;
        self.jog = None;
        self.motion = None;
        for a in &mut self.axes {
            let _ = a.sdo.abort(AbortCode::GENERAL);
            a.sdo_result = None;
            a.hold = None;
        }
        if first || estop {
            for i in 0..6 {
                let mode = self.axes[i].mode;
                let f = self.layouts[i].controlword_frame(cw::QUICK_STOP_CMD, mode);
                if self.send(f, Class::Safety).await.is_ok() {
                    self.axes[i].last_cw = cw::QUICK_STOP_CMD;
                }
            }
            // The slowest axis needs |v| / deceleration to stop.
            let max_rpm = (0..6)
                .map(|i| self.axis(i).units.to_rpm(self.axes[i].velocity).abs())
                .fold(0.0, f64::max);
            let ramp = Duration::from_secs_f64(max_rpm / f64::from(QUICK_STOP_DECELERATION_RPM_S));
            self.pending_disable = Some(self.now() + ramp + DISABLE_MARGIN);
            let now = self.now();
            self.stop_enforce = Some((now + STOP_RESEND, now + STOP_ENFORCE_FOR));
        }
        if !self.faults.iter().any(|f| f.reason == fault.reason) {
            self.faults.push(fault.clone());
            self.emit(RigEvent::Fault(fault.clone()));
        }
        if first || estop {
            self.emit(RigEvent::Stopped {
                reason: fault.reason.clone(),
            });
        }
        let state = if estop || self.state == RigState::EStopped {
            RigState::EStopped
        } else {
            RigState::Faulted
        };
        self.set_state(state);
        tracing::warn!(target: "pkmctl::rig", "stopped every axis: {}", fault.reason);
        RigError::Faulted(fault)
    }

    async fn disable_all(&mut self) {
        self.pending_disable = None;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            let f = self.layouts[i].controlword_frame(cw::DISABLE_VOLTAGE, mode);
            if self.send(f, Class::Safety).await.is_ok() {
                self.axes[i].last_cw = cw::DISABLE_VOLTAGE;
            }
        }
    }

    // ---- the step: one wake-up --------------------------------------------------

    fn next_deadline(&self) -> Duration {
        let now = self.now();
        let hb_lost = self
            .watching
            .then(|| self.hb_consumer.next_deadline())
            .flatten()
            // The consumer reports a loss only strictly after the timeout.
            .map(|d| d + Duration::from_millis(1));
        [
            self.sync.as_ref().and_then(|s| s.next_deadline()),
            self.hb_producer.as_ref().and_then(|h| h.next_deadline()),
            hb_lost,
            self.jog.as_ref().map(|j| j.deadline),
            self.pending_disable,
            self.stop_enforce.map(|(next, _)| next),
            self.op_deadline,
        ]
        .into_iter()
        .flatten()
        .chain(self.axes.iter().filter_map(|a| a.sdo.deadline()))
        .min()
        .unwrap_or(now + Duration::from_secs(1))
        .max(now)
    }

    /// Waits for one thing to happen and handles it. Returns a command only when no
    /// operation is running; during one, commands are answered here (stop is noted,
    /// the rest refused as busy). A fault trips the rig and comes back as `Err`.
    async fn step(&mut self) -> Result<Option<Cmd>, RigError> {
        if let Some(f) = self.pending_trip.take() {
            return Err(self.trip(f, false).await);
        }
        let deadline = self.clock + self.next_deadline();
        let wake = {
            let sleep = tokio::time::sleep_until(deadline);
            tokio::select! {
                biased;
                r = self.estop_rx.recv(), if !self.estop_closed => Wake::Estop(r),
                r = self.transport.recv(), if !self.transport_dead => Wake::Frame(r),
                _ = sleep => Wake::Timer,
                c = self.cmd_rx.recv(), if !self.cmd_closed => Wake::Cmd(c),
            }
        };
        let mut out = None;
        match wake {
            Wake::Estop(Some(reason)) => {
                let f = RigFault {
                    node: 0,
                    axis: "console".into(),
                    reason: format!("e-stop: {reason}"),
                    code: None,
                };
                return Err(self.trip(f, true).await);
            }
            Wake::Estop(None) => self.estop_closed = true,
            Wake::Frame(Ok(f)) => self.on_frame(f).await,
            Wake::Frame(Err(e)) => {
                if e.is_disconnected() {
                    self.transport_dead = true;
                }
                let f = self.bus_fault(format!("receive failed: {e}"));
                self.raise(f);
            }
            Wake::Timer => {}
            Wake::Cmd(Some(c)) if self.busy => self.on_busy_cmd(c),
            Wake::Cmd(Some(c)) => out = Some(c),
            Wake::Cmd(None) => self.cmd_closed = true,
        }
        // Timers run on every step so a busy bus cannot starve them.
        self.on_timers().await;
        if let Some(f) = self.pending_trip.take() {
            return Err(self.trip(f, false).await);
        }
        Ok(out)
    }

    fn on_busy_cmd(&mut self, c: Cmd) {
        let busy = || RigError::Refused(format!("busy ({}): wait, stop or e-stop", self.state));
        match c {
            Cmd::Stop(r) => self.stop_req.push(r),
            Cmd::Disconnect(r) => self.disconnect_req = Some(r),
            Cmd::Home(r) | Cmd::JogStop(r) | Cmd::FaultReset(r) => {
                let _ = r.send(Err(busy()));
            }
            Cmd::Jog { reply, .. } | Cmd::MoveTo { reply, .. } => {
                let _ = reply.send(Err(busy()));
            }
            Cmd::Execute { reply, .. } => {
                let _ = reply.send(Err(busy()));
            }
        }
    }

    fn stop_requested(&self) -> bool {
        !self.stop_req.is_empty() || self.disconnect_req.is_some()
    }

    async fn on_timers(&mut self) {
        let now = self.now();
        if let Some(f) = self.sync.as_mut().and_then(|s| s.poll(now)) {
            if self.sample_pending {
                self.emit_sample();
            }
            let _ = self.send(f, Class::Service).await;
            self.last_sync = now;
            self.tpdo2_seen = [false; 6];
            self.sample_pending = true;
            self.stream_input(None, StreamInput::Sync).await;
        }
        if let Some(f) = self.hb_producer.as_mut().and_then(|h| h.poll(now)) {
            let _ = self.send(f, Class::Service).await;
        }
        if self.watching {
            for ev in self.hb_consumer.poll(now) {
                if let HeartbeatEvent::Lost { node, after } = ev
                    && let Some(i) = self.axis_of_node(node.get())
                {
                    let f = self.axis_fault(
                        i,
                        format!("heartbeat lost (none for {} ms)", after.as_millis()),
                        None,
                    );
                    self.raise(f);
                }
            }
        }
        for i in 0..6 {
            if let Some(SdoEvent::Aborted(a)) = self.axes[i].sdo.poll(now) {
                if let Some(f) = a.send
                    && !self.tripped
                {
                    let _ = self.send(f, Class::Normal).await;
                }
                self.axes[i].sdo_result = Some(Err(a));
            }
        }
        if let Some(j) = &self.jog
            && now >= j.deadline
        {
            let axis = j.axis;
            let reason = format!(
                "{}: jog dead-man, no jog command for {JOG_TIMEOUT_MS} ms",
                self.axis(axis).label()
            );
            let _ = self.jog_halt(axis, reason).await;
        }
        if let Some(d) = self.pending_disable
            && now >= d
        {
            self.disable_all().await;
        }
        if let Some((next, until)) = self.stop_enforce
            && now >= next
        {
            self.enforce_stop(now, until).await;
        }
    }

    /// Sends the quick stop (during the ramp) or the disable (after it) again to every drive
    /// whose last statusword still shows its power stage on.
    async fn enforce_stop(&mut self, now: Duration, until: Duration) {
        let ramping = self.pending_disable.is_some();
        let mut all_off = true;
        for i in 0..6 {
            let state = self.axes[i]
                .statusword
                .and_then(|sw| State::from_statusword(sw).ok());
            // Unknown counts as on; a fault reaction is the drive's own stop.
            let on = match state {
                Some(State::OperationEnabled) | None => true,
                Some(State::QuickStopActive | State::SwitchedOn) => !ramping,
                Some(_) => false,
            };
            if !on {
                continue;
            }
            all_off = false;
            let word = if ramping {
                cw::QUICK_STOP_CMD
            } else {
                cw::DISABLE_VOLTAGE
            };
            let mode = self.axes[i].mode;
            let f = self.layouts[i].controlword_frame(word, mode);
            if self.send(f, Class::Safety).await.is_ok() {
                self.axes[i].last_cw = word;
            }
        }
        self.stop_enforce = (!all_off && now < until).then_some((now + STOP_RESEND, until));
    }

    // ---- frames ------------------------------------------------------------------

    async fn on_frame(&mut self, f: Frame) {
        let now = self.now();
        self.emit(RigEvent::Frame {
            tx: false,
            frame: f,
            at_s: secs(now),
        });
        match f.kind() {
            FrameKind::Error(CanError::BusOff) => {
                let fault = self.bus_fault("bus-off reported by the CAN controller".into());
                self.raise(fault);
                return;
            }
            // Error passive: this controller has counted so many errors that its frames may
            // no longer get through; a trajectory cannot be trusted to arrive, so stop.
            FrameKind::Error(CanError::ErrorPassive) if self.watching => {
                let fault = self.bus_fault(
                    "error passive reported by the CAN controller (too many bus errors)".into(),
                );
                self.raise(fault);
                return;
            }
            FrameKind::Error(e) => {
                self.log(format!("bus {}: {e}", self.uri));
                return;
            }
            FrameKind::Remote => return,
            FrameKind::Data => {}
        }
        let id = f.id();
        let node = (id & 0x7F) as u8;
        let Some(i) = self.axis_of_node(node) else {
            return;
        };
        match id & !0x7F {
            0x080 => self.on_emcy(i, &f),
            0x180 => self.on_tpdo1(i, &f).await,
            0x280 => self.on_tpdo2(i, &f),
            0x580 => self.on_sdo(i, &f, now).await,
            0x700 => self.on_heartbeat(i, &f, now),
            _ => {}
        }
    }

    fn on_emcy(&mut self, i: usize, f: &Frame) {
        let Ok(e) = Emergency::parse(f) else {
            self.log(format!("{}: malformed EMCY {f}", self.axis(i).label()));
            return;
        };
        if e.is_reset() {
            self.log(format!("{}: EMCY error reset", self.axis(i).label()));
            return;
        }
        let fault = self.axis_fault(
            i,
            format!("EMCY 0x{:04X} {}", e.code, error_name(e.code)),
            Some(e.code),
        );
        self.raise(fault);
    }

    fn on_heartbeat(&mut self, i: usize, f: &Frame, now: Duration) {
        if f.payload() == [0x00] {
            if self.watching {
                self.axes[i].rebooted = true;
            }
            self.axes[i].booted = true;
        }
        if !self.watching {
            return;
        }
        match self.hb_consumer.on_frame(f, now) {
            Some(HeartbeatEvent::Rebooted { .. }) => {
                let fault = self.axis_fault(
                    i,
                    "rebooted (boot-up): its configuration is lost".into(),
                    None,
                );
                self.raise(fault);
            }
            Some(HeartbeatEvent::StateChanged { from, to, .. }) if to != NmtState::Operational => {
                let fault = self.axis_fault(i, format!("NMT state {from} -> {to}"), None);
                self.raise(fault);
            }
            Some(ev) => self.log(ev.to_string()),
            None => {}
        }
    }

    async fn on_sdo(&mut self, i: usize, f: &Frame, now: Duration) {
        match self.axes[i].sdo.on_frame(f, now) {
            Some(SdoEvent::Send(frame)) => {
                if let Err(e) = self.send(frame, Class::Normal).await {
                    let _ = self.axes[i].sdo.abort(AbortCode::GENERAL);
                    self.axes[i].sdo_result = Some(Err(SdoAbort {
                        index: 0,
                        sub: 0,
                        code: AbortCode::GENERAL,
                        origin: AbortOrigin::Client,
                        send: None,
                    }));
                    self.log(format!(
                        "{}: SDO segment not sent: {e}",
                        self.axis(i).label()
                    ));
                }
            }
            Some(SdoEvent::Done(d)) => self.axes[i].sdo_result = Some(Ok(d)),
            Some(SdoEvent::Aborted(a)) => {
                if let Some(frame) = a.send
                    && !self.tripped
                {
                    let _ = self.send(frame, Class::Normal).await;
                }
                self.axes[i].sdo_result = Some(Err(a));
            }
            None => {}
        }
    }

    async fn on_tpdo1(&mut self, i: usize, f: &Frame) {
        let Some((sw, buffer)) = self.layouts[i].decode_tpdo1(f) else {
            self.log(format!("{}: malformed TPDO1 {f}", self.axis(i).label()));
            return;
        };
        let before = drive_state(self.axes[i].statusword);
        let now = self.now();
        let a = &mut self.axes[i];
        a.statusword = Some(sw);
        a.status_seq += 1;
        a.status_at = now;
        a.buffer = buffer.map(BufferStatus);
        let mode = a.mode;
        let now_state = drive_state(Some(sw));
        if !self.tripped {
            if matches!(now_state, Some(State::Fault | State::FaultReactionActive))
                && before != now_state
            {
                let fault =
                    self.axis_fault(i, format!("drive fault (statusword 0x{sw:04X})"), None);
                self.raise(fault);
                return;
            }
            let position_mode = matches!(
                mode,
                Mode::InterpolatedPosition | Mode::CyclicSyncPosition | Mode::ProfilePosition
            );
            if position_mode
                && now_state == Some(State::OperationEnabled)
                && Statusword(sw).following_error()
            {
                let fault =
                    self.axis_fault(i, format!("following error (statusword 0x{sw:04X})"), None);
                self.raise(fault);
                return;
            }
            if let Some(b) = buffer.map(BufferStatus)
                && mode == Mode::InterpolatedPosition
                && b.has_error()
            {
                let fault = self.axis_fault(i, format!("IPM buffer error, status {b}"), None);
                self.raise(fault);
                return;
            }
        }
        if let Some(b) = buffer {
            self.stream_input(
                Some(i),
                StreamInput::BufferStatus {
                    status: BufferStatus(b),
                    used_entries: None,
                },
            )
            .await;
        }
    }

    fn on_tpdo2(&mut self, i: usize, f: &Frame) {
        let Some((qc, ma)) = self.layouts[i].decode_tpdo2(f) else {
            self.log(format!("{}: malformed TPDO2 {f}", self.axis(i).label()));
            return;
        };
        let units = self.axis(i).units;
        let t = self.last_sync;
        let a = &mut self.axes[i];
        let p = units.from_qc(f64::from(qc));
        if let Some((p0, t0)) = a.prev
            && t > t0
        {
            a.velocity = (p - p0) / secs(t - t0);
        }
        a.prev = Some((p, t));
        a.position = p;
        a.current_a = f64::from(ma) / 1000.0;
        a.torque_nm = units.torque_nm(f64::from(ma));
        self.tpdo2_seen[i] = true;
        if self.sample_pending && self.tpdo2_seen.iter().all(|&s| s) {
            self.emit_sample();
        }
    }

    /// One Sample (and Progress during motion) from the feedback of the last SYNC.
    fn emit_sample(&mut self) {
        self.sample_pending = false;
        let t = self.last_sync;
        let mut setpoint = [0.0; 6];
        let elapsed_ms = self
            .motion
            .as_ref()
            .and_then(|m| m.start)
            .map(|s| secs(t.saturating_sub(s)) * 1000.0);
        for (i, sp) in setpoint.iter_mut().enumerate() {
            let a = &self.axes[i];
            let traj = self
                .motion
                .as_ref()
                .and_then(|m| m.trajectories[i].as_ref());
            *sp = match (traj, elapsed_ms) {
                (Some(tr), Some(ms)) => {
                    let u = self.cfg.axes[i].units;
                    u.from_qc(tr.position_at(ms, u.qc_per_motor_rev))
                }
                _ => a.hold.unwrap_or(a.position),
            };
        }
        let mut s = JointSample {
            t_s: secs(t),
            position: [0.0; 6],
            velocity: [0.0; 6],
            current_a: [0.0; 6],
            torque_nm: [0.0; 6],
            setpoint,
        };
        for (i, a) in self.axes.iter_mut().enumerate() {
            a.setpoint = setpoint[i];
            s.position[i] = a.position;
            s.velocity[i] = a.velocity;
            s.current_a[i] = a.current_a;
            s.torque_nm[i] = a.torque_nm;
        }
        let mut backstop = None;
        if let (Some(m), Some(ms)) = (self.motion.as_mut(), elapsed_ms) {
            m.samples += 1;
            for i in 0..6 {
                m.peak_torque[i] = m.peak_torque[i].max(s.torque_nm[i].abs());
                if m.trajectories[i].is_some() {
                    let fe = (s.setpoint[i] - s.position[i]).abs();
                    m.peak_fe[i] = m.peak_fe[i].max(fe);
                    // Backstop for a drive whose own window (0x6065) did not trip.
                    if fe > 2.0 * self.cfg.axes[i].following_error && backstop.is_none() {
                        backstop = Some((i, fe));
                    }
                }
            }
            let total = m.duration_s;
            self.emit(RigEvent::Sample(s));
            self.emit(RigEvent::Progress {
                t_s: (ms / 1000.0).min(total),
                total_s: total,
            });
        } else {
            self.emit(RigEvent::Sample(s));
        }
        if let Some((i, fe)) = backstop {
            let lim = self.cfg.axes[i].following_error;
            let f = self.axis_fault(
                i,
                format!("following error {fe:.5} above twice the limit {lim} (rig check)"),
                None,
            );
            self.raise(f);
        }
        self.publish();
    }

    /// Feeds the trajectory streamers (one axis for a buffer status, all for SYNC).
    async fn stream_input(&mut self, axis: Option<usize>, input: StreamInput) {
        let Some(m) = self.motion.as_mut() else {
            return;
        };
        if m.start.is_none() {
            return;
        }
        let mut out = Vec::new();
        let mut err = None;
        for i in 0..6 {
            if axis.is_some_and(|a| a != i) {
                continue;
            }
            if let StreamInput::BufferStatus { status, .. } = input {
                m.ip_seen[i] |= status.ip_active();
                if !m.ip_seen[i] {
                    continue;
                }
            }
            if let Some(s) = m.streamers[i].as_mut() {
                match s.on_input(input) {
                    Ok(frames) => out.extend(frames),
                    Err(e) => {
                        err = Some((i, e));
                        break;
                    }
                }
            }
        }
        if let Some((i, e)) = err {
            let f = self.axis_fault(i, format!("trajectory streaming: {e}"), None);
            self.raise(f);
            return;
        }
        for f in out {
            if self.send(f, Class::Normal).await.is_err() {
                break;
            }
        }
    }

    // ---- waiting -------------------------------------------------------------------

    /// Steps until `cond` holds; `Timeout` naming `what` after `timeout`.
    async fn wait_for(
        &mut self,
        timeout: Duration,
        what: impl Fn(&Core) -> String,
        cond: impl Fn(&Core) -> bool,
    ) -> Result<(), RigError> {
        let until = self.now() + timeout;
        loop {
            if cond(self) {
                return Ok(());
            }
            if self.now() >= until {
                return Err(RigError::Timeout {
                    what: what(self),
                    timeout_ms: timeout.as_millis() as u64,
                });
            }
            self.op_deadline = Some(until);
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
    }

    async fn sdo(
        &mut self,
        i: usize,
        index: u16,
        sub: u8,
        data: Option<&[u8]>,
    ) -> Result<Vec<u8>, RigError> {
        let now = self.now();
        let op = if data.is_some() { "download" } else { "upload" };
        let a = &mut self.axes[i];
        a.sdo_result = None;
        let started = match data {
            Some(d) => a.sdo.start_download(index, sub, d, now),
            None => a.sdo.start_upload(index, sub, now),
        };
        let frame = started.map_err(|e| {
            RigError::Refused(format!(
                "{}: SDO {op} 0x{index:04X}:{sub}: {e}",
                self.cfg.axes[i].label()
            ))
        })?;
        if let Err(e) = self.send(frame, Class::Normal).await {
            let _ = self.axes[i].sdo.abort(AbortCode::GENERAL);
            return Err(e);
        }
        loop {
            if let Some(r) = self.axes[i].sdo_result.take() {
                let a = self.axis(i);
                return match r {
                    Ok(SdoDone::Uploaded(v)) => Ok(v),
                    Ok(SdoDone::Downloaded) => Ok(Vec::new()),
                    Err(ab)
                        if ab.origin == AbortOrigin::Client && ab.code == AbortCode::TIMEOUT =>
                    {
                        Err(RigError::Timeout {
                            what: format!("{}: SDO {op} 0x{index:04X}:{sub}", a.label()),
                            timeout_ms: u64::from(self.cfg.sdo_timeout_ms),
                        })
                    }
                    Err(ab) => Err(RigError::Sdo {
                        axis: a.name.clone(),
                        node: a.node.get(),
                        op,
                        index,
                        sub,
                        abort: ab.code,
                    }),
                };
            }
            self.step().await?;
        }
    }

    async fn sdo_write(
        &mut self,
        i: usize,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<(), RigError> {
        self.sdo(i, index, sub, Some(data)).await.map(|_| ())
    }

    /// Brings `set` (axis, mode) to operation enabled, in their modes, in parallel.
    /// A drive in fault is not reset here: that is `fault_reset`'s decision.
    async fn enable(&mut self, set: &[(usize, Mode)]) -> Result<(), RigError> {
        let until = self.now() + ENABLE_TIMEOUT;
        let mut sent: [Option<(Duration, Option<u16>)>; 6] = [None; 6];
        loop {
            let now = self.now();
            let mut pending = Vec::new();
            for &(i, mode) in set {
                let a = &self.axes[i];
                let Some(state) = drive_state(a.statusword) else {
                    pending.push(i);
                    continue;
                };
                if matches!(state, State::Fault | State::FaultReactionActive) {
                    return Err(RigError::Faulted(self.axis_fault(
                        i,
                        format!("drive in {state}: fault_reset first"),
                        None,
                    )));
                }
                match next_step(state, Target::OperationEnabled, a.last_cw) {
                    Step::Reached => {
                        if a.mode != mode || a.last_cw != cw::ENABLE_OPERATION_CMD {
                            self.controlword(i, cw::ENABLE_OPERATION_CMD, mode).await?;
                        }
                    }
                    Step::Wait => pending.push(i),
                    Step::Send(word) => {
                        pending.push(i);
                        let due = sent[i].is_none_or(|(t, sw)| {
                            sw != a.statusword || now >= t + CONTROLWORD_RETRY
                        });
                        if due {
                            sent[i] = Some((now, a.statusword));
                            self.controlword(i, word, mode).await?;
                        }
                    }
                }
            }
            if pending.is_empty() {
                return Ok(());
            }
            if now >= until {
                let names: Vec<String> = pending
                    .iter()
                    .map(|&i| {
                        format!(
                            "{} in {}",
                            self.axis(i).label(),
                            drive_state(self.axes[i].statusword)
                                .map_or("unknown state".into(), |s| s.to_string())
                        )
                    })
                    .collect();
                return Err(RigError::Timeout {
                    what: format!("enable operation of {}", names.join(", ")),
                    timeout_ms: ENABLE_TIMEOUT.as_millis() as u64,
                });
            }
            self.op_deadline = Some((now + CONTROLWORD_RETRY).min(until));
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
    }

    /// The locked axes held by their position loop, in profile position mode (no setpoint).
    fn holds(&self) -> Vec<(usize, Mode)> {
        (0..6)
            .filter(|&i| self.axis(i).holds_enabled())
            .map(|i| (i, Mode::ProfilePosition))
            .collect()
    }

    fn active(&self) -> Vec<usize> {
        (0..6).filter(|&i| self.axis(i).active).collect()
    }

    fn refuse_if_tripped(&self) -> Result<(), RigError> {
        if self.tripped {
            let why = self
                .faults
                .last()
                .map_or(String::new(), |f| format!(" ({})", f.reason));
            return Err(RigError::Refused(format!(
                "rig is {}{why}: fault_reset first",
                self.state
            )));
        }
        Ok(())
    }

    // ---- the task -------------------------------------------------------------------

    pub(super) async fn run(mut self, ready: oneshot::Sender<Result<(), RigError>>) {
        self.busy = true;
        let r = self.connect().await;
        self.busy = false;
        let failed = r.is_err();
        if let Err(e) = &r {
            self.log(format!("connect failed: {e}"));
        }
        let _ = ready.send(r);
        if failed {
            self.set_state(RigState::Disconnected);
            return;
        }
        loop {
            if let Some(reply) = self.disconnect_req.take() {
                self.shutdown().await;
                let _ = reply.send(());
                return;
            }
            if self.cmd_closed {
                self.shutdown().await;
                return;
            }
            // Errors here are faults already reported by the trip.
            if let Ok(Some(cmd)) = self.step().await {
                self.handle(cmd).await;
            }
        }
    }

    async fn handle(&mut self, cmd: Cmd) {
        self.busy = true;
        match cmd {
            Cmd::Home(reply) => {
                let r = self.home().await;
                self.after_op(&r);
                let _ = reply.send(r);
            }
            Cmd::Jog {
                axis,
                velocity,
                reply,
            } => {
                let r = self.jog(axis, velocity).await;
                let _ = reply.send(r);
            }
            Cmd::JogStop(reply) => {
                let r = match self.jog.take() {
                    Some(j) => self.jog_halt(j.axis, "jog stop".into()).await,
                    None => Ok(()),
                };
                let _ = reply.send(r);
            }
            Cmd::MoveTo {
                target,
                duration_s,
                reply,
            } => {
                let r = self.move_to(target, duration_s).await;
                self.after_op(&r);
                let _ = reply.send(r);
            }
            Cmd::Execute { spec, start, reply } => {
                let r = self.execute(*spec, start).await;
                self.after_op(&r);
                let _ = reply.send(r);
            }
            Cmd::Stop(reply) => {
                let r = match self.jog.take() {
                    Some(j) => self.jog_halt(j.axis, "stop".into()).await,
                    None => Ok(()),
                };
                let _ = reply.send(r);
            }
            Cmd::FaultReset(reply) => {
                let r = self.fault_reset().await;
                let _ = reply.send(r);
            }
            Cmd::Disconnect(reply) => self.disconnect_req = Some(reply),
        }
        self.busy = false;
        for r in self.stop_req.drain(..) {
            let _ = r.send(Ok(()));
        }
    }

    /// After an operation: back to the resting state unless a trip or stop set another.
    fn after_op<T>(&mut self, r: &Result<T, RigError>) {
        if self.tripped {
            return;
        }
        match r {
            Err(RigError::Stopped { .. }) => self.set_state(RigState::Stopped),
            _ => {
                let s = self.idle_state();
                self.set_state(s);
            }
        }
    }

    async fn shutdown(&mut self) {
        self.jog = None;
        self.motion = None;
        self.disable_all().await;
        let _ = self
            .send(
                nmt_frame(NmtCommand::EnterPreOperational, NmtTarget::All),
                Class::Safety,
            )
            .await;
        self.sync = None;
        self.hb_producer = None;
        self.set_state(RigState::Disconnected);
    }

    // ---- connect ------------------------------------------------------------------

    async fn connect(&mut self) -> Result<(), RigError> {
        self.set_state(RigState::Connecting);
        // Drives that are already up reboot their communication; drives still powering
        // up send their boot-up on their own. Either way we wait for every boot-up.
        self.send(
            nmt_frame(NmtCommand::ResetCommunication, NmtTarget::All),
            Class::Normal,
        )
        .await?;
        let boot = Duration::from_millis(BOOT_TIMEOUT_MS);
        self.wait_for(
            boot,
            |c| {
                let missing: Vec<String> = (0..6)
                    .filter(|&i| !c.axes[i].booted)
                    .map(|i| c.axis(i).label())
                    .collect();
                format!("no boot-up from {}", missing.join(", "))
            },
            |c| c.axes.iter().all(|a| a.booted),
        )
        .await?;
        // The master heartbeat runs before the drives' consumers (0x1016) are written.
        let hb = Duration::from_millis(u64::from(self.cfg.heartbeat_period_ms.max(1)));
        self.hb_producer = Some(HeartbeatProducer::new(
            self.master,
            NmtState::PreOperational,
            hb,
        ));
        for i in 0..6 {
            let v = self.sdo(i, obj::IDENTITY, 1, None).await?;
            let vendor = v
                .get(..4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            if vendor != Some(MAXON_VENDOR_ID) {
                let a = self.axis(i);
                return Err(RigError::Identity {
                    axis: a.name.clone(),
                    node: a.node.get(),
                    reason: match vendor {
                        Some(v) => {
                            format!("vendor id 0x{v:08X}, expected 0x{MAXON_VENDOR_ID:08X} (maxon)")
                        }
                        None => format!("vendor id of {} bytes", v.len()),
                    },
                });
            }
        }
        // A drive still in fault from before this connection (typically the heartbeat of a
        // console that went away) is reset once, and says so; a fault that stays is reported.
        for i in 0..6 {
            let v = self.sdo(i, obj::STATUSWORD, 0, None).await?;
            let Some(b) = v.get(..2) else { continue };
            let sw = u16::from_le_bytes([b[0], b[1]]);
            if matches!(drive_state(Some(sw)), Some(State::Fault)) {
                self.log(format!(
                    "{}: in fault before this connection (statusword 0x{sw:04X}): fault reset",
                    self.axis(i).label()
                ));
                self.sdo_write(i, obj::CONTROLWORD, 0, &cw::FAULT_RESET_CMD.to_le_bytes())
                    .await?;
                self.sdo_write(i, obj::CONTROLWORD, 0, &0u16.to_le_bytes())
                    .await?;
            }
        }
        for i in 0..6 {
            for w in configuration_writes(&self.cfg, &self.cfg.axes[i].clone()) {
                self.sdo_write(i, w.index, w.sub, &w.data).await?;
            }
        }
        self.send(nmt_frame(NmtCommand::Start, NmtTarget::All), Class::Normal)
            .await?;
        if let Some(h) = self.hb_producer.as_mut() {
            h.set_state(NmtState::Operational);
        }
        let now = self.now();
        let timeout = Duration::from_millis(u64::from(self.cfg.heartbeat_timeout_ms.max(1)));
        for a in &self.cfg.axes {
            self.hb_consumer.watch(a.node, timeout, now);
        }
        self.watching = true;
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        self.sync = SyncProducer::new(period).ok();
        for i in 0..6 {
            let v = self.sdo(i, obj::STATUSWORD, 0, None).await?;
            if let Some(b) = v.get(..2)
                && self.axes[i].statusword.is_none()
            {
                self.axes[i].statusword = Some(u16::from_le_bytes([b[0], b[1]]));
            }
        }
        self.log(format!(
            "connected: six drives on {}, {} unlocked",
            self.uri,
            self.cfg.unlocked.machine_name()
        ));
        self.set_state(RigState::Connected);
        Ok(())
    }

    // ---- home -----------------------------------------------------------------------

    async fn home(&mut self) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        self.jog = None;
        self.set_state(RigState::Homing);
        let active = self.active();
        for &i in &active {
            let a = self.axis(i).clone();
            let home_qc = a.units.to_qc(a.home_position).round() as i32;
            let zero_search = (a.homing_speed_rpm / 10).max(1);
            self.sdo_write(i, obj::HOMING_METHOD, 0, &a.homing_method.to_le_bytes())
                .await?;
            self.sdo_write(i, obj::HOMING_SPEEDS, 1, &a.homing_speed_rpm.to_le_bytes())
                .await?;
            self.sdo_write(i, obj::HOMING_SPEEDS, 2, &zero_search.to_le_bytes())
                .await?;
            self.sdo_write(
                i,
                obj::HOMING_ACCELERATION,
                0,
                &PROFILE_ACCELERATION_RPM_S.to_le_bytes(),
            )
            .await?;
            self.sdo_write(
                i,
                obj::HOME_CURRENT_THRESHOLD,
                0,
                &a.homing_current_ma.to_le_bytes(),
            )
            .await?;
            self.sdo_write(i, obj::HOME_POSITION, 0, &home_qc.to_le_bytes())
                .await?;
        }
        let mut set: Vec<(usize, Mode)> = active.iter().map(|&i| (i, Mode::Homing)).collect();
        set.extend(self.holds());
        self.enable(&set).await?;
        let mut seq = [0u64; 6];
        for &i in &active {
            seq[i] = self.axes[i].status_seq;
            self.controlword(i, cw::HOMING_START, Mode::Homing).await?;
            self.axes[i].hold = None;
        }
        let act = active.clone();
        // Done when every axis reports attained (or any an error) in a statusword
        // newer than its start command.
        // A statusword sent in the same millisecond as the start may predate it (the drive's
        // periodic TPDO): only later ones tell whether the homing is done.
        let started = self.now();
        let fresh = move |c: &Core, i: usize| {
            c.axes[i].status_seq > seq[i] && c.axes[i].status_at >= started + STATUS_SETTLE
        };
        let res = self
            .wait_for(
                Duration::from_millis(HOMING_TIMEOUT_MS),
                |c| {
                    let names: Vec<String> = act
                        .iter()
                        .filter(|&&i| {
                            !Statusword(c.axes[i].statusword.unwrap_or(0)).homing_attained()
                        })
                        .map(|&i| c.axis(i).label())
                        .collect();
                    format!("homing of {}", names.join(", "))
                },
                |c| {
                    c.stop_requested()
                        || act.iter().any(|&i| {
                            fresh(c, i)
                                && Statusword(c.axes[i].statusword.unwrap_or(0)).homing_error()
                        })
                        || act.iter().all(|&i| {
                            fresh(c, i)
                                && Statusword(c.axes[i].statusword.unwrap_or(0)).homing_attained()
                        })
                },
            )
            .await;
        let failed = active.iter().copied().find(|&i| {
            fresh(self, i) && Statusword(self.axes[i].statusword.unwrap_or(0)).homing_error()
        });
        let stop = self.stop_requested();
        // End homing on every axis either way (bit 4 low holds position).
        if !self.tripped {
            for &i in &active {
                let _ = self
                    .controlword(i, cw::ENABLE_OPERATION_CMD, Mode::Homing)
                    .await;
            }
        }
        res?;
        if let Some(i) = failed {
            let a = self.axis(i);
            return Err(RigError::Homing {
                axis: a.name.clone(),
                node: a.node.get(),
                reason: format!(
                    "statusword 0x{:04X} reports a homing error (bit 13)",
                    self.axes[i].statusword.unwrap_or(0)
                ),
            });
        }
        if stop {
            return Err(RigError::Stopped {
                reason: "homing stopped by operator".into(),
            });
        }
        for &i in &active {
            self.axes[i].hold = Some(self.axis(i).home_position);
        }
        self.homed = true;
        self.log("homed".into());
        Ok(())
    }

    // ---- jog ------------------------------------------------------------------------

    async fn jog(&mut self, axis: usize, velocity: f64) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        if axis >= 6 {
            return Err(RigError::Refused(format!("no axis {axis} (0..6)")));
        }
        let a = self.axis(axis).clone();
        if !a.active {
            return Err(RigError::Refused(format!(
                "{} is locked in this lock pattern ({})",
                a.label(),
                self.cfg.unlocked.machine_name()
            )));
        }
        let rpm = a.units.to_rpm(velocity);
        if !rpm.is_finite() || rpm.abs() > f64::from(a.max_rpm) {
            return Err(RigError::Refused(format!(
                "{}: jog velocity {velocity} ({rpm:.0} rpm) above the motor limit {} rpm",
                a.label(),
                a.max_rpm
            )));
        }
        if self.jog.as_ref().map(|j| j.axis) != Some(axis) {
            if let Some(j) = self.jog.take() {
                self.jog_halt(j.axis, "jog moved to another axis".into())
                    .await?;
            }
            let mut set = vec![(axis, Mode::ProfileVelocity)];
            set.extend(self.holds());
            self.enable(&set).await?;
            self.axes[axis].hold = None;
        }
        let f = self.layouts[axis].velocity_frame(rpm.round() as i32);
        self.send(f, Class::Normal).await?;
        if self.axes[axis].last_cw != cw::ENABLE_OPERATION_CMD {
            self.controlword(axis, cw::ENABLE_OPERATION_CMD, Mode::ProfileVelocity)
                .await?;
        }
        self.jog = Some(Jog {
            axis,
            deadline: self.now() + Duration::from_millis(JOG_TIMEOUT_MS),
        });
        self.set_state(RigState::Jogging);
        Ok(())
    }

    async fn jog_halt(&mut self, axis: usize, reason: String) -> Result<(), RigError> {
        self.jog = None;
        let f = self.layouts[axis].velocity_frame(0);
        let r1 = self.send(f, Class::Normal).await;
        let r2 = self
            .controlword(axis, cw::PV_HALT, Mode::ProfileVelocity)
            .await;
        self.emit(RigEvent::Stopped { reason });
        if !self.tripped {
            let s = self.idle_state();
            self.set_state(s);
        }
        r1.and(r2)
    }

    // ---- motion ---------------------------------------------------------------------

    fn refuse_unless_homed(&self) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        if !self.homed {
            return Err(RigError::Refused("not homed: home first".into()));
        }
        Ok(())
    }

    async fn move_to(&mut self, target: [f64; 6], duration_s: f64) -> Result<(), RigError> {
        self.refuse_unless_homed()?;
        if !(duration_s > 0.0 && duration_s.is_finite()) {
            return Err(RigError::Refused(format!(
                "move duration {duration_s} s is not positive"
            )));
        }
        let mut axes: [Option<DriveTrajectory>; 6] = Default::default();
        for i in self.active() {
            let a = self.axis(i);
            let from = self.axes[i].hold.unwrap_or(self.axes[i].position);
            axes[i] = Some(
                rest_to_rest_trajectory(a, from, target[i], duration_s, self.cfg.ipm_record_ms)
                    .map_err(RigError::from)?,
            );
        }
        let spec = MotionSpec {
            axes,
            duration_s: (duration_s * 1000.0).round().max(1.0) / 1000.0,
            what: "move".into(),
        };
        self.run_motion(spec, RigState::Moving).await.map(|_| ())
    }

    async fn execute(
        &mut self,
        spec: MotionSpec,
        start: [f64; 6],
    ) -> Result<ExecutionReport, RigError> {
        self.refuse_unless_homed()?;
        let mut spec = spec;
        for i in self.active() {
            let p = self.axes[i].position;
            let tol = self.cfg.start_tolerance[i];
            let mut diff = p - start[i];
            if self.axis(i).kind == AxisKind::Revolute {
                // Whole turns apart is the same arm pose: shift the trajectory there.
                let turns = (diff / TAU).round();
                diff -= turns * TAU;
                if turns != 0.0
                    && let Some(t) = spec.axes[i].take()
                {
                    let shift = self.axis(i).units.to_qc(turns * TAU).round() as i32;
                    let pts = t
                        .points()
                        .iter()
                        .map(|p| DrivePoint {
                            position_qc: p.position_qc.saturating_add(shift),
                            ..*p
                        })
                        .collect();
                    spec.axes[i] =
                        Some(DriveTrajectory::new(pts).map_err(|e| RigError::Trajectory {
                            axis: self.axis(i).label(),
                            reason: e.to_string(),
                        })?);
                }
            }
            if diff.abs() > tol {
                return Err(RigError::Refused(format!(
                    "{} stands at {p:.4}, the plan starts at {:.4} (tolerance {tol}): move_to the start first",
                    self.axis(i).label(),
                    start[i]
                )));
            }
        }
        self.run_motion(spec, RigState::Executing).await
    }

    async fn run_motion(
        &mut self,
        spec: MotionSpec,
        state: RigState,
    ) -> Result<ExecutionReport, RigError> {
        self.jog = None;
        self.set_state(state);
        let moving: Vec<usize> = (0..6)
            .filter(|&i| spec.axes[i].is_some() && self.axis(i).active)
            .collect();
        let mut set: Vec<(usize, Mode)> = moving
            .iter()
            .map(|&i| (i, motion_mode(self.axis(i).drive)))
            .collect();
        set.extend(self.holds());
        self.enable(&set).await?;
        for &i in &moving {
            if self.axis(i).drive == DriveModel::Epos2 {
                // 0 clears and disables the buffer, 1 enables it (empty).
                self.sdo_write(
                    i,
                    obj::INTERPOLATION_DATA_CONFIG,
                    obj::IPM_BUFFER_CLEAR_SUB,
                    &[0],
                )
                .await?;
                self.sdo_write(
                    i,
                    obj::INTERPOLATION_DATA_CONFIG,
                    obj::IPM_BUFFER_CLEAR_SUB,
                    &[1],
                )
                .await?;
            }
        }
        let mut streamers: [Option<Box<dyn TrajectoryStreamer + Send>>; 6] = Default::default();
        let mut trajectories: [Option<DriveTrajectory>; 6] = Default::default();
        for &i in &moving {
            let a = self.axis(i).clone();
            let traj = spec.axes[i].clone().expect("moving axes have trajectories");
            let cob = self.layouts[i].rpdo2.cob_id;
            let bad = |e: crate::canopen::epos::StreamError| RigError::Trajectory {
                axis: a.label(),
                reason: e.to_string(),
            };
            let s: Box<dyn TrajectoryStreamer + Send> = match a.drive {
                DriveModel::Epos2 => {
                    Box::new(IpmStreamer::new(cob, &traj, IpmLevels::default()).map_err(bad)?)
                }
                DriveModel::Epos4 => Box::new(
                    CspStreamer::new(
                        cob,
                        &traj,
                        u32::from(self.cfg.sync_period_ms),
                        a.units.qc_per_motor_rev,
                    )
                    .map_err(bad)?,
                ),
            };
            streamers[i] = Some(s);
            trajectories[i] = Some(traj);
        }
        let mut prime = Vec::new();
        for s in streamers.iter_mut().flatten() {
            prime.extend(s.prime());
        }
        self.motion = Some(Motion {
            trajectories,
            streamers,
            start: None,
            duration_s: spec.duration_s,
            peak_torque: [0.0; 6],
            peak_fe: [0.0; 6],
            samples: 0,
            ip_seen: [false; 6],
        });
        for f in prime {
            self.send(f, Class::Normal).await?;
        }
        // Synchronous start: the start controlwords go out back to back.
        for &i in &moving {
            let mode = motion_mode(self.axis(i).drive);
            let word = match self.axis(i).drive {
                DriveModel::Epos2 => cw::IPM_START,
                DriveModel::Epos4 => cw::ENABLE_OPERATION_CMD,
            };
            self.controlword(i, word, mode).await?;
        }
        let start = self.now();
        if let Some(m) = self.motion.as_mut() {
            m.start = Some(start);
        }
        self.log(format!("{} started ({:.3} s)", spec.what, spec.duration_s));
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        let end = start + Duration::from_secs_f64(spec.duration_s) + period;
        let give_up = end + Duration::from_secs(1);
        loop {
            if self.stop_requested() {
                return self.halt_motion(&moving, start).await;
            }
            let now = self.now();
            let finished = self
                .motion
                .as_ref()
                .is_some_and(|m| m.streamers.iter().flatten().all(|s| s.is_finished()));
            if now >= end && finished {
                break;
            }
            if now >= give_up {
                let i = moving[0];
                let f = self.axis_fault(
                    i,
                    "trajectory streaming: the drives stopped asking for records".into(),
                    None,
                );
                return Err(self.trip(f, false).await);
            }
            self.op_deadline = Some(if now < end { end } else { give_up });
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
        let m = self.motion.take().expect("motion running");
        for &i in &moving {
            let mode = motion_mode(self.axis(i).drive);
            // Bit 4 low: leave IP mode at rest on the final record.
            self.controlword(i, cw::ENABLE_OPERATION_CMD, mode).await?;
            let u = self.axis(i).units;
            let last = m.trajectories[i]
                .as_ref()
                .and_then(|t| t.points().last().copied())
                .map(|p| u.from_qc(f64::from(p.position_qc)));
            self.axes[i].hold = last;
        }
        let report = ExecutionReport {
            duration_s: secs(self.now() - start),
            peak_measured_torque_nm: m.peak_torque,
            peak_following_error: m.peak_fe,
            samples: m.samples,
        };
        self.log(format!(
            "{} done in {:.3} s, {} samples",
            spec.what, report.duration_s, report.samples
        ));
        Ok(report)
    }

    /// Controlled halt of a running motion (halt bit), then leave IP mode.
    async fn halt_motion(
        &mut self,
        moving: &[usize],
        start: Duration,
    ) -> Result<ExecutionReport, RigError> {
        let at = secs(self.now() - start);
        let total = self.motion.as_ref().map_or(0.0, |m| m.duration_s);
        for &i in moving {
            let mode = motion_mode(self.axis(i).drive);
            let word = crate::canopen::cia402::with_halt(self.axes[i].last_cw, true);
            self.controlword(i, word, mode).await?;
        }
        // The drives decelerate on their own ramp; stop streaming.
        if let Some(m) = self.motion.as_mut() {
            m.streamers = Default::default();
        }
        let mv = moving.to_vec();
        let _ = self
            .wait_for(
                HALT_TIMEOUT,
                |_| "halt".into(),
                |c| {
                    mv.iter()
                        .all(|&i| c.axis(i).units.to_rpm(c.axes[i].velocity).abs() < STANDSTILL_RPM)
                },
            )
            .await;
        self.motion = None;
        for &i in moving {
            let mode = motion_mode(self.axis(i).drive);
            self.controlword(i, cw::ENABLE_OPERATION_CMD, mode).await?;
            if self.axis(i).drive == DriveModel::Epos2 {
                self.sdo_write(
                    i,
                    obj::INTERPOLATION_DATA_CONFIG,
                    obj::IPM_BUFFER_CLEAR_SUB,
                    &[0],
                )
                .await?;
            }
            self.axes[i].hold = Some(self.axes[i].position);
        }
        let reason = format!("stopped by operator at t = {at:.3} s of {total:.3} s");
        self.emit(RigEvent::Stopped {
            reason: reason.clone(),
        });
        Err(RigError::Stopped { reason })
    }

    // ---- fault reset ------------------------------------------------------------------

    async fn fault_reset(&mut self) -> Result<(), RigError> {
        if self.transport_dead {
            return Err(RigError::Refused(format!(
                "transport {} is disconnected: connect again",
                self.uri
            )));
        }
        if let Some(i) = (0..6).find(|&i| self.axes[i].rebooted) {
            return Err(RigError::Refused(format!(
                "{} rebooted and lost its configuration: disconnect and connect again",
                self.axis(i).label()
            )));
        }
        if let Some(i) = (0..6).find(|&i| self.hb_consumer.is_lost(self.axis(i).node)) {
            return Err(RigError::Refused(format!(
                "{}: heartbeat still lost",
                self.axis(i).label()
            )));
        }
        self.tripped = false;
        self.pending_trip = None;
        self.pending_disable = None;
        self.stop_enforce = None;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            self.controlword(i, cw::DISABLE_VOLTAGE, mode).await?;
        }
        for i in 0..6 {
            let mode = self.axes[i].mode;
            self.controlword(i, cw::FAULT_RESET_CMD, mode).await?;
        }
        let r = self
            .wait_for(
                ENABLE_TIMEOUT,
                |c| {
                    let names: Vec<String> = (0..6)
                        .filter(|&i| {
                            matches!(
                                drive_state(c.axes[i].statusword),
                                Some(State::Fault | State::FaultReactionActive)
                            )
                        })
                        .map(|i| c.axis(i).label())
                        .collect();
                    format!("fault reset of {}", names.join(", "))
                },
                |c| {
                    c.axes.iter().all(|a| {
                        !matches!(
                            drive_state(a.statusword),
                            Some(State::Fault | State::FaultReactionActive)
                        )
                    })
                },
            )
            .await;
        for i in 0..6 {
            let mode = self.axes[i].mode;
            let _ = self.controlword(i, cw::DISABLE_VOLTAGE, mode).await;
        }
        r?;
        self.faults.clear();
        let s = self.idle_state();
        self.set_state(s);
        self.log("fault reset".into());
        Ok(())
    }
}
