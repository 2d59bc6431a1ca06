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

/// The platform's mean speed along the line (m/s).
const MEAN_SPEED_M_S: f64 = 0.02;
/// The carriages' mean speed as a fraction of their speed limit.
const PRISMATIC_SPEED_FRACTION: f64 = 0.1;
/// Peak over mean speed of a quintic rest-to-rest law.
const QUINTIC_PEAK_OVER_MEAN: f64 = 1.875;
/// Shortest and longest move (s).
const DURATION_S: [f64; 2] = [0.5, 30.0];
/// The move is sampled every millisecond, within these sample counts.
const SAMPLES_PER_S: f64 = 1000.0;
const SAMPLES: [usize; 2] = [101, 30001];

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
    let dist = (x_to[0] - x_from[0]).hypot(x_to[1] - x_from[1])
        + profile.geometry.platform_radius_m * (x_to[2] - x_from[2]).abs();
    let stroke = (0..3)
        .map(|i| (delta_to[i] - delta[i]).abs())
        .fold(0.0, f64::max);
    // Peak speeds of a quintic are 1.875 x the mean: keep them to a tenth of the limits.
    let prismatic_m_s = PRISMATIC_SPEED_FRACTION * profile.limits.prismatic_speed_limit_m_s;
    let duration_s = (QUINTIC_PEAK_OVER_MEAN * (dist / MEAN_SPEED_M_S).max(stroke / prismatic_m_s))
        .clamp(DURATION_S[0], DURATION_S[1]);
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
    let scheme = if plan.unlocked.is_empty() {
        SchemeKind::None
    } else {
        SchemeKind::Ongoing
    };
    let n = ((duration_s * SAMPLES_PER_S) as usize + 1).clamp(SAMPLES[0], SAMPLES[1]);
    let problem = ProblemSpec {
        profile,
        task: &task,
        unlocked: plan.unlocked,
        scheme,
        objective: plan.objective,
        weights: plan.weights,
    }
    .problem(n);
    let mut x: Vec<f64> = plan.unlocked.chains().map(|c| delta[c - 1]).collect();
    x.extend(plan.unlocked.chains().map(|c| delta_to[c - 1]));
    Plan::build(&problem, &task, &x).map_err(TransferError::Unreachable)
}
