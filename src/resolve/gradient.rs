//! The gradient-based local method: sequential quadratic programming with a trust region on
//! the epigraph form of the cost (the paper's SQP, with exact derivatives). The cost is
//! a1 max|tau| + a2 max kappa over the samples; written as minimise a1 t1 + a2 t2 subject to
//! every sample's |tau_j| <= t1 and kappa <= t2, each step linearises the samples near either
//! maximum (their torques and kappa with exact derivatives from the model's dual numbers,
//! chained through the scheme's deltas, which are linear in the decision variables) and solves
//! for the step within a box (the strokes, and the trust region) the quadratic program of those
//! rows and a quasi-Newton model of the Lagrangian's curvature (damped BFGS on the change of
//! the binding rows' gradients, weighted by their multipliers; `qp.rs`), or where that fails
//! the linear program of the rows alone; the true cost on the same sampling accepts or refuses
//! the step, and the box grows or shrinks by how well the model predicted the decrease. A
//! max-type cost's optimum sits on a kink where several samples tie: the program finds that
//! corner directly, where a derivative-free search walks towards it along the ridge; and where
//! fewer rows bind than there are variables (a curved ridge), the curvature model takes the
//! long steps a linear model cannot (measured: the excitation task's spline:8 runs on the mid
//! sampling took 800-1300 evaluations with linear steps, 90-130 with these).

use super::lp;
use super::objective::{CostEval, Objective, Problem};
use super::qp::{self, Curvature};
use super::scheme::SchemeKind;
use super::spline::{SplineBasis, spline_extrema, unit_responses};
use crate::model::{
    DELTA_DIRECTIONS, Evaluation, SampleGradient, Trace, TrajectoryInput, sample_gradient,
};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The local method applies: a max-type objective (not the energy integral) with variables.
pub(crate) fn supported(p: &Problem) -> bool {
    p.objective != Objective::Energy && p.scheme.n_vars() > 0
}

/// The weights of the two maxima in the cost.
fn scales(p: &Problem) -> (f64, f64) {
    let w = &p.weights;
    match p.objective {
        Objective::Weighted => (w.w_torque / w.torque_norm_nm, w.w_kappa / w.kappa_norm),
        Objective::Torque => (1.0 / w.torque_norm_nm, 0.0),
        Objective::Kappa => (0.0, 1.0 / w.kappa_norm),
        Objective::Energy => (0.0, 0.0),
    }
}

/// Which epigraph variable a row bounds.
#[derive(Clone, Copy, PartialEq)]
enum Bound {
    Torque,
    Kappa,
    /// A stroke limit between the knots (no epigraph variable).
    Stroke,
}

/// The linear model at one point: rows `g.d - t <= r` (r >= 0 at d = 0).
struct Linear {
    rows: Vec<(Vec<f64>, f64, Bound)>,
    /// Each row's function: its sample and joint ([`KAPPA_ROW`] for kappa, [`stroke_row`] of
    /// the chain for a stroke row), so the same function's gradient is found at the next point.
    keys: Vec<(usize, usize)>,
}

/// The joint index of a kappa row's key.
const KAPPA_ROW: usize = usize::MAX;

/// The joint index of the key of a stroke row of the `ci`-th unlocked chain (below
/// [`KAPPA_ROW`], above every joint).
fn stroke_row(ci: usize) -> usize {
    KAPPA_ROW - 1 - ci
}

/// A sample is linearised where its value is a local maximum over the samples within this
/// fraction of the range below the maximum (its neighbours too: the peak moves between samples).
const NEAR_MAX: f64 = 0.3;
/// Stroke rows where a spline's delta has an extremum within this of a stroke end (m).
const NEAR_STROKE_M: f64 = 0.03;

/// Local maxima of `v` (indices) within `NEAR_MAX` of its range below the maximum, with their
/// neighbours.
fn peaks(v: &[f64], out: &mut Vec<usize>) {
    let n = v.len();
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    for k in local_maxima(v, hi - NEAR_MAX * (hi - lo)) {
        out.extend(k.saturating_sub(1)..(k + 2).min(n));
    }
}

