//! Cyclic synchronous position (EPOS4): a target per SYNC, interpolated over 0x60C2.
//!
//! The drive runs its interpolation cycle on the SYNC period, locked to the SYNCs: the
//! first SYNC in CSP places the cycle's boundaries half a period after each SYNC, a SYNC
//! latches the target received before it (a synchronous RPDO) and the next boundary starts
//! the segment to it. So the jitter with which the simulation delivers frames (its 1 ms
//! tick) never makes a target miss its cycle. No target latched at a boundary (the stream
//! has ended, or a frame was lost): the drive stands on the last one.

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
