//! The preflight: the checks a plan must pass before the rig moves, on its own (against the
//! profile's limits) and against the rig (its lock pattern, where its axes stand). Passing
//! them all makes a [`CheckedPlan`], the only thing `Rig::execute` accepts.

use super::Plan;
use crate::model::UnlockSet;
use crate::profile::{AxisKind, Profile};
use std::sync::Arc;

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

impl CheckFailure {
    /// A failure of where the rig stands, not of the plan: going to the start cures it.
    pub fn is_start_pose(&self) -> bool {
        matches!(self, CheckFailure::StartPose { .. })
    }
    /// A failure of the plan itself (the profile's limits), whatever the rig.
    pub fn is_of_plan(&self) -> bool {
        !matches!(
            self,
            CheckFailure::StartPose { .. } | CheckFailure::LockPattern { .. }
        )
    }
}

/// The rig as a check sees it: the lock pattern it holds and where its axes stand (theta1..3
/// rad, delta1..3 m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigStanding {
    pub unlocked: UnlockSet,
    pub position: [f64; 6],
}

/// A plan that passed every check against one rig: its own limits, the rig's lock pattern and
/// the rig's position at its start. Made only by [`CheckedPlan::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedPlan {
    plan: Arc<Plan>,
    unlocked: UnlockSet,
}

impl CheckedPlan {
    /// Every check of `plan` against `profile` and the rig standing at `rig`. Locked prismatic
    /// axes are compared at the plan's own start (they stand where the profile locks them).
    /// The failures come in order: the plan's own, the lock pattern, the start pose.
    pub fn check(
        plan: Arc<Plan>,
        profile: &Profile,
        rig: &RigStanding,
    ) -> Result<CheckedPlan, Vec<CheckFailure>> {
        let mut failures = preflight(&plan, profile);
        let start = plan.start_position();
        let mut position = rig.position;
        for c in 1..=3 {
            if !rig.unlocked.contains(c) {
                position[2 + c] = start[2 + c];
            }
        }
        failures.extend(check_against_rig(&plan, profile, rig.unlocked, &position));
        if failures.is_empty() {
            Ok(CheckedPlan {
                plan,
                unlocked: rig.unlocked,
            })
        } else {
            Err(failures)
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    pub fn shared(&self) -> &Arc<Plan> {
        &self.plan
    }

    /// The lock pattern of the rig it was checked against.
    pub fn unlocked(&self) -> UnlockSet {
        self.unlocked
    }
}
