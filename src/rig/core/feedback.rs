//! What the drives report on their PDOs: the statusword and buffer status (faults,
//! streamer refills), position and current at every SYNC (samples, progress, the
//! following-error backstop), and the streamers fed from them.

use super::{Class, Core, drive_state, secs};
use crate::can::Frame;
use crate::canopen::cia402::{Mode, State, Statusword};
use crate::canopen::epos::{BufferStatus, StreamInput};
use crate::rig::{JointSample, RigEvent};

impl Core {
    pub(super) async fn on_tpdo1(&mut self, i: usize, f: &Frame, at: std::time::Duration) {
        let Some((sw, buffer)) = self.layouts[i].decode_tpdo1(f) else {
            self.log(format!("{}: malformed TPDO1 {f}", self.axis(i).label()));
            return;
        };
        let before = drive_state(self.axes[i].statusword);
        let a = &mut self.axes[i];
        a.statusword = Some(sw);
        a.status_seq += 1;
        a.status_at = at;
        a.buffer = buffer.map(BufferStatus);
        let mode = a.mode;
        let now_state = drive_state(Some(sw));
        if !self.tripped {
            if matches!(now_state, Some(State::Fault | State::FaultReactionActive))
                && before != now_state
            {
                let fault =
                    self.axis_fault(i, format!("drive fault (statusword 0x{sw:04X})"), None);
                self.raise(fault);
                return;
            }
            let position_mode = matches!(
                mode,
                Mode::InterpolatedPosition | Mode::CyclicSyncPosition | Mode::ProfilePosition
            );
            if position_mode
                && now_state == Some(State::OperationEnabled)
                && Statusword(sw).following_error()
            {
                let fault =
                    self.axis_fault(i, format!("following error (statusword 0x{sw:04X})"), None);
                self.raise(fault);
                return;
            }
            let drive = self.axis(i).drive;
            if let Some(reason) = buffer
                .filter(|_| mode == drive.streaming_mode())
                .and_then(|b| drive.buffer_fault(b))
            {
                let fault = self.axis_fault(i, reason, None);
                self.raise(fault);
                return;
            }
        }
        if let Some(b) = buffer {
            self.stream_input(
                Some(i),
                StreamInput::BufferStatus {
                    status: BufferStatus(b),
                    used_entries: None,
                },
            )
            .await;
        }
    }

    pub(super) fn on_tpdo2(&mut self, i: usize, f: &Frame, at: std::time::Duration) {
        let Some((qc, ma)) = self.layouts[i].decode_tpdo2(f) else {
            self.log(format!("{}: malformed TPDO2 {f}", self.axis(i).label()));
            return;
        };
        self.feedback_at[i] = self.feedback_at[i].max(at);
        let units = self.axis(i).units;
        // The SYNC this frame answers, by its stamp: after a stall of this task the answers
        // to an earlier SYNC may be handled after the next one went out.
        let t = self.sync_answered(at);
        let a = &mut self.axes[i];
        let p = units.from_qc(f64::from(qc));
        if let Some((p0, t0)) = a.prev
            && t > t0
        {
            a.velocity = (p - p0) / secs(t - t0);
        }
        a.prev = Some((p, t));
        a.feedback_sync = Some(t);
        // The frame's own stamp: feedback is as fresh as the drive sent it.
        a.feedback_at = at;
        a.position = p;
        a.current_a = f64::from(ma) / 1000.0;
        a.torque_nm = units.torque_nm(f64::from(ma));
        self.tpdo2_seen[i] = true;
        if self.sample_pending && self.tpdo2_seen.iter().all(|&s| s) {
            self.emit_sample();
        }
    }

    /// The time of the latest SYNC sent at or before `at` (rig clock), else the last one.
    fn sync_answered(&self, at: std::time::Duration) -> std::time::Duration {
        self.sync_sent
            .iter()
            .rev()
            .find(|&&s| s <= at)
            .copied()
            .unwrap_or(self.last_sync)
    }

