//! Profile velocity mode (jog).

use super::SimDrive;
use crate::canopen::epos::objects as obj;

impl SimDrive {
    /// Profile velocity: towards the target velocity (0 on halt) on the profile ramps.
    pub(super) fn pvm_setpoint(&mut self, dt: f64, halt: bool) {
        let target = if halt {
            0.0
        } else {
            let rpm = f64::from(self.od.get_i32(obj::TARGET_VELOCITY, 0).unwrap_or(0));
            let max = f64::from(self.u32_or(obj::MAX_PROFILE_VELOCITY, 0, 25_000));
            self.rpm_to_qc_s(rpm.clamp(-max, max))
        };
        let speeding_up =
            target.abs() > self.demand.v.abs() && target.signum() * self.demand.v.signum() >= 0.0;
        let rate = if speeding_up {
            self.rpm_s_to_qc_s2(self.u32_or(obj::PROFILE_ACCELERATION, 0, 10_000))
        } else {
            self.rpm_s_to_qc_s2(self.u32_or(obj::PROFILE_DECELERATION, 0, 10_000))
        };
        self.ramp_velocity(target, rate, dt);
        self.target_reached = (self.demand.v - target).abs() < 1e-9;
    }
}
