//! The operator state machine: one for every face of pkmctl (the TUI, the script mode, tests).
//!
//! `Console` is synchronous and pure: a command or an event changes the state and yields effects
//! (start the optimiser, connect, execute, e-stop ...) for a driver to carry out; the driver
//! (`session`) feeds the outcomes back as events. A command the state forbids is refused with the
//! reason. e-stop is accepted in every state.

pub mod command;
pub mod recording;
pub mod session;
pub mod sweep;

pub use command::{Command, PARETO_POINTS, PARETO_RANGE, ParseError, PlatformDof, parse_command};

use crate::canopen::cia402::State as DriveState;
use crate::model::UnlockSet;
use crate::plan::{CheckFailure, Plan};
use crate::profile::Profile;
use crate::resolve::{Objective, ParetoPoint, Progress, SchemeKind, Weights};
use std::fmt;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    Idle,
    Planning,
    Planned,
    Connecting,
    Connected,
    Homing,
    Ready,
    Jogging,
    Moving,
    Executing,
    Stopping,
    Done,
    Faulted,
    EStopped,
}

impl State {
    pub fn name(&self) -> &'static str {
        match self {
            State::Idle => "idle",
            State::Planning => "planning",
            State::Planned => "planned",
            State::Connecting => "connecting",
            State::Connected => "connected",
            State::Homing => "homing",
            State::Ready => "ready",
            State::Jogging => "jogging",
            State::Moving => "moving",
            State::Executing => "executing",
            State::Stopping => "stopping",
            State::Done => "done",
            State::Faulted => "faulted",
            State::EStopped => "e-stopped",
        }
    }
    pub fn parse(s: &str) -> Option<State> {
        ALL_STATES.iter().copied().find(|st| st.name() == s.trim())
    }
    /// Motion may be under way: anything that leaves it must stop the axes.
    pub fn is_motion(&self) -> bool {
        matches!(
            self,
            State::Homing | State::Jogging | State::Moving | State::Executing | State::Stopping
        )
    }
    /// A state the console leaves by itself (work under way).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            State::Planning
                | State::Connecting
                | State::Homing
                | State::Jogging
                | State::Moving
                | State::Executing
                | State::Stopping
        )
    }
}

pub const ALL_STATES: [State; 14] = [
    State::Idle,
    State::Planning,
    State::Planned,
    State::Connecting,
    State::Connected,
    State::Homing,
    State::Ready,
    State::Jogging,
    State::Moving,
    State::Executing,
    State::Stopping,
    State::Done,
    State::Faulted,
    State::EStopped,
];

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What the operator has chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub unlocked: UnlockSet,
    pub task: String,
    pub scheme: SchemeKind,
    pub objective: Objective,
    pub weights: Weights,
    pub seed: u64,
}

/// Work for the driver.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    StartOptimiser(Selection),
    /// Start Pareto sweep `id` of the selection over `points` weight pairs.
    StartPareto {
        id: u64,
        selection: Selection,
        points: usize,
    },
    CancelOptimiser,
    Connect,
    Home,
    Jog {
        axis: usize,
        velocity: f64,
    },
    JogPlatform {
        dof: PlatformDof,
        velocity: f64,
    },
    JogStop,
    MoveToStart(Arc<Plan>),
    Execute(Arc<Plan>),
    Stop,
    EStop(String),
    FaultReset,
    Disconnect,
    /// A state change to record (and flush the log at).
    Transition {
        from: State,
        to: State,
        reason: String,
    },
    Quit,
}

/// Outcomes fed back by the driver.
#[derive(Debug, Clone)]
pub enum Event {
    Progress(Progress),
    Planned(Result<Box<Plan>, String>),
    /// One optimum of Pareto sweep `id`, in weight order.
    ParetoPoint(u64, ParetoPoint),
    /// Sweep `id` has ended (Err: cancelled or failed).
    ParetoDone(u64, Result<(), String>),
    Connected(Result<(), String>),
    Homed(Result<(), String>),
    JogEnded(Result<(), String>),
    MovedToStart(Result<(), String>),
    Executed(Result<Execution, String>),
    Stopped(String),
    /// A watchdog or drive fault: every axis has been stopped by the rig.
    Fault(String),
    /// The rig reports its axes (theta1..3 rad, delta1..3 m) and measured torques.
    Joints(JointView),
    ResetDone(Result<(), String>),
    Disconnected(String),
    /// Something the operator should know that changes no state (a warning).
    Notice(String),
}

