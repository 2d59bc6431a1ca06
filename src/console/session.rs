//! The console's driver: one tokio task owning the `Console`, carrying out its effects (the
//! optimiser on a std thread, the rig, the recorder) and feeding their outcomes back as events.
//! The TUI and the script mode both talk to it through a `SessionHandle`.

use super::recording::{self, wall_ns};
use super::{Command, Console, Effect, Event, Refusal, Selection, State};
use crate::can::SimBus;
use crate::model::{Manipulator, Task};
use crate::plan::{PLAN_SAMPLES, Plan};
use crate::profile::{Profile, TaskFile};
use crate::record::{
    ExecutionEvent, FaultMsg, LogLevel, LogMsg, Recorder, RecorderHandle, RecorderState,
    StateTransitionMsg, Time,
};
use crate::resolve::{OptimiseOptions, Phase, Problem, optimise};
use crate::rig::{Rig, RigEvent};
use crate::sim::SimRig;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{Notify, mpsc, oneshot, watch};

/// How a session is set up.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    pub profile: Profile,
    /// Where the profile was loaded from (tasks are looked up beside it).
    pub profile_path: PathBuf,
    /// `sim` (the default: a simulated rig in this process), `socketcan:can0`, `slcan:...`.
    pub bus_uri: String,
    /// Where logs are written (`logs/`); None records nothing.
    pub log_dir: Option<PathBuf>,
}

/// Seams for the fault campaign and the soak test: where the simulated rig lives, what
/// plans, how the log is written. `SessionHooks::default()` is the production session.
#[derive(Clone, Default)]
pub struct SessionHooks {
    /// The bus a `sim` URI connects to, with a simulated rig the caller has spawned on it
    /// (and keeps, to inject faults and watch the drives). None: the session spawns a fresh
    /// bus and simulated rig at every connect.
    pub sim_bus: Option<SimBus>,
    /// Plans instead of the optimiser (the campaign optimises once and reuses the plan).
    pub planner: Option<Planner>,
    /// Options of the session log (a size cap stands in for a full disk).
    pub recorder: Option<crate::record::RecorderOptions>,
}

/// A replacement for the optimiser: the selection in, the plan out.
pub type Planner = Arc<dyn Fn(&Selection) -> Result<Plan, String> + Send + Sync>;

impl std::fmt::Debug for SessionHooks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionHooks")
            .field("sim_bus", &self.sim_bus.is_some())
            .field("planner", &self.planner.is_some())
            .field("recorder", &self.recorder)
            .finish()
    }
}

/// The e-stop line: a flag and a wake-up that jump every queue, and why.
#[derive(Default)]
struct EStopLine {
    raised: AtomicBool,
    notify: Notify,
    reason: std::sync::Mutex<Option<String>>,
}

/// What the faces of the console draw: the console and the session's own status.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub console: Console,
    /// Bumped on every change.
    pub version: u64,
    pub last_refusal: Option<Refusal>,
    pub bus_uri: String,
    pub log_path: Option<PathBuf>,
    /// "recording", "not recording", or the recorder's error.
    pub log_status: String,
    /// The last lines of the session log (commands, refusals, events), newest last.
    pub log_lines: Vec<String>,
}

enum Input {
    Command(Command, Option<oneshot::Sender<Result<(), Refusal>>>),
}

/// Results of rig work that the driver itself must hold (not console events).
enum Link {
    Connected(Result<Connection, String>),
    /// An event of the rig of connection `generation` (older ones are stale).
    RigEvent(u64, RigEvent),
}

/// What a connect brings back: the rig, the simulated rig behind a `sim` bus, the bus lock.
struct Connection {
    rig: Rig,
    sim: Option<SimRig>,
    lock: Option<crate::can::BusLock>,
}

/// How often the session log's health is checked while connected.
const LOG_WATCH: Duration = Duration::from_millis(20);
/// While connected the session flushes its log this often on its own clock (the simulated
/// one in tests), besides the recorder's own flush each second of wall time.
const LOG_FLUSH: Duration = Duration::from_millis(250);

/// A jog ends when no jog command arrives within this (the dead-man), as the rig's own.
const JOG_DEADMAN: Duration = Duration::from_millis(crate::rig::JOG_TIMEOUT_MS);
/// Platform jog: the pose moves by the jog velocity over each step of this length.
const PLATFORM_STEP_S: f64 = 0.1;

/// A platform jog shared between the session and its stepping task.
struct PlatformJog {
    /// The stepping task runs.
    busy: AtomicBool,
    /// The jog is held: the task takes another step after this one.
    active: AtomicBool,
    /// The latest jog command: the degree of freedom and its velocity.
    command: Mutex<(super::PlatformDof, f64)>,
    /// The pose of the last step: forward kinematics starts from it.
    pose: Mutex<Option<[f64; 3]>>,
}

impl Default for PlatformJog {
    fn default() -> PlatformJog {
        PlatformJog {
            busy: AtomicBool::new(false),
            active: AtomicBool::new(false),
            command: Mutex::new((super::PlatformDof::X, 0.0)),
            pose: Mutex::new(None),
        }
    }
}

/// A mutex's value; a panic elsewhere leaves nothing half-done in these plain values.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The handle the TUI and the script mode hold. Cheap to clone.
#[derive(Clone)]
pub struct SessionHandle {
    tx: mpsc::UnboundedSender<Input>,
    estop: Arc<EStopLine>,
    state: watch::Receiver<Arc<Snapshot>>,
}

impl SessionHandle {
    /// Send a command without waiting for the verdict. An e-stop jumps every queue.
    pub fn send(&self, cmd: Command) {
        if cmd == Command::EStop {
            self.estop.raised.store(true, Ordering::SeqCst);
            self.estop.notify.notify_one();
            return;
        }
        let _ = self.tx.send(Input::Command(cmd, None));
    }

