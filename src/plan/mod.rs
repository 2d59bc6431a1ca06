//! A plan: machine + task + scheme + decision variables, sampled into joint trajectories with
//! predicted torques and kappa; the preflight that must pass before the rig moves (and the
//! checked plan it makes, the only thing the rig executes); the plans of the optimiser, of the
//! move to a plan's start and of the platform jog's steps.

mod check;
mod figures;
pub mod jog;
mod optimise;
pub mod transfer;

pub use check::{CheckFailure, CheckedPlan, RigStanding, check_against_rig, preflight};
#[cfg(test)]
pub(crate) use figures::table5::table5_plans;
pub use figures::{TorqueAccumulator, TorqueFigures};
pub use optimise::{PlanningError, optimise_plan};

use crate::model::{
    Evaluation, Manipulator, Task, Trace, TrajectoryInput, TrajectoryUnreachable, UnlockSet,
    evaluate_trajectory,
};
use crate::resolve::{CostEval, Objective, Problem, SchemeKind, Weights};
use serde::Serialize;

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub task: String,
    pub unlocked: UnlockSet,
    pub scheme: SchemeKind,
    pub objective: Objective,
    pub weights: Weights,
    /// Decision variables (m) in the order of `var_names`.
    pub x: Vec<f64>,
    pub var_names: Vec<String>,
    pub cost: CostEval,
    pub evaluation: Evaluation,
    pub trace: Trace,
    pub joint_names: Vec<String>,
    pub evaluations: usize,
    pub wall_s: f64,
}

impl Plan {
    /// Sample the problem's trajectory for x into a plan.
    pub fn build(problem: &Problem, task: &Task, x: &[f64]) -> Result<Plan, TrajectoryUnreachable> {
        let mut trace = Trace::default();
        let evaluation = evaluate_trajectory(
            &problem.manipulator,
            &problem.samples,
            |k| problem.scheme.deltas(x, problem.samples.t_s[k]),
            TrajectoryInput {
                count_prismatic: problem.scheme.moves_prismatic(),
            },
            Some(&mut trace),
        )?;
        let cost = problem.cost(x);
        Ok(Plan {
            task: task.name.clone(),
            unlocked: problem.scheme.unlocked,
            scheme: problem.scheme.kind,
            objective: problem.objective,
            weights: problem.weights,
            x: x.to_vec(),
            var_names: problem.scheme.var_names(),
            cost,
            evaluation,
            trace,
            joint_names: problem.manipulator.joint_names(),
            evaluations: 1,
            wall_s: 0.0,
        })
    }

    pub fn machine_name(&self) -> String {
        self.unlocked.machine_name()
    }

    /// Time of sample k.
    pub fn t_s(&self, k: usize) -> f64 {
        self.trace.t_s.get(k).copied().unwrap_or(f64::NAN)
    }

    pub fn duration_s(&self) -> f64 {
        self.trace.t_s.last().copied().unwrap_or(0.0)
    }

    /// The summary object of `pkmctl evaluate --json` / `plan --json`.
    pub fn summary(&self) -> PlanSummary {
        let e = &self.evaluation;
        PlanSummary {
            machine: self.machine_name(),
            task: self.task.clone(),
            unlock: self.unlocked.to_vec(),
            scheme: self.scheme.to_string(),
            objective: self.objective.to_string(),
            decision_vars_m: self.x.clone(),
            decision_var_names: self.var_names.clone(),
            cost: finite_or_null(self.cost.cost),
            torque_term: finite_or_null(self.cost.torque_term),
            kappa_term: finite_or_null(self.cost.kappa_term),
            max_torque_nm: finite_or_null(e.max_torque_nm),
            max_torque_joint: self
                .joint_names
                .get(e.max_torque_joint)
                .cloned()
                .unwrap_or_default(),
            max_torque_t_s: self.t_s(e.max_torque_sample),
            max_kappa: finite_or_null(e.max_kappa),
            max_kappa_t_s: self.t_s(e.max_kappa_sample),
            max_hold_nm: e.max_hold_nm,
            energy_j: e.energy_j,
            singular: e.singular,
            samples: self.trace.t_s.len(),
            evaluations: self.evaluations,
            wall_s: self.wall_s,
        }
    }
}

fn finite_or_null(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The figures of a plan, as JSON (infinite values are `null`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanSummary {
    pub machine: String,
    pub task: String,
    pub unlock: Vec<u8>,
    pub scheme: String,
    pub objective: String,
    pub decision_vars_m: Vec<f64>,
    pub decision_var_names: Vec<String>,
    pub cost: Option<f64>,
    pub torque_term: Option<f64>,
    pub kappa_term: Option<f64>,
    pub max_torque_nm: Option<f64>,
    pub max_torque_joint: String,
    pub max_torque_t_s: f64,
    pub max_kappa: Option<f64>,
    pub max_kappa_t_s: f64,
    pub max_hold_nm: f64,
    pub energy_j: f64,
    pub singular: bool,
    pub samples: usize,
    pub evaluations: usize,
    pub wall_s: f64,
}

impl Plan {
    /// Positions of all six axes at sample k: theta1..3 (rad), delta1..3 (m).
    pub fn position(&self, k: usize) -> [f64; 6] {
        let th = self.trace.theta_rad.get(k).copied().unwrap_or([0.0; 3]);
        let de = self.trace.delta_m.get(k).copied().unwrap_or([0.0; 3]);
        [th[0], th[1], th[2], de[0], de[1], de[2]]
    }
    /// Rates of all six axes at sample k.
    pub fn velocity(&self, k: usize) -> [f64; 6] {
        let th = self.trace.theta_dot.get(k).copied().unwrap_or([0.0; 3]);
        let de = self.trace.delta_dot.get(k).copied().unwrap_or([0.0; 3]);
        [th[0], th[1], th[2], de[0], de[1], de[2]]
    }
    pub fn start_position(&self) -> [f64; 6] {
        self.position(0)
    }
    /// Predicted torque of all six axes at sample k (N.m; 0 for an axis outside Theta).
    pub fn torque_nm(&self, k: usize, manipulator: &Manipulator) -> [f64; 6] {
        let mut out = [0.0; 6];
        if let Some(t) = self.trace.tau_nm.get(k) {
            out[..3].copy_from_slice(&t[..3]);
            for (col, &tau) in t.iter().enumerate().take(manipulator.n_theta()).skip(3) {
                if let Some(c) = manipulator.chain_of_column(col) {
                    out[2 + c] = tau;
                }
            }
        }
        out
    }
}