/// The samples where `v` is at least `floor` and no lower than its neighbours.
fn local_maxima(v: &[f64], floor: f64) -> impl Iterator<Item = usize> + '_ {
    let n = v.len();
    (0..n).filter(move |&k| {
        let left = if k > 0 { v[k - 1] } else { f64::NEG_INFINITY };
        let right = if k + 1 < n {
            v[k + 1]
        } else {
            f64::NEG_INFINITY
        };
        v[k] >= floor && v[k] >= left && v[k] >= right
    })
}

/// The derivative of each chain's delta, rate and acceleration at `t_s` with respect to the
/// value at each of the scheme's points (the same for every chain: x is points major).
fn basis(p: &Problem, t_s: f64, unit: &mut [f64]) -> Vec<[f64; 3]> {
    let m = p.scheme.unlocked.len();
    let points = p.scheme.n_vars() / m;
    let c0 = p.scheme.unlocked.chains().next().unwrap_or(1) - 1;
    unit.fill(0.0);
    (0..points)
        .map(|q| {
            unit[q * m] = 1.0;
            let d = p.scheme.deltas(unit, t_s);
            unit[q * m] = 0.0;
            [d.delta_m[c0], d.delta_dot[c0], d.delta_ddot[c0]]
        })
        .collect()
}

/// The scheme's [`basis`] at each sample, worked out once per local run: it depends on the
/// sample's time alone, not on x (a spline's value is linear in its knots).
#[derive(Default)]
struct Bases(Vec<Option<Vec<[f64; 3]>>>);

impl Bases {
    fn at(
        &mut self,
        p: &Problem,
        spline: Option<&SplineBasis>,
        k: usize,
        unit: &mut [f64],
    ) -> Vec<[f64; 3]> {
        if let Some(b) = spline {
            return b.at(k).weights().to_vec();
        }
        let n = p.samples.t_s.len();
        if self.0.len() != n {
            self.0 = vec![None; n];
        }
        self.0[k]
            .get_or_insert_with(|| basis(p, p.samples.t_s[k], unit))
            .clone()
    }
}

