//! The optimiser's reliability (issue 15 point 3): the seed does not decide the optimum. A
//! spline's chain that stands at a stroke end is left there by the local method (a bend of it
//! rings past the stroke between the knots, so every step was refused and the seeded runs ended
//! at the lifted ongoing optimum), and each spline:K also starts from spline:K-1's optimum. The
//! full check, seeds 1..10 on every Table 5 row and every K in 1..8 with a long-run reference,
//! is `pkmctl bench optimiser` (release; too slow for a debug test build): here a few seeds
//! and K.

use pkmctl::model::{Task, UnlockSet};
use pkmctl::profile::{Profile, TaskFile};
use pkmctl::resolve::*;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn setup() -> (Profile, Task) {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let task =
        Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
    (p, task)
}

fn solve(
    p: &Profile,
    task: &Task,
    scheme: SchemeKind,
    seed: u64,
    progress: &mut dyn FnMut(&Progress),
) -> OptimiseResult {
    let s = ProblemSpec {
        profile: p,
        task,
        unlocked: UnlockSet::ALL,
        scheme,
        objective: Objective::Weighted,
        weights: Weights::from(&p.cost),
    }
    .samplings(OptimiseOptions {
        seed,
        ..OptimiseOptions::default()
    });
    optimise(
        &s.coarse,
        &s.mid,
        &s.fine,
        &s.opts,
        &AtomicBool::new(false),
        progress,
    )
}

#[test]
fn the_spline_optimum_spreads_within_a_tenth_of_a_percent_over_seeds_and_beats_ongoing() {
    let (p, task) = setup();
    for via in [2, 4] {
        let kind = SchemeKind::OngoingSpline { via };
        let mut costs = Vec::new();
        for seed in 1..=3 {
            let ongoing = solve(&p, &task, SchemeKind::Ongoing, seed, &mut |_| {});
            let spline = solve(&p, &task, kind, seed, &mut |_| {});
            assert!(
                spline.eval.cost <= ongoing.eval.cost * (1.0 + 1e-9),
                "{kind} seed {seed}: {} above ongoing {}",
                spline.eval.cost,
                ongoing.eval.cost
            );
            costs.push(spline.eval.cost);
        }
        let lo = costs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = costs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!((hi - lo) / lo <= 1e-3, "{kind}: seeds 1..3 give {costs:?}");
        // The richer scheme is used: below the lifted ongoing optimum (0.88838) by over 1 %,
        // where the seeded runs used to end.
        assert!(hi < 0.8884 * 0.99, "{kind}: {costs:?}");
    }
}

#[test]
fn the_reported_best_cost_never_rises_and_ends_at_the_answer() {
    let (p, task) = setup();
    let mut seen = Vec::new();
    let r = solve(
        &p,
        &task,
        SchemeKind::OngoingSpline { via: 2 },
        1,
        &mut |g| seen.push(g.best_cost),
    );
    assert!(seen.len() >= 2, "reports: {seen:?}");
    for w in seen.windows(2) {
        assert!(w[1] <= w[0], "the best cost rose: {seen:?}");
    }
    assert_eq!(seen.last().copied(), Some(r.eval.cost));
}

/// The live progress covers the contained schemes' searches (issue 15 point 4): spline:3 runs
/// no global phase of its own, so its reports in the global phase are ongoing's differential
/// evolution, carried up into spline:3's variables; the best shown never rises across them
/// and ends at the answer.
#[test]
fn the_live_progress_covers_the_contained_schemes_searches_and_never_rises() {
    let (p, task) = setup();
    let mut seen = Vec::new();
    let r = solve(
        &p,
        &task,
        SchemeKind::OngoingSpline { via: 3 },
        1,
        &mut |g| seen.push((g.phase, g.best_cost, g.best_x.len())),
    );
    let global = seen.iter().filter(|s| s.0 == Phase::Global).count();
    assert!(global >= 5, "reports in the global phase: {global}");
    assert!(
        seen.iter().all(|s| s.2 == r.x.len()),
        "every point in spline:3's variables"
    );
    for w in seen.windows(2) {
        assert!(
            w[1].1 <= w[0].1,
            "the best cost rose: {:?} then {:?}",
            w[0],
            w[1]
        );
    }
    assert_eq!(seen.last().map(|s| s.1), Some(r.eval.cost));
    assert_eq!(seen.last().map(|s| s.0), Some(Phase::Done));
}
