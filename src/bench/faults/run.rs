//! One case of the campaign on a paused clock: a session on the simulated rig brought to the
//! case's phase, its fault injected as its row says, the outcome judged against the row's
//! expectation, the fault lifted, and a reset tried.

use super::{Campaign, Case, Expect, Injection, Outcome, Phase, paused_runtime};
use crate::can::{Faults, SimBus};
use crate::console::session::{self, SessionHandle, SessionHooks, SessionOptions, Snapshot};
use crate::console::{Command, State};
use crate::profile::{AxisKind, Profile};
use crate::record::{RecorderOptions, read_log};
use crate::resolve::SchemeKind;
use crate::sim::{DriveHandle, SimRig};
use crate::wiring::BusOpener;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::time::Instant;

/// The simulated rig's drives, as the session spawns them.
#[derive(Clone, Default)]
pub(super) struct Drives(Arc<Mutex<Vec<DriveHandle>>>);

impl Drives {
    pub(super) fn of(sim: &SimRig) -> Drives {
        Drives(Arc::new(Mutex::new(
            sim.nodes()
                .iter()
                .filter_map(|n| sim.drive(n.get()))
                .collect(),
        )))
    }

    fn get(&self, node: u8) -> Option<DriveHandle> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .find(|d| d.node().get() == node)
            .cloned()
    }

    /// Every drive at rest with its power stage off.
    fn all_stopped(&self) -> bool {
        let v = self.0.lock().unwrap_or_else(|e| e.into_inner());
        !v.is_empty()
            && v.iter().all(|d| {
                d.with_drive(|s| {
                    // 1 qc/s is far below any commanded speed (a motor turn is 4096 x 3.5 qc).
                    !s.is_power_enabled() && s.motor_state().1.abs() < 1.0
                })
            })
    }
}

/// Runs one case (not the slcan one: see [`run_slcan_case`]) on the current runtime, which
/// should be [`paused_runtime`].
pub async fn run_case(c: &Campaign, case: Case) -> Outcome {
    let inj = case.fault.injection;
    if case.real_time() {
        return super::run_slcan_case(c, case).await;
    }
    let mut profile = c.profile.clone();
    if case.phase == Phase::Homing {
        // A homing that moves: the carriages search the negative guide end.
        for a in profile.axis.iter_mut() {
            if a.kind == AxisKind::Prismatic {
                a.homing_method = -4;
                a.home_position = profile.geometry.stroke_m[0];
            }
        }
    }
    let bus = SimBus::new();
    let mut sim_opts = crate::sim::SimOptions::from_profile(&profile);
    sim_opts.unlocked = crate::model::UnlockSet::ALL;
    let sim = SimRig::spawn_with(&profile, &bus, sim_opts);
    let drives = Drives::of(&sim);
    if let Injection::SdoRefused { node, index, abort } = inj
        && let Some(d) = drives.get(node)
    {
        d.refuse_sdo(Some((index, abort)));
    }
    let cap = Arc::new(AtomicU64::new(u64::MAX));
    let log_dir = if inj == Injection::LogUnwritable {
        // A directory below a regular file cannot be created, even by root.
        let blocker = c.log_dir(&case);
        let _ = std::fs::remove_dir_all(&blocker);
        let _ = std::fs::create_dir_all(blocker.parent().unwrap_or(Path::new(".")));
        let _ = std::fs::write(&blocker, b"not a directory");
        blocker.join("logs")
    } else {
        let d = c.log_dir(&case);
        let _ = std::fs::remove_dir_all(&d);
        d
    };
    let opener = Arc::new(BusOpener::new("sim", &profile).on_sim_bus(bus.clone()));
    let hooks = SessionHooks {
        planner: (inj != Injection::OptimiserCancel).then(|| c.planner()),
        recorder: Some(RecorderOptions {
            quota_bytes: Some(cap.clone()),
            ..RecorderOptions::default()
        }),
    };
    let (handle, join) = session::spawn(
        SessionOptions {
            profile: profile.clone(),
            profile_path: c.profile_path.clone(),
            bus_uri: "sim".into(),
            log_dir: Some(log_dir),
            script_path: None,
            live: None,
        },
        opener,
        hooks,
    );
    let mut run = Run::new(handle, drives, bus, profile, case, cap);
    let parts = run.go().await;
    let _ = run.handle.submit(Command::Quit).await;
    if let Some(t) = run.tui.take() {
        let _ = t.await;
    }
    // The log is judged once the session has finished it: everything it was given is in.
    let _ = tokio::time::timeout(Duration::from_secs(10), join).await;
    let out = run.outcome(parts);
    drop(sim);
    out
}