/// Measured joint state as the console shows it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct JointView {
    pub t_s: f64,
    pub position: [f64; 6],
    pub velocity: [f64; 6],
    pub current_a: [f64; 6],
    pub torque_nm: [f64; 6],
    pub setpoint: [f64; 6],
    /// CiA 402 state of each drive from its last statusword (None before the first).
    pub drive_state: [Option<DriveState>; 6],
}

/// The Pareto sweep the console has run or is running.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParetoSweep {
    /// Bumped at every start: outcomes of an older sweep are ignored.
    pub id: u64,
    /// Weight pairs asked for.
    pub total: usize,
    /// The optimima so far, in weight order (w1 = 0 first).
    pub points: Vec<ParetoPoint>,
    pub running: bool,
}

impl ParetoSweep {
    /// Which points are on the front (`resolve::pareto::on_front`).
    pub fn front(&self) -> Vec<bool> {
        crate::resolve::pareto::on_front(&self.points)
    }
}

/// The outcome of an execution: measured peaks beside the predicted ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Execution {
    pub duration_s: f64,
    pub measured_peak_nm: [f64; 6],
    pub predicted_peak_nm: [f64; 6],
    pub peak_following_error: [f64; 6],
}

/// A refused command.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{command}: {reason}")]
pub struct Refusal {
    pub command: String,
    pub reason: String,
}

/// A jog faster than the profile's jog limit is refused, not attempted.
fn jog_speed_guard(
    name: &str,
    velocity: f64,
    limit: f64,
    unit: &str,
    key: &str,
) -> Result<(), Refusal> {
    if velocity.is_finite() && velocity.abs() <= limit {
        return Ok(());
    }
    Err(refuse(
        name,
        format!(
            "{} {unit} is beyond the jog limit {limit} {unit} (limits.{key})",
            crate::profile::readable(velocity)
        ),
    ))
}

fn refuse(command: &str, reason: impl Into<String>) -> Refusal {
    Refusal {
        command: command.to_string(),
        reason: reason.into(),
    }
}

/// The console: state, selection, plan, rig view, and what happened last.
#[derive(Debug, Clone)]
pub struct Console {
    pub state: State,
    pub profile: Profile,
    pub selection: Selection,
    pub plan: Option<Arc<Plan>>,
    /// Preflight failures of the current plan (empty: it may run).
    pub checks: Vec<CheckFailure>,
    pub progress: Option<Progress>,
    /// (evaluations, best cost): the convergence curve of the last optimisation.
    pub history: Vec<(usize, f64)>,
    pub pareto: ParetoSweep,
    pub connected: bool,
    pub homed: bool,
    /// The lock pattern the rig was connected with.
    pub rig_unlocked: Option<UnlockSet>,
    pub joints: JointView,
    pub last_execution: Option<Execution>,
    pub faults: Vec<String>,
    /// Why the console is in its state (the e-stop or fault reason, a refusal ...).
    pub reason: String,
    pub messages: Vec<String>,
    pub quit: bool,
}

impl Console {
    pub fn new(profile: Profile) -> Console {
        let weights = Weights::from(&profile.cost);
        Console {
            state: State::Idle,
            selection: Selection {
                unlocked: UnlockSet::NONE,
                task: "paper-line".to_string(),
                scheme: SchemeKind::None,
                objective: Objective::Weighted,
                weights,
                seed: 1,
            },
            profile,
            plan: None,
            checks: Vec::new(),
            progress: None,
            history: Vec::new(),
            pareto: ParetoSweep::default(),
            connected: false,
            homed: false,
            rig_unlocked: None,
            joints: JointView::default(),
            last_execution: None,
            faults: Vec::new(),
            reason: String::new(),
            messages: Vec::new(),
            quit: false,
        }
    }