/// Linearise the cost of `p` at x, whose evaluation is `ev` and samples `trace` (a trace of
/// the figures), on both cores where `both_cores`; None where x is singular. `known`: the
/// dual-number samples of x worked out before (each sample's added to it).
#[allow(clippy::too_many_arguments)]
fn linearise(
    p: &Problem,
    x: &[f64],
    ev: &Evaluation,
    trace: &Trace,
    bases: &mut Bases,
    both_cores: bool,
    also: &[(usize, usize)],
    known: &mut Vec<(usize, SampleGradient)>,
) -> Option<Linear> {
    let (a1, a2) = scales(p);
    let scheme = &p.scheme;
    let t_s = &p.samples.t_s;
    let input = TrajectoryInput {
        count_prismatic: scheme.moves_prismatic(),
    };
    let m = &p.manipulator;
    // A spline's knot weights at each sample, looked up once.
    let spline = p.spline_basis();
    let deltas = |k: usize| match spline {
        Some(b) => scheme.spline_deltas(x, b.at(k)),
        None => scheme.deltas(x, t_s[k]),
    };
    if ev.singular || !ev.max_torque_nm.is_finite() || !ev.max_kappa.is_finite() {
        return None;
    }
    let n = scheme.n_vars();
    let chains: Vec<usize> = scheme.unlocked.chains().map(|c| c - 1).collect();
    let mm = chains.len();
    let counted: Vec<usize> = (0..trace.n_theta)
        .filter(|&j| j < 3 || input.count_prismatic)
        .collect();
    // The samples near each maximum.
    let mut torque_at: Vec<(usize, usize)> = Vec::new();
    let mut buf = Vec::new();
    if a1 > 0.0 {
        let mut all = Vec::new();
        for &j in &counted {
            all.extend(trace.tau_nm.iter().map(|t| t[j].abs()));
        }
        // One range for every joint: the maximum is over all of them.
        let hi = all.iter().copied().fold(0.0, f64::max);
        for &j in &counted {
            let v: Vec<f64> = trace.tau_nm.iter().map(|t| t[j].abs()).collect();
            buf.clear();
            peaks(&v, &mut buf);
            torque_at.extend(
                buf.iter()
                    .filter(|&&k| v[k] >= (1.0 - NEAR_MAX) * hi)
                    .map(|&k| (k, j)),
            );
        }
        // Each function once (two peaks share their neighbours): a repeated row would make the
        // quadratic program's working set singular.
        let mut seen = std::collections::HashSet::new();
        torque_at.retain(|kj| seen.insert(*kj));
    }
    let mut kappa_at = Vec::new();
    if a2 > 0.0 {
        peaks(&trace.kappa, &mut kappa_at);
    }
    // The rows asked for besides (the last point's binding ones, for the curvature).
    for &(k, j) in also {
        if k >= t_s.len() {
            continue;
        }
        if j == KAPPA_ROW {
            if a2 > 0.0 && !kappa_at.contains(&k) {
                kappa_at.push(k);
            }
        } else if a1 > 0.0 && counted.contains(&j) && !torque_at.contains(&(k, j)) {
            torque_at.push((k, j));
        }
    }
    let mut samples: Vec<usize> = torque_at
        .iter()
        .map(|&(k, _)| k)
        .chain(kappa_at.iter().copied())
        .collect();
    samples.sort_unstable();
    samples.dedup();
    let mut unit = vec![0.0; n];
    let mut rows = Vec::new();
    let mut keys = Vec::new();
    // d(quantity)/dx from its derivatives along the nine delta directions.
    let chain_rule = |dq: &[f64; DELTA_DIRECTIONS], b: &[[f64; 3]]| -> Vec<f64> {
        let mut g = vec![0.0; n];
        for (q, bq) in b.iter().enumerate() {
            for (ci, &c) in chains.iter().enumerate() {
                g[q * mm + ci] = dq[c] * bq[0] + dq[3 + c] * bq[1] + dq[6 + c] * bq[2];
            }
        }
        g
    };
    // The dual-number samples, on both cores where asked (about one evaluation's work); those
    // of x already worked out are taken from `known`.
    let gradient_at = |k: usize| sample_gradient(m, &p.samples.points[k], &deltas(k)).ok();
    let missing: Vec<usize> = samples
        .iter()
        .copied()
        .filter(|&k| known.iter().all(|(kk, _)| *kk != k))
        .collect();
    let gradients: Vec<Option<SampleGradient>> = if both_cores {
        missing.par_iter().map(|&k| gradient_at(k)).collect()
    } else {
        missing.iter().map(|&k| gradient_at(k)).collect()
    };
    for (&k, sg) in missing.iter().zip(gradients) {
        known.push((k, sg?));
    }
    for &k in &samples {
        let sg = known.iter().find(|(kk, _)| *kk == k)?.1;
        let b = bases.at(p, spline, k, &mut unit);
        for &(_, j) in torque_at.iter().filter(|&&(kk, _)| kk == k) {
            let tau = trace.tau_nm[k][j];
            let s = if tau < 0.0 { -1.0 } else { 1.0 };
            let g: Vec<f64> = chain_rule(&sg.dtau_nm[j], &b)
                .iter()
                .map(|v| s * a1 * v)
                .collect();
            rows.push((g, a1 * (ev.max_torque_nm - tau.abs()), Bound::Torque));
            keys.push((k, j));
        }
        if kappa_at.contains(&k) {
            let g: Vec<f64> = chain_rule(&sg.dkappa, &b).iter().map(|v| a2 * v).collect();
            rows.push((g, a2 * (ev.max_kappa - trace.kappa[k]), Bound::Kappa));
            keys.push((k, KAPPA_ROW));
        }
    }
    // A spline can pass beyond the stroke between its knots (the knots themselves are bounded
    // as variables): its extrema there near a stroke end bound the step. The gradient of an
    // extremum's value is the knots' weights at its place (the slope there is zero).
    if matches!(scheme.kind, SchemeKind::OngoingSpline { .. }) {
        let [lo, hi] = scheme.stroke_m;
        let points = n / mm.max(1);
        let mut at = Vec::new();
        for ci in 0..mm {
            let y: Vec<f64> = (0..points).map(|q| x[q * mm + ci]).collect();
            at.clear();
            spline_extrema(&y, &mut at);
            for (e, &(s, v)) in at.iter().enumerate() {
                let top = hi - v <= v - lo;
                let r = if top { hi - v } else { v - lo };
                if r >= NEAR_STROKE_M {
                    continue;
                }
                let w = unit_responses(points, s);
                let sign = if top { 1.0 } else { -1.0 };
                let mut g = vec![0.0; n];
                for q in 0..points {
                    g[q * mm + ci] = sign * w[q][0];
                }
                rows.push((g, r.max(0.0), Bound::Stroke));
                keys.push((e, stroke_row(ci)));
            }
        }
    }
    Some(Linear { rows, keys })
}

