//! The move to a plan's start. A parallel mechanism moves consistently only through its inverse
//! kinematics, so the move is itself a plan: the platform on a quintic line from where the rig
//! stands (by forward kinematics) to the plan's start pose, the unlocked axes quintic to the
//! plan's start strokes, checked like any other plan before it runs.

use super::Plan;
use crate::model::{
    AssemblyError, Manipulator, Task, TrajectoryUnreachable, Workspace, assembled_pose, held_deltas,
};
use crate::profile::{AlphaSpec, PathSpec, Profile, TaskFile, TimeLawSpec};
use crate::resolve::{ProblemSpec, SchemeKind};

/// Shortest and longest move (s).
const DURATION_S: [f64; 2] = [0.5, 60.0];
/// The move is sampled every millisecond, within these sample counts.
const SAMPLES_PER_S: f64 = 1000.0;
const SAMPLES: [usize; 2] = [101, 30001];
/// The move is first sampled over this long to find its peak joint speeds: along a fixed
/// path a time law's speeds scale as 1 / duration, so one trial gives the duration.
const TRIAL_S: f64 = 1.0;
const TRIAL_SAMPLES: usize = 1001;
/// The sampled peak falls between samples: keep this much below the approach speeds.
const SPEED_MARGIN: f64 = 1.02;

/// Why there is no move to the start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransferError {
    #[error("the plan's start configuration: {0}")]
    Target(AssemblyError),
    #[error("where the rig stands: {0}")]
    Standing(AssemblyError),
    #[error("move to start: {0}")]
    Unreachable(TrajectoryUnreachable),
}

/// The plan that takes the rig from where it stands (`from`: theta1..3, delta1..3) to the start
/// of `plan`, in the rig's assembly mode. Not yet checked: see [`super::CheckedPlan::check`].
pub fn transfer_plan(
    profile: &Profile,
    plan: &Plan,
    from: &[f64; 6],
) -> Result<Plan, TransferError> {
    let m = Manipulator::new(profile, plan.unlocked);
    let target = plan.start_position();
    let theta = [from[0], from[1], from[2]];
    let delta = held_deltas(&m, *from);
    let delta_to = held_deltas(&m, target);
    let mut ws = Workspace::new();
    let t0 = [target[0], target[1], target[2]];
    let x_to = assembled_pose(&m, t0, delta_to, &[], &mut ws).map_err(TransferError::Target)?;
    let x_from =
        assembled_pose(&m, theta, delta, &[x_to], &mut ws).map_err(TransferError::Standing)?;
    let scheme = if plan.unlocked.is_empty() {
        SchemeKind::None
    } else {
        SchemeKind::Ongoing
    };
    let mut x: Vec<f64> = plan.unlocked.chains().map(|c| delta[c - 1]).collect();
    x.extend(plan.unlocked.chains().map(|c| delta_to[c - 1]));
    let build = |duration_s: f64, n: usize| {
        let file = TaskFile {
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
        let problem = ProblemSpec {
            profile,
            task: &task,
            unlocked: plan.unlocked,
            scheme,
            objective: plan.objective,
            weights: plan.weights,
        }
        .problem(n);
        Plan::build(&problem, &task, &x).map_err(TransferError::Unreachable)
    };
    let trial = build(TRIAL_S, TRIAL_SAMPLES)?;
    let duration_s = approach_duration(profile, &trial, TRIAL_S);
    let n = ((duration_s * SAMPLES_PER_S) as usize + 1).clamp(SAMPLES[0], SAMPLES[1]);
    build(duration_s, n)
}

/// The duration that brings `trial` (sampled over `trial_s`) to the profile's approach speeds
/// (`limits.approach_revolute_rad_s`, `limits.approach_prismatic_m_s`) at its fastest joint.
fn approach_duration(profile: &Profile, trial: &Plan, trial_s: f64) -> f64 {
    let l = &profile.limits;
    let peak = |rates: &[[f64; 3]]| {
        rates
            .iter()
            .flat_map(|r| r.iter())
            .fold(0.0_f64, |m, v| m.max(v.abs()))
    };
    let t = &trial.trace;
    let revolute = peak(&t.theta_dot) / l.approach_revolute_rad_s;
    let prismatic = peak(&t.delta_dot) / l.approach_prismatic_m_s;
    (SPEED_MARGIN * trial_s * revolute.max(prismatic)).clamp(DURATION_S[0], DURATION_S[1])
}

/// How long a move to the start takes (s): the duration of its plan.
pub fn transfer_duration_s(transfer: &Plan) -> f64 {
    transfer.trace.t_s.last().copied().unwrap_or(0.0)
}
