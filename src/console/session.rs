//! The console's driver: one tokio task owning the `Console`, carrying out its effects (the
//! optimiser on a std thread, the rig, the recorder) and feeding their outcomes back as events.
//! The TUI and the script mode both talk to it through a `SessionHandle`. How a rig is opened
//! is handed in (a [`RigOpener`]): the session knows no bus.

pub use super::handle::{SessionHandle, Snapshot};

use super::handle::{EStopLine, Input};
use super::opener::{ConnectError, KeepAlive, Opened, RigOpener};
use super::platform_jog::PlatformJog;
use super::recording::SessionLog;
use super::{
    Command, Console, Effect, Event, Execution, JogEnd, JogError, JointView, MotionProgress,
    PlatformDof, Preflight, Refusal, Selection, State,
};
use crate::model::{Manipulator, UnlockSet, pose_of_joints};
use crate::plan::transfer::transfer_plan;
use crate::plan::{Plan, PlanningError};
use crate::profile::{Profile, TaskFile};
use crate::record::{LogLevel, RecorderOptions};
use crate::rig::{PreparedMotion, Rig, RigEvent, RigState};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot, watch};

/// How a session is set up.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    pub profile: Profile,
    /// Where the profile was loaded from (tasks are looked up beside it).
    pub profile_path: PathBuf,
    /// The bus the opener connects to, as the faces show it (`sim`, `socketcan:can0` ...).
    pub bus_uri: String,
    /// Where logs are written (`logs/`); None records nothing.
    pub log_dir: Option<PathBuf>,
    /// The script of `pkmctl run`, attached to the log.
    pub script_path: Option<PathBuf>,
    /// The live view (`--foxglove ADDR`), streaming the log's topics; None: off.
    pub live: Option<crate::record::LiveServer>,
}

/// Seams for the fault campaign and the soak test: what plans, how the log is written.
/// `SessionHooks::default()` is the production session.
#[derive(Clone, Default)]
pub struct SessionHooks {
    /// Plans instead of the optimiser (the campaign optimises once and reuses the plan).
    pub planner: Option<Planner>,
    /// Options of the session log (a size cap stands in for a full disk).
    pub recorder: Option<RecorderOptions>,
}

/// A replacement for the optimiser: the selection in, the plan out.
pub type Planner = Arc<dyn Fn(&Selection) -> Result<Plan, PlanningError> + Send + Sync>;

impl std::fmt::Debug for SessionHooks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionHooks")
            .field("planner", &self.planner.is_some())
            .field("recorder", &self.recorder)
            .finish()
    }
}

// A joint sample (six axes of measured and commanded values) is the common case at the SYNC
// rate; boxing it would allocate per SYNC.
#[allow(clippy::large_enum_variant)]
/// Results of rig work that the driver itself must hold (not console events).
enum Link {
    Connected(Result<Opened, ConnectError>),
    /// An event of the rig of connection `generation` (older ones are stale).
    RigEvent(u64, RigEvent),
    /// The records a plan will be streamed as (its preflight): the execution streams them.
    Prepared(Arc<PreparedMotion>),
}

/// How often the session log's health is checked while connected.
const LOG_WATCH: Duration = Duration::from_millis(20);
/// A jog ends when no jog command arrives within this (the dead-man), as the rig's own.
const JOG_DEADMAN: Duration = Duration::from_millis(crate::rig::JOG_TIMEOUT_MS);

/// A mutex's value; a panic elsewhere leaves nothing half-done in these plain values.
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Start a session on the current tokio runtime; `opener` connects its rig.
pub fn spawn(
    opts: SessionOptions,
    opener: Arc<dyn RigOpener>,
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
        opener,
        rig: None,
        keep_alive: None,
        log: SessionLog::new(opts.log_dir.clone(), hooks.recorder.clone())
            .with_provenance(&opts.bus_uri, &opts.profile_path)
            .with_script(opts.script_path.as_deref())
            .with_live(opts.live.clone()),
        planner: hooks.planner,
        jog_deadline: None,
        platform_jog: false,
        platform: PlatformJog::default(),
        opts,
        console,
        state_tx,
        ev_tx,
        cancel: Arc::new(AtomicBool::new(false)),
        version: 0,
        last_refusal: None,
        next_log_check: tokio::time::Instant::now(),
        generation: 0,
        prepared: None,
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
    opener: Arc<dyn RigOpener>,
    rig: Option<Rig>,
    /// What the opener gave to keep while connected (a simulated rig, the bus lock).
    keep_alive: Option<KeepAlive>,
    log: SessionLog,
    planner: Option<Planner>,
    jog_deadline: Option<tokio::time::Instant>,
    platform_jog: bool,
    platform: PlatformJog,
    opts: SessionOptions,
    console: Console,
    state_tx: watch::Sender<Arc<Snapshot>>,
    ev_tx: mpsc::UnboundedSender<Event>,
    cancel: Arc<AtomicBool>,
    version: u64,
    last_refusal: Option<Refusal>,
    next_log_check: tokio::time::Instant,
    /// Bumped at every connect and disconnect: events of older rigs are ignored.
    generation: u64,
    /// The latest plan's preflight records (`Rig::execute_prepared` checks they are its).
    prepared: Option<Arc<PreparedMotion>>,
}

