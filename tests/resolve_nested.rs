//! Nested warm starts (issue 15 point 1): every scheme starts from the optima of the schemes it
//! contains, so a richer scheme never plans worse than one it contains — ongoing-spline:K than
//! ongoing for every K in 1..8, spline:K than spline:J where J+1 divides K+1, on every shipped
//! task. The guarantee is structural (it holds for any search budget), so the searches here are
//! short.

use pkmctl::model::{Task, UnlockSet};
use pkmctl::profile::{Profile, TaskFile};
use pkmctl::resolve::*;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// A short search: the containment holds whatever the budget.
fn opts() -> OptimiseOptions {
    OptimiseOptions {
        seed: 3,
        population: Some(16),
        max_generations: 4,
        stall_generations: 2,
        local_budget: 300,
        ..OptimiseOptions::default()
    }
}

fn cost(p: &Profile, task: &Task, unlocked: UnlockSet, scheme: SchemeKind) -> f64 {
    let s = ProblemSpec {
        profile: p,
        task,
        unlocked,
        scheme,
        objective: Objective::Weighted,
        weights: Weights::from(&p.cost),
    }
    .samplings(opts());
    let r = optimise(
        &s.coarse,
        &s.mid,
        &s.fine,
        &s.opts,
        &AtomicBool::new(false),
        &mut |_| {},
    );
    assert!(!r.cancelled);
    r.eval.cost
}

/// `richer` is no worse than `contained`, to the rounding of the lift.
fn no_worse(task: &str, richer: (SchemeKind, f64), contained: (SchemeKind, f64)) {
    assert!(
        richer.1 <= contained.1 * (1.0 + 1e-9),
        "{task}: {} costs {:.6}, more than {} at {:.6}",
        richer.0,
        richer.1,
        contained.0,
        contained.1
    );
}

#[test]
fn a_richer_scheme_never_plans_worse_than_one_it_contains_on_every_shipped_task() {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let mut tasks: Vec<_> = std::fs::read_dir("profiles/tasks")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    tasks.sort();
    assert!(tasks.len() >= 4, "the shipped tasks: {tasks:?}");
    for path in tasks {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let task = Task::from_file(&TaskFile::load(&path).unwrap());
        let unlocked = UnlockSet::ALL;
        let ongoing = (
            SchemeKind::Ongoing,
            cost(&p, &task, unlocked, SchemeKind::Ongoing),
        );
        let mut spline = Vec::new();
        for via in 1..=8 {
            let kind = SchemeKind::OngoingSpline { via };
            let c = (kind, cost(&p, &task, unlocked, kind));
            no_worse(&name, c, ongoing);
            spline.push(c);
        }
        // spline:J in spline:K wherever J+1 divides K+1 (1 in 3, 5, 7; 2 in 5, 8; 3 in 7).
        for k in 2..=8 {
            for j in (1..k).filter(|j| (k + 1) % (j + 1) == 0) {
                no_worse(&name, spline[k - 1], spline[j - 1]);
            }
        }
    }
}

/// The lift is exact: the contained optimum, lifted, scores the same in the richer scheme.
#[test]
fn the_ongoing_optimum_scores_the_same_as_a_spline_through_its_line() {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let task =
        Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
    let spec = |scheme| ProblemSpec {
        profile: &p,
        task: &task,
        unlocked: UnlockSet::ALL,
        scheme,
        objective: Objective::Weighted,
        weights: Weights::from(&p.cost),
    };
    let x = [0.0361, 0.1419, 0.3, 0.0876, 0.0905, 0.3];
    let ongoing = spec(SchemeKind::Ongoing).problem(FINE_SAMPLES);
    let want = ongoing.cost(&x).cost;
    for via in 1..=8 {
        let spline = spec(SchemeKind::OngoingSpline { via }).problem(FINE_SAMPLES);
        let y = spline.scheme.lift(&ongoing.scheme, &x).unwrap();
        let got = spline.cost(&y).cost;
        assert!(
            (got - want).abs() <= 1e-12 * want,
            "spline:{via}: {got} vs {want}"
        );
    }
}

/// The Pareto sweep (issue 15 point 5): each weight pair starts from its neighbour's optimum,
/// so no optimum scores worse at its own weights than its neighbour's does; the front holds
/// only non-dominated optima, in weight order.
#[test]
fn the_pareto_sweep_warm_starts_from_its_neighbour_and_keeps_only_the_front() {
    use pkmctl::resolve::pareto::{front, sweep};
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let task =
        Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
    let s = ProblemSpec {
        profile: &p,
        task: &task,
        unlocked: UnlockSet::ALL,
        scheme: SchemeKind::Ongoing,
        objective: Objective::Weighted,
        weights: Weights::from(&p.cost),
    }
    .samplings(opts());
    let mut seen = 0;
    let pts = sweep(
        &s.coarse,
        &s.mid,
        &s.fine,
        6,
        &s.opts,
        &AtomicBool::new(false),
        &mut |_| seen += 1,
    )
    .unwrap();
    assert_eq!((pts.len(), seen), (6, 6));
    for k in 1..pts.len() {
        let mut at_k = s.fine.clone();
        at_k.weights.w_torque = pts[k].w_torque;
        at_k.weights.w_kappa = pts[k].w_kappa;
        let own = at_k.cost(&pts[k].x).cost;
        let neighbour = at_k.cost(&pts[k - 1].x).cost;
        assert!(
            own <= neighbour * (1.0 + 1e-9),
            "w1 {}: its optimum {own} is worse than its neighbour's {neighbour}",
            pts[k].w_torque
        );
    }
    let f = front(&pts);
    assert!(!f.is_empty());
    for (i, a) in f.iter().enumerate() {
        for b in &f {
            let dominates = b.max_torque_nm <= a.max_torque_nm
                && b.max_kappa <= a.max_kappa
                && (b.max_torque_nm < a.max_torque_nm || b.max_kappa < a.max_kappa);
            assert!(!dominates, "front point {i} is dominated");
        }
    }
    assert!(f.windows(2).all(|w| w[0].w_torque < w[1].w_torque));
}