    /// Send a command and wait for the console to accept or refuse it.
    pub async fn submit(&self, cmd: Command) -> Result<(), Refusal> {
        if cmd == Command::EStop {
            self.send(cmd);
            // The verdict of an e-stop is always yes; wait until the driver has applied it.
            let _ = self
                .wait_until(Duration::from_secs(5), |s| {
                    s.console.state == State::EStopped
                })
                .await;
            return Ok(());
        }
        let (tx, rx) = oneshot::channel();
        if self.tx.send(Input::Command(cmd.clone(), Some(tx))).is_err() {
            return Err(Refusal {
                command: cmd.name(),
                reason: "the session has ended".into(),
            });
        }
        rx.await.unwrap_or_else(|_| {
            Err(Refusal {
                command: cmd.name(),
                reason: "the session has ended".into(),
            })
        })
    }

    /// e-stop for a reason other than the operator's key (the terminal lost, SIGTERM, a
    /// panic): the same line as [`Command::EStop`], with the reason carried to the log.
    pub fn estop_because(&self, reason: &str) {
        *self.estop.reason.lock().unwrap_or_else(|e| e.into_inner()) = Some(reason.to_string());
        self.send(Command::EStop);
    }

    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.state.borrow().clone()
    }

    pub fn watch(&self) -> watch::Receiver<Arc<Snapshot>> {
        self.state.clone()
    }

    /// Wait until the console satisfies `pred`, or `timeout` passes (tokio time).
    pub async fn wait_until<F>(
        &self,
        timeout: Duration,
        mut pred: F,
    ) -> Result<Arc<Snapshot>, Arc<Snapshot>>
    where
        F: FnMut(&Snapshot) -> bool,
    {
        let mut rx = self.state.clone();
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let snap = rx.borrow_and_update().clone();
            if pred(&snap) {
                return Ok(snap);
            }
            match tokio::time::timeout_at(deadline, rx.changed()).await {
                Ok(Ok(())) => {}
                _ => return Err(self.snapshot()),
            }
        }
    }
}

/// Start a session on the current tokio runtime.
pub fn spawn(opts: SessionOptions) -> (SessionHandle, tokio::task::JoinHandle<()>) {
    spawn_with(opts, SessionHooks::default())
}

/// Start a session with seams set (see [`SessionHooks`]).
pub fn spawn_with(
    opts: SessionOptions,
    hooks: SessionHooks,
) -> (SessionHandle, tokio::task::JoinHandle<()>) {
    let (tx, rx) = mpsc::unbounded_channel();
    let (ev_tx, ev_rx) = mpsc::unbounded_channel();
    let console = Console::new(opts.profile.clone());
    let snapshot = Arc::new(Snapshot {
        console: console.clone(),
        version: 0,
        last_refusal: None,
        bus_uri: opts.bus_uri.clone(),
        log_path: None,
        log_status: "not recording".into(),
        log_lines: Vec::new(),
    });
    let (state_tx, state_rx) = watch::channel(snapshot);
    let estop = Arc::new(EStopLine::default());
    let (link_tx, link_rx) = mpsc::unbounded_channel();
    let driver = Driver {
        link_tx,
        rig: None,
        sim: None,
        bus_lock: None,
        hooks,
        jog_deadline: None,
        platform_jog: false,
        platform: Arc::new(PlatformJog::default()),
        opts,
        console,
        state_tx,
        ev_tx,
        cancel: Arc::new(AtomicBool::new(false)),
        version: 0,
        last_refusal: None,
        log_lines: Vec::new(),
        recorder: None,
        recorder_error: None,
        finished_log: None,
        plan_seq: 0,
        next_flush: tokio::time::Instant::now(),
        failed_log: None,
        next_log_check: tokio::time::Instant::now(),
        generation: 0,
        plan_id: String::new(),
        exec_start_ns: 0,
    };
    let handle = SessionHandle {
        tx,
        estop: estop.clone(),
        state: state_rx,
    };
    let join = tokio::spawn(driver.run(rx, ev_rx, link_rx, estop));
    (handle, join)
}

struct Driver {
    link_tx: mpsc::UnboundedSender<Link>,
    rig: Option<Rig>,
    /// The simulated rig behind the `sim` bus, alive while connected.
    sim: Option<SimRig>,
    /// Held while connected: a second console on the same bus is refused.
    bus_lock: Option<crate::can::BusLock>,
    hooks: SessionHooks,
    jog_deadline: Option<tokio::time::Instant>,
    platform_jog: bool,
    platform: Arc<PlatformJog>,
    opts: SessionOptions,
    console: Console,
    state_tx: watch::Sender<Arc<Snapshot>>,
    ev_tx: mpsc::UnboundedSender<Event>,
    cancel: Arc<AtomicBool>,
    version: u64,
    last_refusal: Option<Refusal>,
    log_lines: Vec<String>,
    recorder: Option<RecorderHandle>,
    recorder_error: Option<String>,
    finished_log: Option<PathBuf>,
    plan_seq: u64,
    next_flush: tokio::time::Instant,
    /// Why the last session log failed, for the first message of the next one.
    failed_log: Option<String>,
    next_log_check: tokio::time::Instant,
    /// Bumped at every connect and disconnect: events of older rigs are ignored.
    generation: u64,
    plan_id: String,
    exec_start_ns: u64,
}

impl Driver {
    /// Start the session log at the first plan or connection.
    fn ensure_recorder(&mut self) {
        if self.recorder.is_some() || self.recorder_error.is_some() {
            return;
        }
        let Some(dir) = self.opts.log_dir.clone() else {
            return;
        };
        let machine = self.console.selection.unlocked.machine_name();
        let options = self.hooks.recorder.clone().unwrap_or_default();
        // The first flush proves the file takes data (a full disk fails here, not later).
        let started = Recorder::new(dir, &machine)
            .options(options)
            .start(wall_ns())
            .and_then(|h| h.flush_sync().map(|()| h));
        match started {
            Ok(h) => {
                crate::record::install_panic_flush(&h);
                self.log(format!("recording to {}", h.path().display()));
                self.recorder = Some(h);
                if let Some(prev) = self.failed_log.take() {
                    // The new file says why the one before it ends early.
                    self.record_fault("log", 0, &prev);
                }
            }
            Err(e) => {
                let msg = format!("not recording: {e}");
                self.log(msg.clone());
                self.recorder_error = Some(msg);
            }
        }
    }