impl Driver {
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
                let reason = lock(&estop.reason).take();
                match reason {
                    Some(r) => self.hazard(&r),
                    None => self.apply_command(Command::EStop, None),
                }
                self.publish();
                continue;
            }
            let jog_deadline = self.jog_deadline;
            let watch_log = self.console.connected && self.log.is_recording();
            let log_due = self.next_log_check;
            tokio::select! {
                biased;
                _ = estop.notify.notified() => continue,
                // A deadline, not a fresh sleep per turn: events come faster than LOG_WATCH.
                _ = tokio::time::sleep_until(log_due), if watch_log => {
                    self.next_log_check = tokio::time::Instant::now() + LOG_WATCH;
                    self.check_log();
                }
                // Frames come at thousands a second and change nothing a watcher sees: only
                // recorded, no snapshot (a snapshot clones the console).
                Some(link) = link_rx.recv() => if !self.on_link(link) {
                    continue;
                },
                _ = async { tokio::time::sleep_until(jog_deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if jog_deadline.is_some() => {
                    self.jog_deadline = None;
                    self.end_jog(JogEnd::DeadMan);
                }
                input = rx.recv() => match input {
                    Some(Input::Command(cmd, reply)) => self.apply_command(cmd, reply),
                    Some(Input::Note(text)) => self.log(LogLevel::Warning, text),
                    None => {
                        // Every handle is gone: the operator is gone. Stop motion before leaving.
                        if self.console.state.is_motion() || self.console.connected {
                            self.apply_command(Command::EStop, None);
                        }
                        self.apply_command(Command::Quit, None);
                    }
                },
                Some(ev) = ev_rx.recv() => self.feed(ev),
            }
            self.publish();
            if self.console.quit {
                break;
            }
        }
        if let Some(rig) = self.rig.take() {
            rig.disconnect().await;
        }
        // The disconnect's frames (here or in the task of Effect::Disconnect) are still on their
        // way from the forwarding task: log them until the link has been quiet a moment (best
        // effort: the log ends here).
        while let Ok(Some(link)) =
            tokio::time::timeout(std::time::Duration::from_millis(100), link_rx.recv()).await
        {
            if let Link::RigEvent(_, RigEvent::Frame { tx, frame, at_s }) = link {
                self.log.frame(tx, &frame, at_s);
            }
        }
        self.keep_alive = None;
        self.log.finish();
        self.publish();
    }

    /// A hazard the session found itself: e-stop with its reason, and record it.
    fn hazard(&mut self, reason: &str) {
        self.log(LogLevel::Info, format!("> estop ({reason})"));
        let fx = self.console.estop(reason);
        self.carry_out(fx);
    }

    /// A session log that stopped writing: nothing moves unrecorded.
    fn check_log(&mut self) {
        if let Some(reason) = self.log.check()
            && self.console.state != State::EStopped
        {
            self.hazard(&reason);
        }
    }

    /// Why motion cannot be recorded, if it cannot: connect and motion are then refused.
    fn unrecordable(&mut self, cmd: &Command) -> Option<Refusal> {
        let machine = self.console.selection.unlocked.machine_name();
        if matches!(cmd, Command::Reset) && !self.log.is_recording() && self.log.error().is_some() {
            // A failed log is replaced by a new file at reset; if that fails too, no reset.
            return self.log.restart(&machine).map(|e| Refusal {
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
        if !moves || !self.log.has_dir() {
            return None;
        }
        if matches!(cmd, Command::Connect) {
            self.log.ensure(&machine);
        } else {
            self.check_log();
        }
        self.log.error().map(|e| Refusal {
            command: cmd.name(),
            reason: format!(
                "{e}; pkmctl does not move a rig it cannot record (free the disk or choose another --log-dir)"
            ),
        })
    }

    /// Handle `link`; false where nothing a snapshot shows changed.
    fn on_link(&mut self, link: Link) -> bool {
        match link {
            Link::Connected(Ok(Opened { rig, keep_alive })) => {
                // Forward the rig's events for as long as it lives.
                self.generation += 1;
                let generation = self.generation;
                let mut events = rig.subscribe_from_connect();
                // Frames are logged at their own stamps: rig time 0 on the wall clock.
                let since = tokio::time::Instant::now().saturating_duration_since(rig.epoch());
                self.log
                    .set_model(Manipulator::new(&self.opts.profile, rig.config().unlocked));
                self.log.set_rig_epoch(
                    super::recording::wall_ns().saturating_sub(since.as_nanos() as u64),
                );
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
                // The rig says which pattern it holds; the console shows that.
                let held = rig.config().unlocked;
                self.rig = Some(rig);
                self.keep_alive = Some(keep_alive);
                self.feed(Event::Connected(Ok(held)));
            }
            Link::Connected(Err(e)) => self.feed(Event::Connected(Err(e))),
            Link::Prepared(p) => {
                self.prepared = Some(p);
                return false;
            }
            // The frames of a rig being let go (the disconnect's) are logged all the same.
            Link::RigEvent(_, RigEvent::Frame { tx, frame, at_s }) => {
                self.log.frame(tx, &frame, at_s);
                return false;
            }
            Link::RigEvent(generation, _) if generation != self.generation => return false,
            Link::RigEvent(_, ev) => match ev {
                RigEvent::Sample(j) => self.feed(Event::Joints(JointView {
                    t_s: j.t_s,
                    position: j.position,
                    velocity: j.velocity,
                    current_a: j.current_a,
                    torque_nm: j.torque_nm,
                    setpoint: j.setpoint,
                    setpoint_velocity: j.setpoint_velocity,
                    setpoint_acceleration: j.setpoint_acceleration,
                    t_plan_s: j.t_plan_s,
                    drive_state: self.rig.as_ref().map_or([None; 6], |r| {
                        r.watch_status()
                            .borrow()
                            .axes
                            .each_ref()
                            .map(|a| a.drive_state)
                    }),
                })),
                RigEvent::Fault(f) => {
                    // The log gets the code, register, drive and axis; the console the reason.
                    self.log.rig_fault(&f);
                    self.feed(Event::Fault(f.reason.clone()))
                }
                RigEvent::Frame { .. } => return false,
                RigEvent::State(RigState::Disconnected) => {
                    if self.rig.take().is_some() {
                        self.keep_alive = None;
                        self.feed(Event::Disconnected("the rig disconnected".into()));
                    }
                }
                RigEvent::Log(line) => self.log(LogLevel::Info, line),
                RigEvent::Progress { t_s, total_s } => {
                    self.feed(Event::MotionProgress(MotionProgress { t_s, total_s }))
                }
                RigEvent::State(_) | RigEvent::Stopped { .. } => return false,
            },
        }
        true
    }

    /// An outcome for the console: recorded, logged, applied, its effects carried out.
    fn feed(&mut self, ev: Event) {
        self.log.event(&ev, self.console.state == State::Executing);
        let line = event_line(&ev);
        let fx = self.console.event(ev);
        if let Some((level, l)) = line {
            self.log(level, l);
        }
        self.carry_out(fx);
    }

    fn end_jog(&mut self, why: JogEnd) {
        if self.platform_jog {
            // A platform jog is a series of short moves: the last one ends by itself.
            self.platform_jog = false;
            self.platform.end(self.ev_tx.clone());
            return;
        }
        if let Some(rig) = self.rig.clone() {
            let ev = self.ev_tx.clone();
            tokio::spawn(async move {
                let r = rig.jog_stop().await;
                let _ = ev.send(Event::JogEnded(
                    r.map_err(|source| JogError::Stop { why, source }),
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

    fn connect(&mut self, unlocked: UnlockSet) {
        self.log
            .ensure(&self.console.selection.unlocked.machine_name());
        let open = self.opener.open(unlocked);
        let tx = self.link_tx.clone();
        tokio::spawn(async move {
            let _ = tx.send(Link::Connected(open.await));
        });
    }

    fn jog_platform(&mut self, dof: PlatformDof, velocity: f64) {
        self.platform_jog = true;
        self.jog_deadline = Some(tokio::time::Instant::now() + JOG_DEADMAN);
        self.platform.command(
            dof,
            velocity,
            self.rig.clone(),
            &self.opts.profile,
            self.console.joints.position,
            self.ev_tx.clone(),
        );
    }

    fn log(&mut self, level: LogLevel, line: String) {
        self.log.line(level, line);
    }

    fn publish(&mut self) {
        self.version += 1;
        let (log_path, log_status) = self.log.status();
        let snap = Snapshot {
            console: self.console.clone(),
            version: self.version,
            last_refusal: self.last_refusal.clone(),
            bus_uri: self.opts.bus_uri.clone(),
            log_path,
            log_status,
            log_lines: self.log.lines().to_vec(),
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
                self.log(LogLevel::Info, format!("> {}", cmd.name()));
                let fx = fx.clone();
                self.carry_out(fx);
            }
            Err(r) => {
                self.log(LogLevel::Warning, format!("refused: {r}"));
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
                    self.log
                        .ensure(&self.console.selection.unlocked.machine_name());
                    let tasks_dir = TaskFile::tasks_dir_of(&self.opts.profile_path);
                    self.log
                        .planning(sel.seed, TaskFile::resolve_path(&sel.task, &tasks_dir));
                    self.start_optimiser(sel)
                }
                Effect::StartPareto {
                    id,
                    selection,
                    points,
                } => self.start_pareto(id, selection, points),
                Effect::BuildPlan { selection, x } => {
                    self.log
                        .ensure(&self.console.selection.unlocked.machine_name());
                    let ev = self.ev_tx.clone();
                    let profile = self.opts.profile.clone();
                    let tasks_dir = TaskFile::tasks_dir_of(&self.opts.profile_path);
                    // Sampling one x is quick, but not for the event loop.
                    std::thread::spawn(move || {
                        let r = super::optimiser::build_plan(&profile, &tasks_dir, &selection, &x);
                        let _ = ev.send(Event::Planned(r.map(Box::new)));
                    });
                }
                Effect::CancelOptimiser => self.cancel.store(true, Ordering::SeqCst),
                Effect::Transition { from, to, reason } => {
                    self.log(LogLevel::Info, format!("{from} -> {to}: {reason}"));
                    self.log
                        .transition(&from.to_string(), &to.to_string(), &reason);
                }
                Effect::Quit => {}
                Effect::EStop(reason) => {
                    // First: the rig quick-stops every axis before anything else is done.
                    if let Some(rig) = &self.rig {
                        rig.estop(&reason);
                    }
                    self.jog_deadline = None;
                    self.platform.release();
                    self.log(LogLevel::Error, format!("E-STOP: {reason}"));
                    self.log.fault("e-stop", 0, &reason);
                }
                Effect::Connect(unlocked) => self.connect(unlocked),
                Effect::Home => {
                    let profile = self.opts.profile.clone();
                    let ev = self.ev_tx.clone();
                    self.with_rig(move |rig| async move {
                        let r = rig.home().await;
                        if r.is_ok() {
                            // Homing may leave the mechanism where the model cannot place it
                            // (an arm dragged into its other working mode): say so now, not
                            // only when a move is refused.
                            let m = Manipulator::new(&profile, rig.config().unlocked);
                            let q: [f64; 6] = std::array::from_fn(|i| rig.status().axes[i].position);
                            if let Err(e) = pose_of_joints(&m, q) {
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
                                let _ = ev.send(Event::JogEnded(Err(JogError::Rig(e))));
                            }
                        });
                    }
                }
                Effect::JogPlatform { dof, velocity } => self.jog_platform(dof, velocity),
                Effect::JogStop => {
                    self.jog_deadline = None;
                    self.end_jog(JogEnd::Operator);
                }
                Effect::PlanMoveToStart { target, from } => {
                    let profile = self.opts.profile.clone();
                    let ev = self.ev_tx.clone();
                    tokio::spawn(async move {
                        let r = transfer_plan(&profile, &target, &from).map(Box::new);
                        let _ = ev.send(Event::MoveToStartPlanned(r));
                    });
                }
                Effect::MoveToStart(transfer) => self.with_rig(move |rig| async move {
                    Event::MovedToStart(rig.execute(&transfer).await.map(|_| ()))
                }),
                Effect::Execute(plan) => {
                    self.log.execution_started(plan.plan());
                    let m = Manipulator::new(&self.opts.profile, plan.unlocked());
                    let prepared = self.prepared.clone();
                    self.with_rig(move |rig| async move {
                        let r = rig.execute_prepared(&plan, prepared.as_deref()).await;
                        Event::Executed(r.map(|rep| Execution {
                            duration_s: rep.duration_s,
                            measured_peak_nm: rep.peak_measured_torque_nm,
                            predicted_peak_nm: predicted_peaks(plan.plan(), &m),
                            streamed_peak_nm: rep.streamed.map(|s| s.streamed.peak_nm),
                            peak_following_error: rep.peak_following_error,
                        }))
                    })
                }
                Effect::Stop => self.with_rig(|rig| async move {
                    match rig.stop().await {
                        Ok(()) => Event::Stopped("operator stop".into()),
                        Err(e) => Event::Fault(format!("stop: {e}")),
                    }
                }),
                Effect::FaultReset => {
                    self.with_rig(|rig| async move { Event::ResetDone(rig.fault_reset().await) })
                }
                Effect::Disconnect => {
                    if let Some(rig) = self.rig.take() {
                        let keep_alive = self.keep_alive.take();
                        // The console has let go already (see Command::Disconnect).
                        self.generation += 1;
                        tokio::spawn(async move {
                            rig.disconnect().await;
                            // The bus is free for another console once the rig has let go.
                            drop(keep_alive);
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
        let tasks_dir = TaskFile::tasks_dir_of(&self.opts.profile_path);
        std::thread::spawn(move || {
            super::optimiser::run_pareto(&profile, &tasks_dir, &sel, points, id, &cancel, &ev)
        });
    }

    fn start_optimiser(&mut self, sel: Selection) {
        let cancel = Arc::new(AtomicBool::new(false));
        self.cancel = cancel.clone();
        let ev = self.ev_tx.clone();
        let profile = self.opts.profile.clone();
        let tasks_dir = TaskFile::tasks_dir_of(&self.opts.profile_path);
        let planner = self.planner.clone();
        let link = self.link_tx.clone();
        std::thread::spawn(move || {
            let result = match planner {
                Some(p) => p(&sel),
                None => super::optimiser::plan_selection(&profile, &tasks_dir, &sel, &cancel, &ev),
            };
            if let Ok(plan) = &result {
                let p = crate::rig::PreparedMotion::new(&profile, plan).map(Arc::new);
                // First, so the console has it when it shows the plan; the driver keeps the
                // records for the execution.
                if let Ok(p) = &p {
                    let _ = link.send(Link::Prepared(p.clone()));
                }
                let _ = ev.send(Event::Preflight(
                    plan.cost.cost,
                    p.map(|p| Preflight::of(&p)),
                ));
            }
            let _ = ev.send(Event::Planned(result.map(Box::new)));
        });
    }
}

/// The log line of an event, with its level.
fn event_line(ev: &Event) -> Option<(LogLevel, String)> {
    fn done<E: std::fmt::Display>(r: &Result<(), E>) -> String {
        r.as_ref().map_or_else(|e| e.to_string(), |_| "done".into())
    }
    let info = |s: String| Some((LogLevel::Info, s));
    match ev {
        Event::Progress(_) | Event::Joints(_) | Event::MotionProgress(_) => None,
        Event::Planned(Ok(p)) => info(format!("planned: cost {:.4}", p.cost.cost)),
        Event::Planned(Err(e)) => info(format!("planning: {e}")),
        Event::Preflight(_, Ok(p)) => info(format!("preflight: {}", p.text())),
        Event::Preflight(_, Err(e)) => info(format!("preflight: the streamed motion: {e}")),
        Event::ParetoPoint(_, p) => info(format!(
            "pareto w1 {:.2} w2 {:.2}: max tau {:.4} N.m, max kappa {:.3}",
            p.w_torque, p.w_kappa, p.max_torque_nm, p.max_kappa
        )),
        Event::ParetoDone(_, r) => info(format!("pareto: {}", done(r))),
        Event::Connected(Ok(_)) => info("connected".into()),
        Event::Connected(Err(e)) => info(format!("connect failed: {e}")),
        Event::Homed(r) => info(format!("homing: {}", done(r))),
        Event::JogEnded(_) => info("jog ended".into()),
        Event::MoveToStartPlanned(Ok(p)) => info(format!(
            "move to start planned: {:.2} s",
            crate::plan::transfer::transfer_duration_s(p)
        )),
        Event::MoveToStartPlanned(Err(e)) => info(format!("move to start: {e}")),
        Event::MovedToStart(r) => info(format!("move to start: {}", done(r))),
        Event::Executed(Ok(e)) => info(format!("executed in {:.3} s", e.duration_s)),
        Event::Executed(Err(e)) => info(format!("execution failed: {e}")),
        Event::Stopped(r) => info(format!("stopped: {r}")),
        Event::Fault(r) => Some((LogLevel::Error, format!("FAULT: {r}"))),
        Event::ResetDone(r) => info(format!("reset: {}", done(r))),
        Event::Disconnected(r) => info(format!("disconnected: {r}")),
        Event::Notice(text) => Some((LogLevel::Warning, format!("warning: {text}"))),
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
