//! What each outcome the driver reports does to the console.

use super::{Console, Effect, Event, State};
use crate::plan::CheckedPlan;
use crate::plan::transfer::transfer_duration_s;
use std::sync::Arc;

type Fx = Vec<Effect>;

impl Console {
    pub(super) fn event_inner(&mut self, ev: Event) -> Fx {
        let mut fx = Vec::new();
        match ev {
            Event::Progress(p) => {
                self.history.push((p.evaluations, p.best_cost));
                self.progress = Some(p);
            }
            Event::Planned(r) => {
                if self.state != State::Planning || self.pareto.running {
                    return fx; // a late result after an e-stop or cancel
                }
                match r {
                    Ok(plan) => {
                        self.planning_error = None;
                        self.checks = crate::plan::preflight(&plan, &self.profile);
                        let msg = if self.checks.is_empty() {
                            format!("plan ready: cost {:.4}", plan.cost.cost)
                        } else {
                            format!("plan refused by its checks: {}", self.checks[0])
                        };
                        self.messages.push(msg.clone());
                        self.plan = Some(Arc::new(*plan));
                        let to = if self.connected {
                            self.resting()
                        } else {
                            State::Planned
                        };
                        self.go(to, msg, &mut fx);
                    }
                    Err(e) => {
                        self.messages.push(format!("planning failed: {e}"));
                        let to = self.resting();
                        self.go(to, format!("planning failed: {e}"), &mut fx);
                        self.planning_error = Some(e);
                    }
                }
            }
            Event::Preflight(cost, p) => self.preflight = Some((cost, p)),
            Event::ParetoPoint(id, p) => {
                if id == self.pareto.id && self.pareto.running {
                    self.pareto.points.push(p);
                }
            }
            Event::ParetoDone(id, r) => {
                if id != self.pareto.id || !self.pareto.running {
                    return fx; // an older sweep, or one stopped by an e-stop
                }
                self.pareto.running = false;
                let msg = match r {
                    Ok(()) => format!(
                        "Pareto sweep done: {} points, {} on the front",
                        self.pareto.points.len(),
                        self.pareto.front().iter().filter(|f| **f).count()
                    ),
                    Err(e) => format!(
                        "Pareto sweep ended after {} of {} points: {e}",
                        self.pareto.points.len(),
                        self.pareto.total
                    ),
                };
                self.messages.push(msg.clone());
                if self.state == State::Planning {
                    let to = self.resting();
                    self.go(to, msg, &mut fx);
                }
            }
            Event::Connected(r) => match r {
                Ok(held) => {
                    self.connected = true;
                    self.homed = false;
                    self.rig_unlocked = Some(held);
                    if held != self.selection.unlocked {
                        self.messages.push(format!(
                            "warning: the rig holds {} {held}, not the selection's {}",
                            held.machine_name(),
                            self.selection.unlocked
                        ));
                    }
                    if self.state == State::Connecting {
                        self.go(State::Connected, "connected", &mut fx);
                    }
                }
                Err(e) => {
                    self.faults.push(e.to_string());
                    // Faulted until reset: the operator acknowledges what the bus said.
                    if self.state == State::Connecting {
                        self.go(State::Faulted, format!("connect failed: {e}"), &mut fx);
                    }
                }
            },
            Event::Homed(r) => self.finish_motion(r.map(|()| "homed"), true, &mut fx),
            Event::JogEnded(r) => self.finish_motion(r.map(|()| "jog ended"), false, &mut fx),
            Event::MoveToStartPlanned(r) => match r {
                // Stopped or e-stopped while it was planned: it does not run.
                Ok(_) if self.state != State::Moving => {}
                Ok(transfer) => {
                    let checked = self
                        .rig_standing()
                        .map(|rig| CheckedPlan::check(Arc::new(*transfer), &self.profile, &rig));
                    match checked {
                        Some(Ok(c)) => {
                            // Said before it starts: the operator knows how long to wait.
                            let d = transfer_duration_s(c.plan());
                            self.move_to_start_s = Some(d);
                            self.reason = move_to_start_text(d);
                            self.messages.push(self.reason.clone());
                            fx.push(Effect::MoveToStart(c));
                        }
                        Some(Err(failures)) => {
                            let why = failures.first().map_or_else(String::new, |f| f.to_string());
                            self.fault(format!("move to start refused: {why}"), &mut fx);
                        }
                        None => self.fault("move to start: not connected".into(), &mut fx),
                    }
                }
                Err(e) => self.fault(e.to_string(), &mut fx),
            },
            Event::MovedToStart(r) => {
                self.finish_motion(r.map(|()| "at the start pose"), false, &mut fx)
            }
            Event::Executed(r) => match r {
                Ok(ex) => {
                    let worst = ex.measured_peak_nm.iter().cloned().fold(0.0, f64::max);
                    self.last_execution = Some(ex);
                    if self.state == State::Executing {
                        self.go(
                            State::Done,
                            format!("done: measured peak {worst:.4} N.m"),
                            &mut fx,
                        );
                    }
                }
                Err(e) => self.fault(e.to_string(), &mut fx),
            },
            Event::Stopped(reason) => {
                if matches!(
                    self.state,
                    State::Stopping
                        | State::Executing
                        | State::Moving
                        | State::Jogging
                        | State::Homing
                ) {
                    let to = self.resting();
                    self.go(to, format!("stopped: {reason}"), &mut fx);
                }
            }
            Event::Fault(reason) => self.fault(reason, &mut fx),
            Event::Joints(j) => {
                // Along the execution, on the plan's time axis: measured beside predicted.
                if let (State::Executing, Some(t), Some(run)) =
                    (self.state, j.t_plan_s, self.measured_run.as_mut())
                    && t.is_finite()
                    && run.samples.last().is_none_or(|s| t > s.t_plan_s)
                    && run.samples.len() < super::MeasuredRun::MAX_SAMPLES
                {
                    run.samples.push(super::MeasuredSample {
                        t_plan_s: t,
                        torque_nm: j.torque_nm,
                        position: j.position,
                    });
                }
                self.joints = j;
            }
            Event::MotionProgress(m) => {
                if matches!(self.state, State::Moving | State::Executing) {
                    self.motion = Some(m);
                }
            }
            Event::ResetDone(r) => match r {
                Ok(()) => {
                    self.clear_faults();
                    let to = self.resting();
                    self.go(to, "reset", &mut fx);
                }
                Err(e) => self.messages.push(format!("reset failed: {e}")),
            },
            Event::Notice(text) => self.messages.push(format!("warning: {text}")),
            Event::Disconnected(reason) => {
                self.connected = false;
                self.homed = false;
                self.rig_unlocked = None;
                if !matches!(self.state, State::EStopped | State::Faulted) {
                    let to = self.resting();
                    self.go(to, format!("disconnected: {reason}"), &mut fx);
                }
            }
        }
        fx
    }

    fn finish_motion<E: std::fmt::Display>(
        &mut self,
        r: Result<&str, E>,
        homing: bool,
        fx: &mut Fx,
    ) {
        match r {
            Ok(msg) => {
                if homing {
                    self.homed = true;
                }
                if self.state.is_motion() {
                    let to = self.resting();
                    self.go(to, msg, fx);
                }
            }
            Err(e) => self.fault(e.to_string(), fx),
        }
    }

    fn fault(&mut self, reason: String, fx: &mut Fx) {
        self.faults.push(reason.clone());
        if self.state == State::EStopped {
            return; // e-stop stays until reset
        }
        self.go(State::Faulted, reason, fx);
    }
}

/// What the console says of a move to the start of `duration_s` before it starts.
pub fn move_to_start_text(duration_s: f64) -> String {
    format!("moving to the start pose: {duration_s:.1} s")
}
