//! Objectives (eq. 26/31 and more) and the optimisation problem: a machine, a sampled task, a
//! scheme and an objective, scored at given decision variables.

use super::scheme::{SamplerKind, Scheme, SchemeKind, ongoing_deltas};
use super::spline::SplineBasis;
use crate::model::{
    Evaluation, Manipulator, PartialEvaluation, TaskSamples, Trace, TrajectoryInput,
    TrajectoryUnreachable, evaluate_run,
};
use crate::profile::CostWeights;
use std::fmt;
use std::ops::Range;
use std::str::FromStr;
use std::sync::{Arc, OnceLock};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// w1 maxtau / tau_norm + w2 maxkappa / kappa_norm (the paper's, eq. 26/31).
    Weighted,
    /// maxtau / tau_norm alone.
    Torque,
    /// maxkappa / kappa_norm alone.
    Kappa,
    /// Integral of sum_i |tau_i omega_i| over the task, / energy_norm (the paper's future work).
    Energy,
}

/// A name that is not an objective.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("objective `{0}`: expected weighted, torque, kappa or energy")]
pub struct ObjectiveParseError(pub String);

impl FromStr for Objective {
    type Err = ObjectiveParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "weighted" | "paper" => Ok(Objective::Weighted),
            "torque" => Ok(Objective::Torque),
            "kappa" => Ok(Objective::Kappa),
            "energy" => Ok(Objective::Energy),
            _ => Err(ObjectiveParseError(s.to_string())),
        }
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Objective::Weighted => "weighted",
            Objective::Torque => "torque",
            Objective::Kappa => "kappa",
            Objective::Energy => "energy",
        })
    }
}

/// Weights and normalisers (from the profile, overridable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub w_torque: f64,
    pub w_kappa: f64,
    pub torque_norm_nm: f64,
    pub kappa_norm: f64,
    pub energy_norm_j: f64,
}

impl From<&CostWeights> for Weights {
    fn from(c: &CostWeights) -> Self {
        Weights {
            w_torque: c.w_torque,
            w_kappa: c.w_kappa,
            torque_norm_nm: c.torque_norm_nm,
            kappa_norm: c.kappa_norm,
            energy_norm_j: c.energy_norm_j,
        }
    }
}

/// The score of one set of decision variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostEval {
    /// The objective; +inf where infeasible (unreachable, singular, outside the stroke).
    pub cost: f64,
    /// The two terms of the paper's cost, each weighted and normalised.
    pub torque_term: f64,
    pub kappa_term: f64,
    pub evaluation: Option<Evaluation>,
    /// Largest excursion beyond the stroke over the samples (m); 0 when within.
    pub stroke_violation_m: f64,
}

impl CostEval {
    pub fn infeasible() -> CostEval {
        CostEval {
            cost: f64::INFINITY,
            torque_term: f64::INFINITY,
            kappa_term: f64::INFINITY,
            evaluation: None,
            stroke_violation_m: 0.0,
        }
    }
    pub fn feasible(&self) -> bool {
        self.cost.is_finite()
    }
}

/// One redundancy resolution problem.
#[derive(Debug, Clone)]
pub struct Problem {
    pub manipulator: Manipulator,
    pub samples: TaskSamples,
    pub scheme: Scheme,
    pub objective: Objective,
    pub weights: Weights,
    /// A spline's knot weights at every sample, worked out at its first evaluation (checked
    /// against the scheme and samples, which are public and can change after).
    spline_basis: OnceLock<Arc<SplineBasis>>,
}

impl Problem {
    /// The same problem for another scheme kind.
    pub fn with_scheme_kind(&self, kind: SchemeKind) -> Problem {
        let mut q = self.clone();
        q.scheme.kind = kind;
        q.spline_basis = OnceLock::new();
        q
    }

    /// A spline's knot weights at each sample; None for the other schemes.
    pub(crate) fn spline_basis(&self) -> Option<&SplineBasis> {
        let SchemeKind::OngoingSpline { via } = self.scheme.kind else {
            return None;
        };
        let (points, t, t_s) = (via + 2, self.scheme.duration_s, &self.samples.t_s);
        let b = self
            .spline_basis
            .get_or_init(|| Arc::new(SplineBasis::new(points, t, t_s)));
        b.fits(points, t, t_s).then_some(&**b)
    }

    /// Bounds of every decision variable: the stroke.
    pub fn bounds(&self) -> Vec<[f64; 2]> {
        vec![self.scheme.stroke_m; self.scheme.n_vars()]
    }

    /// Evaluate the trajectory for x (the unreachable pose as an error), tracing its samples
    /// into `trace` where given.
    pub fn evaluate(
        &self,
        x: &[f64],
        trace: Option<&mut Trace>,
    ) -> Result<(Evaluation, f64), TrajectoryUnreachable> {
        let (run, violation) = self.evaluate_run(x, 0..self.samples.len(), trace)?;
        Ok((run.finish(), violation))
    }

    /// [`Problem::evaluate`] on two cores: the two halves of the samples at once, joined in
    /// order (the same figures to the bit). `traces`: the trace of the figures, and one to
    /// hold the second half's before it is appended.
    pub fn evaluate_on_both_cores(
        &self,
        x: &[f64],
        traces: Option<[&mut Trace; 2]>,
    ) -> Result<(Evaluation, f64), TrajectoryUnreachable> {
        let n = self.samples.len();
        // Whole batches of samples in the first half.
        let mid = (n / 2) & !3;
        let (mut first, mut second) = match traces {
            Some([a, b]) => (Some(a), Some(b)),
            None => (None, None),
        };
        let (a, b) = rayon::join(
            || self.evaluate_run(x, 0..mid, first.as_deref_mut()),
            || self.evaluate_run(x, mid..n, second.as_deref_mut()),
        );
        let (a, va) = a?;
        let (b, vb) = b?;
        if let (Some(first), Some(second)) = (first, second) {
            first.append(second);
        }
        Ok((a.then(b, &self.samples).finish(), va.max(vb)))
    }

