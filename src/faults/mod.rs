//! The fault campaign: every fault of the matrix injected into a whole session (console,
//! rig, simulated drives on the simulated bus, recorder) during connect, homing, jog or
//! execution, and what came of it — the state and reason the console reached, how long the
//! rig took to notice and to bring every axis to rest with its power stage off (on the sim
//! clock), whether the session log holds the fault, and whether a reset recovers.
//!
//! Each case runs on a paused tokio clock (build the runtime with
//! [`paused_runtime`]), except the slcan adapter case, which needs real TCP and so runs in
//! real time. `pkmctl bench faults` prints [`matrix`] run through [`run_case`]; the tests
//! run the same cases and assert on [`Outcome::failures`].

use crate::can::{Faults, SimBus};
use crate::console::session::{self, SessionHandle, SessionHooks, SessionOptions, Snapshot};
use crate::console::{Command, Selection, State};
use crate::plan::{Plan, PlanningError};
use crate::profile::{AxisKind, Profile};
use crate::record::{RecorderOptions, read_log};
use crate::resolve::SchemeKind;
use crate::sim::{DriveHandle, InjectedFault, SimRig};
use crate::wiring::BusOpener;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use tokio::time::Instant;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// delta2's drive (node 5) stops sending heartbeats.
    HeartbeatLost,
    /// theta2's drive (node 2) reports a following error (EMCY 0x8611).
    FollowingError,
    /// theta2's drive reports an IPM buffer underflow (EMCY 0xFF0C).
    BufferUnderflow,
    /// theta2's drive reports over-current (EMCY 0x2310).
    OverCurrent,
    /// theta2's drive reports its negative limit switch (EMCY 0xFF06).
    LimitSwitch,
    /// The bus goes bus-off: no frame gets through any more.
    BusOff,
    /// The controllers report error passive (frames still flow).
    ErrorPassive,
    /// This percentage of frames is lost.
    FrameLoss(u8),
    /// theta3's drive (node 3) does not answer SDO during connect.
    SdoTimeout,
    /// theta3's drive refuses the TPDO2 mapping (0x1A01) with an SDO abort during connect.
    SdoAbort,
    /// delta1's drive (node 4) power-cycles: boot-up frame, configuration lost.
    DriveReboot,
    /// The slcan adapter's TCP connection closes.
    SlcanClosed,
    /// The operator's terminal hangs up.
    Sighup,
    /// pkmctl is asked to terminate.
    Sigterm,
    /// The TUI panics while drawing.
    TuiPanic,
    /// The disk holding the session log fills up.
    LogDiskFull,
    /// The session log cannot be created.
    LogUnwritable,
    /// The operator cancels the optimiser.
    OptimiserCancel,
}

impl Fault {
    pub fn name(&self) -> String {
        match self {
            Fault::HeartbeatLost => "heartbeat lost (delta2)".into(),
            Fault::FollowingError => "EMCY following error (theta2)".into(),
            Fault::BufferUnderflow => "EMCY IPM buffer underflow (theta2)".into(),
            Fault::OverCurrent => "EMCY over-current (theta2)".into(),
            Fault::LimitSwitch => "EMCY limit switch (theta2)".into(),
            Fault::BusOff => "bus-off".into(),
            Fault::ErrorPassive => "error passive".into(),
            Fault::FrameLoss(p) => format!("{p} % frame loss"),
            Fault::SdoTimeout => "SDO timeout (theta3)".into(),
            Fault::SdoAbort => "SDO abort 0x06040041 (theta3)".into(),
            Fault::DriveReboot => "drive reboot (delta1)".into(),
            Fault::SlcanClosed => "slcan adapter TCP closed".into(),
            Fault::Sighup => "SIGHUP (terminal lost)".into(),
            Fault::Sigterm => "SIGTERM".into(),
            Fault::TuiPanic => "panic in the TUI".into(),
            Fault::LogDiskFull => "log disk full".into(),
            Fault::LogUnwritable => "log file unwritable".into(),
            Fault::OptimiserCancel => "optimiser cancelled".into(),
        }
    }

