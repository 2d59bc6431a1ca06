//! Motion: jog (profile velocity, dead-man), rest-to-rest moves and plan execution
//! (trajectory streaming with a synchronous start), and the controlled halt.

use std::f64::consts::TAU;
use std::time::Duration;

use super::{Class, Core, HALT_TIMEOUT, Jog, Motion, STANDSTILL_RPM, STATUS_SETTLE, secs};
use crate::canopen::cia402::{Mode, controlword as cw};
use crate::canopen::epos::{DrivePoint, DriveTrajectory, TrajectoryStreamer};
use crate::profile::AxisKind;
use crate::rig::trajectory::rest_to_rest_trajectory;
use crate::rig::{
    ExecutionReport, JOG_TIMEOUT_MS, MotionSpec, PROFILE_ACCELERATION_RPM_S, RigError, RigEvent,
    RigState,
};

/// A position older than this many SYNC periods does not confirm where a drive stands.
const FEEDBACK_FRESH_SYNCS: u32 = 3;

impl Core {
    pub(super) async fn jog(&mut self, axis: usize, velocity: f64) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        if axis >= 6 {
            return Err(RigError::Refused(format!("no axis {axis} (0..6)")));
        }
        let a = self.axis(axis).clone();
        if !a.active {
            return Err(RigError::Refused(format!(
                "{} is locked in this lock pattern ({})",
                a.label(),
                self.cfg.unlocked.machine_name()
            )));
        }
        let rpm = a.units.to_rpm(velocity);
        if !rpm.is_finite() || rpm.abs() > f64::from(a.max_rpm) {
            return Err(RigError::Refused(format!(
                "{}: jog velocity {velocity} ({rpm:.0} rpm) above the motor limit {} rpm",
                a.label(),
                a.max_rpm
            )));
        }
        let f = self.layouts[axis].velocity_frame(rpm.round() as i32);
        if self.jog.as_ref().map(|j| j.axis) != Some(axis) {
            if let Some(j) = self.jog.take() {
                self.jog_halt(j.axis, "jog moved to another axis".into())
                    .await?;
            }
            // The target velocity first: enabled in profile velocity mode, a drive runs at
            // once at whatever 0x60FF holds, and a fault leaves the last jog's there (jogging
            // back out of a jam went forwards into it for a tick).
            self.send(f, Class::Normal).await?;
            let mut set = vec![(axis, Mode::ProfileVelocity)];
            set.extend(self.holds());
            self.enable(&set).await?;
            self.axes[axis].hold = None;
        } else {
            self.send(f, Class::Normal).await?;
        }
        if self.axes[axis].last_cw != cw::ENABLE_OPERATION_CMD {
            self.controlword(axis, cw::ENABLE_OPERATION_CMD, Mode::ProfileVelocity)
                .await?;
        }
        self.jog = Some(Jog {
            axis,
            deadline: self.now() + Duration::from_millis(JOG_TIMEOUT_MS),
        });
        self.set_state(RigState::Jogging);
        Ok(())
    }

    pub(super) async fn jog_halt(&mut self, axis: usize, reason: String) -> Result<(), RigError> {
        self.jog = None;
        let f = self.layouts[axis].velocity_frame(0);
        let r1 = self.send(f, Class::Normal).await;
        let r2 = self
            .controlword(axis, cw::PV_HALT, Mode::ProfileVelocity)
            .await;
        self.emit(RigEvent::Stopped { reason });
        if !self.tripped {
            let s = self.idle_state();
            self.set_state(s);
        }
        r1.and(r2)
    }

    pub(super) fn refuse_unless_homed(&self) -> Result<(), RigError> {
        self.refuse_if_tripped()?;
        if !self.homed {
            return Err(RigError::Refused("not homed: home first".into()));
        }
        Ok(())
    }

    pub(super) async fn move_to(
        &mut self,
        target: [f64; 6],
        duration_s: f64,
    ) -> Result<(), RigError> {
        self.refuse_unless_homed()?;
        if !(duration_s > 0.0 && duration_s.is_finite()) {
            return Err(RigError::Refused(format!(
                "move duration {duration_s} s is not positive"
            )));
        }
        let mut axes: [Option<DriveTrajectory>; 6] = Default::default();
        for i in self.active() {
            let a = self.axis(i);
            let from = self.axes[i].hold.unwrap_or(self.axes[i].position);
            axes[i] = Some(
                rest_to_rest_trajectory(a, from, target[i], duration_s, self.cfg.ipm_record_ms)
                    .map_err(RigError::from)?,
            );
        }
        let spec = MotionSpec {
            axes,
            duration_s: (duration_s * 1000.0).round().max(1.0) / 1000.0,
            what: "move".into(),
        };
        self.run_motion(spec, RigState::Moving).await.map(|_| ())
    }

    pub(super) async fn execute(
        &mut self,
        spec: MotionSpec,
        start: [f64; 6],
    ) -> Result<ExecutionReport, RigError> {
        self.refuse_unless_homed()?;
        let mut spec = spec;
        for i in self.active() {
            let p = self.axes[i].position;
            let tol = self.cfg.start_tolerance[i];
            let mut diff = p - start[i];
            if self.axis(i).kind == AxisKind::Revolute {
                // Whole turns apart is the same arm pose: shift the trajectory there.
                let turns = (diff / TAU).round();
                diff -= turns * TAU;
                if turns != 0.0
                    && let Some(t) = spec.axes[i].take()
                {
                    let shift = self.axis(i).units.to_qc(turns * TAU).round() as i32;
                    let pts = t
                        .points()
                        .iter()
                        .map(|p| DrivePoint {
                            position_qc: p.position_qc.saturating_add(shift),
                            ..*p
                        })
                        .collect();
                    spec.axes[i] =
                        Some(DriveTrajectory::new(pts).map_err(|e| RigError::Trajectory {
                            axis: self.axis(i).label(),
                            reason: e.to_string(),
                        })?);
                }
            }
            if diff.abs() > tol {
                return Err(RigError::Refused(format!(
                    "{} stands at {p:.4}, the plan starts at {:.4} (tolerance {tol}): move_to the start first",
                    self.axis(i).label(),
                    start[i]
                )));
            }
        }
        self.run_motion(spec, RigState::Executing).await
    }

    pub(super) async fn run_motion(
        &mut self,
        spec: MotionSpec,
        state: RigState,
    ) -> Result<ExecutionReport, RigError> {
        self.jog = None;
        self.set_state(state);
        let moving: Vec<usize> = (0..6)
            .filter(|&i| spec.axes[i].is_some() && self.axis(i).active)
            .collect();
        for &i in &moving {
            let start_qc = spec.axes[i]
                .as_ref()
                .map_or(0, |t| t.points()[0].position_qc);
            let writes = self.axis(i).drive.writes_before_enable(start_qc);
            self.sdo_writes(i, &writes).await?;
        }
        let mut set: Vec<(usize, Mode)> = moving
            .iter()
            .map(|&i| (i, self.axis(i).drive.streaming_mode()))
            .collect();
        set.extend(self.holds());
        self.enable(&set).await?;
        for &i in &moving {
            let writes = self.axis(i).drive.writes_before_streaming();
            self.sdo_writes(i, &writes).await?;
        }
        // The start goes out right after the streamers are built: the first SYNC after it
        // comes this long after.
        let now = self.now();
        let first_sync_in_ms = self
            .sync
            .as_ref()
            .and_then(|s| s.next_deadline())
            .map_or(0.0, |d| secs(d.saturating_sub(now)) * 1000.0);
        let mut streamers: [Option<Box<dyn TrajectoryStreamer + Send>>; 6] = Default::default();
        let mut trajectories: [Option<DriveTrajectory>; 6] = Default::default();
        for &i in &moving {
            let a = self.axis(i).clone();
            let traj = spec.axes[i].clone().expect("moving axes have trajectories");
            let cob = self.layouts[i].rpdo2.cob_id;
            let s = a
                .drive
                .streamer(
                    cob,
                    &traj,
                    self.cfg.sync_period_ms,
                    a.units.qc_per_motor_rev,
                    first_sync_in_ms,
                )
                .map_err(|e| RigError::Trajectory {
                    axis: a.label(),
                    reason: e.to_string(),
                })?;
            streamers[i] = Some(s);
            trajectories[i] = Some(traj);
        }
        let mut prime = Vec::new();
        for s in streamers.iter_mut().flatten() {
            prime.extend(s.prime());
        }
        self.motion = Some(Motion {
            trajectories,
            streamers,
            start: None,
            duration_s: spec.duration_s,
            peak_torque: [0.0; 6],
            peak_fe: [0.0; 6],
            samples: 0,
            ip_seen: [false; 6],
        });
        for f in prime {
            self.send(f, Class::Normal).await?;
        }
        // Synchronous start: the start controlwords go out back to back.
        for &i in &moving {
            let drive = self.axis(i).drive;
            self.controlword(i, drive.start_controlword(), drive.streaming_mode())
                .await?;
        }
        let start = self.now();
        if let Some(m) = self.motion.as_mut() {
            m.start = Some(start);
        }
        self.log(format!("{} started ({:.3} s)", spec.what, spec.duration_s));
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        let latency = moving
            .iter()
            .map(|&i| self.axis(i).drive.stream_latency_periods())
            .max()
            .unwrap_or(1);
        let end = start + Duration::from_secs_f64(spec.duration_s) + period * latency;
        let give_up = end + Duration::from_secs(1);
        loop {
            if self.stop_requested() {
                return self.halt_motion(&moving, start).await;
            }
            let now = self.now();
            let finished = self
                .motion
                .as_ref()
                .is_some_and(|m| m.streamers.iter().flatten().all(|s| s.is_finished()));
            if now >= end && finished {
                break;
            }
            if now >= give_up {
                let i = moving[0];
                let f = self.axis_fault(
                    i,
                    "trajectory streaming: the drives stopped asking for records".into(),
                    None,
                );
                return Err(self.trip(f, false).await);
            }
            self.op_deadline = Some(if now < end { end } else { give_up });
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
        self.confirm_end(&moving, start, give_up).await?;
        let m = self.motion.take().expect("motion running");
        for &i in &moving {
            let mode = self.axis(i).drive.streaming_mode();
            // Bit 4 low: leave IP mode at rest on the final record.
            self.controlword(i, cw::ENABLE_OPERATION_CMD, mode).await?;
            let u = self.axis(i).units;
            let last = m.trajectories[i]
                .as_ref()
                .and_then(|t| t.points().last().copied())
                .map(|p| u.from_qc(f64::from(p.position_qc)));
            self.axes[i].hold = last;
        }
        let report = ExecutionReport {
            duration_s: secs(self.now() - start),
            peak_measured_torque_nm: m.peak_torque,
            peak_following_error: m.peak_fe,
            samples: m.samples,
            streamed: None,
        };
        self.log(format!(
            "{} done in {:.3} s, {} samples",
            spec.what, report.duration_s, report.samples
        ));
        Ok(report)
    }

    /// Why axis `i` has not confirmed the end of the motion that started at `start`, or
    /// `None` once it has: a statusword newer than the start saying the trajectory ended
    /// (its family's bits), a position within the end tolerance of the last point, and
    /// that position fresher than a few SYNC periods. The master's clock and the records
    /// sent prove nothing about where a drive is.
    fn end_unconfirmed(&self, i: usize, start: Duration) -> Option<String> {
        let a = &self.axes[i];
        let cfg = self.axis(i);
        // Freshness is judged on the horizon (the frames handled), not the rig's own clock: a
        // stall of this task must not make a drive's feedback look old.
        let now = self.horizon;
        let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
        let last = self
            .motion
            .as_ref()
            .and_then(|m| m.trajectories[i].as_ref())
            .and_then(|t| t.points().last().copied())
            .map(|p| cfg.units.from_qc(f64::from(p.position_qc)))?;
        let sw = a.statusword.unwrap_or(0);
        if a.status_at < start + STATUS_SETTLE {
            return Some("no statusword since the start".into());
        }
        if !cfg.drive.confirms_trajectory_end(sw) {
            return Some(format!(
                "statusword 0x{sw:04X} does not report the trajectory ended"
            ));
        }
        if a.feedback_sync.is_none_or(|t| t < start)
            || now > a.feedback_at + period * FEEDBACK_FRESH_SYNCS
        {
            return Some(format!(
                "no position for {} ms (more than {FEEDBACK_FRESH_SYNCS} SYNC periods)",
                now.saturating_sub(a.feedback_at).as_millis()
            ));
        }
        let off = (a.position - last).abs();
        if off > cfg.end_tolerance {
            return Some(format!(
                "stands at {:.5}, the last point is {last:.5} (end tolerance {})",
                a.position, cfg.end_tolerance
            ));
        }
        None
    }

    /// Waits until every moving drive confirms the end (see [`Core::end_unconfirmed`]);
    /// a drive that has not by `give_up` faults the rig, naming it and why.
    async fn confirm_end(
        &mut self,
        moving: &[usize],
        start: Duration,
        give_up: Duration,
    ) -> Result<(), RigError> {
        loop {
            if self.stop_requested() {
                return self.halt_motion(moving, start).await.map(|_| ());
            }
            let pending = moving
                .iter()
                .find_map(|&i| self.end_unconfirmed(i, start).map(|why| (i, why)));
            let Some((i, why)) = pending else {
                return Ok(());
            };
            let now = self.now();
            if now >= give_up {
                let f = self.axis_fault(
                    i,
                    format!("the end of the motion is not confirmed: {why}"),
                    None,
                );
                return Err(self.trip(f, false).await);
            }
            let period = Duration::from_millis(u64::from(self.cfg.sync_period_ms));
            self.op_deadline = Some((now + period).min(give_up));
            let r = self.step().await;
            self.op_deadline = None;
            r?;
        }
    }

    /// Controlled halt of a running motion (halt bit), then leave IP mode.
    pub(super) async fn halt_motion(
        &mut self,
        moving: &[usize],
        start: Duration,
    ) -> Result<ExecutionReport, RigError> {
        let at = secs(self.now() - start);
        let total = self.motion.as_ref().map_or(0.0, |m| m.duration_s);
        for &i in moving {
            let mode = self.axis(i).drive.streaming_mode();
            let word = crate::canopen::cia402::with_halt(self.axes[i].last_cw, true);
            self.controlword(i, word, mode).await?;
        }
        // A drive that halts on the bit decelerates on its own ramp: its stream ends here.
        // One that follows targets (CSP) is sent a ramp down instead.
        let decel: [f64; 6] = std::array::from_fn(|i| {
            f64::from(PROFILE_ACCELERATION_RPM_S) * self.axis(i).units.qc_per_motor_rev / 60.0 / 1e6
        });
        if let Some(m) = self.motion.as_mut() {
            for (i, s) in m.streamers.iter_mut().enumerate() {
                *s = s.as_ref().and_then(|s| s.halted(decel[i]));
            }
        }
        let mv = moving.to_vec();
        let _ = self
            .wait_for(
                HALT_TIMEOUT,
                |_| "halt".into(),
                |c| {
                    mv.iter()
                        .all(|&i| c.axis(i).units.to_rpm(c.axes[i].velocity).abs() < STANDSTILL_RPM)
                },
            )
            .await;
        self.motion = None;
        for &i in moving {
            let drive = self.axis(i).drive;
            self.controlword(i, cw::ENABLE_OPERATION_CMD, drive.streaming_mode())
                .await?;
            self.sdo_writes(i, &drive.writes_after_halt()).await?;
            self.axes[i].hold = Some(self.axes[i].position);
        }
        let reason = format!("stopped by operator at t = {at:.3} s of {total:.3} s");
        self.emit(RigEvent::Stopped {
            reason: reason.clone(),
        });
        Err(RigError::Stopped { reason })
    }
}
