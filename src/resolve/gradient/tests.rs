//! The gradient method's tests: the linear model's exact derivatives, the runs on both
//! cores, the stall test and the frozen chains.

use super::*;
use crate::model::{Task, UnlockSet};
use crate::profile::{Profile, TaskFile};
use crate::resolve::Weights;
use std::path::Path;

fn problem(kind: SchemeKind, n: usize) -> Problem {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles");
    let p = Profile::load(&dir.join("usp-3prrr.toml")).unwrap();
    let task = Task::from_file(&TaskFile::load(&dir.join("tasks/paper-line.toml")).unwrap());
    Problem::new(
        &p,
        &task,
        UnlockSet::ALL,
        kind,
        Objective::Weighted,
        Weights::from(&p.cost),
        n,
    )
}

/// A scheme of each kind with decision variables.
const WITH_VARIABLES: [SchemeKind; 3] = [
    SchemeKind::Prepositioning,
    SchemeKind::Ongoing,
    SchemeKind::OngoingSpline { via: 3 },
];

/// A feasible point of `p`'s scheme, each chain's knots rising a little.
fn a_point(p: &Problem) -> Vec<f64> {
    (0..p.scheme.n_vars())
        .map(|j| [0.03, 0.13, 0.27][j % 3] + 0.004 * (j / 3) as f64)
        .collect()
}

/// The lifted ongoing optimum (chain 3 at its stroke end, 0.3 m, at every knot) is no
/// resting place for the spline: with chain 3 left standing, the steps are taken.
#[test]
fn a_spline_leaves_the_lifted_ongoing_optimum_with_its_chain_at_the_stroke_end_left_alone() {
    let ongoing = problem(SchemeKind::Ongoing, 101);
    let p = problem(SchemeKind::OngoingSpline { via: 4 }, 101);
    let x = p
        .scheme
        .lift(&ongoing.scheme, &[0.0361, 0.1415, 0.3, 0.0875, 0.0901, 0.3])
        .unwrap();
    assert_eq!(
        frozen(&p, &x),
        (0..x.len()).map(|j| j % 3 == 2).collect::<Vec<_>>()
    );
    let e = p.cost(&x);
    let [lo, hi] = p.scheme.stroke_m;
    let (lo, hi) = (vec![lo; x.len()], vec![hi; x.len()]);
    let r = refine(
        &p,
        (x.clone(), e),
        None,
        &lo,
        &hi,
        [0.02, 1e-5, 0.0],
        usize::MAX,
        false,
        &AtomicBool::new(false),
        &mut |_, _| {},
    );
    assert!(
        r.eval.cost < 0.99 * e.cost,
        "{} from {}",
        r.eval.cost,
        e.cost
    );
    for j in (2..x.len()).step_by(3) {
        assert_eq!(r.x[j], 0.3, "chain 3 stays at its stroke end");
    }
    // The stall test, on a run from the same start on the fine sampling with the polish's
    // first step (from 2 cm it ends within the window): it leaves a run that gains alone
    // (this one never stalls at the polish's threshold), and ends one
    // that gains too little for it (here a threshold no run meets) at its window's end.
    let fine = problem(SchemeKind::OngoingSpline { via: 4 }, 1001);
    let polish = |stall: f64| {
        let mut iterations = 0;
        let r = refine(
            &fine,
            (x.clone(), fine.cost(&x)),
            None,
            &lo,
            &hi,
            [1e-4, 1e-7, stall],
            usize::MAX,
            false,
            &AtomicBool::new(false),
            &mut |_, _| iterations += 1,
        );
        (r, iterations)
    };
    let (plain, plain_iterations) = polish(0.0);
    let (gaining, _) = polish(1e-6);
    assert!(
        plain_iterations > STALL_ITERATIONS + 1,
        "{plain_iterations}"
    );
    assert_eq!(
        (&gaining.x, gaining.evaluations),
        (&plain.x, plain.evaluations)
    );
    let (stalled, iterations) = polish(1.0);
    assert_eq!(iterations, STALL_ITERATIONS + 1);
    assert!(stalled.evaluations < plain.evaluations);
}

/// A local run's evaluation on both cores is the one-core evaluation: the same cost and
/// figures to the bit, the same trace of the figures, for every scheme with variables.
#[test]
fn an_evaluation_on_both_cores_is_the_one_core_evaluation_to_the_bit() {
    for kind in WITH_VARIABLES {
        let p = problem(kind, 1001);
        let x = a_point(&p);
        let mut one = Trace::figures();
        let e1 = p.cost_traced(&x, Some(&mut one));
        let (mut both, mut half) = (Trace::figures(), Trace::figures());
        // Twice: the scratch trace of the second half is reused.
        for _ in 0..2 {
            let e2 = p.cost_on_both_cores(&x, Some([&mut both, &mut half]));
            assert!(e1.feasible(), "{kind}");
            assert_eq!(e1, e2, "{kind}");
            assert_eq!(one, both, "{kind}");
        }
        assert_eq!(e1, p.cost_on_both_cores(&x, None), "{kind}");
    }
}

/// The rows' gradients (exact, from dual numbers through the scheme) against central
/// differences of the sampled torque and kappa, for every scheme with variables.
#[test]
fn the_linear_model_has_the_costs_exact_derivatives() {
    for kind in WITH_VARIABLES {
        let p = problem(kind, 201);
        let n = p.scheme.n_vars();
        let x = a_point(&p);
        let (a1, a2) = scales(&p);
        let mut trace = Trace::figures();
        let ev = p.cost_traced(&x, Some(&mut trace));
        let ev = ev.evaluation.unwrap();
        let lin = linearise(
            &p,
            &x,
            &ev,
            &trace,
            &mut Bases::default(),
            false,
            &[],
            &mut Vec::new(),
        )
        .unwrap();
        // The row of the maximum torque sample (r = 0) predicts the first-order change of
        // the maximum along each axis; so does the kappa row of the max-kappa sample.
        for (bound, value, scale) in [
            (Bound::Torque, ev.max_torque_nm, a1),
            (Bound::Kappa, ev.max_kappa, a2),
        ] {
            let (g, _, _) = lin
                .rows
                .iter()
                .find(|r| r.2 == bound && r.1 == 0.0)
                .expect("a row at the maximum");
            for j in 0..n {
                let h = 1e-6;
                let at = |v: f64| {
                    let mut y = x.clone();
                    y[j] += v;
                    let e = p.cost(&y).evaluation.unwrap();
                    if bound == Bound::Torque {
                        e.max_torque_nm
                    } else {
                        e.max_kappa
                    }
                };
                let fd = (at(h) - at(-h)) / (2.0 * h) * scale;
                assert!(
                    (fd - g[j]).abs() <= 1e-5 * (1.0 + g[j].abs()),
                    "{kind} {j}: exact {} vs central difference {fd} (value {value})",
                    g[j]
                );
            }
        }
    }
}