    /// The measured peak torque of the last execution over the active joints.
    pub fn measured_peak_nm(&self) -> Option<f64> {
        self.last_execution
            .as_ref()
            .map(|e| e.measured_peak_nm.iter().cloned().fold(0.0, f64::max))
    }

    fn go(&mut self, to: State, reason: impl Into<String>, fx: &mut Vec<Effect>) {
        let reason = reason.into();
        if self.state != to {
            fx.push(Effect::Transition {
                from: self.state,
                to,
                reason: reason.clone(),
            });
        }
        self.state = to;
        self.reason = reason;
    }

    /// The state the console rests in when nothing is under way.
    fn resting(&self) -> State {
        if self.connected {
            if self.homed {
                State::Ready
            } else {
                State::Connected
            }
        } else if self.plan.is_some() {
            State::Planned
        } else {
            State::Idle
        }
    }

    fn selection_changed(&mut self, fx: &mut Vec<Effect>) {
        // A plan is for one machine, task and scheme: a new selection invalidates it.
        if self.plan.take().is_some() {
            self.checks.clear();
            self.messages
                .push("selection changed: the plan was discarded".into());
            if matches!(self.state, State::Planned | State::Done) {
                let to = self.resting();
                self.go(to, "selection changed", fx);
            }
        }
    }

    /// The last messages only: a session that runs for days must not grow.
    fn trim_messages(&mut self) {
        const KEEP: usize = 100;
        if self.messages.len() > KEEP {
            self.messages.drain(..self.messages.len() - KEEP);
        }
    }

    /// Apply an operator command.
    pub fn command(&mut self, cmd: &Command) -> Result<Vec<Effect>, Refusal> {
        let r = self.command_inner(cmd);
        self.trim_messages();
        r
    }