    fn record(&self, msg: impl Into<crate::record::LogMessage>) {
        if let Some(r) = &self.recorder {
            // A full queue drops and counts; the status reports it.
            let _ = r.log(wall_ns(), msg);
        }
    }

    fn record_log(&self, level: LogLevel, text: &str) {
        self.record(LogMsg::new(wall_ns(), level, "console", text));
    }

    fn record_fault(&self, source: &str, code: u32, text: &str) {
        self.record(FaultMsg {
            timestamp: Time::from_ns(wall_ns()),
            source: source.to_string(),
            code,
            text: text.to_string(),
        });
        if let Some(r) = &self.recorder {
            r.flush();
        }
    }

    fn record_event(&mut self, ev: &Event) {
        match ev {
            Event::Progress(p) => self.record(recording::progress_msg(p, wall_ns())),
            Event::Planned(Ok(plan)) => {
                self.plan_seq += 1;
                self.plan_id = format!("plan-{}", self.plan_seq);
                self.record(recording::plan_msg(plan, &self.plan_id, wall_ns()));
            }
            Event::Joints(j) => {
                self.record(recording::joint_state_msg(j, wall_ns()));
                if self.console.state == State::Executing {
                    self.record(recording::setpoints_msg(j, &self.plan_id, wall_ns()));
                }
            }
            Event::Fault(reason) => self.record_fault("rig", 0, reason),
            Event::Connected(Err(e)) => self.record_fault("connect", 0, e),
            Event::Executed(r) => {
                let outcome = match r {
                    Ok(_) => "completed".to_string(),
                    Err(_) => "faulted".to_string(),
                };
                self.record(recording::execution_msg(
                    &self.plan_id,
                    ExecutionEvent::End,
                    self.exec_start_ns,
                    wall_ns(),
                    &outcome,
                ));
            }
            _ => {}
        }
    }

    fn log_status(&self) -> (Option<PathBuf>, String) {
        match (&self.recorder, &self.recorder_error) {
            (Some(r), _) => {
                let st = r.status();
                let text = match &st.state {
                    RecorderState::Recording => format!(
                        "recording ({} messages, {} dropped)",
                        st.written, st.dropped
                    ),
                    RecorderState::Finished => "finished".to_string(),
                    RecorderState::Failed(e) => format!("log failed: {e}"),
                };
                (Some(r.path().to_path_buf()), text)
            }
            (None, Some(e)) => (self.finished_log.clone(), e.clone()),
            (None, None) if self.finished_log.is_some() => {
                (self.finished_log.clone(), "finished".into())
            }
            (None, None) => (None, "not recording".into()),
        }
    }

