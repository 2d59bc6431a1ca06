//! The optimiser: differential evolution over the whole box (seeded, deterministic, population
//! scored in parallel; skipped for a spline with warm starts), then a local refinement: by
//! default the gradient method on the epigraph form (`gradient`), or the derivative-free
//! Nelder-Mead restarts and compass search of `direct`, all within the bounds. Every result is
//! re-evaluated at the fine sampling.

use super::gradient;
use super::objective::{CostEval, Problem};
use super::qp::Curvature;
use super::scheme::SchemeKind;
use direct::{compass, nelder_mead};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The derivative-free local methods (Nelder-Mead, compass search).
mod direct;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Global,
    Local,
    Done,
    Cancelled,
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Phase::Global => "global",
            Phase::Local => "local",
            Phase::Done => "done",
            Phase::Cancelled => "cancelled",
        })
    }
}

/// A progress event, reported after every generation or local iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub phase: Phase,
    pub iteration: usize,
    pub evaluations: usize,
    pub best_cost: f64,
    pub torque_term: f64,
    pub kappa_term: f64,
    pub best_x: Vec<f64>,
    pub elapsed_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OptimiseOptions {
    pub seed: u64,
    /// Population size; default 15 per variable within [20, 90].
    pub population: Option<usize>,
    pub max_generations: usize,
    /// Stop the global phase after this many generations without improvement (5: the gradient
    /// phase from the population's best distinct members finishes the search; measured over
    /// seeds 1..10, the range of the ongoing scheme's optima on every shipped task is the same
    /// as after 10 or narrower, on half the evaluations, and `bench optimiser` spreads 0.000 %
    /// on every row).
    pub stall_generations: usize,
    /// An improvement of the global phase's best is one of more than this fraction of it. The
    /// local phase finishes the last digits: 1e-4 over 10 generations (was 1e-6 over 25) gave
    /// every Table 5 row's optimum over seeds 1..10 with 0.000 % spread on a fifth of the
    /// evaluations (3PRRR ongoing 21742 -> 4340).
    pub stall_tolerance: f64,
    /// Run the population on the rayon pool (both cores).
    pub parallel: bool,
    /// Points to start from besides the random population (the optima of contained schemes,
    /// lifted): the result is never worse than the best of them on the fine sampling.
    pub warm_starts: Vec<Vec<f64>>,
    /// At most this many evaluations in the local phase (Nelder-Mead and the compass polish);
    /// unbounded by default.
    pub local_budget: usize,
    /// The local phase's method.
    pub local: LocalMethod,
    /// The gradient method starts from this many points at most: the warm starts, then the
    /// best distinct members of the final and the random first population in turn (8, was 4:
    /// the excitation task's ongoing scheme has three optima, 1.6030, 1.6075 and 1.6151; over
    /// seeds 1..10 the final population's members alone found the lowest in 3, in turn with the
    /// first one's in 7, and its spline:8 reached 1.3167 in 8 where it did in 6).
    pub local_starts: usize,
    /// Points scored on the fine sampling besides the warm starts, so the answer is never
    /// worse than they are, but no starts of the local phase.
    pub offered: Vec<Vec<f64>>,
}

/// How the local phase refines the global phase's best points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalMethod {
    /// Nelder-Mead restarts on the mid sampling, then a compass polish on the fine one: no
    /// derivatives.
    Direct,
    /// Sequential quadratic programming with a trust region on the epigraph form, with exact
    /// derivatives, on the fine sampling (`gradient.rs`); the energy objective, not a max,
    /// falls back to `Direct`.
    Gradient,
}

