//! Inverse dynamics of a joint motion: the six joints' (position, velocity, acceleration) in,
//! the platform pose and the joint torques out. What the simulated plant does every tick and
//! what the rig predicts for the splines it streams, so both read one computation.
//!
//! The pose follows the joints by forward kinematics. Its rates come from the velocity and
//! acceleration relations of the model itself: with X fixed, inverse kinematics at X_dot = 0
//! gives theta_dot_0 (the part due to delta_dot), and theta_dot - theta_dot_0 = B0^-1 A X_dot;
//! likewise theta_ddot - theta_ddot_0 = B0^-1 A X_ddot. So A X_dot and A X_ddot are solved
//! exactly from the joints' own velocity and acceleration (no differencing).

use super::{
    CHAINS, DeltaRates, ForwardError, Manipulator, PoseRates, Workspace, forward_kinematics,
    generalised_forces, inverse_kinematics, motor_torques,
};

/// Why a joint motion has no torques.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointMotionError {
    /// The joints do not assemble (forward kinematics failed).
    Assembly(ForwardError),
    /// The joints assemble at `pose`, a singular one: the rates or the forces cannot be solved.
    Singular { pose: [f64; 3] },
}

/// The torques of one joint motion, joint order theta1..3, delta1..3 (N.m; prismatic ones
/// at the screw; 0 for a locked axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTorques {
    pub pose: [f64; 3],
    pub torque_nm: [f64; 6],
}

/// `q[j] = [position, velocity, acceleration]` of joint j (rad or m; theta1..3, delta1..3;
/// the locked prismatic axes are read at the profile's locked delta, at rest). `guess`: the
/// first guess of forward kinematics (the last pose). Leaves the workspace at that motion.
pub fn joint_motion_torques(
    m: &Manipulator,
    q: &[[f64; 3]; 6],
    guess: [f64; 3],
    ws: &mut Workspace,
) -> Result<JointTorques, JointMotionError> {
    let unlocked = m.unlocked();
    let locked = m.locked_delta_m();
    let mut d = DeltaRates::default();
    for i in 0..CHAINS {
        if unlocked.contains(i + 1) {
            d.delta_m[i] = q[3 + i][0];
            d.delta_dot[i] = q[3 + i][1];
            d.delta_ddot[i] = q[3 + i][2];
        } else {
            d.delta_m[i] = locked[i];
        }
    }
    let theta = [q[0][0], q[1][0], q[2][0]];
    let x = forward_kinematics(m, theta, d.delta_m, guess).map_err(JointMotionError::Assembly)?;
    let mut pr = PoseRates {
        x,
        ..PoseRates::default()
    };
    // X_dot from A X_dot = B0 (theta_dot - theta_dot_0).
    inverse_kinematics(m, &pr, &d, ws).map_err(|_| JointMotionError::Singular { pose: x })?;
    let [l1, l2] = m.link_lengths_m();
    let b0: [f64; 3] = std::array::from_fn(|i| l1 * l2 * ws.chains[i].sin_bt);
    let rhs: [f64; 3] = std::array::from_fn(|i| b0[i] * (q[i][1] - ws.chains[i].theta_dot));
    pr.x_dot = solve3(&ws.a, rhs).ok_or(JointMotionError::Singular { pose: x })?;
    inverse_kinematics(m, &pr, &d, ws).map_err(|_| JointMotionError::Singular { pose: x })?;
    let rhs: [f64; 3] = std::array::from_fn(|i| b0[i] * (q[i][2] - ws.chains[i].theta_ddot));
    pr.x_ddot = solve3(&ws.a, rhs).ok_or(JointMotionError::Singular { pose: x })?;
    if inverse_kinematics(m, &pr, &d, ws).is_err() || !generalised_forces(m, &pr, ws) {
        return Err(JointMotionError::Singular { pose: x });
    }
    motor_torques(m, ws);
    let mut torque_nm = [0.0; 6];
    torque_nm[..CHAINS].copy_from_slice(&ws.tau_nm[..CHAINS]);
    for (col, t) in ws.tau_nm.iter().enumerate().take(m.n_theta()).skip(3) {
        if let Some(chain) = m.chain_of_column(col) {
            torque_nm[3 + chain - 1] = *t;
        }
    }
    for t in &mut torque_nm {
        if !t.is_finite() {
            *t = 0.0;
        }
    }
    Ok(JointTorques { pose: x, torque_nm })
}

