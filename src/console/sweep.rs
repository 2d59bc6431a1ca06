//! The console's Pareto sweep (`pareto [N]`): the selection's task, machine and scheme optimised
//! for N weight pairs one after the other on a std thread, each optimum reported as it is found.

use super::{Event, Selection};
use crate::model::Task;
use crate::plan::PLAN_SAMPLES;
use crate::profile::{Profile, TaskFile};
use crate::resolve::pareto::{sweep_point, weight_of};
use crate::resolve::{OptimiseOptions, Problem};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::mpsc;

/// Run sweep `id` and post `ParetoPoint`s then `ParetoDone` (the caller's thread blocks).
pub fn run_pareto(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    points: usize,
    id: u64,
    cancel: &AtomicBool,
    ev: &mpsc::UnboundedSender<Event>,
) {
    let r = sweep(profile, tasks_dir, sel, points, cancel, &mut |p| {
        let _ = ev.send(Event::ParetoPoint(id, p));
    });
    let _ = ev.send(Event::ParetoDone(id, r));
}

fn sweep(
    profile: &Profile,
    tasks_dir: &Path,
    sel: &Selection,
    points: usize,
    cancel: &AtomicBool,
    on_point: &mut dyn FnMut(crate::resolve::ParetoPoint),
) -> Result<(), String> {
    let path = TaskFile::resolve_path(&sel.task, tasks_dir);
    let file = TaskFile::load(&path).map_err(|e| e.to_string())?;
    let task = Task::from_file(&file);
    // The samplings of `session::plan_selection`: the sweep's optima are the plans `optimise`
    // would find at those weights.
    let coarse = Problem::new(
        profile,
        &task,
        sel.unlocked,
        sel.scheme,
        sel.objective,
        sel.weights,
        51,
    );
    let mid = coarse.resampled(task.sample(101));
    let fine = coarse.resampled(task.sample(PLAN_SAMPLES));
    let opts = OptimiseOptions {
        seed: sel.seed,
        ..OptimiseOptions::default()
    };
    for k in 0..points {
        if cancel.load(Ordering::SeqCst) {
            return Err("cancelled".into());
        }
        match sweep_point(&coarse, &mid, &fine, weight_of(k, points), &opts, cancel) {
            Some(p) => on_point(p),
            None => return Err("cancelled".into()),
        }
    }
    Ok(())
}
