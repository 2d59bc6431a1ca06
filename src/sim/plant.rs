//! The simulated manipulator: joint motions in, platform pose and joint torques out.
//!
//! The torques are the model's inverse dynamics at the joints' motion
//! (`model::joint_motion_torques`, which the rig's prediction of its streamed splines
//! reads too).

use crate::model::{
    ForwardError, JointMotionError, JointTorques, Manipulator, UnlockSet, Workspace,
    joint_motion_torques,
};
use crate::profile::{AxisKind, Profile};
use std::f64::consts::TAU;

/// Joint units (rad or m) to motor quadcounts, with the motor's sense.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisScale {
    /// qc per rad (revolute) or per m (prismatic), signed by the axis direction.
    pub qc_per_unit: f64,
}

impl AxisScale {
    /// revolute: qc = rad x gear x qc_per_rev / 2pi x direction;
    /// prismatic: qc = m / lead x gear x qc_per_rev x direction.
    pub fn new(profile: &Profile, kind: AxisKind, direction: i8) -> AxisScale {
        let m = &profile.motor;
        let per_turn = m.gear_ratio * f64::from(m.encoder_qc_per_rev);
        let per_unit = match kind {
            AxisKind::Revolute => per_turn / TAU,
            AxisKind::Prismatic => per_turn / profile.transmission.screw_lead_m,
        };
        AxisScale {
            qc_per_unit: per_unit * f64::from(direction.signum()),
        }
    }
    pub fn to_qc(&self, joint: f64) -> f64 {
        joint * self.qc_per_unit
    }
    pub fn to_joint(&self, qc: f64) -> f64 {
        qc / self.qc_per_unit
    }
}

/// The manipulator the drives move. Joint order: theta1..3, delta1..3.
#[derive(Debug, Clone)]
pub struct Plant {
    m: Manipulator,
    ws: Workspace,
    pose: Option<[f64; 3]>,
    /// Why the last update found no pose.
    assembly_error: Option<ForwardError>,
    guess: [f64; 3],
    torque_nm: [f64; 6],
}

impl Plant {
    /// `unlocked`: the prismatic axes that move the manipulator; the others stand at the
    /// profile's locked delta. `start_pose`: the first guess of forward kinematics.
    pub fn new(profile: &Profile, unlocked: UnlockSet, start_pose: [f64; 3]) -> Plant {
        Plant {
            m: Manipulator::new(profile, unlocked),
            ws: Workspace::new(),
            pose: None,
            assembly_error: None,
            guess: start_pose,
            torque_nm: [0.0; 6],
        }
    }

    pub fn manipulator(&self) -> &Manipulator {
        &self.m
    }
    /// The platform pose, `None` where forward kinematics fails (joints that do not
    /// assemble, a singularity).
    pub fn pose(&self) -> Option<[f64; 3]> {
        self.pose
    }
    /// Why forward kinematics failed at the last update (`None` while the pose is known).
    pub fn assembly_error(&self) -> Option<ForwardError> {
        self.assembly_error
    }
    /// Joint torques (N.m; prismatic ones at the screw), joint order, from the last update.
    pub fn torque_nm(&self) -> [f64; 6] {
        self.torque_nm
    }

    /// The joints' (position, velocity, acceleration) in rad or m, joint order. Returns
    /// the torques; zero where the pose is unknown.
    pub fn update(&mut self, q: &[[f64; 3]; 6]) -> [f64; 6] {
        self.torque_nm = [0.0; 6];
        match joint_motion_torques(&self.m, q, self.guess, &mut self.ws) {
            Ok(JointTorques { pose, torque_nm }) => {
                self.pose = Some(pose);
                self.assembly_error = None;
                self.guess = pose;
                self.torque_nm = torque_nm;
            }
            Err(JointMotionError::Assembly(e)) => {
                self.pose = None;
                self.assembly_error = Some(e);
            }
            // The pose is known; the rates or forces are not (a singularity): no torques.
            Err(JointMotionError::Singular { pose }) => {
                self.pose = Some(pose);
                self.assembly_error = None;
                self.guess = pose;
            }
        }
        self.torque_nm
    }
}