/// Missed peaks taken per function from a refused step.
const MISSED_PEAKS: usize = 4;

/// The rows a refused step found missing from `model`, where the step's maximum is at one: for
/// each joint and kappa, the highest few of its peaks on the step's samples `trial` above the
/// cost at x (`ev`), with their neighbours. Such a function rose past the maximum unseen (a
/// prismatic force between its peaks rises steeply with a knot).
fn unmodelled(p: &Problem, model: &Linear, ev: &Evaluation, trial: &Trace) -> Vec<(usize, usize)> {
    let (a1, a2) = scales(p);
    let count_prismatic = p.scheme.moves_prismatic();
    let n = trial.tau_nm.len();
    let keys: std::collections::HashSet<(usize, usize)> = model.keys.iter().copied().collect();
    let modelled = |key: &(usize, usize)| keys.contains(key);
    let mut out = Vec::new();
    // The unmodelled local maxima of `value` above `floor` (the highest MISSED_PEAKS of them),
    // with their neighbours, per function.
    let mut worst = |value: &dyn Fn(usize) -> f64, j: usize, floor: f64| {
        let v: Vec<f64> = (0..n)
            .map(|k| {
                if modelled(&(k, j)) {
                    f64::NEG_INFINITY
                } else {
                    value(k)
                }
            })
            .collect();
        let mut found: Vec<(usize, f64)> = local_maxima(&v, floor)
            .filter(|&k| v[k] > floor)
            .map(|k| (k, v[k]))
            .collect();
        found.sort_by(|a, b| b.1.total_cmp(&a.1));
        for &(k, _) in found.iter().take(MISSED_PEAKS) {
            for q in k.saturating_sub(1)..(k + 2).min(n) {
                if !modelled(&(q, j)) && !out.contains(&(q, j)) {
                    out.push((q, j));
                }
            }
        }
    };
    // Only where the step's maximum is at an unmodelled row: a modelled one rose by the
    // model's error, which the trust region answers.
    let joints: Vec<usize> = (0..trial.n_theta)
        .filter(|&j| j < 3 || count_prismatic)
        .collect();
    let top = (0..n)
        .flat_map(|k| joints.iter().map(move |&j| (k, j)))
        .max_by(|a, b| {
            let v = |(k, j): (usize, usize)| trial.tau_nm[k][j].abs();
            v(*a).total_cmp(&v(*b))
        });
    if a1 > 0.0
        && let Some(top) = top
        && !modelled(&top)
    {
        for &j in &joints {
            worst(&|k| trial.tau_nm[k][j].abs(), j, ev.max_torque_nm);
        }
    }
    let top = (0..n).max_by(|a, b| trial.kappa[*a].total_cmp(&trial.kappa[*b]));
    if a2 > 0.0
        && let Some(top) = top
        && !modelled(&(top, KAPPA_ROW))
    {
        worst(&|k| trial.kappa[k], KAPPA_ROW, ev.max_kappa);
    }
    out
}

