//! The optimiser and the Pareto sweep as the console runs them: on a std thread, the selection's
//! task loaded beside the profile, progress and optima posted as events.

use super::{Event, Selection};
use crate::model::Task;
use crate::plan::{Plan, PlanningError, optimise_plan};
use crate::profile::{Profile, TaskFile};
use crate::resolve::pareto::sweep;
use crate::resolve::{OptimiseOptions, Phase, ProblemSpec, Samplings};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use tokio::sync::mpsc;

/// Progress of the global phase is posted at most this often.
const PROGRESS_EVERY: Duration = Duration::from_millis(50);

/// The selection's task (by name or path, in `tasks_dir` by name) and its samplings.
fn load(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
) -> Result<(Task, Samplings), PlanningError> {
    let file = TaskFile::load(&TaskFile::resolve_path(&sel.task, tasks_dir))?;
    let task = Task::from_file(&file);
    let s = ProblemSpec {
        profile,
        task: &task,
        unlocked: sel.unlocked,
        scheme: sel.scheme,
        objective: sel.objective,
        weights: sel.weights,
    }
    .samplings(OptimiseOptions {
        seed: sel.seed,
        ..OptimiseOptions::default()
    });
    Ok((task, s))
}

/// Optimise the selection (on this std thread), posting progress.
pub fn plan_selection(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    cancel: &AtomicBool,
    ev: &mpsc::UnboundedSender<Event>,
) -> Result<Plan, PlanningError> {
    let (task, s) = load(profile, tasks_dir, sel)?;
    let mut last = std::time::Instant::now() - Duration::from_secs(1);
    optimise_plan(&s, &task, cancel, &mut |p| {
        if p.phase != Phase::Global || last.elapsed() >= PROGRESS_EVERY {
            last = std::time::Instant::now();
            let _ = ev.send(Event::Progress(p.clone()));
        }
    })
}

/// Decision variables `x` of the selection's problem sampled into a plan, on the samplings
/// `optimise` uses (a Pareto optimum made the plan).
pub fn build_plan(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    x: &[f64],
) -> Result<Plan, PlanningError> {
    let (task, s) = load(profile, tasks_dir, sel)?;
    if x.len() != s.fine.scheme.var_names().len() {
        return Err(PlanningError::Infeasible);
    }
    Ok(Plan::build(&s.fine, &task, x)?)
}

/// Run Pareto sweep `id` of the selection over `points` weight pairs and post `ParetoPoint`s
/// then `ParetoDone` (the caller's thread blocks). The optima are the plans `optimise` would
/// find at those weights: the same samplings.
pub fn run_pareto(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    points: usize,
    id: u64,
    cancel: &AtomicBool,
    ev: &mpsc::UnboundedSender<Event>,
) {
    let r = run_sweep(profile, tasks_dir, sel, points, cancel, &mut |p| {
        let _ = ev.send(Event::ParetoPoint(id, p));
    });
    let _ = ev.send(Event::ParetoDone(id, r));
}

fn run_sweep(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    points: usize,
    cancel: &AtomicBool,
    on_point: &mut dyn FnMut(crate::resolve::ParetoPoint),
) -> Result<(), PlanningError> {
    let (_, s) = load(profile, tasks_dir, sel)?;
    sweep(
        &s.coarse,
        &s.mid,
        &s.fine,
        points,
        &s.opts,
        cancel,
        &mut |p| on_point(p.clone()),
    )
    .map(|_| ())
    .ok_or(PlanningError::Cancelled)
}
