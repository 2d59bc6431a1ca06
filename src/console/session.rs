//! The console's driver: one tokio task owning the `Console`, carrying out its effects (the
//! optimiser on a std thread, the rig, the recorder) and feeding their outcomes back as events.
//! The TUI and the script mode both talk to it through a `SessionHandle`.

use super::recording::{self, wall_ns};
use super::{Command, Console, Effect, Event, Refusal, Selection, State};
use crate::model::Task;
use crate::plan::{PLAN_SAMPLES, Plan};
use crate::profile::{Profile, TaskFile};
use crate::record::{
    ExecutionEvent, FaultMsg, LogLevel, LogMsg, Recorder, RecorderHandle, RecorderState,
    StateTransitionMsg, Time,
};
use crate::resolve::{OptimiseOptions, Phase, Problem, optimise};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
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

/// The handle the TUI and the script mode hold. Cheap to clone.
#[derive(Clone)]
pub struct SessionHandle {
    tx: mpsc::UnboundedSender<Input>,
    estop: Arc<(AtomicBool, Notify)>,
    state: watch::Receiver<Arc<Snapshot>>,
}

impl SessionHandle {
    /// Send a command without waiting for the verdict. An e-stop jumps every queue.
    pub fn send(&self, cmd: Command) {
        if cmd == Command::EStop {
            self.estop.0.store(true, Ordering::SeqCst);
            self.estop.1.notify_one();
            return;
        }
        let _ = self.tx.send(Input::Command(cmd, None));
    }

    /// Send a command and wait for the console to accept or refuse it.
    pub async fn submit(&self, cmd: Command) -> Result<(), Refusal> {
        if cmd == Command::EStop {
            self.send(cmd);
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
    let estop = Arc::new((AtomicBool::new(false), Notify::new()));
    let driver = Driver {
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
        plan_seq: 0,
        plan_id: String::new(),
        exec_start_ns: 0,
    };
    let handle = SessionHandle {
        tx,
        estop: estop.clone(),
        state: state_rx,
    };
    let join = tokio::spawn(driver.run(rx, ev_rx, estop));
    (handle, join)
}

struct Driver {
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
    plan_seq: u64,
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
        match Recorder::new(dir, &machine).start(wall_ns()) {
            Ok(h) => {
                crate::record::install_panic_flush(&h);
                self.log(format!("recording to {}", h.path().display()));
                self.recorder = Some(h);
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
            (None, Some(e)) => (None, e.clone()),
            (None, None) => (None, "not recording".into()),
        }
    }

    async fn run(
        mut self,
        mut rx: mpsc::UnboundedReceiver<Input>,
        mut ev_rx: mpsc::UnboundedReceiver<Event>,
        estop: Arc<(AtomicBool, Notify)>,
    ) {
        loop {
            // e-stop before anything else queued.
            if estop.0.swap(false, Ordering::SeqCst) {
                self.apply_command(Command::EStop, None);
                self.publish();
                continue;
            }
            tokio::select! {
                biased;
                _ = estop.1.notified() => continue,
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
        if let Some(r) = self.recorder.take() {
            let _ = r.finish();
        }
        self.publish();
    }

    fn log(&mut self, line: String) {
        let level = if line.starts_with("FAULT") || line.starts_with("E-STOP") {
            LogLevel::Error
        } else if line.starts_with("refused") {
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
        let result = self.console.command(&cmd);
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
                    self.log(format!("E-STOP: {reason}"));
                    self.record_fault("e-stop", 0, &reason);
                }
                Effect::Connect
                | Effect::Home
                | Effect::Jog { .. }
                | Effect::JogPlatform { .. }
                | Effect::JogStop
                | Effect::MoveToStart(_)
                | Effect::Execute(_)
                | Effect::Stop
                | Effect::FaultReset
                | Effect::Disconnect => {
                    let _ = self.ev_tx.send(Event::Connected(Err(
                        "the rig layer is not available in this build".into(),
                    )));
                }
            }
        }
    }

    fn start_optimiser(&mut self, sel: Selection) {
        let cancel = Arc::new(AtomicBool::new(false));
        self.cancel = cancel.clone();
        let ev = self.ev_tx.clone();
        let profile = self.opts.profile.clone();
        let tasks_dir = self
            .opts
            .profile_path
            .parent()
            .map_or_else(|| PathBuf::from("tasks"), |p| p.join("tasks"));
        std::thread::spawn(move || {
            let result = plan_selection(&profile, &tasks_dir, &sel, &cancel, &ev);
            let _ = ev.send(Event::Planned(result.map(Box::new)));
        });
    }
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
