//! The optimiser finds the global optimum where that can be checked independently, respects the
//! strokes at every sample, and reaches the reference costs of the study (issue 3).

use pkmctl::model::{Task, UnlockSet};
use pkmctl::profile::{Profile, TaskFile};
use pkmctl::resolve::study::{run_study, study_cases};
use pkmctl::resolve::*;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn setup() -> (Profile, Task) {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let task =
        Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
    (p, task)
}

fn problem(p: &Profile, task: &Task, chains: &[u8], kind: SchemeKind, n: usize) -> Problem {
    Problem::new(
        p,
        task,
        UnlockSet::from_chains(chains).unwrap(),
        kind,
        Objective::Weighted,
        Weights::from(&p.cost),
        n,
    )
}

fn solve(
    p: &Profile,
    task: &Task,
    chains: &[u8],
    kind: SchemeKind,
    fine_n: usize,
    seed: u64,
) -> OptimiseResult {
    let coarse = problem(p, task, chains, kind, 51);
    let mid = coarse.resampled(task.sample(101));
    let fine = coarse.resampled(task.sample(fine_n));
    let opts = OptimiseOptions {
        seed,
        ..OptimiseOptions::default()
    };
    optimise(
        &coarse,
        &mid,
        &fine,
        &opts,
        &AtomicBool::new(false),
        &mut |_| {},
    )
}

/// Every sample's delta of the result within the stroke.
fn assert_strokes_hold(prob: &Problem, x: &[f64]) {
    for &t in &prob.samples.t_s {
        let d = prob.scheme.deltas(x, t);
        for c in prob.scheme.unlocked.chains() {
            let v = d.delta_m[c - 1];
            assert!((-0.3..=0.3).contains(&v), "delta{c} = {v} at t = {t}");
        }
    }
}

#[test]
fn prrr_prepositioning_optimum_is_global_against_a_dense_scan() {
    let (p, task) = setup();
    let fine = problem(&p, &task, &[1], SchemeKind::Prepositioning, 101);
    // Dense scan of delta_1 over the stroke, 0.1 mm apart.
    let best_scan = (0..=6000)
        .map(|k| -0.3 + k as f64 * 1e-4)
        .map(|d| fine.cost(&[d]).cost)
        .fold(f64::INFINITY, f64::min);
    let r = solve(&p, &task, &[1], SchemeKind::Prepositioning, 101, 7);
    assert!(
        r.eval.cost <= best_scan + 1e-9,
        "optimiser {} vs scan {}",
        r.eval.cost,
        best_scan
    );
    assert_strokes_hold(&fine, &r.x);
}

#[test]
fn prrr_ongoing_optimum_is_global_against_a_dense_grid() {
    let (p, task) = setup();
    let fine = problem(&p, &task, &[1], SchemeKind::Ongoing, 101);
    // A 5 mm grid over the box, then a 0.25 mm grid around its best cell.
    let mut best = (f64::INFINITY, [0.0, 0.0]);
    for i in 0..=120 {
        for j in 0..=120 {
            let x = [-0.3 + i as f64 * 0.005, -0.3 + j as f64 * 0.005];
            let c = fine.cost(&x).cost;
            if c < best.0 {
                best = (c, x);
            }
        }
    }
    let centre = best.1;
    for i in -20..=20 {
        for j in -20..=20 {
            let x = [
                (centre[0] + i as f64 * 2.5e-4).clamp(-0.3, 0.3),
                (centre[1] + j as f64 * 2.5e-4).clamp(-0.3, 0.3),
            ];
            let c = fine.cost(&x).cost;
            if c < best.0 {
                best = (c, x);
            }
        }
    }
    let r = solve(&p, &task, &[1], SchemeKind::Ongoing, 101, 11);
    assert!(
        r.eval.cost <= best.0 + 1e-6,
        "optimiser {} at {:?} vs grid {} at {:?}",
        r.eval.cost,
        r.x,
        best.0,
        best.1
    );
    assert_strokes_hold(&fine, &r.x);
}

#[test]
fn three_prrr_ongoing_independent_seeds_agree() {
    let (p, task) = setup();
    let fine = problem(&p, &task, &[1, 2, 3], SchemeKind::Ongoing, 1001);
    let costs: Vec<f64> = [1u64, 2, 3]
        .iter()
        .map(|&seed| {
            let r = solve(&p, &task, &[1, 2, 3], SchemeKind::Ongoing, 1001, seed);
            assert_strokes_hold(&fine, &r.x);
            r.eval.cost
        })
        .collect();
    let lo = costs.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = costs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    assert!(hi - lo < 2e-4, "seeds disagree: {costs:?}");
    // And the same seed gives the same answer.
    let a = solve(&p, &task, &[1, 2, 3], SchemeKind::Ongoing, 1001, 5);
    let b = solve(&p, &task, &[1, 2, 3], SchemeKind::Ongoing, 1001, 5);
    assert_eq!(a.x, b.x);
}

