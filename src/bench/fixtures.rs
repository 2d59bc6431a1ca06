//! The plans the figures and the tests share: built from the shipped profile and tasks at
//! fixed decision variables, so no optimiser run stands between a test and what it tests.

use crate::model::{Task, UnlockSet};
use crate::plan::{CheckFailure, CheckedPlan, Plan};
use crate::profile::{Profile, TaskFile};
use crate::resolve::{FINE_SAMPLES, Objective, ProblemSpec, SchemeKind, Weights};
use crate::rig::Rig;
use std::path::Path;
use std::sync::Arc;

/// The paper's 3PRRR ongoing decision variables (Table 5, rounded): delta0 then deltaf, m.
pub const PAPER_3PRRR_ONGOING: [f64; 6] = [0.036, 0.142, 0.29, 0.088, 0.091, 0.29];

/// The 3PRRR ongoing plan on the paper line (`tasks_dir`/paper-line.toml) at the decision
/// variables `x` (delta0 then deltaf), sampled as a plan is.
pub fn paper_line_plan(profile: &Profile, tasks_dir: &Path, x: &[f64]) -> anyhow::Result<Plan> {
    let path = TaskFile::resolve_path("paper-line", tasks_dir);
    let task = Task::from_file(&TaskFile::load(&path)?);
    let problem = ProblemSpec {
        profile,
        task: &task,
        unlocked: UnlockSet::ALL,
        scheme: SchemeKind::Ongoing,
        objective: Objective::Weighted,
        weights: Weights::from(&profile.cost),
    }
    .problem(FINE_SAMPLES);
    Plan::build(&problem, &task, x).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// `plan` checked against the rig as it stands now.
pub fn checked(
    plan: &Plan,
    profile: &Profile,
    rig: &Rig,
) -> Result<CheckedPlan, Vec<CheckFailure>> {
    CheckedPlan::check(Arc::new(plan.clone()), profile, &rig.standing())
}