/// The step of the linear model within [l, u] (l <= 0 <= u) and its predicted decrease.
fn step(lin: &Linear, l: &[f64], u: &[f64]) -> Option<(Vec<f64>, f64)> {
    let n = l.len();
    let has = |b: Bound| lin.rows.iter().any(|r| r.1.is_finite() && r.2 == b);
    let (has_t, has_k) = (has(Bound::Torque), has(Bound::Kappa));
    // Columns: d+ (n), d- (n), then t+ and t- of each epigraph variable present.
    let t_col = 2 * n;
    let k_col = t_col + if has_t { 2 } else { 0 };
    let width = k_col + if has_k { 2 } else { 0 };
    let mut a = Vec::with_capacity(lin.rows.len());
    let mut b = Vec::with_capacity(a.capacity());
    for (g, r, bound) in &lin.rows {
        let mut row = vec![0.0; width];
        for j in 0..n {
            row[j] = g[j];
            row[n + j] = -g[j];
        }
        match bound {
            Bound::Torque => {
                row[t_col] = -1.0;
                row[t_col + 1] = 1.0;
            }
            Bound::Kappa => {
                row[k_col] = -1.0;
                row[k_col + 1] = 1.0;
            }
            Bound::Stroke => {}
        }
        a.push(row);
        b.push(*r);
    }
    // The box as the variables' bounds: d+ up to u, d- up to -l, the epigraph's free.
    let mut upper = vec![f64::INFINITY; width];
    for j in 0..n {
        upper[j] = u[j];
        upper[n + j] = -l[j];
    }
    let mut c = vec![0.0; width];
    if has_t {
        c[t_col] = -1.0;
        c[t_col + 1] = 1.0;
    }
    if has_k {
        c[k_col] = -1.0;
        c[k_col + 1] = 1.0;
    }
    let z = lp::maximise_bounded(&c, &a, &b, &upper, 50 * (a.len() + width))?;
    let d: Vec<f64> = (0..n)
        .map(|j| (z[j] - z[n + j]).clamp(l[j], u[j]))
        .collect();
    // c.z = -(t1 + t2): the decrease the linear model predicts.
    let pred = c.iter().zip(&z).map(|(c, z)| c * z).sum::<f64>();
    Some((d, pred))
}

/// The step of the quadratic model within [l, u]: the linear model's rows with the
/// `curvature` of the Lagrangian, its predicted decrease and each row's multiplier; None where
/// the program fails (the linear step stands in). `warm`: the last program's bounds, then this
/// one's.
fn quadratic_step(
    lin: &Linear,
    curvature: &Curvature,
    l: &[f64],
    u: &[f64],
    warm: &mut Vec<i8>,
) -> Option<(Vec<f64>, f64, Vec<f64>)> {
    let has = |b: Bound| lin.rows.iter().any(|r| r.2 == b);
    let kappa_group = usize::from(has(Bound::Torque));
    let groups = kappa_group + usize::from(has(Bound::Kappa));
    let rows: Vec<qp::Row> = lin
        .rows
        .iter()
        .map(|(g, r, bound)| qp::Row {
            g,
            group: match bound {
                Bound::Torque => Some(0),
                Bound::Kappa => Some(kappa_group),
                Bound::Stroke => None,
            },
            r: *r,
        })
        .collect();
    let n = l.len();
    let c = curvature;
    let sol = qp::minimise(
        &c.model,
        &c.inv,
        groups,
        &rows,
        l,
        u,
        4 * (rows.len() + n),
        warm,
    )?;
    let d: Vec<f64> = (0..n).map(|j| sol.d[j].clamp(l[j], u[j])).collect();
    *warm = sol.bounds;
    Some((d, -sol.objective, sol.lambda))
}

/// The variables a step leaves alone: the knots of a spline's chain that stands flat at a
/// stroke end. Any step that bends such a chain passes the stroke between its knots (a natural
/// spline rings, so even moving one knot inwards lifts its neighbours' segments past the end),
/// and every such step would be refused; the chain stays where it stands in this run.
fn frozen(p: &Problem, x: &[f64]) -> Vec<bool> {
    let n = x.len();
    let m = p.scheme.unlocked.len().max(1);
    if !matches!(p.scheme.kind, SchemeKind::OngoingSpline { .. }) {
        return vec![false; n];
    }
    let [lo, hi] = p.scheme.stroke_m;
    let flat: Vec<bool> = (0..m)
        .map(|c| {
            let at = |e: f64| x.iter().skip(c).step_by(m).all(|v| (v - e).abs() < 1e-12);
            at(lo) || at(hi)
        })
        .collect();
    (0..n).map(|j| flat[j % m]).collect()
}

/// The step's box at x: the strokes, the trust region of `radius_m`, frozen chains fixed.
fn step_box(p: &Problem, x: &[f64], lo: &[f64], hi: &[f64], radius_m: f64) -> (Vec<f64>, Vec<f64>) {
    let fixed = frozen(p, x);
    let l = (0..x.len())
        .map(|j| {
            if fixed[j] {
                0.0
            } else {
                (lo[j] - x[j]).max(-radius_m).min(0.0)
            }
        })
        .collect();
    let u = (0..x.len())
        .map(|j| {
            if fixed[j] {
                0.0
            } else {
                (hi[j] - x[j]).min(radius_m).max(0.0)
            }
        })
        .collect();
    (l, u)
}

