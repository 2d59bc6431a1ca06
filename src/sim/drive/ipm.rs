//! Interpolated Position Mode (EPOS2): the PVT buffer 0x20C1/0x20C4, its start, its
//! cubic Hermite set-point, underflow and overflow.

use super::{AfterStop, Demand, Motion, SimDrive};
use crate::canopen::emcy::{codes, error_register as register};
use crate::canopen::epos::objects as obj;
use crate::canopen::epos::{BufferStatus, PvtRecord};
use crate::sim::od::IPM_BUFFER_SIZE;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The IPM buffer and whether the drive runs it.
#[derive(Debug, Default)]
pub(super) struct Ipm {
    pub(super) buf: VecDeque<PvtRecord>,
    pub(super) enabled: Arc<AtomicBool>,
    pub(super) active: bool,
    /// ms into the segment that starts at buf[0].
    pub(super) seg_ms: f64,
    /// Error bits 8-13 of 0x20C4 sub1.
    pub(super) errors: u16,
}

trait FirstIsEnd {
    fn first_is_end(&self) -> bool;
}

impl FirstIsEnd for VecDeque<PvtRecord> {
    fn first_is_end(&self) -> bool {
        self.front().is_some_and(|r| r.time_ms() == 0)
    }
}

impl SimDrive {
    pub(super) fn push_record(&mut self, r: PvtRecord) {
        if !self.ipm.enabled.load(Ordering::Relaxed) {
            return;
        }
        if self.ipm.buf.len() >= IPM_BUFFER_SIZE {
            self.ipm.errors |= 1 << 9;
            self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
            return;
        }
        self.ipm.buf.push_back(r);
    }

    pub(super) fn ipm_start(&mut self) {
        if !self.ipm.enabled.load(Ordering::Relaxed) || self.ipm.buf.len() < 2 {
            if self.ipm.buf.first_is_end() {
                self.target_reached = true;
                return;
            }
            self.ipm.errors |= 1 << 8;
            self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
            return;
        }
        self.ipm.active = true;
        self.ipm.seg_ms = 0.0;
        self.target_reached = false;
        self.motion = Motion::Ipm;
    }

    pub(super) fn ipm_step(&mut self, dt_ms: f64) {
        self.ipm.seg_ms += dt_ms;
        loop {
            let Some(&r0) = self.ipm.buf.front() else {
                self.ipm_underflow();
                return;
            };
            if r0.time_ms() == 0 {
                // The final record: the motion ends here, cleanly.
                self.demand = Demand {
                    p: f64::from(r0.position_qc()),
                    v: 0.0,
                    a: 0.0,
                };
                self.ipm.buf.pop_front();
                self.ipm.active = false;
                self.target_reached = true;
                self.motion = Motion::Hold;
                return;
            }
            let Some(&r1) = self.ipm.buf.get(1) else {
                self.ipm_underflow();
                return;
            };
            let h = f64::from(r0.time_ms());
            if self.ipm.seg_ms >= h {
                self.ipm.seg_ms -= h;
                self.ipm.buf.pop_front();
                continue;
            }
            self.demand = hermite(r0, r1, self.ipm.seg_ms, self.cfg.qc_per_rev);
            return;
        }
    }

    pub(super) fn ipm_underflow(&mut self) {
        self.ipm.errors |= 1 << 8;
        self.raise_fault(codes::IPM_BUFFER, register::MANUFACTURER);
    }

    pub(super) fn buffer_status(&self) -> u16 {
        let n = self.ipm.buf.len();
        let under = usize::from(self.od.get_u16(obj::IPM_BUFFER_STATUS, 2).unwrap_or(4));
        let over = usize::from(self.od.get_u16(obj::IPM_BUFFER_STATUS, 3).unwrap_or(60));
        let enabled = self.ipm.enabled.load(Ordering::Relaxed);
        let mut s = self.ipm.errors;
        if enabled && n < under {
            s |= 1 << 0;
        }
        if n > over {
            s |= 1 << 1;
        }
        if enabled {
            s |= 1 << 14;
        }
        if self.ipm.active {
            s |= 1 << 15;
        }
        s
    }

    /// 0x20C4 sub1 as [`BufferStatus`].
    pub fn ipm_buffer_status(&self) -> BufferStatus {
        BufferStatus(self.buffer_status())
    }

    pub(super) fn ipm_setpoint(&mut self, dt: f64, halt: bool) {
        if halt {
            self.ipm.active = false;
            self.start_ramp(AfterStop::Hold);
        } else {
            self.ipm_step(dt * 1000.0);
        }
    }
}

/// The PVT cubic Hermite segment from r0 to r1 at `t_ms` into it: position (qc), velocity
/// (qc/s), acceleration (qc/s^2).
fn hermite(r0: PvtRecord, r1: PvtRecord, t_ms: f64, qc_per_rev: f64) -> Demand {
    let h = f64::from(r0.time_ms()) / 1000.0;
    let s = (t_ms / 1000.0 / h).clamp(0.0, 1.0);
    let to_qc_s = qc_per_rev / 60.0;
    let (p0, p1) = (f64::from(r0.position_qc()), f64::from(r1.position_qc()));
    let (m0, m1) = (
        f64::from(r0.velocity_rpm()) * to_qc_s * h,
        f64::from(r1.velocity_rpm()) * to_qc_s * h,
    );
    let (s2, s3) = (s * s, s * s * s);
    let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * m0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * m1;
    let dp = (6.0 * s2 - 6.0 * s) * p0
        + (3.0 * s2 - 4.0 * s + 1.0) * m0
        + (-6.0 * s2 + 6.0 * s) * p1
        + (3.0 * s2 - 2.0 * s) * m1;
    let ddp = (12.0 * s - 6.0) * p0
        + (6.0 * s - 4.0) * m0
        + (-12.0 * s + 6.0) * p1
        + (6.0 * s - 2.0) * m1;
    Demand {
        p,
        v: dp / h,
        a: ddp / (h * h),
    }
}
