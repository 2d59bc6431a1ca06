//! The rig task: owns the transport and every sans-I/O state machine. Operations
//! (connect, home, execute, ...) are written as sequential async code that waits
//! through [`Core::step`], which handles every frame, timer, e-stop and command in
//! the meantime — so watchdogs run whatever the rig is doing.

mod connect;
mod event;
mod feedback;
mod home;
mod motion;
mod reset;
mod sdo;
mod watchdog;

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::Instant;

use crate::can::{CanTransport, Frame, Received};
use crate::canopen::NodeId;
use crate::canopen::cia402::{Mode, State, Step, Target, controlword as cw, next_step};
use crate::canopen::epos::{BufferStatus, DriveTrajectory, TrajectoryStreamer};
use crate::canopen::heartbeat::{HeartbeatConsumer, HeartbeatProducer};
use crate::canopen::sdo::{SdoAbort, SdoClient, SdoDone};
use crate::canopen::sync::SyncProducer;
use crate::rig::axis::AxisConfig;
use crate::rig::beat::Beat;
use crate::rig::layout::PdoLayout;
use crate::rig::stop::StopFrames;
use crate::rig::{
    AxisStatus, Cmd, Reply, RigConfig, RigError, RigEvent, RigFault, RigState, RigStatus,
};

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
    /// A frame, and the bus time when it was taken from the queue (rig clock).
    Frame(Result<Received, crate::can::TransportError>, Duration),
    /// The receive queue was empty at `.0` (the bus time then, rig clock).
    Timer(Duration),
    Cmd(Option<Cmd>),
}

/// The channels between the handle and the rig task.
pub(super) struct Channels {
    pub cmd_rx: mpsc::Receiver<Cmd>,
    pub estop_rx: mpsc::UnboundedReceiver<String>,
    pub events: broadcast::Sender<RigEvent>,
    pub status_tx: watch::Sender<RigStatus>,
}

/// A stretch in which the rig task ran late (its own stall, not a drive's silence).
#[derive(Clone, Copy, Debug)]
struct Stall {
    /// Rig clock when the lateness was first seen.
    seen_at: Duration,
    worst: Duration,
    /// The heartbeat keeper's count when the stall was first seen.
    covered_before: u64,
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
    /// The SYNC the last position (TPDO2) answered, and when that position arrived: a
    /// position is newer than a statusword only if its SYNC went out after the statusword
    /// came in (the drive samples its position at the SYNC).
    feedback_sync: Option<Duration>,
    feedback_at: Duration,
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
    /// The time up to which every frame has been handled (rig clock, from frame stamps
    /// and the bus time): watchdogs judge silence up to here and no further.
    horizon: Duration,
    stall: Option<Stall>,
    /// SYNCs sent recently (rig clock), for the stale-feedback watch.
    sync_sent: VecDeque<Duration>,
    /// Stamp of each drive's last feedback TPDO (rig clock).
    feedback_at: [Duration; 6],
    stop_frames: Arc<StopFrames>,
    /// Shared with the heartbeat keeper thread, which covers for this task when late.
    beat: Arc<Beat>,
    /// [`Beat::covered`] at the last wake-up.
    beat_seen: u64,
    /// Test seam: stall this long right after the next SYNC.
    stall_after_sync: Option<Duration>,
    /// The trip being handled is an e-stop from the handle (its quick stops are claimed
    /// through `stop_frames`, shared with the stop thread).
    estop_from_handle: bool,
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

fn drive_state(sw: Option<u16>) -> Option<State> {
    sw.and_then(|s| State::from_statusword(s).ok())
}

impl Core {
    pub(super) fn new(
        cfg: Arc<RigConfig>,
        transport: Box<dyn CanTransport>,
        channels: Channels,
        stop_frames: Arc<StopFrames>,
        beat: Arc<Beat>,
    ) -> Core {
        let Channels {
            cmd_rx,
            estop_rx,
            events,
            status_tx,
        } = channels;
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
            feedback_sync: None,
            feedback_at: Duration::ZERO,
            hold: None,
            setpoint: 0.0,
        });
        let master = NodeId::new(cfg.master_node_id)
            .unwrap_or_else(|_| NodeId::new(127).expect("127 is a node id"));
        for (i, layout) in layouts.iter().enumerate() {
            stop_frames.set(
                i,
                layout.controlword_frame(cw::QUICK_STOP_CMD, Mode::ProfilePosition),
            );
        }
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
            horizon: Duration::ZERO,
            stall: None,
            sync_sent: VecDeque::new(),
            feedback_at: [Duration::ZERO; 6],
            stop_frames,
            beat,
            beat_seen: 0,
            stall_after_sync: None,
            estop_from_handle: false,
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

    /// The instant of rig time 0.
    pub(crate) fn epoch(&self) -> Instant {
        self.clock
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
            error_register: None,
        }
    }

    fn bus_fault(&self, reason: String) -> RigFault {
        RigFault {
            node: 0,
            axis: "bus".into(),
            reason: format!("bus {}: {reason}", self.uri),
            code: None,
            error_register: None,
        }
    }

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
        if self.axes[i].mode != mode {
            // The stop thread's frame follows the drive into its new mode.
            self.stop_frames.set(
                i,
                self.layouts[i].controlword_frame(cw::QUICK_STOP_CMD, mode),
            );
        }
        self.axes[i].mode = mode;
        Ok(())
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
            if self.horizon >= until {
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
            // Handled by `step` before it gets here.
            Cmd::Stall(_) | Cmd::StallAfterSync(_) => {}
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
}
