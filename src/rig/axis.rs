//! The six axes in the rig's order (theta1..3, delta1..3) with their drive units.

use std::f64::consts::TAU;

use super::RigError;
use crate::canopen::NodeId;
use crate::canopen::epos::DriveFamily;
use crate::model::UnlockSet;
use crate::profile::{AxisKind, HoldMode, Profile};

/// Joint units ↔ drive units of one axis, direction included.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisUnits {
    /// qc per rad (revolute) or per m (prismatic), signed by the motor direction.
    pub qc_per_unit: f64,
    /// Motor rpm per joint unit/s, signed.
    pub rpm_per_unit_s: f64,
    /// Joint torque (N.m) per mA of motor current: Kt x gear / 1000, signed.
    pub nm_per_ma: f64,
    /// Motor quadcounts per motor revolution (for the PVT spline in qc).
    pub qc_per_motor_rev: f64,
}

impl AxisUnits {
    /// Revolute: qc = rad x gear x qc_per_rev / 2π x direction. Prismatic:
    /// qc = m / lead x gear x qc_per_rev x direction. Velocities in motor rpm.
    pub fn new(profile: &Profile, kind: AxisKind, direction: i8) -> AxisUnits {
        let m = &profile.motor;
        let dir = if direction < 0 { -1.0 } else { 1.0 };
        let qc_rev = f64::from(m.encoder_qc_per_rev);
        let motor_rev_per_unit = match kind {
            AxisKind::Revolute => m.gear_ratio / TAU,
            AxisKind::Prismatic => m.gear_ratio / profile.transmission.screw_lead_m,
        };
        AxisUnits {
            qc_per_unit: dir * motor_rev_per_unit * qc_rev,
            rpm_per_unit_s: dir * motor_rev_per_unit * 60.0,
            nm_per_ma: dir * m.torque_constant_nm_per_a * m.gear_ratio / 1000.0,
            qc_per_motor_rev: qc_rev,
        }
    }

    pub fn to_qc(&self, x: f64) -> f64 {
        x * self.qc_per_unit
    }
    pub fn from_qc(&self, qc: f64) -> f64 {
        qc / self.qc_per_unit
    }
    pub fn to_rpm(&self, v: f64) -> f64 {
        v * self.rpm_per_unit_s
    }
    pub fn from_rpm(&self, rpm: f64) -> f64 {
        rpm / self.rpm_per_unit_s
    }
    pub fn torque_nm(&self, current_ma: f64) -> f64 {
        current_ma * self.nm_per_ma
    }
}

/// One axis of the rig.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisConfig {
    pub name: String,
    pub node: NodeId,
    pub kind: AxisKind,
    pub chain: u8,
    pub drive: DriveFamily,
    /// Moves in this lock pattern: revolute always, prismatic if unlocked.
    pub active: bool,
    pub hold: HoldMode,
    pub units: AxisUnits,
    pub homing_method: i8,
    pub home_position: f64,
    pub homing_current_ma: u16,
    pub homing_speed_rpm: u32,
    /// Following error window 0x6065, qc.
    pub following_error_qc: u32,
    /// Following error limit, joint units.
    pub following_error: f64,
    /// 0x607F max profile velocity, motor rpm.
    pub max_rpm: u32,
    /// Software position limits 0x607D [min, max], qc in the homed frame: the stroke of a
    /// prismatic axis, `limits.revolute_range_rad` of an arm (else the whole i32 range).
    pub position_limits_qc: [i32; 2],
    /// An execution ends within this of the last point, joint units.
    pub end_tolerance: f64,
}

impl AxisConfig {
    /// `theta1 (node 1)`: how errors name a drive.
    pub fn label(&self) -> String {
        format!("{} (node {})", self.name, self.node)
    }
    pub fn locked(&self) -> bool {
        self.kind == AxisKind::Prismatic && !self.active
    }
    /// A locked axis held by its position loop.
    pub fn holds_enabled(&self) -> bool {
        self.locked() && self.hold == HoldMode::Enabled
    }
}

/// 0x607D of an axis: its joint range in drive units, rounded inwards, ordered by the
/// motor's direction; the whole i32 range where the profile sets none (an arm that turns).
fn position_limits_qc(profile: &Profile, kind: AxisKind, units: AxisUnits) -> [i32; 2] {
    let range = match kind {
        AxisKind::Prismatic => Some(profile.geometry.stroke_m),
        AxisKind::Revolute => profile.limits.revolute_range_rad,
    };
    let Some([a, b]) = range else {
        return [i32::MIN, i32::MAX];
    };
    let (a, b) = (units.to_qc(a), units.to_qc(b));
    let clamp = |v: f64| v.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    // Inwards, but not by a whole count for a bound that is an integer up to rounding
    // (the stroke end a carriage is homed to must lie within its limits).
    [
        clamp((a.min(b) - 1e-6).ceil()),
        clamp((a.max(b) + 1e-6).floor()),
    ]
}

/// The six axes of the profile in rig order, checked: one per (kind, chain).
pub(super) fn axes_from_profile(
    profile: &Profile,
    unlocked: UnlockSet,
) -> Result<[AxisConfig; 6], RigError> {
    let mut out = Vec::with_capacity(6);
    for j in 0..6 {
        let (kind, chain) = if j < 3 {
            (AxisKind::Revolute, j as u8 + 1)
        } else {
            (AxisKind::Prismatic, j as u8 - 2)
        };
        let a = profile.axis(kind, chain).ok_or_else(|| {
            RigError::Refused(format!(
                "profile {} has no {} axis for chain {chain}",
                profile.name,
                if j < 3 { "revolute" } else { "prismatic" }
            ))
        })?;
        let node = NodeId::new(a.node_id)
            .map_err(|e| RigError::Refused(format!("axis {}: {e}", a.name)))?;
        let units = AxisUnits::new(profile, kind, a.direction);
        let fe = match kind {
            AxisKind::Revolute => profile.limits.following_error_rad,
            AxisKind::Prismatic => profile.limits.following_error_m,
        };
        let active = kind == AxisKind::Revolute || unlocked.contains(usize::from(chain));
        out.push(AxisConfig {
            name: a.name.clone(),
            node,
            kind,
            chain,
            drive: a.drive,
            active,
            hold: a.locked_hold,
            units,
            homing_method: a.homing_method,
            home_position: a.home_position,
            homing_current_ma: a.homing_current_ma,
            homing_speed_rpm: a.homing_speed_rpm,
            following_error_qc: units.to_qc(fe).abs().round().min(f64::from(u32::MAX)) as u32,
            following_error: fe,
            max_rpm: (profile.motor.nominal_speed_rpm * profile.motor.gear_ratio).round() as u32,
            position_limits_qc: position_limits_qc(profile, kind, units),
            end_tolerance: match kind {
                AxisKind::Revolute => profile.limits.end_tolerance_rad,
                AxisKind::Prismatic => profile.limits.end_tolerance_m,
            },
        });
    }
    let mut nodes: Vec<u8> = out.iter().map(|a| a.node.get()).collect();
    nodes.sort_unstable();
    nodes.dedup();
    if nodes.len() != 6 {
        return Err(RigError::Refused(format!(
            "profile {}: two axes share a node id",
            profile.name
        )));
    }
    if nodes.contains(&profile.bus.master_node_id) {
        return Err(RigError::Refused(format!(
            "profile {}: master node id {} is also a drive",
            profile.name, profile.bus.master_node_id
        )));
    }
    Ok(out.try_into().expect("six axes"))
}
