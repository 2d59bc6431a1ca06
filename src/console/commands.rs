//! What each operator command does to the console: one handler per command, grouped by family
//! (selection, planning, the rig, motion, leaving). A new command is one arm of `command_inner`
//! and its handler here, plus its word in `command.rs`.

use super::{
    Command, Console, Effect, PARETO_RANGE, ParetoSweep, PlatformDof, Refusal, State, refuse,
};
use crate::model::UnlockSet;
use crate::plan::{CheckFailure, CheckedPlan};
use crate::resolve::{Objective, SchemeKind};

type Fx = Vec<Effect>;

impl Console {
    pub(super) fn command_inner(&mut self, cmd: &Command) -> Result<Fx, Refusal> {
        let name = cmd.name();
        let name = name.as_str();
        // e-stop first, in every state.
        if let Command::EStop = cmd {
            return Ok(self.estop("operator e-stop"));
        }
        if self.state == State::EStopped
            && !matches!(cmd, Command::Reset | Command::Quit | Command::Disconnect)
        {
            return Err(refuse(
                name,
                format!("e-stopped ({}); reset first", self.reason),
            ));
        }
        let mut fx = Vec::new();
        let f = &mut fx;
        match cmd {
            Command::Unlock(set) => self.lock_pattern(name, *set, true, f),
            Command::Lock(set) => self.lock_pattern(name, *set, false, f),
            Command::Task(task) => self.task(name, task, f),
            Command::Scheme(kind) => self.scheme(name, *kind, f),
            Command::Objective(o) => self.objective(name, *o, f),
            Command::Weights { w_torque, w_kappa } => self.weights(name, *w_torque, *w_kappa, f),
            Command::Seed(s) => self.seed(name, *s),
            Command::Optimise => self.optimise(name, f),
            Command::Pareto { points } => self.pareto(name, *points, f),
            Command::Choose(k) => self.choose(name, *k, f),
            Command::Cancel => self.cancel(name, f),
            Command::Connect => self.connect(name, f),
            Command::Home => self.home(name, f),
            Command::Reset => self.reset(name, f),
            Command::Disconnect => self.disconnect(name, f),
            Command::Jog { axis, velocity } => self.jog(name, *axis, *velocity, f),
            Command::JogPlatform { dof, velocity } => self.jog_platform(name, *dof, *velocity, f),
            Command::JogStop => self.jog_stop(name, f),
            Command::GoToStart => self.go_to_start(name, f),
            Command::Execute => self.execute(name, f),
            Command::Stop => self.stop(name, f),
            Command::Quit => self.quit_command(f),
            Command::EStop => Ok(()), // handled above
        }?;
        Ok(fx)
    }

    // --- the selection --------------------------------------------------------------------

    fn lock_pattern(
        &mut self,
        name: &str,
        set: UnlockSet,
        unlock: bool,
        fx: &mut Fx,
    ) -> Result<(), Refusal> {
        // The rig holds the pattern it connects with, from the connect on.
        if self.state == State::Connecting {
            let s = self.selection.unlocked;
            return Err(refuse(
                name,
                format!(
                    "connecting: the rig connects as {} {s}; disconnect once connected to change \
                     the lock pattern",
                    s.machine_name()
                ),
            ));
        }
        if self.connected {
            return Err(refuse(
                name,
                "connected: disconnect before changing the lock pattern",
            ));
        }
        self.steady_guard(name)?;
        if self.state == State::Planning {
            return Err(refuse(name, "planning: cancel first"));
        }
        let old = self.selection.unlocked;
        let new = set.chains().fold(old, |u, c| u.with(c, unlock));
        if new != old {
            self.selection.unlocked = new;
            if new.is_empty() {
                self.selection.scheme = SchemeKind::None;
            } else if self.selection.scheme == SchemeKind::None {
                self.selection.scheme = SchemeKind::Prepositioning;
            }
            self.selection_changed(fx);
        }
        self.messages
            .push(format!("machine {}", new.machine_name()));
        Ok(())
    }