fn solve3(a: &[[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |a: &[[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(a);
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut ak = *a;
        for row in 0..3 {
            ak[row][k] = r[row];
        }
        det(&ak) / d
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::UnlockSet;
    use crate::profile::Profile;
    use std::path::Path;

    /// The arms' viscous and Coulomb friction and the rotors' reflected inertia add to each
    /// motor torque exactly their own terms (b theta_dot + c sign theta_dot + J g^2
    /// theta_ddot at an arm; (lead / 2 pi) J (2 pi g / lead)^2 delta_ddot at a carriage),
    /// and with all of them 0 nothing changes. (No joint at rest: the Coulomb term's sign
    /// there is that of the rounding in the model's own joint rate.)
    #[test]
    fn friction_and_rotor_inertia_add_their_own_terms() {
        let base = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        let mut p = base.clone();
        p.friction.revolute_viscous_nm_s_per_rad = 0.02;
        p.friction.revolute_coulomb_nm = 0.015;
        p.inertia.motor_rotor_inertia_kg_m2 = 8.3e-5;
        let q0 = {
            let m = Manipulator::new(&base, UnlockSet::ALL);
            let mut ws = Workspace::new();
            let pr = PoseRates {
                x: [0.0, 0.02, 0.0],
                ..PoseRates::default()
            };
            inverse_kinematics(&m, &pr, &DeltaRates::default(), &mut ws).unwrap();
            [
                ws.chains[0].theta_rad(),
                ws.chains[1].theta_rad(),
                ws.chains[2].theta_rad(),
            ]
        };
        let q: [[f64; 3]; 6] = [
            [q0[0], 0.4, -2.0],
            [q0[1], -0.3, 1.5],
            [q0[2], 0.25, 0.7],
            [0.0, 0.01, 0.2],
            [0.0, -0.02, -0.1],
            [0.0, 0.0, 0.3],
        ];
        let run = |p: &Profile| {
            let m = Manipulator::new(p, UnlockSet::ALL);
            joint_motion_torques(&m, &q, [0.0, 0.02, 0.0], &mut Workspace::new()).unwrap()
        };
        let (plain, full) = (run(&base), run(&p));
        let g = p.motor.gear_ratio;
        let lead = p.transmission.screw_lead_m;
        let j = p.inertia.motor_rotor_inertia_kg_m2;
        for i in 0..3 {
            let sign = if q[i][1] > 0.0 {
                1.0
            } else if q[i][1] < 0.0 {
                -1.0
            } else {
                0.0
            };
            let expected = 0.02 * q[i][1] + 0.015 * sign + j * g * g * q[i][2];
            let got = full.torque_nm[i] - plain.torque_nm[i];
            assert!(
                (got - expected).abs() < 1e-9,
                "theta{}: {got} vs {expected}",
                i + 1
            );
            let k = lead / std::f64::consts::TAU;
            let expected = k * j * (std::f64::consts::TAU * g / lead).powi(2) * q[3 + i][2];
            let got = full.torque_nm[3 + i] - plain.torque_nm[3 + i];
            assert!(
                (got - expected).abs() < 1e-9 * expected.abs().max(1.0),
                "delta{}: {got} vs {expected}",
                i + 1
            );
        }
        let mut zero = base.clone();
        zero.friction.revolute_viscous_nm_s_per_rad = 0.0;
        assert_eq!(run(&zero), plain);
    }
}