    /// Whether the console can still reach the drives after this fault; if not, the drives
    /// stop on their own heartbeat watchdog (0x1016) and the deadline counts from the fault.
    fn cuts_the_bus(&self) -> bool {
        matches!(self, Fault::BusOff | Fault::SlcanClosed)
    }

    /// What the reason must name.
    fn names(&self) -> &'static [&'static str] {
        match self {
            Fault::HeartbeatLost => &["delta2", "heartbeat"],
            Fault::FollowingError => &["theta2", "0x8611"],
            Fault::BufferUnderflow => &["theta2", "0xFF0C"],
            Fault::OverCurrent => &["theta2", "0x2310"],
            Fault::LimitSwitch => &["theta2", "0xFF06"],
            Fault::BusOff => &["bus-off"],
            Fault::ErrorPassive => &["error passive"],
            Fault::FrameLoss(_) => &[],
            Fault::SdoTimeout => &["theta3", "timeout"],
            Fault::SdoAbort => &["theta3", "0x06040041"],
            Fault::DriveReboot => &["delta1", "boot-up"],
            Fault::SlcanClosed => &["closed"],
            Fault::Sighup => &["SIGHUP"],
            Fault::Sigterm => &["SIGTERM"],
            Fault::TuiPanic => &["panic"],
            Fault::LogDiskFull => &["session log failed", "No space left"],
            Fault::LogUnwritable => &["cannot record"],
            Fault::OptimiserCancel => &["cancelled"],
        }
    }
}

/// When the fault strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Connect,
    Homing,
    Jog,
    Execution,
    Planning,
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::Connect => "connect",
            Phase::Homing => "homing",
            Phase::Jog => "jog",
            Phase::Execution => "execution",
            Phase::Planning => "planning",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    pub fault: Fault,
    pub phase: Phase,
}

impl Case {
    /// A stable identifier, e.g. `heartbeat-lost@execution`, for `--case` and test names.
    pub fn id(&self) -> String {
        let f: String = self
            .fault
            .name()
            .split(" (")
            .next()
            .unwrap_or("")
            .to_lowercase()
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        let f = f.split('-').filter(|s| !s.is_empty()).collect::<Vec<_>>();
        format!("{}@{}", f.join("-"), self.phase.name())
    }
}

/// Every case of the campaign.
pub fn matrix() -> Vec<Case> {
    let on_the_bus = [
        Fault::HeartbeatLost,
        Fault::FollowingError,
        Fault::BufferUnderflow,
        Fault::OverCurrent,
        Fault::LimitSwitch,
        Fault::BusOff,
        Fault::ErrorPassive,
        Fault::FrameLoss(1),
        Fault::FrameLoss(10),
        Fault::FrameLoss(50),
        Fault::DriveReboot,
    ];
    let mut out = Vec::new();
    for phase in [Phase::Execution, Phase::Jog, Phase::Homing] {
        for fault in on_the_bus {
            out.push(Case { fault, phase });
        }
    }
    for fault in [Fault::SdoTimeout, Fault::SdoAbort, Fault::LogUnwritable] {
        out.push(Case {
            fault,
            phase: Phase::Connect,
        });
    }
    for fault in [
        Fault::SlcanClosed,
        Fault::Sighup,
        Fault::Sigterm,
        Fault::TuiPanic,
        Fault::LogDiskFull,
    ] {
        out.push(Case {
            fault,
            phase: Phase::Execution,
        });
    }
    out.push(Case {
        fault: Fault::OptimiserCancel,
        phase: Phase::Planning,
    });
    out
}