    fn command_inner(&mut self, cmd: &Command) -> Result<Vec<Effect>, Refusal> {
        let mut fx = Vec::new();
        let name = cmd.name();
        let st = self.state;
        // e-stop first, in every state.
        if let Command::EStop = cmd {
            return Ok(self.estop("operator e-stop"));
        }
        if matches!(st, State::EStopped)
            && !matches!(cmd, Command::Reset | Command::Quit | Command::Disconnect)
        {
            return Err(refuse(
                &name,
                format!("e-stopped ({}); reset first", self.reason),
            ));
        }
        match cmd {
            Command::Unlock(chain) | Command::Lock(chain) => {
                let unlock = matches!(cmd, Command::Unlock(_));
                if !(1..=3).contains(chain) {
                    return Err(refuse(
                        &name,
                        format!("axis {chain} does not exist; prismatic axes are 1, 2, 3"),
                    ));
                }
                if self.connected {
                    return Err(refuse(
                        &name,
                        "connected: disconnect before changing the lock pattern",
                    ));
                }
                if st == State::Planning {
                    return Err(refuse(&name, "planning: cancel first"));
                }
                let new = self.selection.unlocked.with(*chain, unlock);
                if new != self.selection.unlocked {
                    self.selection.unlocked = new;
                    if new.is_empty() {
                        self.selection.scheme = SchemeKind::None;
                    } else if self.selection.scheme == SchemeKind::None {
                        self.selection.scheme = SchemeKind::Prepositioning;
                    }
                    self.selection_changed(&mut fx);
                }
                self.messages
                    .push(format!("machine {}", new.machine_name()));
            }
            Command::Task(task) => {
                self.planning_guard(&name)?;
                if self.selection.task != *task {
                    self.selection.task = task.clone();
                    self.selection_changed(&mut fx);
                }
            }
            Command::Scheme(kind) => {
                self.planning_guard(&name)?;
                if self.selection.unlocked.is_empty() && *kind != SchemeKind::None {
                    return Err(refuse(
                        &name,
                        "no prismatic axis is unlocked: the 3RRR has no scheme but none",
                    ));
                }
                if self.selection.scheme != *kind {
                    self.selection.scheme = *kind;
                    self.selection_changed(&mut fx);
                }
            }
            Command::Objective(o) => {
                self.planning_guard(&name)?;
                if self.selection.objective != *o {
                    self.selection.objective = *o;
                    self.selection_changed(&mut fx);
                }
            }
            Command::Weights { w_torque, w_kappa } => {
                self.planning_guard(&name)?;
                self.selection.weights.w_torque = *w_torque;
                self.selection.weights.w_kappa = *w_kappa;
                self.selection_changed(&mut fx);
            }
            Command::Seed(s) => {
                self.planning_guard(&name)?;
                self.selection.seed = *s;
            }
            Command::Optimise => {
                if st.is_transient() {
                    return Err(refuse(&name, format!("busy ({st})")));
                }
                self.plan = None;
                self.checks.clear();
                self.progress = None;
                self.history.clear();
                fx.push(Effect::StartOptimiser(self.selection.clone()));
                self.go(State::Planning, "optimising", &mut fx);
            }
            Command::Pareto { points } => {
                if st.is_transient() {
                    return Err(refuse(&name, format!("busy ({st})")));
                }
                if !PARETO_RANGE.contains(points) {
                    return Err(refuse(
                        &name,
                        format!(
                            "{points} weight pairs: expected {}..={}",
                            PARETO_RANGE.start(),
                            PARETO_RANGE.end()
                        ),
                    ));
                }
                // The sweep leaves the selection and its plan as they are.
                self.pareto = ParetoSweep {
                    id: self.pareto.id + 1,
                    total: *points,
                    points: Vec::new(),
                    running: true,
                };
                fx.push(Effect::StartPareto {
                    id: self.pareto.id,
                    selection: self.selection.clone(),
                    points: *points,
                });
                self.go(
                    State::Planning,
                    format!("Pareto sweep over {points} weight pairs"),
                    &mut fx,
                );
            }
            Command::Cancel => {
                if st != State::Planning {
                    return Err(refuse(&name, "nothing to cancel: not planning"));
                }
                fx.push(Effect::CancelOptimiser);
            }
            Command::Connect => {
                if self.connected {
                    return Err(refuse(&name, "already connected"));
                }
                if st.is_transient() {
                    return Err(refuse(&name, format!("busy ({st})")));
                }
                fx.push(Effect::Connect);
                self.go(State::Connecting, "connecting", &mut fx);
            }
            Command::Home => {
                self.rig_idle_guard(&name)?;
                fx.push(Effect::Home);
                self.go(State::Homing, "homing", &mut fx);
            }
            Command::Jog { axis, velocity } => {
                self.jog_guard(&name)?;
                if *axis >= 6 {
                    return Err(refuse(
                        &name,
                        format!("axis {axis} does not exist: 1..6 (theta1..3, delta1..3)"),
                    ));
                }
                if *axis >= 3 && !self.selection.unlocked.contains(axis - 2) {
                    return Err(refuse(
                        &name,
                        format!("axis {} (delta{}) is locked", axis + 1, axis - 2),
                    ));
                }
                // The jog limit, or the joint's speed limit where that is lower.
                let l = &self.profile.limits;
                let (jog, speed, unit) = if *axis < 3 {
                    (
                        (l.jog_revolute_rad_s, "jog_revolute_rad_s"),
                        (l.revolute_speed_limit_rad_s, "revolute_speed_limit_rad_s"),
                        "rad/s",
                    )
                } else {
                    (
                        (l.jog_prismatic_m_s, "jog_prismatic_m_s"),
                        (l.prismatic_speed_limit_m_s, "prismatic_speed_limit_m_s"),
                        "m/s",
                    )
                };
                let (limit, key) = if speed.0 < jog.0 { speed } else { jog };
                jog_speed_guard(&name, *velocity, limit, unit, key)?;
                fx.push(Effect::Jog {
                    axis: *axis,
                    velocity: *velocity,
                });
                self.go(State::Jogging, "jogging", &mut fx);
            }
            Command::JogPlatform { dof, velocity } => {
                self.jog_guard(&name)?;
                let l = &self.profile.limits;
                let (limit, unit, key) = match dof {
                    PlatformDof::Alpha => (l.jog_platform_rad_s, "rad/s", "jog_platform_rad_s"),
                    PlatformDof::X | PlatformDof::Y => {
                        (l.jog_platform_m_s, "m/s", "jog_platform_m_s")
                    }
                };
                jog_speed_guard(&name, *velocity, limit, unit, key)?;
                fx.push(Effect::JogPlatform {
                    dof: *dof,
                    velocity: *velocity,
                });
                self.go(State::Jogging, "jogging the platform", &mut fx);
            }
            Command::JogStop => {
                if st != State::Jogging {
                    return Err(refuse(&name, "not jogging"));
                }
                fx.push(Effect::JogStop);
            }
            Command::GoToStart => {
                self.rig_idle_guard(&name)?;
                if !self.homed {
                    return Err(refuse(&name, "not homed: home first"));
                }
                let plan = self
                    .plan
                    .clone()
                    .ok_or_else(|| refuse(&name, "no plan yet"))?;
                self.plan_guard(&name, &plan)?;
                fx.push(Effect::MoveToStart(plan));
                self.go(State::Moving, "moving to the start pose", &mut fx);
            }
            Command::Execute => {
                let plan = self
                    .plan
                    .clone()
                    .ok_or_else(|| refuse(&name, "no plan yet"))?;
                if !self.connected {
                    return Err(refuse(&name, "not connected"));
                }
                self.rig_idle_guard(&name)?;
                if !self.homed {
                    return Err(refuse(&name, "not homed: home first"));
                }
                self.plan_guard(&name, &plan)?;
                let start = plan.start_position();
                let rig_checks = crate::plan::check_against_rig(
                    &plan,
                    &self.profile,
                    self.rig_unlocked.unwrap_or(self.selection.unlocked),
                    &self.rest_position(&start),
                );
                if let Some(f) = rig_checks.first() {
                    return Err(refuse(&name, format!("{f}; go to start first")));
                }
                fx.push(Effect::Execute(plan));
                self.go(State::Executing, "executing", &mut fx);
            }
            Command::Stop => {
                if !st.is_motion() {
                    return Err(refuse(&name, "nothing is moving"));
                }
                fx.push(Effect::Stop);
                self.go(State::Stopping, "operator stop", &mut fx);
            }
            Command::EStop => unreachable!("handled above"),
            Command::Reset => {
                if !matches!(st, State::Faulted | State::EStopped) {
                    return Err(refuse(&name, format!("nothing to reset ({st})")));
                }
                if self.connected {
                    fx.push(Effect::FaultReset);
                } else {
                    self.faults.clear();
                    let to = self.resting();
                    self.go(to, "reset", &mut fx);
                }
            }
            Command::Disconnect => {
                if !self.connected {
                    return Err(refuse(&name, "not connected"));
                }
                if st.is_motion() {
                    return Err(refuse(&name, format!("{st}: stop first")));
                }
                fx.push(Effect::Disconnect);
                // The rig closes in the background; the console no longer drives it.
                self.connected = false;
                self.homed = false;
                self.rig_unlocked = None;
                let to = self.resting();
                self.go(to, "disconnected by the operator", &mut fx);
            }
            Command::Quit => {
                if st.is_motion() || self.connected {
                    // Stop motion and close the rig before leaving.
                    if st.is_motion() {
                        fx.push(Effect::EStop("quit while moving".into()));
                    }
                    if self.connected {
                        fx.push(Effect::Disconnect);
                    }
                }
                if st == State::Planning {
                    fx.push(Effect::CancelOptimiser);
                    self.pareto.running = false;
                }
                self.quit = true;
                fx.push(Effect::Quit);
            }
        }
        Ok(fx)
    }

