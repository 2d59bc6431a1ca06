//! Nested warm starts: a scheme is optimised after the schemes it contains (prepositioning in
//! ongoing, ongoing in every spline, spline:J in spline:K where J+1 divides K+1), and starts
//! from their optima lifted into its own variables, so a richer scheme never plans worse than
//! one it contains. A spline also starts from the optimum of the spline with one knot fewer,
//! its knots inserted (a continuation on K: close, not the same motion).
//!
//! The live progress covers the contained schemes' searches too: each of their reports is
//! carried up into the planned scheme's variables (lifted, or its knots inserted), scored
//! there, and shown where it lowers the best so far; the best shown never rises, and the
//! answer is never above it.

use super::objective::{CostEval, Problem};
use super::optimise::{OptimiseOptions, OptimiseResult, Phase, Progress, search};
use super::scheme::{Scheme, SchemeKind};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Minimise `fine`'s objective, its contained schemes first: the global phase scores on
/// `coarse` (same problem, fewer samples), the local phase on `mid`, the final polish and the
/// answer on `fine`. `cancel` is polled every iteration (well under 100 ms). `progress` sees
/// every search, the contained schemes' in `fine`'s variables; their evaluations are counted
/// in the result.
pub fn optimise(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> OptimiseResult {
    optimise_sharing(
        coarse,
        mid,
        fine,
        opts,
        cancel,
        progress,
        &mut Solved::default(),
    )
}

/// The optima of the schemes solved so far on one problem (machine, task, objective,
/// samplings and options), each as the nested search finds it for a contained scheme: no
/// warm starts of its own. A study shares one per machine, so its ongoing row does not solve
/// prepositioning again.
#[derive(Debug, Clone, Default)]
pub struct Solved(Vec<(SchemeKind, OptimiseResult)>);

/// [`optimise`], taking the contained schemes' optima from `solved` where they are there
/// and adding every scheme solved here to it (the planned one too, where `opts` has no warm
/// starts or offered points of its own): the same answer as [`optimise`] alone, for `solved`
/// holds only what it would find itself. The evaluations and wall are this search's own (an
/// optimum taken from `solved` costs none).
pub fn optimise_sharing(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
    solved: &mut Solved,
) -> OptimiseResult {
    let solved = &mut solved.0;
    let mut shown = Shown {
        fine,
        start: Instant::now(),
        best: None,
        evaluations: 0,
        progress,
    };
    let mut r = nested(
        coarse,
        mid,
        fine,
        opts,
        cancel,
        &mut |p, done, carried| shown.report(p, done, carried),
        solved,
    );
    // As a contained scheme it is solved without warm starts: only such a search is kept.
    let kind = fine.scheme.kind;
    if opts.warm_starts.is_empty()
        && opts.offered.is_empty()
        && !r.cancelled
        && solved.iter().all(|(k, _)| *k != kind)
    {
        solved.push((kind, r.clone()));
    }
    // A contained scheme's point, carried up, can be lower than the search's own answer.
    if let Some((x, e)) = shown.best.clone()
        && e.cost < r.eval.cost
    {
        r.x = x;
        r.eval = e;
        if let Some(last) = r.history.last_mut() {
            last.1 = e.cost;
        }
    }
    r.evaluations += shown.evaluations;
    r
}

/// The planned scheme's live progress: the best point shown so far, scored on its sampling.
struct Shown<'a> {
    fine: &'a Problem,
    start: Instant,
    best: Option<(Vec<f64>, CostEval)>,
    /// Evaluations spent scoring the contained schemes' points.
    evaluations: usize,
    progress: &'a mut dyn FnMut(&Progress),
}