/// What a case came to.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub case: Case,
    /// The console's state after the fault (before any reset).
    pub state: State,
    pub reason: String,
    /// From the fault to the console faulted or e-stopped, s (sim clock).
    pub detected_s: Option<f64>,
    /// From the detection (or the fault, where the bus is cut) to every axis at rest with
    /// its power stage off, s.
    pub stopped_s: Option<f64>,
    /// The deadline `stopped_s` is held to, s.
    pub deadline_s: f64,
    /// Whether the session log holds the fault.
    pub logged: bool,
    /// None: no reset attempted (not safe, or the console has exited).
    pub recovered: Option<bool>,
    /// What the criteria found wrong; empty means the case passed.
    pub failures: Vec<String>,
    pub note: String,
}

impl Outcome {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// One row of the table `pkmctl bench faults` prints.
    pub fn row(&self) -> String {
        let ms = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |s| format!("{:.1}", s * 1e3));
        format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            self.case.fault.name(),
            self.case.phase.name(),
            self.state,
            ms(self.detected_s),
            ms(self.stopped_s),
            if self.logged { "yes" } else { "no" },
            match self.recovered {
                Some(true) => "yes",
                Some(false) => "no",
                None => "n/a",
            },
            if self.passed() {
                self.note.clone()
            } else {
                format!("FAILED: {}", self.failures.join("; "))
            }
        )
    }
}

pub const TABLE_HEADER: &str = "| fault | injected during | console | detected (ms) | all axes stopped (ms) | in the log | reset recovers | note |\n|---|---|---|---|---|---|---|---|";

/// A current-thread tokio runtime on a paused clock: the sim and the watchdogs run on
/// simulated time, as fast as the machine allows, and the same on every run.
pub fn paused_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
}

/// What every case shares: the profile, where logs go, and the plan (optimised once).
pub struct Campaign {
    pub profile: Profile,
    pub profile_path: PathBuf,
    pub log_root: PathBuf,
    plan: Arc<OnceLock<Result<Plan, PlanningError>>>,
}

impl Campaign {
    pub fn new(profile_path: &Path, log_root: &Path) -> anyhow::Result<Campaign> {
        let profile = Profile::load(profile_path)?;
        Ok(Campaign {
            profile,
            profile_path: profile_path.to_path_buf(),
            log_root: log_root.to_path_buf(),
            plan: Arc::new(OnceLock::new()),
        })
    }

    /// Plans through the optimiser the first time, then hands out the same plan.
    fn planner(&self) -> session::Planner {
        let cache = self.plan.clone();
        let profile = self.profile.clone();
        let tasks = crate::profile::TaskFile::tasks_dir_of(&self.profile_path);
        Arc::new(move |sel: &Selection| {
            cache
                .get_or_init(|| {
                    let (tx, _rx) = tokio::sync::mpsc::unbounded_channel();
                    crate::console::optimiser::plan_selection(
                        &profile,
                        &tasks,
                        sel,
                        &AtomicBool::new(false),
                        &tx,
                    )
                })
                .clone()
        })
    }

    fn log_dir(&self, case: &Case) -> PathBuf {
        self.log_root.join(case.id().replace('@', "-at-"))
    }
}

/// The simulated rig's drives, as the session spawns them.
#[derive(Clone, Default)]
struct Drives(Arc<Mutex<Vec<DriveHandle>>>);