    /// One Sample (and Progress during motion) from the feedback of the last SYNC. Each
    /// axis's setpoint is taken at the SYNC its feedback answers, so a late answer is
    /// compared with where the axis was meant to be then.
    pub(super) fn emit_sample(&mut self) {
        self.sample_pending = false;
        let t = self
            .axes
            .iter()
            .filter_map(|a| a.feedback_sync)
            .max()
            .unwrap_or(self.last_sync);
        let mut setpoint = [0.0; 6];
        let mut setpoint_velocity = [0.0; 6];
        let mut setpoint_acceleration = [0.0; 6];
        let start = self.motion.as_ref().and_then(|m| m.start);
        let elapsed_ms = start.map(|s| secs(t.saturating_sub(s)) * 1000.0);
        for (i, sp) in setpoint.iter_mut().enumerate() {
            let a = &self.axes[i];
            let traj = self
                .motion
                .as_ref()
                .and_then(|m| m.trajectories[i].as_ref());
            let at_ms =
                start.map(|s| secs(a.feedback_sync.unwrap_or(t).saturating_sub(s)) * 1000.0);
            *sp = match (traj, at_ms) {
                (Some(tr), Some(ms)) => {
                    let u = self.cfg.axes[i].units;
                    let [p, v, acc] = tr.state_at(ms, u.qc_per_motor_rev);
                    // qc/s and qc/s^2 to joint units per s and per s^2.
                    setpoint_velocity[i] = u.from_qc(v);
                    setpoint_acceleration[i] = u.from_qc(acc);
                    u.from_qc(p)
                }
                _ => a.hold.unwrap_or(a.position),
            };
        }
        let mut s = JointSample {
            t_s: secs(t),
            position: [0.0; 6],
            velocity: [0.0; 6],
            current_a: [0.0; 6],
            torque_nm: [0.0; 6],
            setpoint,
            setpoint_velocity,
            setpoint_acceleration,
            t_plan_s: elapsed_ms.map(|ms| ms / 1000.0),
        };
        for (i, a) in self.axes.iter_mut().enumerate() {
            a.setpoint = setpoint[i];
            s.position[i] = a.position;
            s.velocity[i] = a.velocity;
            s.current_a[i] = a.current_a;
            s.torque_nm[i] = a.torque_nm;
        }
        let mut backstop = None;
        if let (Some(m), Some(ms)) = (self.motion.as_mut(), elapsed_ms) {
            m.samples += 1;
            for i in 0..6 {
                m.peak_torque[i] = m.peak_torque[i].max(s.torque_nm[i].abs());
                if m.trajectories[i].is_some() {
                    let fe = (s.setpoint[i] - s.position[i]).abs();
                    m.peak_fe[i] = m.peak_fe[i].max(fe);
                    // Backstop for a drive whose own window (0x6065) did not trip.
                    if fe > 2.0 * self.cfg.axes[i].following_error && backstop.is_none() {
                        backstop = Some((i, fe));
                    }
                }
            }
            let total = m.duration_s;
            self.emit(RigEvent::Sample(s));
            self.emit(RigEvent::Progress {
                t_s: (ms / 1000.0).min(total),
                total_s: total,
            });
        } else {
            self.emit(RigEvent::Sample(s));
        }
        if let Some((i, fe)) = backstop {
            let lim = self.cfg.axes[i].following_error;
            let f = self.axis_fault(
                i,
                format!("following error {fe:.5} above twice the limit {lim} (rig check)"),
                None,
            );
            self.raise(f);
        }
        self.publish();
    }

    /// Feeds the trajectory streamers (one axis for a buffer status, all for SYNC).
    pub(super) async fn stream_input(&mut self, axis: Option<usize>, input: StreamInput) {
        let Some(m) = self.motion.as_mut() else {
            return;
        };
        if m.start.is_none() {
            return;
        }
        let mut out = Vec::new();
        let mut err = None;
        for i in 0..6 {
            if axis.is_some_and(|a| a != i) {
                continue;
            }
            if let StreamInput::BufferStatus { status, .. } = input {
                m.ip_seen[i] |= status.ip_active();
                if !m.ip_seen[i] {
                    continue;
                }
            }
            if let Some(s) = m.streamers[i].as_mut() {
                match s.on_input(input) {
                    Ok(frames) => out.extend(frames),
                    Err(e) => {
                        err = Some((i, e));
                        break;
                    }
                }
            }
        }
        if let Some((i, e)) = err {
            let f = self.axis_fault(i, format!("trajectory streaming: {e}"), None);
            self.raise(f);
            return;
        }
        for f in out {
            if self.send(f, Class::Normal).await.is_err() {
                break;
            }
        }
    }
}