    /// Positions the start-pose check compares against: locked prismatic axes are compared with
    /// the plan's own (they stand where the profile locks them), the rest with the rig's.
    fn rest_position(&self, plan_start: &[f64; 6]) -> [f64; 6] {
        let mut p = self.joints.position;
        for c in 1..=3 {
            if !self.selection.unlocked.contains(c) {
                p[2 + c] = plan_start[2 + c];
            }
        }
        p
    }

    fn planning_guard(&self, name: &str) -> Result<(), Refusal> {
        if self.state == State::Planning {
            return Err(refuse(name, "planning: cancel first"));
        }
        if self.state == State::Executing {
            return Err(refuse(name, "executing: stop first"));
        }
        Ok(())
    }

    fn rig_idle_guard(&self, name: &str) -> Result<(), Refusal> {
        if !self.connected {
            return Err(refuse(name, "not connected"));
        }
        match self.state {
            State::Faulted => Err(refuse(
                name,
                format!("faulted ({}); reset first", self.reason),
            )),
            s if s.is_transient() => Err(refuse(name, format!("busy ({s})"))),
            _ => Ok(()),
        }
    }

    fn jog_guard(&self, name: &str) -> Result<(), Refusal> {
        if self.state == State::Jogging {
            return Ok(()); // a repeated jog command keeps the dead-man alive
        }
        self.rig_idle_guard(name)?;
        if !self.homed {
            return Err(refuse(name, "not homed: home first"));
        }
        Ok(())
    }