impl Drives {
    fn of(sim: &SimRig) -> Drives {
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
    if case.fault == Fault::SlcanClosed {
        return run_slcan_case(c).await;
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
    if case.fault == Fault::SdoAbort
        && let Some(d) = drives.get(3)
    {
        d.refuse_sdo(Some((0x1A01, 0x0604_0041)));
    }
    let cap = Arc::new(AtomicU64::new(u64::MAX));
    let log_dir = if case.fault == Fault::LogUnwritable {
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
        planner: (case.fault != Fault::OptimiserCancel).then(|| c.planner()),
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
type Parts = (Option<f64>, Option<f64>, f64, Option<bool>);

struct Run {
    handle: SessionHandle,
    drives: Drives,
    bus: SimBus,
    profile: Profile,
    case: Case,
    failures: Vec<String>,
    note: String,
    cap: Arc<AtomicU64>,
    /// The TUI loop of the terminal cases, its inputs, and the trigger of its panic.
    tui: Option<tokio::task::JoinHandle<()>>,
    tui_inputs: Option<tokio::sync::mpsc::UnboundedSender<crate::tui::Input>>,
    panic_now: Arc<tokio::sync::Notify>,
    /// The console after the fault, before any reset.
    faulted_state: Option<State>,
    faulted_reason: Option<String>,
}

/// How long a step may take on the sim clock before the case is failed.
const STEP: Duration = Duration::from_secs(30);

impl Run {
    fn new(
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

    async fn cmd(&mut self, c: Command) -> bool {
        if let Err(r) = self.handle.submit(c).await {
            self.fail(format!("refused: {r}"));
            return false;
        }
        true
    }

    /// Wait for a state other than `busy`; true if it is `want`.
    async fn settle(&mut self, want: State) -> bool {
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

    async fn plan(&mut self) -> bool {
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

    async fn connect_home(&mut self) -> bool {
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
        if matches!(case.fault, Fault::FrameLoss(_)) && detected.is_none() {
            // Riding through the losses: let the motion end as it would.
            let _ = self.wait_not_transient().await;
        }
        // Let the rig finish its stop and the log its flush.
        tokio::time::sleep(Duration::from_millis(300)).await;
        let snap = self.handle.snapshot();
        let detected_s = detected.map(|t| (t - injected).as_secs_f64());
        let stopped_s = stopped.map(|t| {
            let from = if case.fault.cuts_the_bus() {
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
        let deadline = if case.fault.cuts_the_bus() {
            // Nothing reaches the drives: their consumer of our heartbeat stops them.
            f64::from(self.profile.bus.heartbeat_timeout_ms) / 1e3 + reaction
        } else {
            reaction
        };
        if case.fault == Fault::OptimiserCancel {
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
            if case.fault == Fault::SdoTimeout {
                self.bus.set_faults(Faults {
                    drop_fraction: 1.0,
                    ids: Some(0x583..=0x583),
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
        if matches!(case.fault, Fault::Sighup | Fault::Sigterm | Fault::TuiPanic) {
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
        match self.case.fault {
            Fault::HeartbeatLost => self.drive(5).set_heartbeat_muted(true),
            Fault::FollowingError => self.drive(2).inject_fault(InjectedFault::FollowingError),
            Fault::BufferUnderflow => self
                .drive(2)
                .inject_fault(InjectedFault::Code(crate::canopen::emcy::codes::IPM_BUFFER)),
            Fault::OverCurrent => self.drive(2).inject_fault(InjectedFault::OverCurrent),
            Fault::LimitSwitch => self.drive(2).inject_fault(InjectedFault::NegativeLimit),
            Fault::BusOff => self.bus.set_bus_off(true),
            Fault::ErrorPassive => self.bus.set_error_passive(),
            Fault::FrameLoss(p) => self.bus.set_drop_fraction(f64::from(p) / 100.0),
            Fault::DriveReboot => self.drive(4).reboot(),
            // What the TUI's signal forwarder sends on these signals.
            Fault::Sighup => self.tui_input(crate::tui::Input::Lost(crate::tui::SIGHUP.into())),
            Fault::Sigterm => self.tui_input(crate::tui::Input::Lost(crate::tui::SIGTERM.into())),
            Fault::TuiPanic => self.panic_now.notify_one(),
            // The disk is full from now on.
            Fault::LogDiskFull => self.cap.store(0, Ordering::SeqCst),
            Fault::SdoTimeout
            | Fault::SdoAbort
            | Fault::LogUnwritable
            | Fault::SlcanClosed
            | Fault::OptimiserCancel => {}
        }
    }

    /// Polls every millisecond of sim time: when the console reached faulted or e-stopped,
    /// when every axis was at rest and off. Ends early if the motion ends without a fault.
    async fn watch(&self, injected: Instant) -> (Option<Instant>, Option<Instant>) {
        let mut detected = None;
        let mut stopped = None;
        let loss = matches!(self.case.fault, Fault::FrameLoss(_));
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

    fn judge(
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
        match case.fault {
            Fault::OptimiserCancel => {
                if st.is_transient() || snap.console.plan.is_some() {
                    self.fail(format!("still {st} with a plan after cancel"));
                }
                if !self.drives.all_at_rest() {
                    self.fail("an axis moved while planning");
                }
                self.note = "no plan; nothing moves".into();
            }
            Fault::LogUnwritable => {
                if !self.note.contains("cannot record") {
                    self.fail(format!(
                        "connect was not refused for the unwritable log ({st}: {reason})"
                    ));
                }
                if snap.console.connected {
                    self.fail("connected to the rig without a session log");
                }
            }
            Fault::FrameLoss(_) if st == State::Done || st == State::Ready => {
                // The protocol rode through the losses (SDO and heartbeats have margins).
                self.note = format!("rode through: {}", reason);
            }
            _ => {
                if !matches!(st, State::Faulted | State::EStopped) {
                    self.fail(format!("console {st} ({reason}), not faulted or e-stopped"));
                }
                for n in case.fault.names() {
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
                if case.fault.cuts_the_bus() {
                    self.note = "stopped by the drives' own heartbeat watchdog (0x1016)".into();
                }
            }
        }
    }

    async fn recover(&mut self) -> Option<bool> {
        let case = self.case;
        if matches!(case.fault, Fault::Sighup | Fault::Sigterm | Fault::TuiPanic) {
            // The console has left (that is the reaction); a restart is the recovery.
            return None;
        }
        let st = self.handle.snapshot().console.state;
        if !matches!(st, State::Faulted | State::EStopped) {
            return None;
        }
        match case.fault {
            Fault::HeartbeatLost => self.drive(5).set_heartbeat_muted(false),
            Fault::FrameLoss(_) => self.bus.set_drop_fraction(0.0),
            Fault::BusOff => self.bus.set_bus_off(false),
            Fault::SdoTimeout => self.bus.set_faults(Faults::default()),
            Fault::SdoAbort => {
                if let Some(d) = self.drives.get(3) {
                    d.refuse_sdo(None);
                }
            }
            Fault::LogDiskFull => {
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
        let needs_reconnect = matches!(case.fault, Fault::DriveReboot | Fault::BusOff)
            || (snap.console.connected && st == State::Faulted);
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

    fn outcome(&mut self, parts: Parts) -> Outcome {
        let (detected_s, stopped_s, deadline_s, recovered) = parts;
        let snap = self.handle.snapshot();
        let logged = self.log_holds_fault(&snap);
        let rode_through = matches!(self.case.fault, Fault::FrameLoss(_)) && detected_s.is_none();
        if !logged && self.case.fault != Fault::LogUnwritable && !rode_through {
            self.fail("the session log does not hold the fault");
        }
        if recovered == Some(false) && self.case.fault != Fault::LogUnwritable {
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
        let names = self.case.fault.names();
        summary.faults.iter().any(|f| {
            let text = format!("{} {}", f.source, f.text);
            names.is_empty() || names.iter().any(|n| text.contains(n))
        }) || (self.case.fault == Fault::OptimiserCancel
            && summary.messages.iter().any(|m| {
                m.message
                    .as_ref()
                    .is_some_and(|x| format!("{x:?}").contains("cancelled"))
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
    let rt = if case.fault == Fault::SlcanClosed {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
    } else {
        paused_runtime()?
    };
    Ok(rt.block_on(run_case(c, case)))
}

/// The slcan adapter case, in real time: the simulated drives sit behind a second slcan
/// client of an slcan TCP hub (as behind a USB-CAN adapter on the rig), the console
/// connects with `slcan+tcp:`; the fault closes the hub, cutting both TCP connections.
pub async fn run_slcan_case(c: &Campaign) -> Outcome {
    use crate::can::CanTransport;
    use crate::can::slcan::{SlcanHub, SlcanTransport};
    let case = Case {
        fault: Fault::SlcanClosed,
        phase: Phase::Execution,
    };
    let fail_early = |why: String| Outcome {
        case,
        state: State::Idle,
        reason: why.clone(),
        detected_s: None,
        stopped_s: None,
        deadline_s: 0.0,
        logged: false,
        recovered: None,
        failures: vec![why],
        note: String::new(),
    };
    let hub = match SlcanHub::start().await {
        Ok(h) => h,
        Err(e) => return fail_early(format!("slcan hub: {e}")),
    };
    // Real time on a shared machine: heartbeats with more slack than the rig's 150 ms (600 ms
    // timeout), so a busy scheduler is not taken for a lost drive before the fault.
    let mut profile = c.profile.clone();
    profile.bus.heartbeat_period_ms = 100;
    profile.bus.heartbeat_timeout_ms = 600;
    let bus = SimBus::new();
    let mut opts = crate::sim::SimOptions::from_profile(&profile);
    opts.unlocked = crate::model::UnlockSet::ALL;
    let sim = SimRig::spawn_with(&profile, &bus, opts);
    let adapter = match SlcanTransport::open_tcp(
        &hub.uri(),
        &hub.addr().to_string(),
        crate::can::Bitrate::B1M,
    )
    .await
    {
        Ok(a) => Arc::new(a),
        Err(e) => return fail_early(format!("rig-side adapter: {e}")),
    };
    let port = Arc::new(bus.connect("adapter"));
    // The adapter on the rig side relays between its TCP line and the drives' bus.
    let (a, p) = (adapter.clone(), port.clone());
    let up = tokio::spawn(async move {
        while let Ok(f) = p.recv().await {
            if a.send(f).await.is_err() {
                break;
            }
        }
    });
    let (a, p) = (adapter.clone(), port.clone());
    let down = tokio::spawn(async move {
        while let Ok(f) = a.recv().await {
            if p.send(f).await.is_err() {
                break;
            }
        }
    });
    let drives = Drives::of(&sim);
    let log_dir = c.log_dir(&case);
    let _ = std::fs::remove_dir_all(&log_dir);
    let (handle, join) = crate::wiring::spawn_session_with(
        SessionOptions {
            profile: profile.clone(),
            profile_path: c.profile_path.clone(),
            bus_uri: hub.uri(),
            log_dir: Some(log_dir),
        },
        SessionHooks {
            planner: Some(c.planner()),
            ..SessionHooks::default()
        },
    );
    let no_quota = Arc::new(AtomicU64::new(u64::MAX));
    let mut run = Run::new(handle, drives, bus, profile.clone(), case, no_quota);
    let mut hub = Some(hub);
    let parts = async {
        let reaction = run.profile.limits.reaction_time_s;
        let deadline_s = f64::from(run.profile.bus.heartbeat_timeout_ms) / 1e3 + reaction;
        if !(run.plan().await
            && run.connect_home().await
            && run.cmd(Command::GoToStart).await
            && run.settle(State::Ready).await
            && run.cmd(Command::Execute).await)
        {
            return (None, None, deadline_s, None);
        }
        tokio::time::sleep(Duration::from_millis(400)).await;
        let injected = Instant::now();
        drop(hub.take());
        let (detected, stopped) = run.watch(injected).await;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let snap = run.handle.snapshot();
        run.faulted_state = Some(snap.console.state);
        run.faulted_reason = Some(snap.console.reason.clone());
        let detected_s = detected.map(|t| (t - injected).as_secs_f64());
        let stopped_s = stopped.map(|t| (t - injected).as_secs_f64());
        run.judge(&snap, detected_s, stopped_s, deadline_s);
        // Recovery needs the adapter back: a new connection, which is the operator's call.
        (detected_s, stopped_s, deadline_s, None)
    }
    .await;
    let _ = run.handle.submit(Command::Quit).await;
    let _ = tokio::time::timeout(Duration::from_secs(10), join).await;
    let out = run.outcome(parts);
    up.abort();
    down.abort();
    drop(sim);
    out
}
