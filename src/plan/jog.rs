//! The platform jog's steps: the pose of the measured joints moved along one degree of freedom,
//! back to joint targets through the inverse kinematics with the prismatic axes held.

use crate::model::{
    AssemblyError, DeltaRates, Manipulator, PoseRates, Unreachable, Workspace, assembled_pose,
    held_deltas, inverse_kinematics,
};
use std::f64::consts::{PI, TAU};

/// A degree of freedom of the platform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlatformDof {
    X,
    Y,
    Alpha,
}

impl PlatformDof {
    /// Its index in the pose [x, y, alpha].
    pub fn index(self) -> usize {
        match self {
            PlatformDof::X => 0,
            PlatformDof::Y => 1,
            PlatformDof::Alpha => 2,
        }
    }
}

/// The pose moves by the jog velocity over each step of this length (s).
pub const PLATFORM_STEP_S: f64 = 0.1;

/// Why a platform-jog step cannot be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JogStepError {
    #[error("where the rig stands: {0}")]
    Standing(AssemblyError),
    #[error("{0}")]
    Unreachable(Unreachable),
}

/// One step: the joint targets (theta1..3 rad, delta1..3 m) and the pose they reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JogStep {
    pub target: [f64; 6],
    pub pose: [f64; 3],
}

/// The step [`PLATFORM_STEP_S`] away from the measured joints `position` at `velocity` (m/s or
/// rad/s) along `dof`: the pose by forward kinematics (from the last step's pose where there is
/// one), moved, then inverse kinematics with the deltas held. The revolute targets are
/// continuous with the measured angles.
pub fn platform_step(
    m: &Manipulator,
    position: [f64; 6],
    last_pose: Option<[f64; 3]>,
    dof: PlatformDof,
    velocity: f64,
) -> Result<JogStep, JogStepError> {
    let theta = [position[0], position[1], position[2]];
    let delta = held_deltas(m, position);
    let mut ws = Workspace::new();
    let preferred: Vec<[f64; 3]> = last_pose.into_iter().collect();
    let pose =
        assembled_pose(m, theta, delta, &preferred, &mut ws).map_err(JogStepError::Standing)?;
    let mut target = pose;
    target[dof.index()] += velocity * PLATFORM_STEP_S;
    let mut ws = Workspace::new();
    let d = DeltaRates {
        delta_m: delta,
        ..DeltaRates::default()
    };
    let x = PoseRates {
        x: target,
        ..PoseRates::default()
    };
    inverse_kinematics(m, &x, &d, &mut ws).map_err(JogStepError::Unreachable)?;
    let mut out = position;
    for i in 0..3 {
        // Continuous with the measured angle (atan2 wraps at +-pi).
        let d = ws.chains[i].theta_rad() - position[i];
        out[i] = position[i] + (d + PI).rem_euclid(TAU) - PI;
    }
    Ok(JogStep {
        target: out,
        pose: target,
    })
}
