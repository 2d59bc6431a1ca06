//! A plan: machine + task + scheme + decision variables, sampled into joint trajectories with
//! predicted torques and kappa, and the preflight checks that must pass before the rig moves.

use crate::model::{
    Evaluation, Manipulator, Task, Trace, TrajectoryInput, TrajectoryUnreachable, UnlockSet,
    Workspace, evaluate_trajectory,
};
use crate::profile::{AxisKind, Profile};
use crate::resolve::{CostEval, Objective, Problem, SchemeKind, Weights};
use serde::Serialize;

/// The samples of a plan (what the rig streams and the gauges compare against).
pub const PLAN_SAMPLES: usize = 1001;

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
        let mut ws = Workspace::new();
        let mut trace = Trace::default();
        let evaluation = evaluate_trajectory(
            &problem.manipulator,
            &problem.samples,
            |k| problem.scheme.deltas(x, problem.samples.t_s[k]),
            TrajectoryInput {
                count_prismatic: problem.scheme.moves_prismatic(),
            },
            &mut ws,
            Some(&mut trace),
        )?;
        let cost = problem.cost(x, &mut ws);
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

/// One reason a plan may not be executed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckFailure {
    #[error("the trajectory crosses or touches a singularity")]
    Singular,
    #[error("kappa reaches {kappa:.3} at t = {t_s:.3} s, above the singularity limit {limit:.3}")]
    Kappa { kappa: f64, t_s: f64, limit: f64 },
    #[error("{joint} needs {torque_nm:.3} N.m, above the torque limit {limit_nm:.3} N.m")]
    Torque {
        joint: String,
        torque_nm: f64,
        limit_nm: f64,
    },
    #[error("{joint} moves at {rate:.4} {unit}, above the limit {limit:.4} {unit}")]
    Speed {
        joint: String,
        rate: f64,
        limit: f64,
        unit: &'static str,
    },
    #[error(
        "delta{chain} reaches {delta_m:.4} m at t = {t_s:.3} s, outside the stroke [{min:.3}, {max:.3}] m"
    )]
    Stroke {
        chain: usize,
        delta_m: f64,
        t_s: f64,
        min: f64,
        max: f64,
    },
    #[error("the plan is for {plan} but the rig has {rig} unlocked")]
    LockPattern { plan: String, rig: String },
    #[error(
        "{joint} stands at {actual:.4}, the plan starts at {planned:.4} (tolerance {tolerance:.4})"
    )]
    StartPose {
        joint: String,
        actual: f64,
        planned: f64,
        tolerance: f64,
    },
}

/// The checks that depend on the plan and the profile alone.
pub fn preflight(plan: &Plan, profile: &Profile) -> Vec<CheckFailure> {
    let mut out = Vec::new();
    let e = &plan.evaluation;
    let l = &profile.limits;
    if e.singular || !e.max_kappa.is_finite() {
        out.push(CheckFailure::Singular);
    } else if e.max_kappa > l.kappa_limit {
        out.push(CheckFailure::Kappa {
            kappa: e.max_kappa,
            t_s: plan.t_s(e.max_kappa_sample),
            limit: l.kappa_limit,
        });
    }
    for (j, name) in plan.joint_names.iter().enumerate() {
        let tau = e.peak_torque_nm[j];
        if tau.is_nan() || tau > l.torque_limit_nm {
            out.push(CheckFailure::Torque {
                joint: name.clone(),
                torque_nm: tau,
                limit_nm: l.torque_limit_nm,
            });
        }
        let (limit, unit) = if j < 3 {
            (l.revolute_speed_limit_rad_s, "rad/s")
        } else {
            (l.prismatic_speed_limit_m_s, "m/s")
        };
        if e.peak_rate[j].is_nan() || e.peak_rate[j] > limit {
            out.push(CheckFailure::Speed {
                joint: name.clone(),
                rate: e.peak_rate[j],
                limit,
                unit,
            });
        }
    }
    let [lo, hi] = profile.geometry.stroke_m;
    'chains: for c in plan.unlocked.chains() {
        for (k, d) in plan.trace.delta_m.iter().enumerate() {
            let v = d[c - 1];
            if !(lo..=hi).contains(&v) {
                out.push(CheckFailure::Stroke {
                    chain: c,
                    delta_m: v,
                    t_s: plan.t_s(k),
                    min: lo,
                    max: hi,
                });
                continue 'chains;
            }
        }
    }
    out
}

/// The checks against the rig: its lock pattern and where its axes stand (joint units, Theta of
/// all six axes: theta1..3 then delta1..3).
pub fn check_against_rig(
    plan: &Plan,
    profile: &Profile,
    rig_unlocked: UnlockSet,
    rig_position: &[f64; 6],
) -> Vec<CheckFailure> {
    let mut out = Vec::new();
    if rig_unlocked != plan.unlocked {
        out.push(CheckFailure::LockPattern {
            plan: format!("{} {}", plan.machine_name(), plan.unlocked),
            rig: format!("{} {}", rig_unlocked.machine_name(), rig_unlocked),
        });
    }
    let start = plan.start_position();
    for (j, (&actual, &planned)) in rig_position.iter().zip(start.iter()).enumerate() {
        let kind = if j < 3 {
            AxisKind::Revolute
        } else {
            AxisKind::Prismatic
        };
        let tolerance = if j < 3 {
            profile.limits.start_tolerance_rad
        } else {
            profile.limits.start_tolerance_m
        };
        let name = profile
            .axis(kind, (j % 3 + 1) as u8)
            .map_or_else(|| format!("joint {j}"), |a| a.name.clone());
        let mut diff = actual - planned;
        if j < 3 {
            // A revolute motor turns freely: whole turns between the plan and the rig do not count.
            diff -= (diff / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
        if diff.abs() > tolerance {
            out.push(CheckFailure::StartPose {
                joint: name,
                actual,
                planned,
                tolerance,
            });
        }
    }
    out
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
