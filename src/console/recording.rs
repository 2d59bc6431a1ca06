//! What the console records, as `record` messages (the recorder's own thread writes them).

use super::JointView;
use crate::plan::Plan;
use crate::record::*;
use crate::resolve::Progress;

pub const AXIS_NAMES: [&str; 6] = ["theta1", "theta2", "theta3", "delta1", "delta2", "delta3"];

pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

pub fn plan_msg(plan: &Plan, plan_id: &str, now_ns: u64) -> PlanMsg {
    let t = &plan.trace;
    let n = t.n_theta;
    let row = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { (0..t.t_s.len()).map(f).collect() };
    PlanMsg {
        timestamp: Time::from_ns(now_ns),
        plan_id: plan_id.to_string(),
        machine: plan.machine_name(),
        unlocked: plan.unlocked.to_vec(),
        scheme: plan.scheme.to_string(),
        objective: format!(
            "{}: w1*tau/tau_max + w2*kappa/kappa_max, w1 = {}, w2 = {}",
            plan.objective, plan.weights.w_torque, plan.weights.w_kappa
        ),
        decision_variables: plan.x.clone(),
        cost: plan.cost.cost,
        cost_terms: vec![
            CostTerm {
                name: "torque".into(),
                value: plan.cost.torque_term,
                weight: plan.weights.w_torque,
            },
            CostTerm {
                name: "kappa".into(),
                value: plan.cost.kappa_term,
                weight: plan.weights.w_kappa,
            },
        ],
        joint_names: plan.joint_names.clone(),
        t_s: t.t_s.clone(),
        theta_rad: (0..3).map(|i| row(&|k| t.theta_rad[k][i])).collect(),
        delta_m: (0..3).map(|i| row(&|k| t.delta_m[k][i])).collect(),
        tau_nm: (0..n).map(|j| row(&|k| t.tau_nm[k][j])).collect(),
        kappa: t.kappa.clone(),
    }
}

pub fn joint_state_msg(j: &JointView, now_ns: u64) -> JointStateMsg {
    JointStateMsg {
        timestamp: Time::from_ns(now_ns),
        name: AXIS_NAMES.iter().map(|s| s.to_string()).collect(),
        position: j.position.to_vec(),
        velocity: j.velocity.to_vec(),
        effort: j.torque_nm.to_vec(),
        current: j.current_a.to_vec(),
    }
}

pub fn setpoints_msg(j: &JointView, plan_id: &str, now_ns: u64) -> SetpointsMsg {
    SetpointsMsg {
        timestamp: Time::from_ns(now_ns),
        plan_id: plan_id.to_string(),
        t_s: j.t_s,
        name: AXIS_NAMES.iter().map(|s| s.to_string()).collect(),
        position: j.setpoint.to_vec(),
        velocity: vec![],
    }
}

pub fn progress_msg(p: &Progress, now_ns: u64) -> OptimiserProgressMsg {
    OptimiserProgressMsg {
        timestamp: Time::from_ns(now_ns),
        phase: p.phase.to_string(),
        iteration: p.iteration as u64,
        evaluations: p.evaluations as u64,
        best_cost: p.best_cost,
        best_terms: vec![
            CostTerm {
                name: "torque".into(),
                value: p.torque_term,
                weight: 1.0,
            },
            CostTerm {
                name: "kappa".into(),
                value: p.kappa_term,
                weight: 1.0,
            },
        ],
        best_x: p.best_x.clone(),
        elapsed_s: p.elapsed_s,
    }
}

pub fn execution_msg(
    plan_id: &str,
    event: ExecutionEvent,
    start_ns: u64,
    end_ns: u64,
    outcome: &str,
) -> ExecutionMsg {
    ExecutionMsg {
        timestamp: Time::from_ns(end_ns),
        plan_id: plan_id.to_string(),
        event,
        start: Time::from_ns(start_ns),
        end: Time::from_ns(end_ns),
        outcome: outcome.to_string(),
    }
}