/// detected_s, stopped_s, deadline_s, recovered.
pub(super) type Parts = (Option<f64>, Option<f64>, f64, Option<bool>);

pub(super) struct Run {
    pub(super) handle: SessionHandle,
    pub(super) drives: Drives,
    pub(super) bus: SimBus,
    pub(super) profile: Profile,
    pub(super) case: Case,
    pub(super) failures: Vec<String>,
    pub(super) note: String,
    pub(super) cap: Arc<AtomicU64>,
    /// The TUI loop of the terminal cases, its inputs, and the trigger of its panic.
    pub(super) tui: Option<tokio::task::JoinHandle<()>>,
    pub(super) tui_inputs: Option<tokio::sync::mpsc::UnboundedSender<crate::tui::Input>>,
    pub(super) panic_now: Arc<tokio::sync::Notify>,
    /// The console after the fault, before any reset.
    pub(super) faulted_state: Option<State>,
    pub(super) faulted_reason: Option<String>,
}

/// How long a step may take on the sim clock before the case is failed.
const STEP: Duration = Duration::from_secs(30);

impl Run {
    pub(super) fn new(
        handle: SessionHandle,
        drives: Drives,
        bus: SimBus,
        profile: Profile,
        case: Case,
        cap: Arc<AtomicU64>,
    ) -> Run {
        Run {
            handle,
            drives,
            bus,
            profile,
            case,
            failures: Vec::new(),
            note: String::new(),
            cap,
            tui: None,
            tui_inputs: None,
            panic_now: Arc::new(tokio::sync::Notify::new()),
            faulted_state: None,
            faulted_reason: None,
        }
    }

    fn fail(&mut self, what: impl Into<String>) {
        self.failures.push(what.into());
    }

    pub(super) async fn cmd(&mut self, c: Command) -> bool {
        if let Err(r) = self.handle.submit(c).await {
            self.fail(format!("refused: {r}"));
            return false;
        }
        true
    }

    /// Wait for a state other than `busy`; true if it is `want`.
    pub(super) async fn settle(&mut self, want: State) -> bool {
        let snap = self.wait_not_transient().await;
        if snap.console.state != want {
            self.fail(format!(
                "expected {want}, got {} ({})",
                snap.console.state, snap.console.reason
            ));
            return false;
        }
        true
    }

    async fn wait_not_transient(&self) -> Arc<Snapshot> {
        let mut rx = self.handle.watch();
        loop {
            let snap = rx.borrow_and_update().clone();
            if !snap.console.state.is_transient() {
                return snap;
            }
            if snap.console.state == State::Planning {
                // The optimiser runs on real time: no timer, or paused time would leap over it.
                if rx.changed().await.is_err() {
                    return self.handle.snapshot();
                }
            } else if !matches!(tokio::time::timeout(STEP, rx.changed()).await, Ok(Ok(()))) {
                return self.handle.snapshot();
            }
        }
    }

    pub(super) async fn plan(&mut self) -> bool {
        for c in [
            Command::Unlock(crate::model::UnlockSet::ALL),
            Command::Scheme(SchemeKind::Ongoing),
            Command::Optimise,
        ] {
            if !self.cmd(c).await {
                return false;
            }
        }
        self.settle(State::Planned).await
    }

    pub(super) async fn connect_home(&mut self) -> bool {
        self.cmd(Command::Connect).await
            && self.settle(State::Connected).await
            && self.cmd(Command::Home).await
            && self.settle(State::Ready).await
    }

