//! The optimiser's pipeline: the samplings of a problem searched (global, then local), the best
//! decision variables sampled into a plan.

use super::Plan;
use crate::model::{Task, TrajectoryUnreachable};
use crate::profile::ConfigError;
use crate::resolve::{Progress, Samplings, optimise};
use std::sync::atomic::AtomicBool;

/// Why planning gave no plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    /// The task file could not be read.
    #[error("{0}")]
    Task(#[from] ConfigError),
    #[error("cancelled")]
    Cancelled,
    #[error("no feasible plan: every candidate was unreachable, singular or outside the stroke")]
    Infeasible,
    #[error("{0}")]
    Unreachable(#[from] TrajectoryUnreachable),
}

/// Optimise `s` (on this thread; the global phase uses the rayon pool) and sample the optimum
/// into a plan of `task`. `progress` sees every report of the optimiser.
pub fn optimise_plan(
    s: &Samplings,
    task: &Task,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Plan, PlanningError> {
    let r = optimise(&s.coarse, &s.mid, &s.fine, &s.opts, cancel, progress);
    if r.cancelled {
        return Err(PlanningError::Cancelled);
    }
    if !r.eval.feasible() {
        return Err(PlanningError::Infeasible);
    }
    let mut plan = Plan::build(&s.fine, task, &r.x)?;
    plan.evaluations = r.evaluations;
    plan.wall_s = r.wall_s;
    Ok(plan)
}
