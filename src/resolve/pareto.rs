//! The Pareto sweep: the weighted cost optimised for weight pairs from all kappa (w1 = 0,
//! w2 = 1) to all torque (w1 = 1, w2 = 0); each optimum's max |tau| and max kappa is one point,
//! and the points no other point beats in both are the front. The `pareto` command line and
//! the console's `pareto` command both run it.

use super::nested::optimise;
use super::objective::{Objective, Problem};
use super::optimise::OptimiseOptions;
use std::sync::atomic::AtomicBool;

/// One optimum of the sweep. Infeasible optima have infinite max torque and kappa.
#[derive(Debug, Clone, PartialEq)]
pub struct ParetoPoint {
    pub w_torque: f64,
    pub w_kappa: f64,
    pub max_torque_nm: f64,
    pub max_kappa: f64,
    /// The decision variables of the optimum (m).
    pub x: Vec<f64>,
}

impl ParetoPoint {
    pub fn feasible(&self) -> bool {
        self.max_torque_nm.is_finite() && self.max_kappa.is_finite()
    }
}

/// The torque weight of point `k` of `n` (w1 = k / (n - 1); w2 = 1 - w1).
pub fn weight_of(k: usize, n: usize) -> f64 {
    if n < 2 {
        return 0.5;
    }
    k as f64 / (n - 1) as f64
}

/// The whole sweep: `n` weight pairs in weight order (w1 = 0 first), each warm-started from
/// its neighbour's optimum; `on_point` sees every optimum as it is found. Returns every
/// optimum in weight order ([`front`] keeps the non-dominated ones); None when cancelled.
pub fn sweep(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    n: usize,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    on_point: &mut dyn FnMut(&ParetoPoint),
) -> Option<Vec<ParetoPoint>> {
    let mut points: Vec<ParetoPoint> = Vec::with_capacity(n);
    for k in 0..n {
        let warm = points
            .last()
            .filter(|p| p.feasible())
            .map(|p| p.x.as_slice());
        let p = sweep_point(coarse, mid, fine, weight_of(k, n), warm, opts, cancel)?;
        on_point(&p);
        points.push(p);
    }
    Some(points)
}

/// The optima no other optimum beats in both max torque and max kappa, in weight order; of
/// equal optima the first.
pub fn front(points: &[ParetoPoint]) -> Vec<ParetoPoint> {
    let mut out: Vec<ParetoPoint> = Vec::new();
    for (p, on) in points.iter().zip(on_front(points)) {
        let repeated = out
            .iter()
            .any(|q| q.max_torque_nm == p.max_torque_nm && q.max_kappa == p.max_kappa);
        if on && !repeated {
            out.push(p.clone());
        }
    }
    out
}

/// Optimise the weighted cost at torque weight `w_torque` (kappa weight `1 - w_torque`), the
/// norms of `fine`'s weights kept, from `warm` (a neighbour's optimum) besides its own search.
/// None when cancelled.
pub fn sweep_point(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    w_torque: f64,
    warm: Option<&[f64]>,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
) -> Option<ParetoPoint> {
    let mut opts = opts.clone();
    if let Some(x) = warm {
        opts.warm_starts.push(x.to_vec());
    }
    let weighted = |p: &Problem| {
        let mut p = p.clone();
        p.objective = Objective::Weighted;
        p.weights.w_torque = w_torque;
        p.weights.w_kappa = 1.0 - w_torque;
        p
    };
    let (c, m, f) = (weighted(coarse), weighted(mid), weighted(fine));
    let r = optimise(&c, &m, &f, &opts, cancel, &mut |_| {});
    if r.cancelled {
        return None;
    }
    let (max_torque_nm, max_kappa) = match (&r.eval.evaluation, r.eval.feasible()) {
        (Some(ev), true) => (ev.max_torque_nm, ev.max_kappa),
        _ => (f64::INFINITY, f64::INFINITY),
    };
    Some(ParetoPoint {
        w_torque,
        w_kappa: 1.0 - w_torque,
        max_torque_nm,
        max_kappa,
        x: r.x,
    })
}

/// Which points are on the front: feasible and not dominated (another point at most as large
/// in both, smaller in one).
pub fn on_front(points: &[ParetoPoint]) -> Vec<bool> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.feasible()
                && !points.iter().enumerate().any(|(j, q)| {
                    j != i
                        && q.max_torque_nm <= p.max_torque_nm
                        && q.max_kappa <= p.max_kappa
                        && (q.max_torque_nm < p.max_torque_nm || q.max_kappa < p.max_kappa)
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t: f64, k: f64) -> ParetoPoint {
        ParetoPoint {
            w_torque: 0.5,
            w_kappa: 0.5,
            max_torque_nm: t,
            max_kappa: k,
            x: vec![],
        }
    }

    #[test]
    fn the_front_keeps_the_undominated_feasible_points() {
        let pts = [
            pt(0.2, 1.5),
            pt(0.18, 1.6),
            pt(0.2, 1.7), // dominated by the first
            pt(0.2, 1.5), // equal to the first: neither beats the other
            pt(f64::INFINITY, f64::INFINITY),
        ];
        assert_eq!(on_front(&pts), vec![true, true, false, true, false]);
        // The front itself: in order, the equal point once.
        let f = front(&pts);
        assert_eq!(f.len(), 2);
        assert_eq!((f[0].max_torque_nm, f[1].max_torque_nm), (0.2, 0.18));
        assert_eq!(weight_of(0, 11), 0.0);
        assert_eq!(weight_of(10, 11), 1.0);
        assert!((weight_of(3, 11) - 0.3).abs() < 1e-12);
    }
}
