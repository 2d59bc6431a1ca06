//! The motor's position loop and the following-error watch.

use super::{Demand, Motion, SimDrive};
use crate::canopen::cia402::State;
use crate::canopen::emcy::{codes, error_register as register};
use crate::canopen::epos::loop_tick;
use crate::canopen::epos::objects as obj;

impl SimDrive {
    /// Moves the demand velocity towards `target` (qc/s) at `accel` (qc/s^2).
    pub(super) fn ramp_velocity(&mut self, target: f64, accel: f64, dt: f64) {
        let dv = (target - self.demand.v).clamp(-accel * dt, accel * dt);
        let v0 = self.demand.v;
        self.demand.v += dv;
        self.demand.a = dv / dt;
        self.demand.p += 0.5 * (v0 + self.demand.v) * dt;
    }

    /// The drive's position loop (`canopen::epos::loop_tick`) over one tick.
    pub(super) fn loop_step(&mut self, dt: f64, start: Demand) {
        if self.stalled {
            self.vel = 0.0;
            self.acc = 0.0;
            return;
        }
        let wn = std::f64::consts::TAU * self.cfg.bandwidth_hz;
        let end = self.demand;
        let (hard_stops, [lo, hi]) = (self.cfg.hard_stops, self.cfg.ends_qc);
        self.acc = loop_tick(
            &mut self.pos,
            &mut self.vel,
            [start.p - self.offset, start.v, start.a],
            [end.p - self.offset, end.v, end.a],
            wn,
            dt,
            |pos, vel| {
                if hard_stops && (*pos < lo || *pos > hi) {
                    *pos = pos.clamp(lo, hi);
                    *vel = 0.0;
                }
            },
        );
    }

    pub(super) fn check_following_error(&mut self) {
        if self.dsm.state() != State::OperationEnabled {
            return;
        }
        let window = self.u32_or(obj::FOLLOWING_ERROR_WINDOW, 0, 2000);
        let err = (self.demand.p - self.position_qc()).abs();
        if window != 0 && err > f64::from(window) {
            self.raise_fault(codes::FOLLOWING_ERROR, register::DEVICE_PROFILE);
        }
    }

    /// The software position limits 0x607D (sub1 min, sub2 max, reported frame): a demand
    /// outside them in a position mode that follows a stream (IPM, CSP) is the EPOS2's
    /// "software position limit error" (EMCY 0xFF09), and its fault reaction stops the
    /// axis, whatever the master keeps sending. Homing and the velocity modes are not
    /// checked (the firmware's homing runs to the ends on purpose).
    pub(super) fn check_software_limits(&mut self) {
        if self.dsm.state() != State::OperationEnabled
            || !matches!(self.motion, Motion::Ipm | Motion::Csp { .. })
        {
            return;
        }
        let min = self
            .od
            .get_i32(obj::SOFTWARE_POSITION_LIMIT, 1)
            .unwrap_or(i32::MIN);
        let max = self
            .od
            .get_i32(obj::SOFTWARE_POSITION_LIMIT, 2)
            .unwrap_or(i32::MAX);
        // The firmware compares its demand in whole counts.
        let p = self.demand.p.round();
        if p < f64::from(min) || p > f64::from(max) {
            self.raise_fault(codes::SOFTWARE_POSITION_LIMIT, register::DEVICE_PROFILE);
        }
    }
}
