//! Homing mode: actual position, current threshold / limit switch at the axis ends,
//! the move away by the home offset, and the reference it sets.

use super::{AfterStop, Motion, SimDrive};
use crate::canopen::epos::objects as obj;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum HomingPhase {
    /// Moving towards an end at the switch search speed (sign = direction).
    Search { dir: f64 },
    /// Moving away from the reference by the home offset.
    Offset { target: f64, dir: f64 },
}

impl SimDrive {
    pub(super) fn homing_start(&mut self) {
        self.homing_attained = false;
        self.homing_error = false;
        self.target_reached = false;
        let method = self.od.get_i8(obj::HOMING_METHOD, 0).unwrap_or(0);
        match method {
            // Actual position (the firmware takes the one of the two its family has).
            35 | 37 => self.set_reference(self.home_position()),
            -4 | -2 | 17 | 1 => self.motion = Motion::Homing(HomingPhase::Search { dir: -1.0 }),
            -3 | -1 | 18 | 2 => self.motion = Motion::Homing(HomingPhase::Search { dir: 1.0 }),
            _ => {
                self.homing_error = true;
                self.target_reached = true;
            }
        }
    }

    /// The home position object of the family, qc.
    pub(super) fn home_position(&self) -> f64 {
        let index = self.cfg.family.firmware().homing.home_position;
        f64::from(self.od.get_i32(index, 0).unwrap_or(0))
    }

    /// The reported position becomes `home` here; homing attained.
    pub(super) fn set_reference(&mut self, home: f64) {
        self.offset = home - self.pos;
        self.hold_here();
        self.motion = Motion::Hold;
        self.homing_attained = true;
        self.referenced = true;
        self.target_reached = true;
    }

    pub(super) fn homing_step(&mut self, phase: HomingPhase, dt: f64) {
        let accel = self.rpm_s_to_qc_s2(self.u32_or(obj::HOMING_ACCELERATION, 0, 1000));
        match phase {
            HomingPhase::Search { dir } => {
                let speed = self.rpm_to_qc_s(f64::from(self.u32_or(obj::HOMING_SPEEDS, 1, 100)));
                self.ramp_velocity(dir * speed, accel, dt);
                let end = if dir < 0.0 {
                    self.cfg.ends_qc[0]
                } else {
                    self.cfg.ends_qc[1]
                };
                // The current threshold (or the switch) is reached at the end.
                if (self.pos - end) * dir >= -0.5 {
                    let off = f64::from(
                        self.od
                            .get_i32(self.cfg.family.firmware().homing.home_offset, 0)
                            .unwrap_or(0),
                    );
                    self.demand.p = self.pos + self.offset;
                    self.demand.v = 0.0;
                    self.demand.a = 0.0;
                    if off == 0.0 {
                        self.set_reference(self.home_position());
                    } else {
                        // Move away from the end by the home offset.
                        let away = -dir;
                        self.motion = Motion::Homing(HomingPhase::Offset {
                            target: self.pos + away * off.abs(),
                            dir: away,
                        });
                    }
                }
            }
            HomingPhase::Offset { target, dir } => {
                let speed = self.rpm_to_qc_s(f64::from(self.u32_or(obj::HOMING_SPEEDS, 2, 10)));
                let left = (target - (self.demand.p - self.offset)) * dir;
                // Slow down to arrive at rest.
                let v_max = (2.0 * accel * left.max(0.0)).sqrt().min(speed);
                self.ramp_velocity(dir * v_max, accel, dt);
                if left <= 0.5 {
                    self.demand.p = target + self.offset;
                    self.demand.v = 0.0;
                    self.demand.a = 0.0;
                    if (self.pos - target).abs() < 1.0 {
                        self.set_reference(self.home_position());
                    }
                }
            }
        }
    }

    pub(super) fn homing_setpoint(&mut self, phase: HomingPhase, dt: f64, halt: bool) {
        if halt {
            self.start_ramp(AfterStop::Hold);
        } else {
            self.homing_step(phase, dt);
        }
    }
}