impl Shown<'_> {
    /// `p` of a search whose `done` evaluations came before it; `carried`: of a contained
    /// scheme, its best point in the planned scheme's variables (its cost is the contained
    /// scheme's).
    fn report(&mut self, p: &Progress, done: usize, carried: bool) {
        let mut shown = p.clone();
        shown.evaluations += done + self.evaluations;
        shown.elapsed_s = self.start.elapsed().as_secs_f64();
        if carried {
            // A contained scheme's search is done; the plan is not.
            if shown.phase == Phase::Done {
                shown.phase = Phase::Local;
            }
            let e = self.fine.cost(&p.best_x);
            self.evaluations += 1;
            shown.evaluations += 1;
            if self.best.as_ref().is_none_or(|b| e.cost < b.1.cost) {
                self.best = Some((p.best_x.clone(), e));
            }
        } else if self.best.as_ref().is_none_or(|b| p.best_cost <= b.1.cost) {
            let e = CostEval {
                cost: p.best_cost,
                torque_term: p.torque_term,
                kappa_term: p.kappa_term,
                evaluation: None,
                stroke_violation_m: 0.0,
            };
            self.best = Some((p.best_x.clone(), e));
        }
        if let Some((x, e)) = &self.best {
            shown.best_cost = e.cost;
            shown.torque_term = e.torque_term;
            shown.kappa_term = e.kappa_term;
            shown.best_x = x.clone();
        }
        (self.progress)(&shown);
    }
}

/// A search's reports in the variables of the scheme one level up, with the evaluations done
/// before it, and whether it is of a scheme below that one.
type Report<'a> = dyn FnMut(&Progress, usize, bool) + 'a;

/// `optimise` with the optima found so far (each contained scheme is solved once, even where
/// two schemes of the chain contain it). `progress` takes reports in `fine`'s variables.
fn nested(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut Report<'_>,
    solved: &mut Vec<(SchemeKind, OptimiseResult)>,
) -> OptimiseResult {
    let start = Instant::now();
    let mut opts = opts.clone();
    let mut inner_evaluations = 0;
    let continued = fine.scheme.continued_from();
    for inner in fine.scheme.contained().into_iter().chain(continued) {
        let inner_fine = fine.with_scheme_kind(inner);
        let up = |x: &[f64]| {
            carry(
                &fine.scheme,
                &inner_fine.scheme,
                x,
                Some(inner) == continued,
            )
        };
        let r = match solved.iter().find(|(k, _)| *k == inner) {
            Some((_, r)) => r.clone(),
            None => {
                let inner_opts = OptimiseOptions {
                    warm_starts: Vec::new(),
                    offered: Vec::new(),
                    ..opts.clone()
                };
                let before = inner_evaluations;
                // Only a lower best is carried up (each one is scored there).
                let mut last = f64::INFINITY;
                let r = nested(
                    &coarse.with_scheme_kind(inner),
                    &mid.with_scheme_kind(inner),
                    &inner_fine,
                    &inner_opts,
                    cancel,
                    &mut |p, done, _| {
                        if p.best_cost < last
                            && let Some(x) = up(&p.best_x)
                        {
                            last = p.best_cost;
                            let mut carried = p.clone();
                            carried.best_x = x;
                            progress(&carried, before + done, true);
                        }
                    },
                    solved,
                );
                inner_evaluations += r.evaluations;
                solved.push((inner, r.clone()));
                r
            }
        };
        if r.cancelled {
            // The contained scheme's best so far, in this scheme's variables.
            let x = up(&r.x).unwrap_or_default();
            let eval = if x.len() == fine.scheme.n_vars() {
                inner_evaluations += 1;
                fine.cost(&x)
            } else {
                CostEval::infeasible()
            };
            return OptimiseResult {
                x,
                eval,
                evaluations: inner_evaluations,
                wall_s: start.elapsed().as_secs_f64(),
                ..r
            };
        }
        // A spline continued from the one with a knot fewer runs its local phase from that
        // start alone (and its bends): the contained schemes' optima are offered (the answer
        // is never above them) but not refined again at every K, which cost 30 % of a K = 8
        // plan and found the same optima (seeds 1..3).
        if let Some(x) = up(&r.x) {
            if continued.is_some() && Some(inner) != continued {
                opts.offered.push(x);
            } else {
                opts.warm_starts.push(x);
            }
        }
    }
    let mut r = search(coarse, mid, fine, &opts, cancel, &mut |p| {
        progress(p, inner_evaluations, false)
    });
    r.evaluations += inner_evaluations;
    r.wall_s = start.elapsed().as_secs_f64();
    r
}

/// `x` of `from` in `to`'s variables: the same motion (lifted), or where `inserted` the knots
/// of `to` taking `from`'s values (the continuation on K).
fn carry(to: &Scheme, from: &Scheme, x: &[f64], inserted: bool) -> Option<Vec<f64>> {
    if inserted {
        to.insert_knots(from, x)
    } else {
        to.lift(from, x)
    }
}