/// A local run on both cores splits its evaluations from this many samples (the mid and fine
/// samplings: a split of the mid sampling's 101 still gains where a core is idle).
const BOTH_CORES_FROM: usize = 64;

/// A local run's window of iterations for its stall test (see [`refine`]).
const STALL_ITERATIONS: usize = 50;

/// A point and its score.
pub(crate) type Best = (Vec<f64>, CostEval);

/// What one local run found and spent.
pub(crate) struct Refined {
    pub x: Vec<f64>,
    pub eval: CostEval,
    pub evaluations: usize,
    /// The curvature model at the end: the next refinement of the same point starts from it.
    pub curvature: Option<Curvature>,
}

/// Sequential quadratic programming from `start` on `p` within the box [lo, hi], the trust region
/// first `first_step_m` wide (max norm), until it is below `min_step_m`, the last
/// [`STALL_ITERATIONS`] iterations gained at most `stall` of the cost (0: none), or `budget`
/// evaluations are spent (a step's trial evaluation counts one, the dual-number samples of a
/// linearisation one). Its evaluations split over both cores where `both_cores` and the
/// sampling is long enough. `on_iteration` sees the best point after every step.
#[allow(clippy::too_many_arguments)]
pub(crate) fn refine(
    p: &Problem,
    start: (Vec<f64>, CostEval),
    mut curvature: Option<Curvature>,
    lo: &[f64],
    hi: &[f64],
    [first_step_m, min_step_m, stall]: [f64; 3],
    budget: usize,
    both_cores: bool,
    cancel: &AtomicBool,
    on_iteration: &mut dyn FnMut(&Best, usize),
) -> Refined {
    // The samples of x, and of the step tried (the cost of an accepted step comes with the
    // figures its linearisation needs).
    let mut trace = Trace::figures();
    let mut trial = Trace::figures();
    // The second half's samples, on both cores.
    let mut half = Trace::figures();
    let both_cores = both_cores && p.samples.t_s.len() >= BOTH_CORES_FROM;
    let traced_cost = |x: &[f64], trace: &mut Trace, half: &mut Trace| {
        if both_cores {
            p.cost_on_both_cores(x, Some([trace, half]))
        } else {
            p.cost_traced(x, Some(trace))
        }
    };
    // `trace` holds x's samples.
    let mut traced = false;
    let (mut x, mut e) = start;
    let mut evaluations = 0;
    let mut radius = first_step_m;
    let mut lin: Option<Linear> = None;
    let mut bases = Bases::default();
    // The last accepted quadratic step: its binding rows (key, multiplier, sign of the torque),
    // their weighted gradient at the point it left, and the step.
    type Pending = (Vec<((usize, usize), f64, bool)>, Vec<f64>, Vec<f64>);
    let mut pending: Option<Pending> = None;
    // The last program's bounds, its successor's start.
    let mut warm_bounds: Vec<i8> = Vec::new();
    // Rows a refused step found above the cost outside the model, linearised from then on.
    let mut found: Vec<(usize, usize)> = Vec::new();
    // The dual-number samples of x worked out so far (x linearised again with the rows found).
    let mut known: Vec<(usize, SampleGradient)> = Vec::new();
    // The cost at each of the last STALL_ITERATIONS iterations.
    let mut recent = std::collections::VecDeque::with_capacity(STALL_ITERATIONS + 1);
    while radius > min_step_m && evaluations < budget && e.feasible() {
        if cancel.load(Ordering::Relaxed) {
            break;
        }
        if lin.is_none() {
            // The start's samples are traced once; every accepted step brings its own.
            let ev = if traced {
                e.evaluation
            } else {
                traced = true;
                evaluations += 1;
                traced_cost(&x, &mut trace, &mut half).evaluation
            };
            // The dual-number samples: about one evaluation's work.
            evaluations += 1;
            let also: Vec<(usize, usize)> = pending
                .as_ref()
                .into_iter()
                .flat_map(|p| p.0.iter().map(|k| k.0))
                .chain(found.iter().copied())
                .collect();
            lin = ev.and_then(|ev| {
                linearise(
                    p, &x, &ev, &trace, &mut bases, both_cores, &also, &mut known,
                )
            });
            // The curvature along the step just taken: the change of the Lagrangian's gradient.
            if let (Some(model), Some((keyed, old, s))) = (&lin, pending.take())
                && let Some(c) = curvature.as_mut()
            {
                let mut y: Vec<f64> = old.iter().map(|v| -v).collect();
                let mut whole = true;
                for &(key, lambda, positive) in &keyed {
                    let found = model
                        .keys
                        .iter()
                        .zip(&model.rows)
                        .find(|(k, r)| **k == key && r.2 != Bound::Stroke);
                    let same_sign =
                        key.1 == KAPPA_ROW || (trace.tau_nm[key.0][key.1] >= 0.0) == positive;
                    match found {
                        Some((_, r)) if same_sign => {
                            for (yj, gj) in y.iter_mut().zip(&r.0) {
                                *yj += lambda * gj;
                            }
                        }
                        _ => whole = false,
                    }
                }
                if whole {
                    c.update(&s, &y);
                }
            }
        }
        let Some(model) = &lin else { break };
        let (l, u) = step_box(p, &x, lo, hi, radius);
        if curvature.is_none() {
            let g_max = model
                .rows
                .iter()
                .flat_map(|r| r.0.iter())
                .fold(0.0_f64, |a, v| a.max(v.abs()));
            curvature = Some(Curvature::new(x.len(), 1e-3 * g_max.max(1e-9) / radius));
        }
        let quadratic = curvature
            .as_ref()
            .and_then(|c| quadratic_step(model, c, &l, &u, &mut warm_bounds));
        let (d, pred, multipliers) = match quadratic {
            Some((d, pred, m)) => (d, pred, Some(m)),
            None => match step(model, &l, &u) {
                Some((d, pred)) => (d, pred, None),
                None => break,
            },
        };
        // No decrease left in the linear model: a stationary point of the max, to rounding.
        if pred <= 1e-10 * e.cost.abs().max(1e-9) {
            break;
        }
        let xn: Vec<f64> = (0..x.len())
            .map(|j| (x[j] + d[j]).clamp(lo[j], hi[j]))
            .collect();
        let en = traced_cost(&xn, &mut trial, &mut half);
        evaluations += 1;
        let actual = e.cost - en.cost;
        let ratio = if en.feasible() { actual / pred } else { -1.0 };
        let length = d.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        if ratio > 1e-2 {
            pending = multipliers.map(|m| {
                let mut keyed = Vec::new();
                let mut old = vec![0.0; x.len()];
                for ((row, key), lambda) in model.rows.iter().zip(&model.keys).zip(m) {
                    if lambda > 0.0 && row.2 != Bound::Stroke {
                        let positive = key.1 == KAPPA_ROW || trace.tau_nm[key.0][key.1] >= 0.0;
                        keyed.push((*key, lambda, positive));
                        for (o, g) in old.iter_mut().zip(&row.0) {
                            *o += lambda * g;
                        }
                    }
                }
                let s: Vec<f64> = xn.iter().zip(&x).map(|(a, b)| a - b).collect();
                (keyed, old, s)
            });
            x = xn;
            e = en;
            std::mem::swap(&mut trace, &mut trial);
            lin = None;
            known.clear();
            if ratio > 0.75 && length >= 0.99 * radius {
                radius = (2.0 * radius).min(0.2);
            } else if ratio < 0.25 {
                radius = 0.5 * length.min(radius);
            }
        } else {
            let missed = e
                .evaluation
                .as_ref()
                .filter(|_| en.feasible())
                .map(|ev| unmodelled(p, model, ev, &trial))
                .unwrap_or_default();
            if missed.is_empty() {
                radius = 0.5 * length.min(radius);
            } else {
                // The model missed a row the step lifted above the cost: the same box again,
                // the model with it.
                found.extend(missed);
                lin = None;
            }
        }
        on_iteration(&(x.clone(), e), evaluations);
        // A trust region that swings between accepted and refused steps without the cost
        // moving (a ridge the linear model cannot follow) ends here, not at its floor.
        recent.push_back(e.cost);
        if recent.len() > STALL_ITERATIONS {
            let old = recent.pop_front().unwrap_or(e.cost);
            if old - e.cost <= stall * e.cost.abs() {
                break;
            }
        }
    }
    Refined {
        x,
        eval: e,
        evaluations,
        curvature,
    }
}

#[cfg(test)]
mod tests;