impl Default for OptimiseOptions {
    fn default() -> Self {
        OptimiseOptions {
            seed: 1,
            population: None,
            max_generations: 300,
            stall_generations: 5,
            stall_tolerance: 1e-4,
            parallel: true,
            warm_starts: Vec::new(),
            local_budget: usize::MAX,
            local: LocalMethod::Gradient,
            local_starts: 8,
            offered: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct OptimiseResult {
    pub x: Vec<f64>,
    /// The score at the fine sampling.
    pub eval: CostEval,
    pub evaluations: usize,
    pub wall_s: f64,
    pub cancelled: bool,
    /// (evaluations, best cost) after each iteration: the convergence curve.
    pub history: Vec<(usize, f64)>,
}

/// splitmix64: small, seedable, deterministic.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Counts, reports, and keeps the best point seen scored on the fine sampling: the phases
/// search on coarser samplings, whose costs are not the fine one, so each phase's best is
/// offered here and the answer (and every reported cost) is the lowest fine score so far,
/// which never rises.
struct Tracker<'a> {
    start: Instant,
    evaluations: usize,
    history: Vec<(usize, f64)>,
    progress: &'a mut dyn FnMut(&Progress),
    fine: &'a Problem,
    best: Option<(Vec<f64>, CostEval)>,
    /// The last point offered, so an unchanged best is not scored again.
    last_offered: Vec<f64>,
    /// The evaluation count at which the local phase stops.
    local_end: usize,
}

impl Tracker<'_> {
    /// `x`, scored on the fine sampling, becomes the best if it is lower.
    fn offer(&mut self, x: &[f64]) {
        if self.best.is_some() && x == self.last_offered.as_slice() {
            return;
        }
        self.last_offered = x.to_vec();
        let e = self.fine.cost(x);
        self.evaluations += 1;
        self.offer_scored(x, e);
    }

    /// As [`offer`](Self::offer), for a point already scored on the fine sampling.
    fn offer_scored(&mut self, x: &[f64], e: CostEval) {
        self.last_offered = x.to_vec();
        if self.best.as_ref().is_none_or(|b| e.cost < b.1.cost) {
            self.best = Some((x.to_vec(), e));
        }
    }

    fn report(&mut self, phase: Phase, iteration: usize, phase_best: &(Vec<f64>, CostEval)) {
        self.offer(&phase_best.0);
        let Some(best) = self.best.clone() else {
            return;
        };
        self.history.push((self.evaluations, best.1.cost));
        (self.progress)(&Progress {
            phase,
            iteration,
            evaluations: self.evaluations,
            best_cost: best.1.cost,
            torque_term: best.1.torque_term,
            kappa_term: best.1.kappa_term,
            best_x: best.0,
            elapsed_s: self.start.elapsed().as_secs_f64(),
        });
    }
}

fn score_all(problem: &Problem, xs: &[Vec<f64>], parallel: bool) -> Vec<CostEval> {
    if parallel {
        xs.par_iter().map(|x| problem.cost(x)).collect()
    } else {
        xs.iter().map(|x| problem.cost(x)).collect()
    }
}

/// Minimise `fine`'s objective for its own scheme alone (see [`super::optimise`] for the
/// nested search): the global phase scores on `coarse` (same problem, fewer samples),
/// Nelder-Mead runs on `mid`, the final polish and the answer on `fine`. `cancel` is polled
/// every iteration (well under 100 ms).
pub fn search(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> OptimiseResult {
    let mut t = Tracker {
        start: Instant::now(),
        evaluations: 0,
        history: Vec::new(),
        progress,
        fine,
        best: None,
        last_offered: Vec::new(),
        local_end: usize::MAX,
    };
    let bounds = fine.bounds();
    let dim = bounds.len();
    if dim == 0 {
        let eval = fine.cost(&[]);
        t.evaluations = 1;
        let best = (Vec::new(), eval);
        t.report(Phase::Done, 0, &best);
        return finish(t, best, false);
    }
    let mut rng = Rng(opts.seed ^ 0xD1B5_4A32_D192_ED03);
    let np = opts.population.unwrap_or((10 * dim).clamp(16, 60));
    let lo: Vec<f64> = bounds.iter().map(|b| b[0]).collect();
    let hi: Vec<f64> = bounds.iter().map(|b| b[1]).collect();

    // Global phase: DE/rand/1/bin with dithered F, on the coarse sampling, from a random
    // population. The warm starts are no members of it: they are scored on the fine sampling
    // at once, so the answer is never worse than they are, and start the local phase.
    let mut pop: Vec<Vec<f64>> = (0..np)
        .map(|_| {
            (0..dim)
                .map(|j| lo[j] + rng.uniform() * (hi[j] - lo[j]))
                .collect()
        })
        .collect();
    for w in opts
        .warm_starts
        .iter()
        .chain(&opts.offered)
        .filter(|w| w.len() == dim)
    {
        let mut member = w.clone();
        project(&mut member, &lo, &hi);
        t.offer(&member);
    }
    let mut scores = score_all(coarse, &pop, opts.parallel);
    t.evaluations += np;
    // The random population's best, before the search gathers it into one basin: local starts
    // after the final population's (a multimodal task's other basins).
    let initial: Vec<Vec<f64>> = {
        let mut order: Vec<usize> = (0..np).filter(|&i| scores[i].feasible()).collect();
        order.sort_by(|&a, &b| scores[a].cost.total_cmp(&scores[b].cost));
        order.into_iter().map(|i| pop[i].clone()).collect()
    };
    let argmin = |s: &[CostEval]| {
        (0..s.len())
            .min_by(|&a, &b| s[a].cost.total_cmp(&s[b].cost))
            .unwrap_or(0)
    };
    let mut ib = argmin(&scores);
    let mut best = (pop[ib].clone(), scores[ib]);
    t.report(Phase::Global, 0, &best);
    let mut stall = 0;
    let mut cancelled = false;
    // A spline with warm starts searches from them alone: in its box of up to 30 dimensions
    // the population stays far above them (measured: coarse costs 1.5-29 against 0.89 for the
    // lifted ongoing optimum), and its members, as local starts, only made the answer depend
    // on the seed.
    let local_only = local_only(fine, opts);
    let generations = if local_only { 0 } else { opts.max_generations };
    for generation in 1..=generations {
        if cancel.load(Ordering::Relaxed) {
            cancelled = true;
            break;
        }
        let f = 0.5 + 0.4 * rng.uniform();
        let cr = 0.9;
        let trials: Vec<Vec<f64>> = (0..np)
            .map(|i| {
                let (mut a, mut b, mut c) = (i, i, i);
                while a == i {
                    a = rng.below(np);
                }
                while b == i || b == a {
                    b = rng.below(np);
                }
                while c == i || c == a || c == b {
                    c = rng.below(np);
                }
                let jr = rng.below(dim);
                (0..dim)
                    .map(|j| {
                        if j == jr || rng.uniform() < cr {
                            let v = pop[a][j] + f * (pop[b][j] - pop[c][j]);
                            // Out of the box: land between the parent and the violated bound.
                            if v < lo[j] {
                                lo[j] + rng.uniform() * (pop[i][j] - lo[j])
                            } else if v > hi[j] {
                                hi[j] - rng.uniform() * (hi[j] - pop[i][j])
                            } else {
                                v
                            }
                        } else {
                            pop[i][j]
                        }
                    })
                    .collect()
            })
            .collect();
        let trial_scores = score_all(coarse, &trials, opts.parallel);
        t.evaluations += np;
        for (i, (x, s)) in trials.into_iter().zip(trial_scores).enumerate() {
            if s.cost <= scores[i].cost {
                pop[i] = x;
                scores[i] = s;
            }
        }
        ib = argmin(&scores);
        if scores[ib].cost < best.1.cost - opts.stall_tolerance * best.1.cost.abs().max(1e-3) {
            stall = 0;
        } else {
            stall += 1;
        }
        if scores[ib].cost <= best.1.cost {
            best = (pop[ib].clone(), scores[ib]);
        }
        let worst = scores
            .iter()
            .map(|s| s.cost)
            .fold(f64::NEG_INFINITY, f64::max);
        let last = stall >= opts.stall_generations
            || (worst - best.1.cost).abs() < 1e-10
            || generation == generations;
        // Each report scores the best on the fine sampling (20 times a coarse score, half a
        // generation's work for a population of 40): every few generations, and the last.
        if last || generation % GLOBAL_REPORT_EVERY == 0 {
            t.report(Phase::Global, generation, &best);
        }
        if last {
            break;
        }
    }

    let mut order: Vec<usize> = (0..np).collect();
    order.sort_by(|&a, &b| scores[a].cost.total_cmp(&scores[b].cost));
    if opts.local == LocalMethod::Gradient && gradient::supported(fine) {
        let last: Vec<Vec<f64>> = order
            .iter()
            .filter(|&&i| scores[i].feasible())
            .map(|&i| pop[i].clone())
            .collect();
        // In turn: the final population's best, the random one's best, and so on.
        let mut members = Vec::new();
        for q in 0..last.len().max(initial.len()) {
            members.extend(last.get(q).cloned());
            members.extend(initial.get(q).cloned());
        }
        return gradient_phase(t, mid, fine, opts, &members, &lo, &hi, cancelled, cancel);
    }
    // Local phase on the fine sampling, from the best few distinct population members.
    let mut starts: Vec<Vec<f64>> = Vec::new();
    for &i in &order {
        if starts.len() >= 2 || !scores[i].feasible() {
            break;
        }
        let far = starts.iter().all(|s| {
            s.iter()
                .zip(&pop[i])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                > 0.01
        });
        if far {
            starts.push(pop[i].clone());
        }
    }
    if starts.is_empty() {
        starts.push(best.0.clone());
    }
    // Nelder-Mead on the coarse sampling from each start, then a compass polish of the best on
    // the fine sampling (the fine cost differs from the coarse one by ~1e-4 relative).
    t.local_end = t.evaluations.saturating_add(opts.local_budget);
    let mut coarse_best: Option<(Vec<f64>, CostEval)> = None;
    let mut iteration = 0;
    for x0 in starts {
        if cancelled || cancel.load(Ordering::Relaxed) {
            cancelled = true;
            break;
        }
        let e0 = mid.cost(&x0);
        t.evaluations += 1;
        let local = nelder_mead(mid, (x0, e0), &lo, &hi, &mut t, &mut iteration, cancel);
        if coarse_best.as_ref().is_none_or(|b| local.1.cost < b.1.cost) {
            coarse_best = Some(local);
        }
    }
    // Polish the local phase's best on the fine sampling; and the best seen, where that is
    // another point and lower (a warm start can be): the better of the two polishes stands.
    let x0 = coarse_best.map_or(best.0, |b| b.0);
    let e0 = fine.cost(&x0);
    t.evaluations += 1;
    let seen = t.best.clone();
    t.offer_scored(&x0, e0);
    let mut best = compass(
        fine,
        (x0.clone(), e0),
        &lo,
        &hi,
        1e-4,
        &mut t,
        &mut iteration,
        cancel,
    );
    if let Some(seen) = seen.filter(|s| s.0 != x0 && s.1.cost < e0.cost) {
        t.offer_scored(&best.0, best.1);
        let other = compass(fine, seen, &lo, &hi, 1e-4, &mut t, &mut iteration, cancel);
        if other.1.cost < best.1.cost {
            best = other;
        }
    }
    if cancel.load(Ordering::Relaxed) {
        cancelled = true;
    }
    t.offer_scored(&best.0, best.1);
    t.report(
        if cancelled {
            Phase::Cancelled
        } else {
            Phase::Done
        },
        iteration,
        &best,
    );
    let best = t.best.clone().unwrap_or(best);
    finish(t, best, cancelled)
}

/// A spline with warm starts (the optima of the schemes it contains, lifted, and of the spline
/// with one knot fewer) runs the local phase alone, from them and their bends.
fn local_only(p: &Problem, opts: &OptimiseOptions) -> bool {
    matches!(p.scheme.kind, SchemeKind::OngoingSpline { .. })
        && opts.local == LocalMethod::Gradient
        && gradient::supported(p)
        && opts
            .warm_starts
            .iter()
            .any(|w| w.len() == p.scheme.n_vars())
}

/// The global phase reports (and scores its best on the fine sampling) every this many
/// generations, and at its end.
const GLOBAL_REPORT_EVERY: usize = 4;

/// A local run on the mid sampling ends where 50 iterations gained at most this fraction of its
/// cost, the fine polish at this much less (measured: the paper line's runs never stall so,
/// its optima and evaluations are the same to the bit; the excitation task's spline:8 walked
/// a ridge for 160 000 evaluations, 48 s, and now ends in 2 s within 1e-5 of that cost).
const MID_STALL: f64 = 1e-5;
const FINE_STALL: f64 = 1e-6;

/// The polish runs on every this many samples of the fine sampling first (measured over seeds
/// 1..10 on the paper line: every K reaches its lowest optimum, the spread 0.000 % where it was
/// 0.024 % at K = 8, in less time; the excitation task's spline:8 in half the time).
const POLISH_STRIDE: usize = 4;

/// The fine polish of a rival to the best: only within this fraction of its cost.
const POLISH_WITHIN: f64 = 0.002;

/// Bends of each warm start of a spline, at most (`local_starts` where fewer).
const BENDS: usize = 2;

/// The largest random bend of a spline's warm start (m, each knot).
const BEND_M: f64 = 0.03;

/// The gradient local phase: sequential quadratic programming on the mid sampling from the warm
/// starts and the best distinct members of the population (`members`, best first), each start
/// farther than 1 cm (max norm) from the others; then on the fine sampling from the best two
/// of those results (scored on the fine sampling), to 0.1 um. The lowest result stands.
#[allow(clippy::too_many_arguments)]
fn gradient_phase(
    mut t: Tracker<'_>,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    members: &[Vec<f64>],
    lo: &[f64],
    hi: &[f64],
    mut cancelled: bool,
    cancel: &AtomicBool,
) -> OptimiseResult {
    let far = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
            > 0.01
    };
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let warm = opts.warm_starts.iter().filter(|w| w.len() == lo.len());
    let no_members = local_only(fine, opts);
    let members = if no_members { &members[..0] } else { members };
    let limit = if no_members {
        usize::MAX
    } else {
        opts.local_starts.max(1)
    };
    let n_warm = warm.clone().count();
    // The distinct warm starts (a lifted optimum within 1 cm of another adds nothing).
    let mut distinct_warm = 0;
    for (i, x) in warm.chain(members).enumerate() {
        if starts.len() >= limit {
            break;
        }
        let mut x = x.clone();
        project(&mut x, lo, hi);
        if starts.iter().all(|s| far(s, &x)) {
            starts.push(x);
            if i < n_warm {
                distinct_warm += 1;
            }
        }
    }
    // A contained scheme's optimum, lifted, is often a stationary point of the richer scheme
    // too (the directions that bend its motion are unused there): a spline also starts from
    // seeded random bends of its warm starts.
    if matches!(fine.scheme.kind, SchemeKind::OngoingSpline { .. }) {
        let mut rng = Rng(opts.seed ^ 0x5DEE_CE66_D1CE_4E5B);
        let warm: Vec<Vec<f64>> = starts[..distinct_warm].to_vec();
        let m = fine.scheme.unlocked.len().max(1);
        for w in &warm {
            // A chain flat at a stroke end stays there: any bend of it overshoots the stroke
            // between its knots (a natural spline rings), and halving the bend never helps.
            let flat: Vec<bool> = (0..m)
                .map(|c| {
                    let at_end = |e: f64| w.iter().skip(c).step_by(m).all(|v| (v - e).abs() < 1e-9);
                    at_end(lo[c]) || at_end(hi[c])
                })
                .collect();
            // Two bends each: measured over seeds 1..3 and K 1..8, four gave the same optima
            // at more cost.
            for _ in 0..opts.local_starts.min(BENDS) {
                let mut x: Vec<f64> = w
                    .iter()
                    .enumerate()
                    .map(|(j, v)| {
                        let r = BEND_M * (2.0 * rng.uniform() - 1.0);
                        if flat[j % m] { *v } else { v + r }
                    })
                    .collect();
                project(&mut x, lo, hi);
                // A bend can carry the spline past a stroke end between its knots (a chain
                // at its end often is): halve it until the start is feasible.
                for _ in 0..6 {
                    t.evaluations += 1;
                    if mid.cost(&x).feasible() {
                        starts.push(x);
                        break;
                    }
                    for (v, &wv) in x.iter_mut().zip(w) {
                        *v = wv + 0.5 * (*v - wv);
                    }
                }
            }
        }
    }
    t.local_end = t.evaluations.saturating_add(opts.local_budget);
    let mut iteration = 0;
    // Each start on the mid sampling; its result scored on the fine one. The starts are
    // independent: on both cores where the budget is unbounded (a bounded one is spent in
    // order), their results taken in the starts' order, so the answer does not depend on
    // which finishes first.
    let run_start = |x0: Vec<f64>, budget: usize| {
        let e0 = mid.cost(&x0);
        let mut iterations = 0;
        let r = gradient::refine(
            mid,
            (x0, e0),
            None,
            lo,
            hi,
            [0.02, 1e-5, MID_STALL],
            budget,
            // Three starts on two cores: the one left running alone splits its work.
            opts.parallel,
            cancel,
            &mut |_, _| iterations += 1,
        );
        let e = fine.cost(&r.x);
        (r, e, iterations)
    };
    let parallel = opts.parallel && opts.local_budget == usize::MAX;
    let mut runs: Vec<(gradient::Refined, CostEval, usize)> = Vec::new();
    if cancelled || cancel.load(Ordering::Relaxed) {
        cancelled = true;
    } else if parallel {
        runs = starts
            .into_par_iter()
            .map(|x0| run_start(x0, usize::MAX))
            .collect();
        // Each run: its start and its result scored besides the refinement's own.
        t.evaluations += runs.iter().map(|r| r.0.evaluations + 2).sum::<usize>();
    } else {
        for x0 in starts {
            if cancel.load(Ordering::Relaxed) {
                cancelled = true;
                break;
            }
            let budget = t.local_end.saturating_sub(t.evaluations + 1);
            let run = run_start(x0, budget);
            t.evaluations += run.0.evaluations + 2;
            runs.push(run);
        }
    }
    // Each result with the curvature model its run ended with.
    let mut results: Vec<(Vec<f64>, CostEval, Option<Curvature>)> = Vec::new();
    for (r, e, iterations) in runs {
        iteration += iterations;
        t.offer_scored(&r.x, e);
        t.report(Phase::Local, iteration, &(r.x.clone(), e));
        results.push((r.x, e, r.curvature));
    }
    results.sort_by(|a, b| a.1.cost.total_cmp(&b.1.cost));
    // The best seen so far (a warm start scored on the fine sampling can be lower still).
    if let Some(b) = t.best.clone() {
        let curvature = results
            .iter()
            .find(|r| r.0 == b.0)
            .and_then(|r| r.2.clone());
        results.insert(0, (b.0, b.1, curvature));
    }
    // The polishes: the best, and a rival within POLISH_WITHIN of it (polishing a distant one
    // on the fine sampling cost up to 4 s and never won), chosen before either runs.
    let mut chosen: Vec<(Vec<f64>, CostEval, Option<Curvature>)> = Vec::new();
    for start in results {
        if chosen.len() >= 2 || cancelled || cancel.load(Ordering::Relaxed) {
            break;
        }
        if !start.1.feasible() || chosen.iter().any(|p| !far(&p.0, &start.0)) {
            continue;
        }
        if let Some(b) = &t.best
            && start.1.cost > b.1.cost * (1.0 + POLISH_WITHIN)
        {
            continue;
        }
        chosen.push(start);
    }
    // The polish first runs on every POLISH_STRIDE-th sample of the fine sampling, then on the
    // fine one from there (its evaluations a quarter of the price while it walks the longest).
    let coarser = fine.every(POLISH_STRIDE);
    let polish = |(x, e, curvature): (Vec<f64>, CostEval, Option<Curvature>),
                  budget: usize,
                  on_iteration: &mut dyn FnMut(&gradient::Best, usize)| {
        let start = (x, e);
        let e0 = coarser.cost(&start.0);
        // A polish mostly runs alone: its evaluations and dual-number samples split over both
        // cores (the same figures to the bit).
        let first = gradient::refine(
            &coarser,
            (start.0.clone(), e0),
            curvature.clone(),
            lo,
            hi,
            [1e-3, 1e-6, MID_STALL],
            budget,
            opts.parallel,
            cancel,
            &mut |_, _| {},
        );
        let e1 = fine.cost(&first.x);
        let spent = first.evaluations + 2;
        // The coarser sampling's optimum stands only where the fine sampling agrees (its
        // curvature model with it).
        let (start, curvature) = if e1.cost < start.1.cost {
            ((first.x, e1), first.curvature)
        } else {
            (start, curvature)
        };
        let mut r = gradient::refine(
            fine,
            start,
            curvature,
            lo,
            hi,
            [1e-4, 1e-7, FINE_STALL],
            budget.saturating_sub(spent),
            opts.parallel,
            cancel,
            &mut |best, evaluations| on_iteration(best, spent + evaluations),
        );
        r.evaluations += spent;
        r
    };
    let polish = &polish;
    let mut chosen = chosen.into_iter();
    let (first, rival) = (chosen.next(), chosen.next());
    // The rival on the other core where the budget is unbounded (offered after the best's
    // polish, whichever finishes first), else after the best's.
    let (here, spawned): (Vec<_>, Option<_>) = if parallel {
        (first.into_iter().collect(), rival)
    } else {
        (first.into_iter().chain(rival).collect(), None)
    };
    std::thread::scope(|scope| {
        let rival_run = spawned.map(|r| scope.spawn(move || polish(r, usize::MAX, &mut |_, _| {})));
        for start in here {
            let base = t.evaluations;
            let budget = t.local_end.saturating_sub(base);
            let r = polish(start, budget, &mut |best, spent| {
                t.evaluations = base + spent;
                t.offer_scored(&best.0, best.1);
                iteration += 1;
                if iteration % 5 == 0 {
                    t.report(Phase::Local, iteration, best);
                }
            });
            t.evaluations = base + r.evaluations;
            t.offer_scored(&r.x, r.eval);
            if cancel.load(Ordering::Relaxed) {
                break;
            }
        }
        if let Some(h) = rival_run {
            let r = h.join().unwrap_or_else(|e| std::panic::resume_unwind(e));
            t.evaluations += r.evaluations;
            t.offer_scored(&r.x, r.eval);
        }
    });
    if cancel.load(Ordering::Relaxed) {
        cancelled = true;
    }
    let best = t
        .best
        .clone()
        .unwrap_or_else(|| (Vec::new(), CostEval::infeasible()));
    let phase = if cancelled {
        Phase::Cancelled
    } else {
        Phase::Done
    };
    t.report(phase, iteration, &best);
    finish(t, best, cancelled)
}

fn finish(t: Tracker<'_>, best: (Vec<f64>, CostEval), cancelled: bool) -> OptimiseResult {
    OptimiseResult {
        x: best.0,
        eval: best.1,
        evaluations: t.evaluations,
        wall_s: t.start.elapsed().as_secs_f64(),
        cancelled,
        history: t.history,
    }
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for j in 0..x.len() {
        x[j] = x[j].clamp(lo[j], hi[j]);
    }
}