#[test]
fn ongoing_spline_strokes_hold_at_every_sample_and_it_does_no_worse_than_ongoing() {
    let (p, task) = setup();
    let fine = problem(
        &p,
        &task,
        &[1, 2, 3],
        SchemeKind::OngoingSpline { via: 1 },
        1001,
    );
    let r = solve(
        &p,
        &task,
        &[1, 2, 3],
        SchemeKind::OngoingSpline { via: 1 },
        1001,
        3,
    );
    assert_strokes_hold(&fine, &r.x);
    assert!(r.eval.cost.is_finite());
    assert!(r.eval.cost < 0.8884 + 1e-3, "spline cost {}", r.eval.cost);
}

#[test]
fn study_reaches_the_reference_costs() {
    // Reference implementation of MODEL.md's model at 1001 samples (issue 3), published to 4
    // decimals: a row passes at or below the reference plus its rounding (5e-5).
    let reference = [
        (vec![], "none", 1.4745),
        (vec![1u8], "prepositioning", 1.2146),
        (vec![1], "ongoing", 1.2101),
        (vec![1, 2], "prepositioning", 1.1956),
        (vec![1, 2], "ongoing", 1.1691),
        (vec![1, 2, 3], "prepositioning", 0.9697),
        (vec![1, 2, 3], "ongoing", 0.8884),
    ];
    let (p, task) = setup();
    let rows = run_study(&p, &task, &study_cases(false), &OptimiseOptions::default());
    assert_eq!(rows.len(), 7);
    for (chains, scheme, cost) in reference {
        let row = rows
            .iter()
            .find(|r| r.unlocked.to_vec() == chains && r.scheme.to_string() == scheme)
            .unwrap();
        assert!(
            row.cost <= cost + 5e-5,
            "{chains:?} {scheme}: {} > {cost}",
            row.cost
        );
        assert!(row.paper.is_some());
    }
}

#[test]
fn the_study_shares_each_machines_contained_optima_and_finds_what_each_case_alone_finds() {
    // PRRR+2RRR: prepositioning, ongoing (contains it) and spline:1 and :2 (contain ongoing;
    // spline:2 is continued from spline:1), each row also optimised alone.
    let (p, task) = setup();
    let one = UnlockSet::from_chains(&[1]).unwrap();
    let cases: Vec<(UnlockSet, SchemeKind)> = [
        SchemeKind::Prepositioning,
        SchemeKind::Ongoing,
        SchemeKind::OngoingSpline { via: 1 },
        SchemeKind::OngoingSpline { via: 2 },
    ]
    .into_iter()
    .map(|k| (one, k))
    .chain([(UnlockSet::NONE, SchemeKind::None)])
    .collect();
    let rows = run_study(&p, &task, &cases, &OptimiseOptions::default());
    assert_eq!(rows.len(), cases.len());
    for (row, &(unlocked, kind)) in rows.iter().zip(&cases) {
        assert_eq!(
            (row.unlocked, row.scheme),
            (unlocked, kind),
            "in the cases' order"
        );
        let alone = solve(&p, &task, &unlocked.to_vec(), kind, 1001, 1);
        assert_eq!(row.x, alone.x, "{kind}: the same optimum as alone");
        assert_eq!(row.cost, alone.eval.cost, "{kind}");
        // Shared: the contained schemes were not searched again.
        if kind != SchemeKind::Prepositioning && kind != SchemeKind::None {
            assert!(
                row.evaluations < alone.evaluations,
                "{kind}: {} evaluations in the study, {} alone",
                row.evaluations,
                alone.evaluations
            );
        }
    }
}

#[test]
fn cancel_stops_the_optimiser_and_reports_it() {
    let (p, task) = setup();
    let coarse = problem(&p, &task, &[1, 2, 3], SchemeKind::Ongoing, 51);
    let cancel = AtomicBool::new(false);
    let mut seen = 0;
    let r = optimise(
        &coarse,
        &coarse,
        &coarse,
        &OptimiseOptions::default(),
        &cancel,
        &mut |pr| {
            seen += 1;
            if pr.iteration >= 3 {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        },
    );
    assert!(r.cancelled);
    assert!(seen < 20, "stopped soon after the flag: {seen} reports");
}
