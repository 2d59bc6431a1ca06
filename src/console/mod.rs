//! The operator state machine: one for every face of pkmctl (the TUI, the script mode, tests).
//!
//! `Console` is synchronous and pure: a command or an event changes the state and yields effects
//! (start the optimiser, connect, execute, e-stop ...) for a driver to carry out; the driver
//! (`session`) feeds the outcomes back as events. A command the state forbids is refused with the
//! reason. e-stop is accepted in every state.
//!
//! Files: `command` (the commands and their text form), `commands` (what each does to the
//! console), `effects` (effects, events and their errors), `events` (what each event does), `measured` (what the rig measured along a run),
//! `session` (the driver) and `handle` (what the faces hold), `recording` (what the session logs), `optimiser` (the optimiser and
//! the Pareto sweep on their std threads), `opener` (how the session is handed a rig), `platform_jog` (its stepping task), `preview`
//! (what a motion command would move, for the faces to ask first).

pub mod command;
mod commands;
mod effects;
mod events;
mod handle;
mod measured;
pub mod opener;
pub mod optimiser;
mod platform_jog;
mod preview;
pub mod recording;
pub mod scene;
pub mod session;

pub use command::{
    COMMAND_USAGE, Command, PARETO_POINTS, PARETO_RANGE, ParseError, PlatformDof, command_words,
    parse_command,
};
pub use effects::{
    DriveState, Effect, Event, Execution, JogEnd, JogError, JointView, MotionProgress, ParetoSweep,
    PlatformJogError, Preflight,
};
pub use events::move_to_start_text;
pub use measured::{MeasuredRun, MeasuredSample, RunSamples};
pub use preview::MotionPreview;

use crate::model::UnlockSet;
use crate::plan::{CheckFailure, Plan, PlanningError, RigStanding};
use crate::profile::Profile;
use crate::resolve::{Objective, Progress, SchemeKind, Weights};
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

/// A refused command.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{command}: {reason}")]
pub struct Refusal {
    pub command: String,
    pub reason: String,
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
    /// Why the last optimisation gave no plan (None once it gives one, or while it runs).
    pub planning_error: Option<PlanningError>,
    pub connected: bool,
    pub homed: bool,
    /// The lock pattern the rig holds, as it reported at connect (None when not connected).
    pub rig_unlocked: Option<UnlockSet>,
    pub joints: JointView,
    pub last_execution: Option<Execution>,
    /// The measured torques along the running or last execution, on the plan's time axis.
    pub measured_run: Option<MeasuredRun>,
    /// How long the move to the start under way (or the last one) takes (s), known once it
    /// is planned and checked, before it starts.
    pub move_to_start_s: Option<f64>,
    /// The streamed motion's peak torque beside the plan's, for the plan of this cost
    /// (`Console::preflight` gives it only while that plan is the console's).
    pub preflight: Option<(f64, Result<Preflight, String>)>,
    /// The running move to the start or execution: where the rig is in its plan (None
    /// outside those motions).
    pub motion: Option<MotionProgress>,
    pub faults: Vec<String>,
    /// Faults a reset acknowledged, oldest first (the last `KEEP_CLEARED`): the faults panel
    /// keeps them, marked cleared, so a reset does not wipe what happened.
    pub cleared_faults: Vec<String>,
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
            planning_error: None,
            connected: false,
            homed: false,
            rig_unlocked: None,
            joints: JointView::default(),
            last_execution: None,
            measured_run: None,
            move_to_start_s: None,
            preflight: None,
            motion: None,
            faults: Vec::new(),
            cleared_faults: Vec::new(),
            reason: String::new(),
            messages: Vec::new(),
            quit: false,
        }
    }

    /// The lock pattern the console works with: the rig's while connected, else the selection's.
    pub fn machine(&self) -> UnlockSet {
        self.rig_unlocked.unwrap_or(self.selection.unlocked)
    }

    /// The connected rig as the preflight sees it: its lock pattern and where it stands.
    fn rig_standing(&self) -> Option<RigStanding> {
        self.rig_unlocked.map(|unlocked| RigStanding {
            unlocked,
            position: self.joints.position,
        })
    }

    /// The measured peak torque of the last execution over the active joints.
    /// The preflight of the console's plan: its peak torque beside the streamed motion's
    /// (Err: why the streamed motion could not be predicted); None until it is known.
    pub fn preflight(&self) -> Option<&Result<Preflight, String>> {
        let plan = self.plan.as_ref()?;
        match &self.preflight {
            Some((cost, p)) if cost.to_bits() == plan.cost.cost.to_bits() => Some(p),
            _ => None,
        }
    }

    pub fn measured_peak_nm(&self) -> Option<f64> {
        self.last_execution
            .as_ref()
            .map(|e| e.measured_peak_nm.iter().cloned().fold(0.0, f64::max))
    }

    fn go(&mut self, to: State, reason: impl Into<String>, fx: &mut Vec<Effect>) {
        let reason = reason.into();
        if !matches!(to, State::Moving | State::Executing) {
            self.motion = None;
        }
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

    /// A reset acknowledges the faults: they leave the active list for the cleared history.
    fn clear_faults(&mut self) {
        const KEEP_CLEARED: usize = 100;
        self.cleared_faults.append(&mut self.faults);
        if self.cleared_faults.len() > KEEP_CLEARED {
            self.cleared_faults
                .drain(..self.cleared_faults.len() - KEEP_CLEARED);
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
}
