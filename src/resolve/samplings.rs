//! The one place a problem and its samplings are built: a machine, scheme and objective on a
//! task, sampled coarse for the global search, finer for the local refinement and at the plan's
//! own density for the final score. `plan`, `study`, `pareto`, the console's optimiser and the
//! move to start all build theirs here.

use super::{Objective, OptimiseOptions, Problem, SchemeKind, Weights};
use crate::model::{Task, UnlockSet};
use crate::profile::Profile;

/// Samples of the global search.
pub const COARSE_SAMPLES: usize = 51;
/// Samples of the local refinement's first pass.
pub const MID_SAMPLES: usize = 101;
/// Samples of the final score and of a plan (what the rig streams and the gauges compare with).
pub const FINE_SAMPLES: usize = 1001;

/// A machine, scheme and objective on one task.
#[derive(Debug, Clone, Copy)]
pub struct ProblemSpec<'a> {
    pub profile: &'a Profile,
    pub task: &'a Task,
    pub unlocked: UnlockSet,
    pub scheme: SchemeKind,
    pub objective: Objective,
    pub weights: Weights,
}

/// The problem at the three densities the optimiser runs on, with its options.
#[derive(Debug, Clone)]
pub struct Samplings {
    pub coarse: Problem,
    pub mid: Problem,
    pub fine: Problem,
    pub opts: OptimiseOptions,
}

impl ProblemSpec<'_> {
    /// The problem sampled at `n_samples` points of the task (at least 2).
    pub fn problem(&self, n_samples: usize) -> Problem {
        Problem::new(
            self.profile,
            self.task,
            self.unlocked,
            self.scheme,
            self.objective,
            self.weights,
            n_samples,
        )
    }

    /// The problem at [`COARSE_SAMPLES`], [`MID_SAMPLES`] and [`FINE_SAMPLES`], optimised with
    /// `opts`.
    pub fn samplings(&self, opts: OptimiseOptions) -> Samplings {
        let coarse = self.problem(COARSE_SAMPLES);
        let mid = coarse.resampled(self.task.sample(MID_SAMPLES));
        let fine = coarse.resampled(self.task.sample(FINE_SAMPLES));
        Samplings {
            coarse,
            mid,
            fine,
            opts,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::TaskFile;
    use std::path::Path;

    #[test]
    fn the_samplings_are_one_problem_at_three_densities() {
        let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        let task =
            Task::from_file(&TaskFile::load(Path::new("profiles/tasks/paper-line.toml")).unwrap());
        let spec = ProblemSpec {
            profile: &p,
            task: &task,
            unlocked: UnlockSet::ALL,
            scheme: SchemeKind::Ongoing,
            objective: Objective::Weighted,
            weights: Weights::from(&p.cost),
        };
        let s = spec.samplings(OptimiseOptions {
            seed: 7,
            ..OptimiseOptions::default()
        });
        assert_eq!(s.coarse.samples.t_s.len(), COARSE_SAMPLES);
        assert_eq!(s.mid.samples.t_s.len(), MID_SAMPLES);
        assert_eq!(s.fine.samples.t_s.len(), FINE_SAMPLES);
        assert_eq!(s.opts.seed, 7);
        let x = [0.036, 0.142, 0.29, 0.088, 0.091, 0.29];
        // The fine sampling scores as a problem built at that density directly.
        assert_eq!(
            s.fine.cost(&x).cost,
            spec.problem(FINE_SAMPLES).cost(&x).cost
        );
        // Every 4th of the fine sampling's samples and its last: the polish's first pass.
        let every = s.fine.every(4);
        assert_eq!(every.samples.t_s.len(), 251);
        assert_eq!(every.samples.t_s[1], s.fine.samples.t_s[4]);
        assert_eq!(every.samples.t_s.last(), s.fine.samples.t_s.last());
        let odd = s.mid.every(3);
        assert_eq!(odd.samples.t_s.len(), 35);
        assert_eq!(odd.samples.t_s.last(), s.mid.samples.t_s.last());
        assert!(every.cost(&x).feasible());
    }
}