    fn plan_guard(&self, name: &str, plan: &Plan) -> Result<(), Refusal> {
        if let Some(f) = self.checks.first() {
            return Err(refuse(name, format!("the plan failed its checks: {f}")));
        }
        let rig = self.rig_unlocked.unwrap_or(self.selection.unlocked);
        if plan.unlocked != rig {
            return Err(refuse(
                name,
                format!(
                    "the plan is for {} {} but the rig has {} {} unlocked",
                    plan.machine_name(),
                    plan.unlocked,
                    rig.machine_name(),
                    rig
                ),
            ));
        }
        Ok(())
    }

    /// e-stop, in every state, naming why: the operator, or a hazard the driver found itself
    /// (the terminal lost, a signal, the session log failing, a panic in the TUI).
    pub fn estop(&mut self, reason: &str) -> Vec<Effect> {
        let mut fx = vec![Effect::EStop(reason.to_string())];
        if self.state == State::Planning {
            fx.push(Effect::CancelOptimiser);
            self.pareto.running = false;
        }
        self.go(State::EStopped, reason, &mut fx);
        fx
    }

    /// Apply an outcome from the driver.
    pub fn event(&mut self, ev: Event) -> Vec<Effect> {
        let fx = self.event_inner(ev);
        self.trim_messages();
        fx
    }