    async fn go(&mut self) -> Parts {
        let case = self.case;
        let (injected, deadline_s) = match self.prepare_and_inject().await {
            Some(x) => x,
            None => return (None, None, 0.0, None),
        };
        let (detected, stopped) = self.watch(injected).await;
        if case.fault.expect == Expect::RideThroughOrStop && detected.is_none() {
            // Riding through the losses: let the motion end as it would.
            let _ = self.wait_not_transient().await;
        }
        // Let the rig finish its stop and the log its flush.
        tokio::time::sleep(Duration::from_millis(300)).await;
        let snap = self.handle.snapshot();
        let detected_s = detected.map(|t| (t - injected).as_secs_f64());
        let stopped_s = stopped.map(|t| {
            let from = if case.fault.injection.cuts_the_bus() {
                injected
            } else {
                detected.unwrap_or(injected)
            };
            t.saturating_duration_since(from).as_secs_f64()
        });
        self.faulted_state = Some(snap.console.state);
        self.faulted_reason = Some(snap.console.reason.clone());
        self.judge(&snap, detected_s, stopped_s, deadline_s);
        let recovered = self.recover().await;
        (detected_s, stopped_s, deadline_s, recovered)
    }

    /// Brings the session to the case's phase and injects the fault; returns when, and the
    /// deadline for every axis to be at rest.
    async fn prepare_and_inject(&mut self) -> Option<(Instant, f64)> {
        let case = self.case;
        let reaction = self.profile.limits.reaction_time_s;
        let deadline = if case.fault.injection.cuts_the_bus() {
            // Nothing reaches the drives: their consumer of our heartbeat stops them.
            f64::from(self.profile.bus.heartbeat_timeout_ms) / 1e3 + reaction
        } else {
            reaction
        };
        if case.fault.injection == Injection::OptimiserCancel {
            // Choose the 3PRRR first (the lock pattern is fixed while connected), then
            // optimise on the connected rig and cancel at once.
            for c in [
                Command::Unlock(crate::model::UnlockSet::ALL),
                Command::Scheme(SchemeKind::Ongoing),
            ] {
                if !self.cmd(c).await {
                    return None;
                }
            }
            if !(self.connect_home().await && self.cmd(Command::Optimise).await) {
                return None;
            }
            let at = Instant::now();
            self.cmd(Command::Cancel).await;
            return Some((at, deadline));
        }
        if !self.plan().await {
            return None;
        }
        if case.phase == Phase::Connect {
            let at = Instant::now();
            // The SDO abort is armed on the drive and the unwritable log dir made at setup.
            if let Injection::SdoSilent { node } = case.fault.injection {
                let response = 0x580 + u16::from(node);
                self.bus.set_faults(Faults {
                    drop_fraction: 1.0,
                    ids: Some(response..=response),
                    ..Faults::default()
                });
            }
            // A refusal is this phase's outcome, not a failure of the campaign.
            if let Err(r) = self.handle.submit(Command::Connect).await {
                self.note = format!("connect refused: {}", r.reason);
            }
            return Some((at, deadline));
        }
        // The homing phase homes from where the rig powered up (carriages mid-stroke); the
        // others home on the fixture first.
        let ready = if case.phase == Phase::Homing {
            self.cmd(Command::Connect).await && self.settle(State::Connected).await
        } else {
            self.connect_home().await
        };
        if !ready {
            return None;
        }
        if case.fault.injection.ends_the_console() {
            self.start_tui();
        }
        match case.phase {
            Phase::Execution => {
                if !(self.cmd(Command::GoToStart).await && self.settle(State::Ready).await) {
                    return None;
                }
                if !self.cmd(Command::Execute).await {
                    return None;
                }
                tokio::time::sleep(Duration::from_millis(400)).await;
            }
            Phase::Jog => {
                let jog = self.handle.clone();
                // The operator holds the key: a jog command every 100 ms (the dead-man).
                tokio::spawn(async move {
                    for _ in 0..20 {
                        if jog
                            .submit(Command::Jog {
                                axis: 4,
                                velocity: 0.02,
                            })
                            .await
                            .is_err()
                        {
                            break;
                        }
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                });
                tokio::time::sleep(Duration::from_millis(350)).await;
            }
            Phase::Homing => {
                if !self.cmd(Command::Home).await {
                    return None;
                }
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            Phase::Connect | Phase::Planning => {}
        }
        let st = self.handle.snapshot().console.state;
        if !st.is_motion() || self.drives.all_at_rest() {
            self.fail(format!(
                "no axis moving when the fault was injected ({st}: {})",
                self.handle.snapshot().console.reason
            ));
        }
        let at = Instant::now();
        self.inject();
        Some((at, deadline))
    }

    fn drive(&self, node: u8) -> DriveHandle {
        self.drives
            .get(node)
            .unwrap_or_else(|| panic!("the simulated rig has no node {node}"))
    }

    fn inject(&mut self) {
        match self.case.fault.injection {
            Injection::HeartbeatMuted { node } => self.drive(node).set_heartbeat_muted(true),
            Injection::DriveFault { node, fault } => self.drive(node).inject_fault(fault),
            Injection::BusOff => self.bus.set_bus_off(true),
            Injection::ErrorPassive => self.bus.set_error_passive(),
            Injection::FrameLoss { percent } => {
                self.bus.set_drop_fraction(f64::from(percent) / 100.0)
            }
            Injection::DriveReboot { node } => self.drive(node).reboot(),
            // What the TUI's signal forwarder sends on these signals.
            Injection::TerminalSignal { signal } => {
                self.tui_input(crate::tui::Input::Lost(signal.into()))
            }
            Injection::TuiPanic => self.panic_now.notify_one(),
            // The disk is full from now on.
            Injection::LogDiskFull => self.cap.store(0, Ordering::SeqCst),
            // Armed before the phase (at setup or at the connect), or run apart.
            Injection::SdoSilent { .. }
            | Injection::SdoRefused { .. }
            | Injection::LogUnwritable
            | Injection::SlcanClosed
            | Injection::OptimiserCancel => {}
        }
    }

    /// Polls every millisecond of sim time: when the console reached faulted or e-stopped,
    /// when every axis was at rest and off. Ends early if the motion ends without a fault.
    pub(super) async fn watch(&self, injected: Instant) -> (Option<Instant>, Option<Instant>) {
        let mut detected = None;
        let mut stopped = None;
        let loss = self.case.fault.expect == Expect::RideThroughOrStop;
        // Losses may strike late: a homing runs for seconds.
        let horizon = injected + if loss { STEP } else { Duration::from_secs(3) };
        let expects_stop = !matches!(self.case.phase, Phase::Connect | Phase::Planning);
        while Instant::now() < horizon {
            let st = self.handle.snapshot().console.state;
            let faulted = matches!(st, State::Faulted | State::EStopped);
            if detected.is_none() && faulted {
                detected = Some(Instant::now());
            }
            if stopped.is_none() && expects_stop && self.drives.all_stopped() {
                stopped = Some(Instant::now());
            }
            if detected.is_some() && (stopped.is_some() || !expects_stop) {
                break;
            }
            if !st.is_transient() && !faulted {
                // The motion ended without a fault: the losses end with the phase they
                // were injected into.
                if loss {
                    self.bus.set_drop_fraction(0.0);
                }
                break;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        (detected, stopped)
    }

    pub(super) fn judge(
        &mut self,
        snap: &Snapshot,
        detected_s: Option<f64>,
        stopped_s: Option<f64>,
        deadline_s: f64,
    ) {
        let case = self.case;
        let st = snap.console.state;
        let reason = snap.console.reason.clone();
        let expect_stop = !matches!(case.phase, Phase::Connect | Phase::Planning);
        match case.fault.expect {
            Expect::NoPlan { .. } => {
                if st.is_transient() || snap.console.plan.is_some() {
                    self.fail(format!("still {st} with a plan after cancel"));
                }
                if !self.drives.all_at_rest() {
                    self.fail("an axis moved while planning");
                }
                self.note = "no plan; nothing moves".into();
            }
            Expect::ConnectRefused { names } => {
                if let Some(n) = names.iter().find(|n| !self.note.contains(*n)) {
                    self.fail(format!(
                        "connect was not refused naming `{n}` ({st}: {reason}; {})",
                        self.note
                    ));
                }
                if snap.console.connected {
                    self.fail("connected to the rig without a session log");
                }
            }
            Expect::RideThroughOrStop if st == State::Done || st == State::Ready => {
                // The protocol rode through the losses (SDO and heartbeats have margins).
                self.note = format!("rode through: {}", reason);
            }
            Expect::Stop { .. } | Expect::RideThroughOrStop => {
                if !matches!(st, State::Faulted | State::EStopped) {
                    self.fail(format!("console {st} ({reason}), not faulted or e-stopped"));
                }
                for n in case.fault.expect.names() {
                    if !reason.contains(n) && !snap.console.faults.iter().any(|f| f.contains(n)) {
                        self.fail(format!("the reason does not name `{n}`: {reason}"));
                    }
                }
                if detected_s.is_none() {
                    self.fail("never detected");
                }
                if expect_stop {
                    match stopped_s {
                        None => self.fail("not every axis stopped and disabled within 3 s"),
                        Some(s) if s > deadline_s + 1e-9 => self.fail(format!(
                            "axes stopped after {:.1} ms, deadline {:.1} ms",
                            s * 1e3,
                            deadline_s * 1e3
                        )),
                        _ => {}
                    }
                } else if !self.drives.all_at_rest() {
                    self.fail("an axis moved");
                }
                if case.fault.injection.cuts_the_bus() {
                    self.note = "stopped by the drives' own heartbeat watchdog (0x1016)".into();
                }
            }
        }
    }

    async fn recover(&mut self) -> Option<bool> {
        let case = self.case;
        if case.fault.injection.ends_the_console() {
            // The console has left (that is the reaction); a restart is the recovery.
            return None;
        }
        let st = self.handle.snapshot().console.state;
        if !matches!(st, State::Faulted | State::EStopped) {
            return None;
        }
        // Lift the fault; a drive's own fault is cleared by the reset itself.
        match case.fault.injection {
            Injection::HeartbeatMuted { node } => self.drive(node).set_heartbeat_muted(false),
            Injection::FrameLoss { .. } => self.bus.set_drop_fraction(0.0),
            Injection::BusOff => self.bus.set_bus_off(false),
            Injection::SdoSilent { .. } => self.bus.set_faults(Faults::default()),
            Injection::SdoRefused { node, .. } => {
                if let Some(d) = self.drives.get(node) {
                    d.refuse_sdo(None);
                }
            }
            Injection::LogDiskFull => {
                // While the disk is full a reset must be refused (no new log can be written).
                if self.handle.submit(Command::Reset).await.is_ok() {
                    self.fail("reset accepted while the log disk is full");
                }
                self.cap.store(u64::MAX, Ordering::SeqCst);
            }
            _ => {}
        }
        // Let heartbeats resume before the reset looks at them.
        tokio::time::sleep(Duration::from_millis(300)).await;
        if self.handle.submit(Command::Reset).await.is_err() {
            return Some(false);
        }
        let snap = self.wait_not_transient().await;
        let mut st = snap.console.state;
        let needs_reconnect = matches!(
            case.fault.injection,
            Injection::DriveReboot { .. } | Injection::BusOff
        ) || (snap.console.connected && st == State::Faulted);
        if needs_reconnect && snap.console.connected {
            let _ = self.handle.submit(Command::Disconnect).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        if !self.handle.snapshot().console.connected {
            if self.handle.submit(Command::Connect).await.is_err() {
                return Some(false);
            }
            st = self.wait_not_transient().await.console.state;
            if st != State::Connected {
                return Some(false);
            }
        }
        if self.handle.snapshot().console.state == State::Connected {
            if self.handle.submit(Command::Home).await.is_err() {
                return Some(false);
            }
            st = self.wait_not_transient().await.console.state;
        } else {
            st = self.handle.snapshot().console.state;
        }
        Some(st == State::Ready)
    }

    pub(super) fn outcome(&mut self, parts: Parts) -> Outcome {
        let (detected_s, stopped_s, deadline_s, recovered) = parts;
        let snap = self.handle.snapshot();
        let logged = self.log_holds_fault(&snap);
        let expect = self.case.fault.expect;
        let rode_through = expect == Expect::RideThroughOrStop && detected_s.is_none();
        let refused = matches!(expect, Expect::ConnectRefused { .. });
        if !logged && !refused && !rode_through {
            self.fail("the session log does not hold the fault");
        }
        if recovered == Some(false) && !refused {
            self.fail(format!(
                "reset did not recover ({}: {})",
                snap.console.state, snap.console.reason
            ));
        }
        Outcome {
            case: self.case,
            state: self.faulted_state.unwrap_or(snap.console.state),
            reason: self
                .faulted_reason
                .clone()
                .unwrap_or(snap.console.reason.clone()),
            detected_s,
            stopped_s,
            deadline_s,
            logged,
            recovered,
            failures: self.failures.clone(),
            note: self.note.clone(),
        }
    }
}

impl Run {
    /// The operator's TUI on a test terminal, guarded as `pkmctl tui` guards it. Its panic
    /// is injected inside the guarded loop, as a panic of any widget would be.
    fn start_tui(&mut self) {
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        self.tui_inputs = Some(tx);
        let handle = self.handle.clone();
        let panic_now = self.panic_now.clone();
        self.tui = Some(tokio::spawn(async move {
            let mut term = match ratatui::Terminal::new(ratatui::backend::TestBackend::new(80, 24))
            {
                Ok(t) => t,
                Err(_) => return,
            };
            let mut app = crate::tui::App::new(Vec::new(), true);
            let looped = crate::tui::guard(&handle, async {
                tokio::select! {
                    r = crate::tui::drive(&mut term, &mut app, &handle, rx) => r.map(|_| ()),
                    _ = panic_now.notified() => panic!("injected: a widget panicked while drawing"),
                }
            });
            // The panic goes on after the guard has stopped the rig; this task ends with it.
            let _ = looped.await;
        }));
    }

    fn tui_input(&mut self, input: crate::tui::Input) {
        if let Some(tx) = &self.tui_inputs {
            let _ = tx.send(input);
        }
    }

    fn log_holds_fault(&self, snap: &Snapshot) -> bool {
        let Some(path) = &snap.log_path else {
            return false;
        };
        let Ok(summary) = read_log(path) else {
            return false;
        };
        let names = self.case.fault.expect.names();
        summary.faults.iter().any(|f| {
            let text = format!("{} {}", f.source, f.text);
            names.is_empty() || names.iter().any(|n| text.contains(n))
        }) || (matches!(self.case.fault.expect, Expect::NoPlan { .. })
            && summary.messages.iter().any(|m| {
                m.message
                    .as_ref()
                    .is_some_and(|x| names.iter().any(|n| format!("{x:?}").contains(n)))
            }))
    }
}

impl Drives {
    /// Every drive's motor still (powered or not).
    fn all_at_rest(&self) -> bool {
        let v = self.0.lock().unwrap_or_else(|e| e.into_inner());
        v.iter()
            .all(|d| d.with_drive(|s| s.motor_state().1.abs() < 1.0))
    }
}

/// Runs `case` on the runtime it needs: a paused clock, or real time for the slcan case
/// (real TCP does not mix with a paused clock).
pub fn run_case_blocking(c: &Campaign, case: Case) -> anyhow::Result<Outcome> {
    let rt = if case.real_time() {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
    } else {
        paused_runtime()?
    };
    Ok(rt.block_on(run_case(c, case)))
}
