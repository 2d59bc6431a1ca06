//! The simulated manipulator: joint motions in, platform pose and joint torques out.
//!
//! The pose follows the joints by forward kinematics. Its rates come from the velocity
//! and acceleration relations of the model itself: with X fixed, inverse kinematics at
//! X_dot = 0 gives theta_dot_0 (the part due to delta_dot), and theta_dot - theta_dot_0
//! = B0^-1 A X_dot; likewise theta_ddot - theta_ddot_0 = B0^-1 A X_ddot. So A X_dot and
//! A X_ddot are solved exactly from the joints' own velocity and acceleration (no
//! differencing). The torques are the model's inverse dynamics at that motion.

use crate::model::{
    CHAINS, DeltaRates, ForwardError, Manipulator, PoseRates, UnlockSet, Workspace,
    forward_kinematics, generalised_forces, inverse_kinematics, motor_torques,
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
        let m = &self.m;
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
        self.torque_nm = [0.0; 6];
        let x = match forward_kinematics(m, theta, d.delta_m, self.guess) {
            Ok(x) => x,
            Err(e) => {
                self.pose = None;
                self.assembly_error = Some(e);
                return self.torque_nm;
            }
        };
        self.pose = Some(x);
        self.assembly_error = None;
        self.guess = x;
        let ws = &mut self.ws;
        let mut pr = PoseRates {
            x,
            ..PoseRates::default()
        };
        // X_dot from A X_dot = B0 (theta_dot - theta_dot_0).
        if inverse_kinematics(m, &pr, &d, ws).is_err() {
            return self.torque_nm;
        }
        let b0: [f64; 3] = std::array::from_fn(|i| {
            let [l1, l2] = m.link_lengths_m();
            l1 * l2 * ws.chains[i].sin_bt
        });
        let rhs: [f64; 3] = std::array::from_fn(|i| b0[i] * (q[i][1] - ws.chains[i].theta_dot));
        let Some(x_dot) = solve3(&ws.a, rhs) else {
            return self.torque_nm;
        };
        pr.x_dot = x_dot;
        if inverse_kinematics(m, &pr, &d, ws).is_err() {
            return self.torque_nm;
        }
        let rhs: [f64; 3] = std::array::from_fn(|i| b0[i] * (q[i][2] - ws.chains[i].theta_ddot));
        let Some(x_ddot) = solve3(&ws.a, rhs) else {
            return self.torque_nm;
        };
        pr.x_ddot = x_ddot;
        if inverse_kinematics(m, &pr, &d, ws).is_err() || !generalised_forces(m, &pr, ws) {
            return self.torque_nm;
        }
        motor_torques(m, ws);
        for i in 0..CHAINS {
            self.torque_nm[i] = ws.tau_nm[i];
        }
        for (col, t) in ws.tau_nm.iter().enumerate().take(m.n_theta()).skip(3) {
            if let Some(chain) = m.chain_of_column(col) {
                self.torque_nm[3 + chain - 1] = *t;
            }
        }
        for t in &mut self.torque_nm {
            if !t.is_finite() {
                *t = 0.0;
            }
        }
        self.torque_nm
    }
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