    fn task(&mut self, name: &str, task: &str, fx: &mut Fx) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        if self.selection.task != task {
            self.selection.task = task.to_string();
            self.selection_changed(fx);
        }
        Ok(())
    }

    fn scheme(&mut self, name: &str, kind: SchemeKind, fx: &mut Fx) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        if self.selection.unlocked.is_empty() && kind != SchemeKind::None {
            return Err(refuse(
                name,
                "no prismatic axis is unlocked: the 3RRR has no scheme but none",
            ));
        }
        if self.selection.scheme != kind {
            self.selection.scheme = kind;
            self.selection_changed(fx);
        }
        Ok(())
    }

    fn objective(&mut self, name: &str, o: Objective, fx: &mut Fx) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        if self.selection.objective != o {
            self.selection.objective = o;
            self.selection_changed(fx);
        }
        Ok(())
    }

    fn weights(&mut self, name: &str, w1: f64, w2: f64, fx: &mut Fx) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        self.selection.weights.w_torque = w1;
        self.selection.weights.w_kappa = w2;
        self.selection_changed(fx);
        Ok(())
    }

    fn seed(&mut self, name: &str, seed: u64) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        self.selection.seed = seed;
        Ok(())
    }

    // --- planning -------------------------------------------------------------------------

    fn optimise(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        self.steady_guard(name)?;
        self.idle_guard(name)?;
        self.plan = None;
        self.checks.clear();
        self.progress = None;
        self.history.clear();
        self.planning_error = None;
        fx.push(Effect::StartOptimiser(self.selection.clone()));
        self.go(State::Planning, "optimising", fx);
        Ok(())
    }

    fn pareto(&mut self, name: &str, points: usize, fx: &mut Fx) -> Result<(), Refusal> {
        self.steady_guard(name)?;
        self.idle_guard(name)?;
        if !PARETO_RANGE.contains(&points) {
            return Err(refuse(
                name,
                format!(
                    "{points} weight pairs: expected {}..={}",
                    PARETO_RANGE.start(),
                    PARETO_RANGE.end()
                ),
            ));
        }
        // The sweep leaves the selection and its plan as they are.
        self.pareto = ParetoSweep {
            id: self.pareto.id + 1,
            total: points,
            points: Vec::new(),
            running: true,
            selection: Some(self.selection.clone()),
        };
        fx.push(Effect::StartPareto {
            id: self.pareto.id,
            selection: self.selection.clone(),
            points,
        });
        self.go(
            State::Planning,
            format!("Pareto sweep over {points} weight pairs"),
            fx,
        );
        Ok(())
    }

    /// Optimum `k` of the last sweep becomes the plan: the selection takes its weights and the
    /// optimum's decision variables are sampled as `optimise` samples its own.
    fn choose(&mut self, name: &str, k: usize, fx: &mut Fx) -> Result<(), Refusal> {
        self.planning_guard(name)?;
        self.idle_guard(name)?;
        let sweep = &self.pareto;
        let Some(swept) = sweep.selection.clone() else {
            return Err(refuse(name, "no Pareto sweep yet: P sweeps"));
        };
        let Some(p) = sweep.points.get(k) else {
            return Err(refuse(
                name,
                format!(
                    "the sweep has {} optima; expected 1..={}",
                    sweep.points.len(),
                    sweep.points.len()
                ),
            ));
        };
        if !p.feasible() {
            return Err(refuse(name, format!("optimum {} is infeasible", k + 1)));
        }
        let s = &self.selection;
        if (s.unlocked, &s.task, s.scheme) != (swept.unlocked, &swept.task, swept.scheme) {
            return Err(refuse(
                name,
                "the axes, task or scheme changed since the sweep: sweep again (P)",
            ));
        }
        let (w1, w2, x) = (p.w_torque, p.w_kappa, p.x.clone());
        let mut sel = swept;
        sel.weights.w_torque = w1;
        sel.weights.w_kappa = w2;
        sel.objective = Objective::Weighted;
        self.selection = sel.clone();
        self.plan = None;
        self.checks.clear();
        self.planning_error = None;
        fx.push(Effect::BuildPlan { selection: sel, x });
        self.go(
            State::Planning,
            format!(
                "Pareto optimum {} (w1 {w1:.2}, w2 {w2:.2}) as the plan",
                k + 1
            ),
            fx,
        );
        Ok(())
    }

    fn cancel(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        if self.state != State::Planning {
            return Err(refuse(name, "nothing to cancel: not planning"));
        }
        fx.push(Effect::CancelOptimiser);
        Ok(())
    }

    // --- the rig --------------------------------------------------------------------------

    fn connect(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        if self.connected {
            return Err(refuse(name, "already connected"));
        }
        self.steady_guard(name)?;
        self.idle_guard(name)?;
        fx.push(Effect::Connect(self.selection.unlocked));
        self.go(State::Connecting, "connecting", fx);
        Ok(())
    }

    fn home(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        self.rig_idle_guard(name)?;
        fx.push(Effect::Home);
        self.go(State::Homing, "homing", fx);
        Ok(())
    }

    fn reset(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        if !matches!(self.state, State::Faulted | State::EStopped) {
            return Err(refuse(name, format!("nothing to reset ({})", self.state)));
        }
        if self.connected {
            fx.push(Effect::FaultReset);
        } else {
            self.clear_faults();
            let to = self.resting();
            self.go(to, "reset", fx);
        }
        Ok(())
    }

    fn disconnect(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        if !self.connected {
            return Err(refuse(name, "not connected"));
        }
        if self.state.is_motion() {
            return Err(refuse(name, format!("{}: stop first", self.state)));
        }
        fx.push(Effect::Disconnect);
        // The rig closes in the background; the console no longer drives it.
        self.connected = false;
        self.homed = false;
        self.rig_unlocked = None;
        let to = self.resting();
        self.go(to, "disconnected by the operator", fx);
        Ok(())
    }

    // --- motion ---------------------------------------------------------------------------

    fn jog(&mut self, name: &str, axis: usize, velocity: f64, fx: &mut Fx) -> Result<(), Refusal> {
        self.jog_guard(name)?;
        if axis >= 6 {
            return Err(refuse(
                name,
                format!("axis {axis} does not exist: 1..6 (theta1..3, delta1..3)"),
            ));
        }
        if axis >= 3 && !self.machine().contains(axis - 2) {
            return Err(refuse(
                name,
                format!("axis {} (delta{}) is locked", axis + 1, axis - 2),
            ));
        }
        // The jog limit, or the joint's speed limit where that is lower.
        let l = &self.profile.limits;
        let (jog, speed, unit) = if axis < 3 {
            (
                (l.jog_revolute_rad_s, "jog_revolute_rad_s"),
                (l.revolute_speed_limit_rad_s, "revolute_speed_limit_rad_s"),
                "rad/s",
            )
        } else {
            (
                (l.jog_prismatic_m_s, "jog_prismatic_m_s"),
                (l.prismatic_speed_limit_m_s, "prismatic_speed_limit_m_s"),
                "m/s",
            )
        };
        let (limit, key) = if speed.0 < jog.0 { speed } else { jog };
        jog_speed_guard(name, velocity, limit, unit, key)?;
        fx.push(Effect::Jog { axis, velocity });
        self.go(State::Jogging, "jogging", fx);
        Ok(())
    }

    fn jog_platform(
        &mut self,
        name: &str,
        dof: PlatformDof,
        velocity: f64,
        fx: &mut Fx,
    ) -> Result<(), Refusal> {
        self.jog_guard(name)?;
        let l = &self.profile.limits;
        let (limit, unit, key) = match dof {
            PlatformDof::Alpha => (l.jog_platform_rad_s, "rad/s", "jog_platform_rad_s"),
            PlatformDof::X | PlatformDof::Y => (l.jog_platform_m_s, "m/s", "jog_platform_m_s"),
        };
        jog_speed_guard(name, velocity, limit, unit, key)?;
        fx.push(Effect::JogPlatform { dof, velocity });
        self.go(State::Jogging, "jogging the platform", fx);
        Ok(())
    }

    fn jog_stop(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        // A jog key's release when the jog has already ended (the dead-man, a refusal) stops
        // nothing and is no refusal: stopping is always allowed.
        let _ = name;
        if self.state == State::Jogging {
            fx.push(Effect::JogStop);
        }
        Ok(())
    }

    fn go_to_start(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        self.rig_idle_guard(name)?;
        if !self.homed {
            return Err(refuse(name, "not homed: home first"));
        }
        let plan = self
            .plan
            .clone()
            .ok_or_else(|| refuse(name, "no plan yet"))?;
        let rig = self
            .rig_standing()
            .ok_or_else(|| refuse(name, "not connected"))?;
        // Everything but where the rig stands must pass: the move to the start cures that.
        if let Err(failures) = CheckedPlan::check(plan.clone(), &self.profile, &rig)
            && let Some(f) = failures.iter().find(|f| !f.is_start_pose())
        {
            return Err(refuse(name, plan_refusal(f)));
        }
        fx.push(Effect::PlanMoveToStart {
            target: plan,
            from: self.joints.position,
        });
        self.move_to_start_s = None;
        self.go(State::Moving, "moving to the start pose", fx);
        Ok(())
    }

    fn execute(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        let plan = self
            .plan
            .clone()
            .ok_or_else(|| refuse(name, "no plan yet"))?;
        if !self.connected {
            return Err(refuse(name, "not connected"));
        }
        self.rig_idle_guard(name)?;
        if !self.homed {
            return Err(refuse(name, "not homed: home first"));
        }
        let rig = self
            .rig_standing()
            .ok_or_else(|| refuse(name, "not connected"))?;
        let checked = CheckedPlan::check(plan, &self.profile, &rig).map_err(|failures| {
            refuse(
                name,
                failures.first().map_or_else(String::new, |f| {
                    if f.is_start_pose() {
                        format!("{f}; go to start first")
                    } else {
                        plan_refusal(f)
                    }
                }),
            )
        })?;
        self.measured_run = Some(super::MeasuredRun {
            plan: checked.shared().clone(),
            samples: super::RunSamples::default(),
        });
        fx.push(Effect::Execute(checked));
        self.go(State::Executing, "executing", fx);
        Ok(())
    }

    fn stop(&mut self, name: &str, fx: &mut Fx) -> Result<(), Refusal> {
        if !self.state.is_motion() {
            return Err(refuse(name, "nothing is moving"));
        }
        fx.push(Effect::Stop);
        self.go(State::Stopping, "operator stop", fx);
        Ok(())
    }

    // --- leaving --------------------------------------------------------------------------

    fn quit_command(&mut self, fx: &mut Fx) -> Result<(), Refusal> {
        // Stop motion and close the rig before leaving.
        if self.state.is_motion() {
            fx.push(Effect::EStop("quit while moving".into()));
        }
        if self.connected {
            fx.push(Effect::Disconnect);
        }
        if self.state == State::Planning {
            fx.push(Effect::CancelOptimiser);
            self.pareto.running = false;
        }
        self.quit = true;
        fx.push(Effect::Quit);
        Ok(())
    }

    // --- guards ---------------------------------------------------------------------------

    /// Nothing under way (planning, connecting, moving ...).
    fn idle_guard(&self, name: &str) -> Result<(), Refusal> {
        if self.state.is_transient() {
            return Err(refuse(name, format!("busy ({})", self.state)));
        }
        Ok(())
    }

    fn planning_guard(&self, name: &str) -> Result<(), Refusal> {
        self.steady_guard(name)?;
        if self.state == State::Planning {
            return Err(refuse(name, "planning: cancel first"));
        }
        if self.state == State::Executing {
            return Err(refuse(name, "executing: stop first"));
        }
        Ok(())
    }

    /// Neither moving nor faulted: what changes the plan, the lock pattern or the connection
    /// waits until the rig stands still and every fault is acknowledged.
    fn steady_guard(&self, name: &str) -> Result<(), Refusal> {
        if self.state == State::Faulted {
            return Err(refuse(
                name,
                format!("faulted ({}); reset first", self.reason),
            ));
        }
        if self.state.is_motion() {
            return Err(refuse(
                name,
                format!("{}: the rig is moving; stop first", self.state),
            ));
        }
        Ok(())
    }

    fn rig_idle_guard(&self, name: &str) -> Result<(), Refusal> {
        if !self.connected {
            return Err(refuse(name, "not connected"));
        }
        match self.state {
            State::Faulted => Err(refuse(
                name,
                format!("faulted ({}); reset first", self.reason),
            )),
            s if s.is_transient() => Err(refuse(name, format!("busy ({s})"))),
            _ => Ok(()),
        }
    }

    fn jog_guard(&self, name: &str) -> Result<(), Refusal> {
        if self.state == State::Jogging {
            return Ok(()); // a repeated jog command keeps the dead-man alive
        }
        self.rig_idle_guard(name)?;
        if !self.homed {
            return Err(refuse(name, "not homed: home first"));
        }
        Ok(())
    }
}

/// How a check failure refuses a motion command.
fn plan_refusal(f: &CheckFailure) -> String {
    if f.is_of_plan() {
        format!("the plan failed its checks: {f}")
    } else {
        f.to_string()
    }
}

/// A jog faster than the profile's jog limit is refused, not attempted.
fn jog_speed_guard(
    name: &str,
    velocity: f64,
    limit: f64,
    unit: &str,
    key: &str,
) -> Result<(), Refusal> {
    if velocity.is_finite() && velocity.abs() <= limit {
        return Ok(());
    }
    Err(refuse(
        name,
        format!(
            "{} {unit} is beyond the jog limit {limit} {unit} (limits.{key})",
            crate::profile::readable(velocity)
        ),
    ))
}
