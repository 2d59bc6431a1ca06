//! Unit conversions between the model (rad, m, N·m) and the drive (qc, rpm, mA).
//!
//! EPOS units (CANOPEN.md): position in quadcounts, qc = 4 x encoder pulses
//! (0x2210 sub1 = pulses per turn); velocity in rpm at the motor shaft; current in mA.
//! `gear_ratio` is motor revolutions per output revolution (joint or screw).

use std::f64::consts::TAU;

/// Quadcounts per motor revolution for an encoder of `pulses_per_turn` (0x2210 sub1).
pub fn qc_per_rev(pulses_per_turn: u32) -> f64 {
    4.0 * f64::from(pulses_per_turn)
}

/// A revolute joint driven through a gear.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotary {
    pub qc_per_motor_rev: f64,
    pub gear_ratio: f64,
}

impl Rotary {
    /// Joint angle (rad) → motor position (qc).
    pub fn rad_to_qc(&self, rad: f64) -> f64 {
        rad / TAU * self.gear_ratio * self.qc_per_motor_rev
    }
    pub fn qc_to_rad(&self, qc: f64) -> f64 {
        qc / self.qc_per_motor_rev / self.gear_ratio * TAU
    }
    /// Joint rate (rad/s) → motor speed (rpm).
    pub fn rad_s_to_rpm(&self, rad_s: f64) -> f64 {
        rad_s * self.gear_ratio * 60.0 / TAU
    }
    pub fn rpm_to_rad_s(&self, rpm: f64) -> f64 {
        rpm / self.gear_ratio / 60.0 * TAU
    }
    /// Joint torque (N·m) from motor current: Kt x I x gear ratio (efficiency 1).
    pub fn torque_nm(&self, kt_nm_per_a: f64, current_ma: f64) -> f64 {
        kt_nm_per_a * current_ma / 1000.0 * self.gear_ratio
    }
}

/// A prismatic joint on a ball screw of `lead_m` per screw revolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallScrew {
    pub qc_per_motor_rev: f64,
    /// Motor revolutions per screw revolution.
    pub gear_ratio: f64,
    pub lead_m: f64,
}

impl BallScrew {
    /// Carriage position (m) → motor position (qc).
    pub fn m_to_qc(&self, m: f64) -> f64 {
        m / self.lead_m * self.gear_ratio * self.qc_per_motor_rev
    }
    pub fn qc_to_m(&self, qc: f64) -> f64 {
        qc / self.qc_per_motor_rev / self.gear_ratio * self.lead_m
    }
    /// Carriage speed (m/s) → motor speed (rpm).
    pub fn m_s_to_rpm(&self, m_s: f64) -> f64 {
        m_s / self.lead_m * self.gear_ratio * 60.0
    }
    pub fn rpm_to_m_s(&self, rpm: f64) -> f64 {
        rpm / 60.0 / self.gear_ratio * self.lead_m
    }
    /// Screw torque (N·m) from motor current: Kt x I x gear ratio.
    pub fn screw_torque_nm(&self, kt_nm_per_a: f64, current_ma: f64) -> f64 {
        kt_nm_per_a * current_ma / 1000.0 * self.gear_ratio
    }
    /// Axial force (N) of an ideal screw: 2π T / lead.
    pub fn force_n(&self, kt_nm_per_a: f64, current_ma: f64) -> f64 {
        TAU * self.screw_torque_nm(kt_nm_per_a, current_ma) / self.lead_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn rotary_conversions() {
        // 500-pulse encoder -> 2000 qc/rev (EPOS2: qc = 4 x pulses); gear 100:1
        let r = Rotary {
            qc_per_motor_rev: qc_per_rev(500),
            gear_ratio: 100.0,
        };
        assert_eq!(r.qc_per_motor_rev, 2000.0);
        assert!(close(r.rad_to_qc(TAU), 200_000.0));
        assert!(close(r.qc_to_rad(50_000.0), TAU / 4.0));
        // 1 rad/s at the joint = 100/(2π) rev/s at the motor = 954.93 rpm
        assert!(close(r.rad_s_to_rpm(1.0), 6000.0 / TAU));
        assert!(close(r.rpm_to_rad_s(r.rad_s_to_rpm(0.7)), 0.7));
        // Kt 0.0302 N·m/A, 2 A, gear 100 -> 6.04 N·m
        assert!(close(r.torque_nm(0.0302, 2000.0), 6.04));
    }

    #[test]
    fn ball_screw_conversions() {
        // 4 mm lead, direct drive, 1024-pulse encoder
        let s = BallScrew {
            qc_per_motor_rev: qc_per_rev(1024),
            gear_ratio: 1.0,
            lead_m: 0.004,
        };
        assert!(close(s.m_to_qc(0.004), 4096.0));
        assert!(close(s.qc_to_m(2048.0), 0.002));
        // 0.1 m/s = 25 rev/s = 1500 rpm
        assert!(close(s.m_s_to_rpm(0.1), 1500.0));
        assert!(close(s.rpm_to_m_s(1500.0), 0.1));
        // 0.05 N·m/A x 1 A = 0.05 N·m -> 2π 0.05 / 0.004 = 78.54 N
        assert!(close(s.force_n(0.05, 1000.0), TAU * 0.05 / 0.004));
    }
}
