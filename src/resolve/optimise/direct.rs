//! The derivative-free local methods: Nelder-Mead with restarts and a shrinking compass
//! search, both projected onto the bounds (the cost is a max over samples, non-smooth where
//! the worst sample changes; direct search handles those kinks without gradients).

use super::{Phase, Tracker, project};
use crate::resolve::objective::{CostEval, Problem};
use std::sync::atomic::{AtomicBool, Ordering};

/// Nelder-Mead with restarts while it improves, projected onto the bounds.
#[allow(clippy::too_many_arguments)]
pub(super) fn nelder_mead(
    p: &Problem,
    start: (Vec<f64>, CostEval),
    lo: &[f64],
    hi: &[f64],
    t: &mut Tracker<'_>,
    iteration: &mut usize,
    cancel: &AtomicBool,
) -> (Vec<f64>, CostEval) {
    let dim = start.0.len();
    let mut best = start;
    let mut step = 0.02;
    for _restart in 0..6 {
        let mut simplex: Vec<(Vec<f64>, CostEval)> = vec![best.clone()];
        for j in 0..dim {
            let mut x = best.0.clone();
            x[j] += if x[j] + step <= hi[j] { step } else { -step };
            project(&mut x, lo, hi);
            let e = p.cost(&x);
            t.evaluations += 1;
            simplex.push((x, e));
        }
        let before = best.1.cost;
        for _ in 0..200 * dim {
            if cancel.load(Ordering::Relaxed) || t.evaluations >= t.local_end {
                return best;
            }
            simplex.sort_by(|a, b| a.1.cost.total_cmp(&b.1.cost));
            let spread = simplex[dim].1.cost - simplex[0].1.cost;
            let size = simplex
                .iter()
                .flat_map(|s| s.0.iter().zip(&simplex[0].0).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max);
            if (spread.is_finite() && spread < 1e-12) || size < 1e-9 {
                break;
            }
            let centroid: Vec<f64> = (0..dim)
                .map(|j| simplex[..dim].iter().map(|s| s.0[j]).sum::<f64>() / dim as f64)
                .collect();
            let worst = simplex[dim].clone();
            let point = |c: f64| -> Vec<f64> {
                let mut x: Vec<f64> = (0..dim)
                    .map(|j| centroid[j] + c * (worst.0[j] - centroid[j]))
                    .collect();
                project(&mut x, lo, hi);
                x
            };
            let xr = point(-1.0);
            let er = p.cost(&xr);
            t.evaluations += 1;
            if er.cost < simplex[0].1.cost {
                let xe = point(-2.0);
                let ee = p.cost(&xe);
                t.evaluations += 1;
                simplex[dim] = if ee.cost < er.cost {
                    (xe, ee)
                } else {
                    (xr, er)
                };
            } else if er.cost < simplex[dim - 1].1.cost {
                simplex[dim] = (xr, er);
            } else {
                let xc = if er.cost < worst.1.cost {
                    point(-0.5)
                } else {
                    point(0.5)
                };
                let ec = p.cost(&xc);
                t.evaluations += 1;
                if ec.cost < worst.1.cost.min(er.cost) {
                    simplex[dim] = (xc, ec);
                } else {
                    // Shrink towards the best vertex.
                    let b = simplex[0].0.clone();
                    for s in simplex.iter_mut().skip(1) {
                        for (v, bj) in s.0.iter_mut().zip(&b) {
                            *v = bj + 0.5 * (*v - bj);
                        }
                        s.1 = p.cost(&s.0);
                        t.evaluations += 1;
                    }
                }
            }
            *iteration += 1;
            simplex.sort_by(|a, b| a.1.cost.total_cmp(&b.1.cost));
            if simplex[0].1.cost < best.1.cost {
                best = simplex[0].clone();
            }
            if (*iteration).is_multiple_of(20) {
                t.report(Phase::Local, *iteration, &best);
            }
        }
        if best.1.cost >= before - 1e-10 {
            break;
        }
        step *= 0.5;
    }
    best
}

/// Compass search with a shrinking step: polishes the corner a max-type cost often sits on.
#[allow(clippy::too_many_arguments)]
pub(super) fn compass(
    p: &Problem,
    start: (Vec<f64>, CostEval),
    lo: &[f64],
    hi: &[f64],
    first_step: f64,
    t: &mut Tracker<'_>,
    iteration: &mut usize,
    cancel: &AtomicBool,
) -> (Vec<f64>, CostEval) {
    let dim = start.0.len();
    let mut best = start;
    let mut step = first_step;
    while step > 1e-6 {
        if cancel.load(Ordering::Relaxed) || t.evaluations >= t.local_end {
            break;
        }
        let mut improved = false;
        for j in 0..dim {
            for sign in [1.0, -1.0] {
                let mut x = best.0.clone();
                x[j] += sign * step;
                project(&mut x, lo, hi);
                let e = p.cost(&x);
                t.evaluations += 1;
                if e.cost < best.1.cost {
                    best = (x, e);
                    improved = true;
                }
            }
        }
        // Diagonal moves between pairs: the ridge of a max of two terms runs diagonally.
        if !improved && dim <= 4 {
            for a in 0..dim {
                for b in a + 1..dim {
                    for (sa, sb) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                        let mut x = best.0.clone();
                        x[a] += sa * step;
                        x[b] += sb * step;
                        project(&mut x, lo, hi);
                        let e = p.cost(&x);
                        t.evaluations += 1;
                        if e.cost < best.1.cost {
                            best = (x, e);
                            improved = true;
                        }
                    }
                }
            }
        }
        *iteration += 1;
        if !improved {
            step *= 0.5;
        }
    }
    best
}