    fn event_inner(&mut self, ev: Event) -> Vec<Effect> {
        let mut fx = Vec::new();
        match ev {
            Event::Progress(p) => {
                self.history.push((p.evaluations, p.best_cost));
                self.progress = Some(p);
            }
            Event::Planned(r) => {
                if self.state != State::Planning || self.pareto.running {
                    return fx; // a late result after an e-stop or cancel
                }
                match r {
                    Ok(plan) => {
                        self.checks = crate::plan::preflight(&plan, &self.profile);
                        let msg = if self.checks.is_empty() {
                            format!("plan ready: cost {:.4}", plan.cost.cost)
                        } else {
                            format!("plan refused by its checks: {}", self.checks[0])
                        };
                        self.messages.push(msg.clone());
                        self.plan = Some(Arc::new(*plan));
                        let to = if self.connected {
                            self.resting()
                        } else {
                            State::Planned
                        };
                        self.go(to, msg, &mut fx);
                    }
                    Err(e) => {
                        self.messages.push(format!("planning failed: {e}"));
                        let to = self.resting();
                        self.go(to, format!("planning failed: {e}"), &mut fx);
                    }
                }
            }
            Event::ParetoPoint(id, p) => {
                if id == self.pareto.id && self.pareto.running {
                    self.pareto.points.push(p);
                }
            }
            Event::ParetoDone(id, r) => {
                if id != self.pareto.id || !self.pareto.running {
                    return fx; // an older sweep, or one stopped by an e-stop
                }
                self.pareto.running = false;
                let msg = match r {
                    Ok(()) => format!(
                        "Pareto sweep done: {} points, {} on the front",
                        self.pareto.points.len(),
                        self.pareto.front().iter().filter(|f| **f).count()
                    ),
                    Err(e) => format!(
                        "Pareto sweep ended after {} of {} points: {e}",
                        self.pareto.points.len(),
                        self.pareto.total
                    ),
                };
                self.messages.push(msg.clone());
                if self.state == State::Planning {
                    let to = self.resting();
                    self.go(to, msg, &mut fx);
                }
            }
            Event::Connected(r) => match r {
                Ok(()) => {
                    self.connected = true;
                    self.homed = false;
                    self.rig_unlocked = Some(self.selection.unlocked);
                    if self.state == State::Connecting {
                        self.go(State::Connected, "connected", &mut fx);
                    }
                }
                Err(e) => {
                    self.faults.push(e.clone());
                    // Faulted until reset: the operator acknowledges what the bus said.
                    if self.state == State::Connecting {
                        self.go(State::Faulted, format!("connect failed: {e}"), &mut fx);
                    }
                }
            },
            Event::Homed(r) => self.finish_motion(r.map(|_| "homed".to_string()), true, &mut fx),
            Event::JogEnded(r) => {
                self.finish_motion(r.map(|_| "jog ended".to_string()), false, &mut fx)
            }
            Event::MovedToStart(r) => {
                self.finish_motion(r.map(|_| "at the start pose".to_string()), false, &mut fx)
            }
            Event::Executed(r) => match r {
                Ok(ex) => {
                    let worst = ex.measured_peak_nm.iter().cloned().fold(0.0, f64::max);
                    self.last_execution = Some(ex);
                    if self.state == State::Executing {
                        self.go(
                            State::Done,
                            format!("done: measured peak {worst:.4} N.m"),
                            &mut fx,
                        );
                    }
                }
                Err(e) => self.fault(e, &mut fx),
            },
            Event::Stopped(reason) => {
                if matches!(
                    self.state,
                    State::Stopping
                        | State::Executing
                        | State::Moving
                        | State::Jogging
                        | State::Homing
                ) {
                    let to = self.resting();
                    self.go(to, format!("stopped: {reason}"), &mut fx);
                }
            }
            Event::Fault(reason) => self.fault(reason, &mut fx),
            Event::Joints(j) => self.joints = j,
            Event::ResetDone(r) => match r {
                Ok(()) => {
                    self.faults.clear();
                    let to = self.resting();
                    self.go(to, "reset", &mut fx);
                }
                Err(e) => self.messages.push(format!("reset failed: {e}")),
            },
            Event::Notice(text) => self.messages.push(format!("warning: {text}")),
            Event::Disconnected(reason) => {
                self.connected = false;
                self.homed = false;
                self.rig_unlocked = None;
                if !matches!(self.state, State::EStopped | State::Faulted) {
                    let to = self.resting();
                    self.go(to, format!("disconnected: {reason}"), &mut fx);
                }
            }
        }
        fx
    }

    fn finish_motion(&mut self, r: Result<String, String>, homing: bool, fx: &mut Vec<Effect>) {
        match r {
            Ok(msg) => {
                if homing {
                    self.homed = true;
                }
                if self.state.is_motion() {
                    let to = self.resting();
                    self.go(to, msg, fx);
                }
            }
            Err(e) => self.fault(e, fx),
        }
    }

    fn fault(&mut self, reason: String, fx: &mut Vec<Effect>) {
        self.faults.push(reason.clone());
        if self.state == State::EStopped {
            return; // e-stop stays until reset
        }
        self.go(State::Faulted, reason, fx);
    }
}
