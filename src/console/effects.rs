//! What the console asks of its driver (effects) and what the driver tells it back (events),
//! with the errors events carry.

use super::opener::ConnectError;
use super::{PlatformDof, Selection, State};
use crate::model::UnlockSet;
use crate::plan::jog::JogStepError;
use crate::plan::transfer::TransferError;
use crate::plan::{CheckedPlan, Plan, PlanningError};
use crate::resolve::{ParetoPoint, Progress};
pub use crate::rig::DriveState;
use crate::rig::RigError;
use std::fmt;
use std::sync::Arc;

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
    /// Sample decision variables `x` of the selection's problem into a plan (a Pareto
    /// optimum chosen): `Event::Planned` reports it as an optimisation's plan.
    BuildPlan {
        selection: Selection,
        x: Vec<f64>,
    },
    /// Connect the rig with this lock pattern.
    Connect(UnlockSet),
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
    /// Plan the move from where the rig stands (`from`) to the start of `target`.
    PlanMoveToStart {
        target: Arc<Plan>,
        from: [f64; 6],
    },
    /// Run the checked move to the start.
    MoveToStart(CheckedPlan),
    Execute(CheckedPlan),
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

// A joint sample (six axes of measured and commanded values) is the common case at the SYNC
// rate; boxing it would allocate per SYNC.
#[allow(clippy::large_enum_variant)]
/// Outcomes fed back by the driver.
#[derive(Debug, Clone)]
pub enum Event {
    Progress(Progress),
    Planned(Result<Box<Plan>, PlanningError>),
    /// The streamed motion's torques beside the plan's, for the plan of this cost (the
    /// preflight said before anything moves).
    Preflight(f64, Result<Preflight, String>),
    /// One optimum of Pareto sweep `id`, in weight order.
    ParetoPoint(u64, ParetoPoint),
    /// Sweep `id` has ended (Err: cancelled or failed).
    ParetoDone(u64, Result<(), PlanningError>),
    /// The rig is connected and holds this lock pattern (its own, whatever was asked).
    Connected(Result<UnlockSet, ConnectError>),
    Homed(Result<(), RigError>),
    JogEnded(Result<(), JogError>),
    /// The move to the start, planned (not yet checked).
    MoveToStartPlanned(Result<Box<Plan>, TransferError>),
    MovedToStart(Result<(), RigError>),
    Executed(Result<Execution, RigError>),
    Stopped(String),
    /// A watchdog or drive fault: every axis has been stopped by the rig.
    Fault(String),
    /// The rig reports its axes (theta1..3 rad, delta1..3 m) and measured torques.
    Joints(JointView),
    /// Where the running motion (move to the start, execution) is in its plan, by the rig's
    /// clock: the faces draw the gauge and the plan time the rig is at.
    MotionProgress(MotionProgress),
    ResetDone(Result<(), RigError>),
    Disconnected(String),
    /// Something the operator should know that changes no state (a warning).
    Notice(String),
}

/// The plan's peak torque beside the streamed motion's (`rig::PreparedMotion`).
#[derive(Debug, Clone, PartialEq)]
pub struct Preflight {
    pub plan_peak_nm: f64,
    pub streamed_peak_nm: f64,
    pub ratio: f64,
    pub limit: f64,
    /// The rig will refuse it: why.
    pub refusal: Option<String>,
}

impl Preflight {
    pub fn of(p: &crate::rig::PreparedMotion) -> Preflight {
        let s = p.prediction();
        Preflight {
            plan_peak_nm: s.plan.peak_nm,
            streamed_peak_nm: s.streamed.peak_nm,
            ratio: s.peak_ratio,
            limit: p.ratio_limit(),
            refusal: p.refusal().map(str::to_owned),
        }
    }

    /// "peak torque: plan 0.1785 N.m, streamed 0.1786 N.m, ratio 1.001 (limit 1.05)".
    pub fn text(&self) -> String {
        let mut s = format!(
            "peak torque: plan {:.4} N.m, streamed {:.4} N.m, ratio {:.3} (limit {})",
            self.plan_peak_nm, self.streamed_peak_nm, self.ratio, self.limit
        );
        if self.refusal.is_some() {
            s.push_str(": the rig will refuse it");
        }
        s
    }
}

/// Why a jog ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JogEnd {
    /// The operator's `jog stop`.
    Operator,
    /// No jog command within the dead-man time.
    DeadMan,
}

impl fmt::Display for JogEnd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            JogEnd::Operator => "jog stop",
            JogEnd::DeadMan => "dead-man: no jog command within the timeout",
        })
    }
}

/// Why a jog failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum JogError {
    /// The rig refused or failed the jog.
    #[error("{0}")]
    Rig(RigError),
    /// The rig failed to stop the jog.
    #[error("{why}: {source}")]
    Stop { why: JogEnd, source: RigError },
    #[error("platform jog: {0}")]
    Platform(PlatformJogError),
}

/// Why a platform jog failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlatformJogError {
    #[error("{0}")]
    Step(JogStepError),
    #[error("{0}")]
    Rig(RigError),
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
    /// Commanded velocity and acceleration per axis (of the records streamed), and the
    /// plan's time, during motion.
    pub setpoint_velocity: [f64; 6],
    pub setpoint_acceleration: [f64; 6],
    pub t_plan_s: Option<f64>,
    /// CiA 402 state of each drive from its last statusword (None before the first).
    pub drive_state: [Option<DriveState>; 6],
}

/// Plan time the rig is at in the running motion, of how long it takes (s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionProgress {
    pub t_s: f64,
    pub total_s: f64,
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
    /// The selection swept (its weights aside): an optimum is a plan of this selection only.
    pub selection: Option<Selection>,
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
    /// The peak torque of the motion streamed (the model along the drives' PVT splines),
    /// predicted before the start; `None` where the rig did not say.
    pub streamed_peak_nm: Option<f64>,
    pub peak_following_error: [f64; 6],
}
