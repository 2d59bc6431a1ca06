//! Cyclic synchronous position (EPOS4): a target per SYNC, interpolated over 0x60C2.
//!
//! The drive runs its interpolation cycle on the SYNC period, locked to the SYNCs: the
//! first SYNC in CSP places the cycle's boundaries half a period after each SYNC, a SYNC
//! latches the target received before it (a synchronous RPDO) and the next boundary starts
//! the segment to it. So the jitter with which the simulation delivers frames (its 1 ms
//! tick) never makes a target miss its cycle. No target latched at a boundary (the stream
//! has ended, or a frame was lost): the drive stands on the last one.
//!
//! What is known of the real drive, and from where (issue 14; looked up in the stored
//! public material, December 2026):
//! - CiA 402 CSP: the trajectory generator is in the master; the drive takes 0x607A every
//!   cycle (0x60C2, value x 10^index s, index -3 for ms: Nanotec's 60C2h page) and closes
//!   position, velocity and torque loops. 0x60B0 position offset is added to the target;
//!   0x60B1 velocity offset and 0x60B2 torque offset are the master's feed-forward inputs
//!   in CSP ("in cyclic synchronous position mode ... the input value for an external
//!   calculated torque feed forward", in 0.1 % of the motor's rated torque 0x6076:
//!   Beckhoff AMP8000 object 60B2). Drives that close the loop faster than the cycle
//!   interpolate the targets, linearly unless a cubic sub-mode is offered (Beckhoff
//!   AX8000 0x60C0: linear 0 default, cubic -2; Lenze 931K, Stober CiA 402 manual).
//! - maxon: the EPOS4 Firmware Specification (rel8234, section 3.6 CSP; rel6624) is stored
//!   only as its table of contents, so its CSP text could not be read here; maxon's own
//!   ROS configuration (Roboprotos/maxon_epos4_ros1, node_layer_2dof_csp.yaml) sets
//!   0x60C2 sub1 to the SYNC interval, 10 ms recommended, and maxon's support article
//!   "EPOS4 IDX CSP or CSV Mode: Relevance of Interpolation Time Period Value" (cited in
//!   ros-industrial/ros2_canopen#405) ties the two. Users report EPOS4s that vibrate and
//!   run noisily in CSP on a plain target stream (ICube-Robotics/ethercat_driver_ros2#186,
//!   ros2_canopen#405): the drive does not smooth the stream into a spline.
//! - Not established: whether the EPOS4 derives a velocity feed-forward from the target
//!   stream or takes it only from 0x60B1, whether it interpolates 0x60B1/0x60B2 over the
//!   cycle, and what it does on a missing target beyond the RPDO timeout EMCY.
//!
//! So this drive is as strict as those facts allow: linear interpolation of the targets
//! over 0x60C2 with the segment's slope as the velocity feed-forward (the derivative of
//! the only demand it has; it steps at every target by the plan's acceleration times the
//! period, and by a whole count over the period where the integer targets step), no
//! acceleration feed-forward, no cubic sub-mode, standing at once on a missing target
//! (no extrapolation), and no 0x60B0-0x60B2 in its dictionary: a master that maps them
//! gets the SDO abort "object does not exist", so nothing can rely on feed-forward
//! behaviour nobody has read in maxon's specification. The console predicts this motion
//! before it moves (`rig::streamed`, the same loop at `motor.position_loop_bandwidth_hz`).

use super::{Demand, Motion, SimDrive};
use crate::canopen::cia402::State;
use crate::canopen::epos::objects as obj;

impl SimDrive {
    pub(super) fn csp_on_sync(&mut self) {
        if self.dsm.state() != State::OperationEnabled {
            return;
        }
        let target = f64::from(self.od.get_i32(obj::TARGET_POSITION, 0).unwrap_or(0));
        let period = self.csp_period_ms();
        self.motion = match self.motion {
            Motion::Csp {
                from,
                to,
                t_ms,
                locked: true,
                ..
            } if period > 0.0 => Motion::Csp {
                from,
                to,
                t_ms,
                next: Some(target),
                locked: true,
            },
            // The first SYNC (or no interpolation): the cycle starts here.
            _ => {
                let p = if period > 0.0 { self.demand.p } else { target };
                Motion::Csp {
                    from: p,
                    to: p,
                    t_ms: period / 2.0,
                    next: (period > 0.0).then_some(target),
                    locked: true,
                }
            }
        };
    }

    fn csp_period_ms(&self) -> f64 {
        f64::from(
            self.od
                .get_u8(obj::INTERPOLATION_TIME_PERIOD, 1)
                .unwrap_or(0),
        )
    }

    /// CSP: linearly from target to target over the interpolation period 0x60C2 (0: each
    /// target applies at its SYNC). The halt bit has no function in CSP.
    pub(super) fn csp_setpoint(&mut self, dt: f64) {
        let Motion::Csp {
            mut from,
            mut to,
            t_ms,
            mut next,
            locked,
        } = self.motion
        else {
            return;
        };
        let period = self.csp_period_ms();
        if period == 0.0 {
            self.demand = Demand {
                p: to,
                v: 0.0,
                a: 0.0,
            };
            return;
        }
        let mut t = t_ms + dt * 1000.0;
        if t >= period - 1e-9 {
            match next.take() {
                Some(n) => {
                    (from, to) = (to, n);
                    t -= period;
                }
                None => t = period,
            }
        }
        let standing = t >= period - 1e-9 && next.is_none();
        self.demand = Demand {
            p: from + (to - from) * t / period,
            v: if standing {
                0.0
            } else {
                (to - from) / (period / 1000.0)
            },
            a: 0.0,
        };
        self.motion = Motion::Csp {
            from,
            to,
            t_ms: t,
            next,
            locked,
        };
    }
}