    async fn run(
        mut self,
        mut rx: mpsc::UnboundedReceiver<Input>,
        mut ev_rx: mpsc::UnboundedReceiver<Event>,
        mut link_rx: mpsc::UnboundedReceiver<Link>,
        estop: Arc<EStopLine>,
    ) {
        loop {
            // e-stop before anything else queued.
            if estop.raised.swap(false, Ordering::SeqCst) {
                let reason = estop
                    .reason
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .take();
                match reason {
                    Some(r) => self.hazard(&r),
                    None => self.apply_command(Command::EStop, None),
                }
                self.publish();
                continue;
            }
            let jog_deadline = self.jog_deadline;
            let watch_log = self.console.connected && self.recorder.is_some();
            let log_due = self.next_log_check;
            tokio::select! {
                biased;
                _ = estop.notify.notified() => continue,
                // A deadline, not a fresh sleep per turn: events come faster than LOG_WATCH.
                _ = tokio::time::sleep_until(log_due), if watch_log => {
                    self.next_log_check = tokio::time::Instant::now() + LOG_WATCH;
                    self.check_log();
                }
                Some(link) = link_rx.recv() => self.on_link(link),
                _ = async { tokio::time::sleep_until(jog_deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if jog_deadline.is_some() => {
                    self.jog_deadline = None;
                    self.end_jog("dead-man: no jog command within the timeout");
                }
                input = rx.recv() => match input {
                    Some(Input::Command(cmd, reply)) => self.apply_command(cmd, reply),
                    None => {
                        // Every handle is gone: the operator is gone. Stop motion before leaving.
                        if self.console.state.is_motion() || self.console.connected {
                            self.apply_command(Command::EStop, None);
                        }
                        self.apply_command(Command::Quit, None);
                    }
                },
                Some(ev) = ev_rx.recv() => {
                    self.record_event(&ev);
                    let line = event_line(&ev);
                    let fx = self.console.event(ev);
                    if let Some(l) = line {
                        self.log(l);
                    }
                    self.carry_out(fx);
                }
            }
            self.publish();
            if self.console.quit {
                break;
            }
        }
        if let Some(rig) = self.rig.take() {
            rig.disconnect().await;
        }
        self.sim = None;
        self.bus_lock = None;
        if let Some(r) = self.recorder.take() {
            let _ = r.finish();
            self.finished_log = Some(r.path().to_path_buf());
        }
        self.publish();
    }

    /// A hazard the session found itself: e-stop with its reason, and record it.
    fn hazard(&mut self, reason: &str) {
        self.log(format!("> estop ({reason})"));
        let fx = self.console.estop(reason);
        self.carry_out(fx);
    }

    /// A session log that stopped writing: nothing moves unrecorded.
    fn check_log(&mut self) {
        let Some(r) = &self.recorder else { return };
        let now = tokio::time::Instant::now();
        if now >= self.next_flush {
            self.next_flush = now + LOG_FLUSH;
            r.flush();
        }
        if let RecorderState::Failed(e) = r.status().state {
            let reason = format!("session log failed: {e}");
            self.recorder = None;
            self.failed_log = Some(reason.clone());
            self.recorder_error = Some(reason.clone());
            if self.console.state != State::EStopped {
                self.hazard(&reason);
            }
        }
    }

    /// Why motion cannot be recorded, if it cannot: connect and motion are then refused.
    fn unrecordable(&mut self, cmd: &Command) -> Option<Refusal> {
        if matches!(cmd, Command::Reset)
            && self.recorder_error.is_some()
            && self.recorder.is_none()
            && self.opts.log_dir.is_some()
        {
            // A failed log is replaced by a new file at reset; if that fails too, no reset.
            self.recorder_error = None;
            self.ensure_recorder();
            return self.recorder_error.as_ref().map(|e| Refusal {
                command: cmd.name(),
                reason: format!("{e}: the session log still cannot be written"),
            });
        }
        let moves = matches!(
            cmd,
            Command::Connect
                | Command::Home
                | Command::Jog { .. }
                | Command::JogPlatform { .. }
                | Command::GoToStart
                | Command::Execute
        );
        if !moves || self.opts.log_dir.is_none() {
            return None;
        }
        if matches!(cmd, Command::Connect) {
            self.ensure_recorder();
        } else {
            self.check_log();
        }
        self.recorder_error.as_ref().map(|e| Refusal {
            command: cmd.name(),
            reason: format!(
                "{e}; pkmctl does not move a rig it cannot record (free the disk or choose another --log-dir)"
            ),
        })
    }

    fn on_link(&mut self, link: Link) {
        match link {
            Link::Connected(Ok(Connection { rig, sim, lock })) => {
                // Forward the rig's events for as long as it lives.
                self.generation += 1;
                let generation = self.generation;
                let mut events = rig.subscribe();
                let tx = self.link_tx.clone();
                tokio::spawn(async move {
                    loop {
                        match events.recv().await {
                            Ok(ev) => {
                                if tx.send(Link::RigEvent(generation, ev)).is_err() {
                                    break;
                                }
                            }
                            Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                            Err(_) => break,
                        }
                    }
                });
                self.rig = Some(rig);
                self.sim = sim;
                self.bus_lock = lock;
                self.feed(Event::Connected(Ok(())));
            }
            Link::Connected(Err(e)) => self.feed(Event::Connected(Err(e))),
            Link::RigEvent(generation, _) if generation != self.generation => {}
            Link::RigEvent(_, ev) => match ev {
                RigEvent::Sample(j) => self.feed(Event::Joints(super::JointView {
                    t_s: j.t_s,
                    position: j.position,
                    velocity: j.velocity,
                    current_a: j.current_a,
                    torque_nm: j.torque_nm,
                    setpoint: j.setpoint,
                    drive_state: self.rig.as_ref().map_or([None; 6], |r| {
                        r.watch_status()
                            .borrow()
                            .axes
                            .each_ref()
                            .map(|a| a.drive_state)
                    }),
                })),
                RigEvent::Fault(f) => self.feed(Event::Fault(f.reason.clone())),
                RigEvent::Frame { tx, frame, at_s: _ } => self.record_frame(tx, &frame),
                RigEvent::State(crate::rig::RigState::Disconnected) => {
                    if self.rig.take().is_some() {
                        self.sim = None;
                        self.bus_lock = None;
                        self.feed(Event::Disconnected("the rig disconnected".into()));
                    }
                }
                RigEvent::Log(line) => self.log(line),
                RigEvent::State(_) | RigEvent::Progress { .. } | RigEvent::Stopped { .. } => {}
            },
        }
    }

    /// An event produced by the driver itself.
    fn feed(&mut self, ev: Event) {
        self.record_event(&ev);
        if let Some(l) = event_line(&ev) {
            self.log(l);
        }
        let fx = self.console.event(ev);
        self.carry_out(fx);
    }

    fn record_frame(&self, tx: bool, frame: &crate::can::Frame) {
        use crate::record::{CanFrameKind, CanFrameMsg, Direction};
        if self.recorder.is_none() {
            return;
        }
        let (kind, err) = match frame.kind() {
            crate::can::FrameKind::Data => (CanFrameKind::Data, None),
            crate::can::FrameKind::Remote => (CanFrameKind::Remote, None),
            crate::can::FrameKind::Error(e) => (CanFrameKind::Error, Some(e.to_string())),
        };
        let mut msg = CanFrameMsg::new(
            wall_ns(),
            u32::from(frame.id()),
            frame.len() as u8,
            frame.payload(),
            kind,
            if tx { Direction::Tx } else { Direction::Rx },
        );
        if let Some(e) = err {
            msg.error = e;
        }
        self.record(msg);
    }

    fn end_jog(&mut self, why: &str) {
        if self.platform_jog {
            // A platform jog is a series of short moves: the last one ends by itself.
            self.platform_jog = false;
            self.platform.active.store(false, Ordering::SeqCst);
            let platform = self.platform.clone();
            let ev = self.ev_tx.clone();
            tokio::spawn(async move {
                while platform.busy.load(Ordering::SeqCst) {
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
                let _ = ev.send(Event::JogEnded(Ok(())));
            });
            return;
        }
        if let Some(rig) = self.rig.clone() {
            let ev = self.ev_tx.clone();
            let why = why.to_string();
            tokio::spawn(async move {
                let r = rig.jog_stop().await.map_err(|e| e.to_string());
                let _ = ev.send(Event::JogEnded(
                    r.map(|_| ()).map_err(|e| format!("{why}: {e}")),
                ));
            });
        }
    }

    /// Run a rig call in its own task and post its outcome as an event.
    fn with_rig<F, Fut>(&mut self, f: F)
    where
        F: FnOnce(Rig) -> Fut + Send + 'static,
        Fut: std::future::Future<Output = Event> + Send + 'static,
    {
        match self.rig.clone() {
            Some(rig) => {
                let ev = self.ev_tx.clone();
                tokio::spawn(async move {
                    let e = f(rig).await;
                    let _ = ev.send(e);
                });
            }
            None => {
                let _ = self.ev_tx.send(Event::Fault("no rig connected".into()));
            }
        }
    }

    fn connect(&mut self) {
        self.ensure_recorder();
        let uri = self.opts.bus_uri.clone();
        let profile = self.opts.profile.clone();
        let unlocked = self.console.selection.unlocked;
        let tx = self.link_tx.clone();
        let hooks = self.hooks.clone();
        tokio::spawn(async move {
            let r = open_rig(&uri, &profile, unlocked, &hooks).await;
            let _ = tx.send(Link::Connected(r));
        });
    }

    fn jog_platform(&mut self, dof: super::PlatformDof, velocity: f64) {
        self.platform_jog = true;
        self.jog_deadline = Some(tokio::time::Instant::now() + JOG_DEADMAN);
        *lock(&self.platform.command) = (dof, velocity);
        self.platform.active.store(true, Ordering::SeqCst);
        if self.platform.busy.swap(true, Ordering::SeqCst) {
            return; // the stepping task runs and takes the latest command at its next step
        }
        let m = Manipulator::new(&self.opts.profile, self.console.selection.unlocked);
        let mut position = self.console.joints.position;
        let platform = self.platform.clone();
        let ev = self.ev_tx.clone();
        let Some(rig) = self.rig.clone() else {
            platform.busy.store(false, Ordering::SeqCst);
            return;
        };
        // Step after step while the jog is held (the dead-man or a stop clears `active`), so
        // the platform moves at the commanded rate whatever the command repeat rate.
        tokio::spawn(async move {
            let result = loop {
                let (dof, velocity) = *lock(&platform.command);
                let guess = *lock(&platform.pose);
                let (target, pose) = match platform_step(&m, position, guess, dof, velocity) {
                    Ok(step) => step,
                    Err(e) => break Err(e),
                };
                *lock(&platform.pose) = Some(pose);
                if let Err(e) = rig.move_to(target, PLATFORM_STEP_S).await {
                    break Err(e.to_string());
                }
                position = target;
                if !platform.active.load(Ordering::SeqCst) {
                    break Ok(());
                }
            };
            platform.busy.store(false, Ordering::SeqCst);
            if let Err(e) = result {
                let _ = ev.send(Event::JogEnded(Err(format!("platform jog: {e}"))));
            }
        });
    }

    fn log(&mut self, line: String) {
        let level = if line.starts_with("FAULT") || line.starts_with("E-STOP") {
            LogLevel::Error
        } else if line.starts_with("refused") || line.starts_with("warning") {
            LogLevel::Warning
        } else {
            LogLevel::Info
        };
        self.record_log(level, &line);
        self.log_lines.push(line);
        if self.log_lines.len() > 200 {
            self.log_lines.drain(..self.log_lines.len() - 200);
        }
    }

    fn publish(&mut self) {
        self.version += 1;
        let (log_path, log_status) = self.log_status();
        let snap = Snapshot {
            console: self.console.clone(),
            version: self.version,
            last_refusal: self.last_refusal.clone(),
            bus_uri: self.opts.bus_uri.clone(),
            log_path,
            log_status,
            log_lines: self.log_lines.clone(),
        };
        let _ = self.state_tx.send(Arc::new(snap));
    }

    fn apply_command(&mut self, cmd: Command, reply: Option<oneshot::Sender<Result<(), Refusal>>>) {
        let result = match self.unrecordable(&cmd) {
            Some(r) => Err(r),
            None => self.console.command(&cmd),
        };
        match &result {
            Ok(fx) => {
                self.last_refusal = None;
                self.log(format!("> {}", cmd.name()));
                let fx = fx.clone();
                self.carry_out(fx);
            }
            Err(r) => {
                self.log(format!("refused: {r}"));
                self.last_refusal = Some(r.clone());
            }
        }
        if let Some(reply) = reply {
            // Publish first: whoever waits on the verdict then sees the state it led to.
            self.publish();
            let _ = reply.send(result.map(|_| ()));
        }
    }

    fn carry_out(&mut self, fx: Vec<Effect>) {
        for e in fx {
            match e {
                Effect::StartOptimiser(sel) => {
                    self.ensure_recorder();
                    self.start_optimiser(sel)
                }
                Effect::StartPareto {
                    id,
                    selection,
                    points,
                } => self.start_pareto(id, selection, points),
                Effect::CancelOptimiser => self.cancel.store(true, Ordering::SeqCst),
                Effect::Transition { from, to, reason } => {
                    self.log(format!("{from} -> {to}: {reason}"));
                    self.record(StateTransitionMsg {
                        timestamp: Time::from_ns(wall_ns()),
                        from: from.to_string(),
                        to: to.to_string(),
                        reason,
                    });
                    if let Some(r) = &self.recorder {
                        r.flush();
                    }
                }
                Effect::Quit => {}
                Effect::EStop(reason) => {
                    // First: the rig quick-stops every axis before anything else is done.
                    if let Some(rig) = &self.rig {
                        rig.estop(&reason);
                    }
                    self.jog_deadline = None;
                    self.platform.active.store(false, Ordering::SeqCst);
                    self.log(format!("E-STOP: {reason}"));
                    self.record_fault("e-stop", 0, &reason);
                }
                Effect::Connect => self.connect(),
                Effect::Home => {
                    let m = Manipulator::new(&self.opts.profile, self.console.selection.unlocked);
                    let ev = self.ev_tx.clone();
                    self.with_rig(move |rig| async move {
                        let r = rig.home().await.map_err(|e| e.to_string());
                        if r.is_ok() {
                            // Homing may leave the mechanism where the model cannot place it
                            // (an arm dragged into its other working mode): say so now, not
                            // only when a move is refused.
                            let q: [f64; 6] = std::array::from_fn(|i| rig.status().axes[i].position);
                            if let Err(e) = where_it_stands(&m, q) {
                                let _ = ev.send(Event::Notice(format!(
                                    "after homing, where the rig stands: {e}; moves to a plan's start will be refused"
                                )));
                            }
                        }
                        Event::Homed(r)
                    })
                }
                Effect::Jog { axis, velocity } => {
                    self.jog_deadline = Some(tokio::time::Instant::now() + JOG_DEADMAN);
                    if let Some(rig) = self.rig.clone() {
                        let ev = self.ev_tx.clone();
                        tokio::spawn(async move {
                            if let Err(e) = rig.jog(axis, velocity).await {
                                let _ = ev.send(Event::JogEnded(Err(e.to_string())));
                            }
                        });
                    }
                }
                Effect::JogPlatform { dof, velocity } => self.jog_platform(dof, velocity),
                Effect::JogStop => {
                    self.jog_deadline = None;
                    self.end_jog("jog stop");
                }
                Effect::MoveToStart(plan) => {
                    let from = self.console.joints.position;
                    let profile = self.opts.profile.clone();
                    self.with_rig(move |rig| async move {
                        // A parallel mechanism moves consistently only through its inverse
                        // kinematics: the move to the start is itself a plan (a line in the
                        // task space, the unlocked axes on a quintic), checked like any other.
                        let r = match transfer_plan(&profile, &plan, &from) {
                            Ok(t) => rig.execute(&t).await.map(|_| ()).map_err(|e| e.to_string()),
                            Err(e) => Err(e),
                        };
                        Event::MovedToStart(r)
                    })
                }
                Effect::Execute(plan) => {
                    self.exec_start_ns = wall_ns();
                    self.record(recording::execution_msg(
                        &self.plan_id,
                        ExecutionEvent::Start,
                        self.exec_start_ns,
                        self.exec_start_ns,
                        "",
                    ));
                    let m = Manipulator::new(&self.opts.profile, plan.unlocked);
                    self.with_rig(move |rig| async move {
                        let r = rig.execute(&plan).await;
                        Event::Executed(
                            r.map(|rep| super::Execution {
                                duration_s: rep.duration_s,
                                measured_peak_nm: rep.peak_measured_torque_nm,
                                predicted_peak_nm: predicted_peaks(&plan, &m),
                                peak_following_error: rep.peak_following_error,
                            })
                            .map_err(|e| e.to_string()),
                        )
                    })
                }
                Effect::Stop => self.with_rig(|rig| async move {
                    match rig.stop().await {
                        Ok(()) => Event::Stopped("operator stop".into()),
                        Err(e) => Event::Fault(format!("stop: {e}")),
                    }
                }),
                Effect::FaultReset => self.with_rig(|rig| async move {
                    Event::ResetDone(rig.fault_reset().await.map_err(|e| e.to_string()))
                }),
                Effect::Disconnect => {
                    if let Some(rig) = self.rig.take() {
                        let ev = self.ev_tx.clone();
                        let sim = self.sim.take();
                        let lock = self.bus_lock.take();
                        // The console has let go already (see Command::Disconnect).
                        self.generation += 1;
                        let _ = ev;
                        tokio::spawn(async move {
                            rig.disconnect().await;
                            drop(sim);
                            // The bus is free for another console once the rig has let go.
                            drop(lock);
                        });
                    }
                }
            }
        }
    }

    fn start_pareto(&mut self, id: u64, sel: Selection, points: usize) {
        let cancel = Arc::new(AtomicBool::new(false));
        self.cancel = cancel.clone();
        let ev = self.ev_tx.clone();
        let profile = self.opts.profile.clone();
        let tasks_dir = tasks_dir_of(&self.opts.profile_path);
        std::thread::spawn(move || {
            super::sweep::run_pareto(&profile, &tasks_dir, &sel, points, id, &cancel, &ev)
        });
    }

    fn start_optimiser(&mut self, sel: Selection) {
        let cancel = Arc::new(AtomicBool::new(false));
        self.cancel = cancel.clone();
        let ev = self.ev_tx.clone();
        let profile = self.opts.profile.clone();
        let tasks_dir = tasks_dir_of(&self.opts.profile_path);
        let planner = self.hooks.planner.clone();
        std::thread::spawn(move || {
            let result = match planner {
                Some(p) => p(&sel),
                None => plan_selection(&profile, &tasks_dir, &sel, &cancel, &ev),
            };
            let _ = ev.send(Event::Planned(result.map(Box::new)));
        });
    }
}

/// Where a profile's tasks live: `tasks/` beside it.
pub fn tasks_dir_of(profile_path: &std::path::Path) -> PathBuf {
    profile_path
        .parent()
        .map_or_else(|| PathBuf::from("tasks"), |p| p.join("tasks"))
}

/// The selection's task and its three samplings (51, 101 and the plan's), with the optimiser's
/// options: what `optimise` and the Pareto sweep both run on.
pub(crate) struct Samplings {
    pub task: Task,
    pub coarse: Problem,
    pub mid: Problem,
    pub fine: Problem,
    pub opts: OptimiseOptions,
}

pub(crate) fn samplings(
    profile: &Profile,
    tasks_dir: &std::path::Path,
    sel: &Selection,
) -> Result<Samplings, String> {
    let path = TaskFile::resolve_path(&sel.task, tasks_dir);
    let file = TaskFile::load(&path).map_err(|e| e.to_string())?;
    let task = Task::from_file(&file);
    let coarse = Problem::new(
        profile,
        &task,
        sel.unlocked,
        sel.scheme,
        sel.objective,
        sel.weights,
        51,
    );
    let mid = coarse.resampled(task.sample(101));
    let fine = coarse.resampled(task.sample(PLAN_SAMPLES));
    let opts = OptimiseOptions {
        seed: sel.seed,
        ..OptimiseOptions::default()
    };
    Ok(Samplings {
        task,
        coarse,
        mid,
        fine,
        opts,
    })
}

/// Load the task and optimise the selection (on this std thread), reporting progress at most
/// every 50 ms.
pub fn plan_selection(
    profile: &Profile,
    tasks_dir: &std::path::Path,
    sel: &Selection,
    cancel: &AtomicBool,
    ev: &mpsc::UnboundedSender<Event>,
) -> Result<Plan, String> {
    let Samplings {
        task,
        coarse,
        mid,
        fine,
        opts,
    } = samplings(profile, tasks_dir, sel)?;
    let mut last = std::time::Instant::now() - Duration::from_secs(1);
    let r = optimise(&coarse, &mid, &fine, &opts, cancel, &mut |p| {
        if p.phase != Phase::Global || last.elapsed() >= Duration::from_millis(50) {
            last = std::time::Instant::now();
            let _ = ev.send(Event::Progress(p.clone()));
        }
    });
    if r.cancelled {
        return Err("cancelled".into());
    }
    if !r.eval.feasible() {
        return Err(
            "no feasible plan: every candidate was unreachable, singular or outside the stroke"
                .into(),
        );
    }
    let mut plan = Plan::build(&fine, &task, &r.x).map_err(|e| e.to_string())?;
    plan.evaluations = r.evaluations;
    plan.wall_s = r.wall_s;
    Ok(plan)
}

fn event_line(ev: &Event) -> Option<String> {
    match ev {
        Event::Progress(_) | Event::Joints(_) => None,
        Event::Planned(Ok(p)) => Some(format!("planned: cost {:.4}", p.cost.cost)),
        Event::Planned(Err(e)) => Some(format!("planning: {e}")),
        Event::ParetoPoint(_, p) => Some(format!(
            "pareto w1 {:.2} w2 {:.2}: max tau {:.4} N.m, max kappa {:.3}",
            p.w_torque, p.w_kappa, p.max_torque_nm, p.max_kappa
        )),
        Event::ParetoDone(_, r) => Some(format!(
            "pareto: {}",
            r.as_ref().map_or_else(|e| e.clone(), |_| "done".into())
        )),
        Event::Connected(Ok(())) => Some("connected".into()),
        Event::Connected(Err(e)) => Some(format!("connect failed: {e}")),
        Event::Homed(r) => Some(format!(
            "homing: {}",
            r.as_ref().map_or_else(|e| e.clone(), |_| "done".into())
        )),
        Event::JogEnded(_) => Some("jog ended".into()),
        Event::MovedToStart(r) => Some(format!(
            "move to start: {}",
            r.as_ref().map_or_else(|e| e.clone(), |_| "done".into())
        )),
        Event::Executed(Ok(e)) => Some(format!("executed in {:.3} s", e.duration_s)),
        Event::Executed(Err(e)) => Some(format!("execution failed: {e}")),
        Event::Stopped(r) => Some(format!("stopped: {r}")),
        Event::Fault(r) => Some(format!("FAULT: {r}")),
        Event::ResetDone(r) => Some(format!(
            "reset: {}",
            r.as_ref().map_or_else(|e| e.clone(), |_| "done".into())
        )),
        Event::Disconnected(r) => Some(format!("disconnected: {r}")),
        Event::Notice(text) => Some(format!("warning: {text}")),
    }
}

/// States a script's `wait` may name, for its error messages.
pub fn state_names() -> String {
    super::ALL_STATES
        .iter()
        .map(State::name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Open the bus (and, for `sim`, the simulated rig behind it) and connect. A real bus is
/// locked first: two consoles commanding one rig would fight over it.
async fn open_rig(
    uri: &str,
    profile: &Profile,
    unlocked: crate::model::UnlockSet,
    hooks: &SessionHooks,
) -> Result<Connection, String> {
    let (transport, sim, lock) = if uri == "sim" || uri.starts_with("sim:") {
        let (bus, sim) = match &hooks.sim_bus {
            Some(bus) => (bus.clone(), None),
            None => {
                let bus = SimBus::new();
                let mut opts = crate::sim::SimOptions::from_profile(profile);
                opts.unlocked = unlocked;
                let sim = SimRig::spawn_with(profile, &bus, opts);
                (bus, Some(sim))
            }
        };
        let t = crate::can::open_with_sim(uri, &bus)
            .await
            .map_err(|e| e.to_string())?;
        (t, sim, None)
    } else {
        let lock = crate::can::BusLock::acquire(uri).map_err(|e| e.to_string())?;
        (
            crate::can::open(uri).await.map_err(|e| e.to_string())?,
            None,
            Some(lock),
        )
    };
    let rig = crate::rig::connect(profile, unlocked, transport)
        .await
        .map_err(|e| e.to_string())?;
    Ok(Connection { rig, sim, lock })
}

/// The plan that takes the rig from where it stands (`from`: theta1..3, delta1..3) to the start
/// of `plan`: the pose by forward kinematics, a quintic line to the plan's start pose, the
/// unlocked axes quintic to the plan's start strokes.
pub fn transfer_plan(profile: &Profile, plan: &Plan, from: &[f64; 6]) -> Result<Plan, String> {
    use crate::model::Workspace;
    use crate::profile::{AlphaSpec, PathSpec, TimeLawSpec};
    use crate::resolve::{Problem, SchemeKind};
    let m = Manipulator::new(profile, plan.unlocked);
    let target = plan.start_position();
    let theta = [from[0], from[1], from[2]];
    let delta = held_deltas(&m, *from);
    let delta_to = held_deltas(&m, target);
    // The start pose of the plan, and where the rig stands, in the rig's assembly mode.
    let mut ws = Workspace::new();
    let t0 = [target[0], target[1], target[2]];
    let x_to = assembled_pose(&m, t0, delta_to, &POSE_GUESSES, &mut ws)
        .map_err(|e| format!("the plan's start configuration: {e}"))?;
    let mut guesses = vec![x_to];
    guesses.extend(POSE_GUESSES);
    let x_from = assembled_pose(&m, theta, delta, &guesses, &mut ws)
        .map_err(|e| format!("where the rig stands: {e}"))?;
    let dist = (x_to[0] - x_from[0]).hypot(x_to[1] - x_from[1])
        + profile.geometry.platform_radius_m * (x_to[2] - x_from[2]).abs();
    let stroke = (0..3)
        .map(|i| (delta_to[i] - delta[i]).abs())
        .fold(0.0, f64::max);
    // Peak speeds of a quintic are 1.875 x the mean: keep them to a tenth of the limits.
    let duration_s = (1.875
        * (dist / 0.02).max(stroke / (0.1 * profile.limits.prismatic_speed_limit_m_s)))
    .clamp(0.5, 30.0);
    let file = crate::profile::TaskFile {
        name: "move to start".into(),
        duration_s,
        time_law: TimeLawSpec::Quintic,
        accel_fraction: None,
        path: PathSpec::Line {
            from: [x_from[0], x_from[1]],
            to: [x_to[0], x_to[1]],
            alpha_rad: AlphaSpec::Linear([x_from[2], x_to[2]]),
        },
    };
    let task = Task::from_file(&file);
    let kind = if plan.unlocked.is_empty() {
        SchemeKind::None
    } else {
        SchemeKind::Ongoing
    };
    let n = ((duration_s * 1000.0) as usize + 1).clamp(101, 30001);
    let problem = Problem::new(
        profile,
        &task,
        plan.unlocked,
        kind,
        plan.objective,
        plan.weights,
        n,
    );
    let mut x: Vec<f64> = plan.unlocked.chains().map(|c| delta[c - 1]).collect();
    x.extend(plan.unlocked.chains().map(|c| delta_to[c - 1]));
    let transfer = Plan::build(&problem, &task, &x).map_err(|e| format!("move to start: {e}"))?;
    if let Some(f) = crate::plan::preflight(&transfer, profile).first() {
        return Err(format!("move to start refused: {f}"));
    }
    Ok(transfer)
}

/// Peak predicted |tau| per axis (theta1..3, delta1..3) of a plan.
fn predicted_peaks(plan: &Plan, m: &Manipulator) -> [f64; 6] {
    let mut out = [0.0; 6];
    for k in 0..plan.trace.t_s.len() {
        let t = plan.torque_nm(k, m);
        for j in 0..6 {
            out[j] = f64::max(out[j], t[j].abs());
        }
    }
    out
}

/// Joint targets one platform-jog step away, and the pose they reach: the pose from forward
/// kinematics of the measured joints (from the last step's pose where there is one), moved
/// along one degree of freedom, then inverse kinematics with the deltas held.
fn platform_step(
    m: &Manipulator,
    position: [f64; 6],
    last_pose: Option<[f64; 3]>,
    dof: super::PlatformDof,
    velocity: f64,
) -> Result<([f64; 6], [f64; 3]), String> {
    use crate::model::{DeltaRates, PoseRates, Workspace, inverse_kinematics};
    let theta = [position[0], position[1], position[2]];
    let delta = held_deltas(m, position);
    let mut ws = Workspace::new();
    let mut guesses = vec![];
    guesses.extend(last_pose);
    guesses.extend(POSE_GUESSES);
    let pose = assembled_pose(m, theta, delta, &guesses, &mut ws)
        .map_err(|e| format!("where the rig stands: {e}"))?;
    let mut target = pose;
    let k = match dof {
        super::PlatformDof::X => 0,
        super::PlatformDof::Y => 1,
        super::PlatformDof::Alpha => 2,
    };
    target[k] += velocity * PLATFORM_STEP_S;
    let mut ws = Workspace::new();
    let d = DeltaRates {
        delta_m: delta,
        ..DeltaRates::default()
    };
    inverse_kinematics(
        m,
        &PoseRates {
            x: target,
            ..PoseRates::default()
        },
        &d,
        &mut ws,
    )
    .map_err(|e| e.to_string())?;
    let mut out = position;
    for i in 0..3 {
        // Continuous with the measured angle (atan2 wraps at +-pi).
        let d = ws.chains[i].theta_rad() - position[i];
        out[i] = position[i] + (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
    }
    Ok((out, target))
}

/// The platform pose of the measured joints (theta1..3, delta1..3; a locked axis at its
/// locked delta).
fn where_it_stands(m: &Manipulator, q: [f64; 6]) -> Result<[f64; 3], String> {
    let mut ws = crate::model::Workspace::new();
    assembled_pose(
        m,
        [q[0], q[1], q[2]],
        held_deltas(m, q),
        &POSE_GUESSES,
        &mut ws,
    )
}

/// delta1..3 of the measured joints, a locked axis at its locked delta.
fn held_deltas(m: &Manipulator, q: [f64; 6]) -> [f64; 3] {
    let mut delta = [q[3], q[4], q[5]];
    for c in 1..=3 {
        if !m.unlocked().contains(c) {
            delta[c - 1] = m.locked_delta_m()[c - 1];
        }
    }
    delta
}

/// Where forward kinematics starts when nothing better is known: the workspace centre, and the
/// paper line's start.
const POSE_GUESSES: [[f64; 3]; 2] = [[0.0, 0.0, 0.0], [-0.0208, 0.1182, 0.0]];

/// The platform pose of joints `theta` with the axes at `delta`: forward kinematics from each
/// guess in turn, then from a spread of orientations, kept only if the inverse kinematics gives
/// the joint angles back (the same assembly mode as the rig's). Where the joints assemble only
/// with an arm in the other working mode, the error names the chain.
fn assembled_pose(
    m: &Manipulator,
    theta: [f64; 3],
    delta: [f64; 3],
    guesses: &[[f64; 3]],
    ws: &mut crate::model::Workspace,
) -> Result<[f64; 3], String> {
    use crate::model::{DeltaRates, PoseRates, forward_kinematics, inverse_kinematics};
    // Then a spread of orientations (Newton converges within about a third of a radian):
    // after homing to the guide ends, say, the platform may have turned far.
    let spread = (-5..=6).map(|k| [0.0, 0.0, f64::from(k) * std::f64::consts::PI / 6.0]);
    let mut other_mode: Option<Vec<usize>> = None;
    for g in guesses.iter().copied().chain(spread) {
        let Ok(x) = forward_kinematics(m, theta, delta, g) else {
            continue;
        };
        let d = DeltaRates {
            delta_m: delta,
            ..DeltaRates::default()
        };
        let pose = PoseRates {
            x,
            ..PoseRates::default()
        };
        if inverse_kinematics(m, &pose, &d, ws).is_err() {
            continue;
        }
        let differ: Vec<usize> = (0..3)
            .filter(|&i| {
                let e = ws.chains[i].theta_rad() - theta[i];
                (e - (e / std::f64::consts::TAU).round() * std::f64::consts::TAU).abs() >= 1e-6
            })
            .map(|i| i + 1)
            .collect();
        if differ.is_empty() {
            return Ok(x);
        }
        other_mode.get_or_insert(differ);
    }
    Err(match other_mode {
        Some(chains) => format!(
            "chain {} stands in the other working mode than geometry.working_mode (its arm \
             passed the stretched or folded position): the model cannot place the platform; \
             bring the arm back by hand",
            chains
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(" and ")
        ),
        None => "the joints do not assemble (forward kinematics)".into(),
    })
}
