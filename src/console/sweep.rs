//! The console's Pareto sweep (`pareto [N]`): the selection's task, machine and scheme optimised
//! for N weight pairs one after the other on a std thread, each optimum reported as it is found.

use super::{Event, Selection};
use crate::profile::Profile;
use crate::resolve::pareto::{sweep_point, weight_of};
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
    // The samplings of `session::plan_selection`: the sweep's optima are the plans `optimise`
    // would find at those weights.
    let super::session::Samplings {
        task: _,
        coarse,
        mid,
        fine,
        opts,
    } = super::session::samplings(profile, tasks_dir, sel)?;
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
