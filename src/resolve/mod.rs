//! Redundancy resolution: a scheme maps decision variables to delta(t); an objective scores the
//! resulting trajectory; the optimiser (global then local) finds the best decision variables.
//! CPU-heavy: runs on rayon/std threads, never on the async runtime.

mod gradient;
mod lp;
mod nested;
mod objective;
mod optimise;
pub mod pareto;
mod qp;
mod samplings;
mod scheme;
mod spline;
pub mod study;

pub use nested::{Solved, optimise, optimise_sharing};
pub use objective::{CostEval, Objective, ObjectiveParseError, Problem, Weights};
pub use optimise::{LocalMethod, OptimiseOptions, OptimiseResult, Phase, Progress, search};
pub use pareto::ParetoPoint;
pub use samplings::{COARSE_SAMPLES, FINE_SAMPLES, MID_SAMPLES, ProblemSpec, Samplings};
pub use scheme::{DeltaSampler, SamplerKind, Scheme, SchemeKind, SchemeParseError, ongoing_deltas};