    /// The evaluation of the samples in `run` alone, and their largest stroke violation.
    fn evaluate_run(
        &self,
        x: &[f64],
        run: Range<usize>,
        trace: Option<&mut Trace>,
    ) -> Result<(PartialEvaluation, f64), TrajectoryUnreachable> {
        let sampler = self.scheme.sampler(x);
        let t_s = &self.samples.t_s;
        let input = TrajectoryInput {
            count_prismatic: self.scheme.moves_prismatic(),
        };
        // A spline's excursion between the samples too, so that feasibility does not depend
        // on the sampling.
        let mut violation: f64 = self.scheme.spline_excursion_m(x).max(0.0);
        let m = &self.manipulator;
        // One loop per kind of sampler, each with its delta computation inlined.
        let basis = self.spline_basis();
        let ev = match (*sampler.kind(), basis) {
            (SamplerKind::Fixed(d), _) => evaluate_run(
                m,
                &self.samples,
                run.clone(),
                |_| {
                    violation = violation.max(sampler.stroke_violation(&d));
                    d
                },
                input,
                trace,
            ),
            (SamplerKind::Ongoing { inv_t, d0, span }, _) => evaluate_run(
                m,
                &self.samples,
                run.clone(),
                |k| {
                    let d = ongoing_deltas(inv_t, &d0, &span, t_s[k]);
                    violation = violation.max(sampler.stroke_violation(&d));
                    d
                },
                input,
                trace,
            ),
            (SamplerKind::General, Some(basis)) => evaluate_run(
                m,
                &self.samples,
                run.clone(),
                |k| {
                    let d = self.scheme.spline_deltas(x, basis.at(k));
                    violation = violation.max(sampler.stroke_violation(&d));
                    d
                },
                input,
                trace,
            ),
            (SamplerKind::General, None) => evaluate_run(
                m,
                &self.samples,
                run.clone(),
                |k| {
                    let d = sampler.at(t_s[k]);
                    violation = violation.max(sampler.stroke_violation(&d));
                    d
                },
                input,
                trace,
            ),
        }?;
        Ok((ev, violation))
    }

    /// The objective at x; +inf where infeasible.
    pub fn cost(&self, x: &[f64]) -> CostEval {
        self.cost_traced(x, None)
    }

    /// [`Problem::cost`], tracing the samples into `trace` where given.
    pub fn cost_traced(&self, x: &[f64], trace: Option<&mut Trace>) -> CostEval {
        self.scored(self.evaluate(x, trace))
    }

    /// [`Problem::cost`] on two cores ([`Problem::evaluate_on_both_cores`]): the same cost.
    pub fn cost_on_both_cores(&self, x: &[f64], traces: Option<[&mut Trace; 2]>) -> CostEval {
        self.scored(self.evaluate_on_both_cores(x, traces))
    }

    /// The objective of an evaluation and its stroke violation.
    fn scored(&self, evaluated: Result<(Evaluation, f64), TrajectoryUnreachable>) -> CostEval {
        let Ok((ev, violation)) = evaluated else {
            return CostEval::infeasible();
        };
        let w = &self.weights;
        let torque_term = w.w_torque * ev.max_torque_nm / w.torque_norm_nm;
        let kappa_term = w.w_kappa * ev.max_kappa / w.kappa_norm;
        let mut cost = match self.objective {
            Objective::Weighted => torque_term + kappa_term,
            Objective::Torque => ev.max_torque_nm / w.torque_norm_nm,
            Objective::Kappa => ev.max_kappa / w.kappa_norm,
            Objective::Energy => ev.energy_j / w.energy_norm_j,
        };
        if ev.singular || cost.is_nan() || violation > 0.0 {
            cost = f64::INFINITY;
        }
        CostEval {
            cost,
            torque_term,
            kappa_term,
            evaluation: Some(ev),
            stroke_violation_m: violation.max(0.0),
        }
    }

    /// The same problem at every `stride`-th of its samples, and its last.
    pub fn every(&self, stride: usize) -> Problem {
        let n = self.samples.len();
        let keep: Vec<usize> = (0..n)
            .filter(|k| k % stride.max(1) == 0 || k + 1 == n)
            .collect();
        self.resampled(TaskSamples {
            t_s: keep.iter().map(|&k| self.samples.t_s[k]).collect(),
            points: keep.iter().map(|&k| self.samples.points[k]).collect(),
        })
    }

    /// The same problem sampled at `n` points.
    pub fn resampled(&self, samples: TaskSamples) -> Problem {
        Problem {
            samples,
            spline_basis: OnceLock::new(),
            ..self.clone()
        }
    }
}

impl Problem {
    /// The problem for a profile, task, machine, scheme and objective at `n_samples` samples.
    pub fn new(
        profile: &crate::profile::Profile,
        task: &crate::model::Task,
        unlocked: crate::model::UnlockSet,
        kind: super::SchemeKind,
        objective: Objective,
        weights: Weights,
        n_samples: usize,
    ) -> Problem {
        let manipulator = Manipulator::new(profile, unlocked);
        Problem {
            scheme: Scheme {
                kind,
                unlocked,
                duration_s: task.duration_s,
                locked_delta_m: profile.geometry.locked_delta_m,
                stroke_m: profile.geometry.stroke_m,
            },
            manipulator,
            samples: task.sample(n_samples),
            objective,
            weights,
            spline_basis: OnceLock::new(),
        }
    }
}
