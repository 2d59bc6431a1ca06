//! Nested warm starts: a scheme is optimised after the schemes it contains (prepositioning in
//! ongoing, ongoing in every spline, spline:K in spline:2K+1), and starts from their optima
//! lifted into its own variables, so a richer scheme never plans worse than one it contains.
//! A spline also starts from the optimum of the spline with one knot fewer, its knots inserted
//! (a continuation on K: close, not the same motion).

use super::objective::Problem;
use super::optimise::{OptimiseOptions, OptimiseResult, Progress, search};
use super::scheme::SchemeKind;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Minimise `fine`'s objective, its contained schemes first: the global phase scores on
/// `coarse` (same problem, fewer samples), Nelder-Mead runs on `mid`, the final polish and the
/// answer on `fine`. `cancel` is polled every iteration (well under 100 ms). `progress` sees
/// the search of `fine`'s own scheme; the contained ones run first, unreported, and their
/// evaluations are counted in the result.
pub fn optimise(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
) -> OptimiseResult {
    let mut solved = Vec::new();
    nested(coarse, mid, fine, opts, cancel, progress, &mut solved)
}

fn with_scheme(p: &Problem, kind: SchemeKind) -> Problem {
    let mut q = p.clone();
    q.scheme.kind = kind;
    q
}

/// `optimise` with the optima found so far (each contained scheme is solved once, even where
/// two schemes of the chain contain it).
fn nested(
    coarse: &Problem,
    mid: &Problem,
    fine: &Problem,
    opts: &OptimiseOptions,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&Progress),
    solved: &mut Vec<(SchemeKind, OptimiseResult)>,
) -> OptimiseResult {
    let start = Instant::now();
    let mut opts = opts.clone();
    let mut inner_evaluations = 0;
    let continued = fine.scheme.continued_from();
    for inner in fine.scheme.contained().into_iter().chain(continued) {
        let inner_fine = with_scheme(fine, inner);
        let r = match solved.iter().find(|(k, _)| *k == inner) {
            Some((_, r)) => r.clone(),
            None => {
                let inner_opts = OptimiseOptions {
                    warm_starts: Vec::new(),
                    ..opts.clone()
                };
                let r = nested(
                    &with_scheme(coarse, inner),
                    &with_scheme(mid, inner),
                    &inner_fine,
                    &inner_opts,
                    cancel,
                    &mut |_| {},
                    solved,
                );
                inner_evaluations += r.evaluations;
                solved.push((inner, r.clone()));
                r
            }
        };
        if r.cancelled {
            return OptimiseResult {
                evaluations: inner_evaluations,
                wall_s: start.elapsed().as_secs_f64(),
                ..r
            };
        }
        let lifted = if Some(inner) == continued {
            fine.scheme.insert_knots(&inner_fine.scheme, &r.x)
        } else {
            fine.scheme.lift(&inner_fine.scheme, &r.x)
        };
        if let Some(x) = lifted {
            opts.warm_starts.push(x);
        }
    }
    let mut r = search(coarse, mid, fine, &opts, cancel, progress);
    r.evaluations += inner_evaluations;
    r.wall_s = start.elapsed().as_secs_f64();
    r
}
