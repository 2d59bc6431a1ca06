//! What a motion command would do, told before it is done: the faces ask the operator with it
//! (the TUI's `g`, `e` and `h` confirmations). The preview applies the command to a copy of the
//! console, so it is refused exactly when the command would be, for the same reason.

use super::{Command, Console, Effect, Refusal};
use crate::plan::Plan;
use crate::plan::transfer::{transfer_duration_s, transfer_plan};
use crate::profile::{AxisKind, Profile};

/// What will move, in lines for the screen.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionPreview {
    /// "execute the plan", "move to the start pose", "home every axis".
    pub title: String,
    /// The plan (machine, task, scheme) and how long the motion takes.
    pub summary: Vec<String>,
    /// One line per axis that moves: its name, its travel and its peak speed, with units.
    pub axes: Vec<String>,
}

impl Console {
    /// What `cmd` would move. `Ok(None)`: it moves nothing that needs asking (not a motion
    /// command, or a homing by actual position, which only sets the position counter).
    pub fn preview(&self, cmd: &Command) -> Result<Option<MotionPreview>, Refusal> {
        if !matches!(cmd, Command::Home | Command::GoToStart | Command::Execute) {
            return Ok(None);
        }
        let mut probe = self.clone();
        let fx = probe.command(cmd)?;
        let p = &self.profile;
        Ok(fx.iter().find_map(|e| match e {
            Effect::Execute(checked) => {
                let mut pv = plan_preview("execute the plan", checked.plan(), p);
                if let Some(Ok(pf)) = self.preflight() {
                    pv.summary.push(pf.text());
                }
                Some(pv)
            }
            Effect::PlanMoveToStart { target, from } => {
                Some(match transfer_plan(p, target, from) {
                    Ok(t) => {
                        let mut pv = plan_preview("move to the start pose", &t, p);
                        pv.summary[0] = format!("to the start of {}", plan_words(target));
                        pv.summary[1] = format!(
                            "takes {:.1} s at the approach speeds (limits.approach_*)",
                            transfer_duration_s(&t)
                        );
                        pv
                    }
                    // The session will say so too; the operator sees why before choosing.
                    Err(e) => MotionPreview {
                        title: "move to the start pose".into(),
                        summary: vec![format!("cannot be planned: {e}")],
                        axes: Vec::new(),
                    },
                })
            }
            Effect::Home => home_preview(p),
            _ => None,
        }))
    }
}

/// "PRRR+2RRR, paper-line, ongoing".
fn plan_words(plan: &Plan) -> String {
    format!(
        "{}, task {}, scheme {}",
        plan.machine_name(),
        plan.task,
        plan.scheme
    )
}

fn plan_preview(title: &str, plan: &Plan, profile: &Profile) -> MotionPreview {
    let t = &plan.trace;
    let n = t.t_s.len();
    let mut axes = Vec::new();
    for (j, name) in ["theta1", "theta2", "theta3"].iter().enumerate() {
        let peak = t.theta_dot.iter().fold(0.0_f64, |m, v| m.max(v[j].abs()));
        let travel = t.theta_rad.last().map_or(0.0, |e| e[j]) - t.theta_rad[0][j];
        axes.push(format!(
            "{name:<7} {:+.3} rad  peak {:.3} rad/s (limit {})",
            travel, peak, profile.limits.revolute_speed_limit_rad_s
        ));
    }
    for c in plan.unlocked.chains() {
        let peak = t
            .delta_dot
            .iter()
            .fold(0.0_f64, |m, v| m.max(v[c - 1].abs()));
        let travel = t.delta_m.last().map_or(0.0, |e| e[c - 1]) - t.delta_m[0][c - 1];
        axes.push(format!(
            "delta{c:<2} {:+.4} m  peak {:.4} m/s (limit {})",
            travel, peak, profile.limits.prismatic_speed_limit_m_s
        ));
    }
    if n == 0 {
        axes.clear();
    }
    MotionPreview {
        title: title.into(),
        summary: vec![
            plan_words(plan),
            format!("takes {:.2} s", plan.duration_s()),
        ],
        axes,
    }
}

/// CiA 402 "actual position" homing (35 on the EPOS2, 37 in CiA 402 2016 and on the EPOS4):
/// the drive takes its present position as the home and nothing moves.
fn homing_moves(method: i8) -> bool {
    !matches!(method, 35 | 37)
}

fn home_preview(profile: &Profile) -> Option<MotionPreview> {
    let moving: Vec<_> = profile
        .axis
        .iter()
        .filter(|a| homing_moves(a.homing_method))
        .collect();
    if moving.is_empty() {
        return None;
    }
    Some(MotionPreview {
        title: "home every axis".into(),
        summary: vec![format!(
            "{} of {} axes search their home; the others take their present position",
            moving.len(),
            profile.axis.len()
        )],
        axes: moving
            .iter()
            .map(|a| {
                let unit = match a.kind {
                    AxisKind::Revolute => "rad",
                    AxisKind::Prismatic => "m",
                };
                format!(
                    "{:<7} method {}  {} rpm, current limit {} mA, home at {} {unit}",
                    a.name,
                    a.homing_method,
                    a.homing_speed_rpm,
                    a.homing_current_ma,
                    a.home_position
                )
            })
            .collect(),
    })
}
