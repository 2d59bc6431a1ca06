//! The physics of the paper (Sections 3-4, MODEL.md), pure and allocation-free in the hot path.
//!
//! `Manipulator` is immutable, built from a profile and the set of unlocked prismatic axes.
//! Per-call results live in a `Workspace` (Pinocchio's model/data split), so evaluations run in
//! parallel with one workspace per thread.

mod conditioning;
mod dual;
mod dynamics;
mod evaluate;
mod forward;
pub mod identify;
mod joint_motion;
mod kinematics;
mod real;
pub mod task;
mod unlock;
mod vec2;

pub use conditioning::{KappaParts, kappa, kappa_of};
pub use dual::{DELTA_DIRECTIONS, Dual, SampleGradient, sample_gradient};
pub use dynamics::{
    BodyJacobians, Jacobians, generalised_forces, jacobians, kinetic_energy_rate, motor_torques,
};
pub use evaluate::{
    Evaluation, PartialEvaluation, Trace, TrajectoryInput, TrajectoryUnreachable,
    batched_evaluation, evaluate_run, evaluate_trajectory,
};
pub use forward::{
    AssemblyError, FORWARD_MAX_ITERATIONS, FORWARD_TOLERANCE, ForwardError, assembled_pose,
    forward_kinematics, held_deltas, pose_guesses, pose_of_joints,
};
pub use joint_motion::{JointMotionError, JointTorques, joint_motion_torques};
pub use kinematics::{ChainState, inverse_kinematics};
pub use task::{Task, TaskPoint, TaskSamples, TimeLaw};
pub use unlock::{UnlockSet, UnlockSetError};

use crate::profile::{InertiaReference, Profile};

/// Index of chain i (0-based here; the paper counts 1..3).
pub const CHAINS: usize = 3;
/// Largest Theta: three revolute joints and three prismatic axes.
pub const MAX_JOINTS: usize = 6;

/// A pose X = [x, y, alpha] (m, m, rad) with its first and second time derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseRates<T = f64> {
    pub x: [T; 3],
    pub x_dot: [T; 3],
    pub x_ddot: [T; 3],
}

/// Where the three prismatic axes stand and move (locked ones at their fixed delta, at rest).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DeltaRates<T = f64> {
    pub delta_m: [T; 3],
    pub delta_dot: [T; 3],
    pub delta_ddot: [T; 3],
}

/// A pose no working mode of a chain reaches.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "chain {chain} cannot reach the pose (x={x_m:.4} m, y={y_m:.4} m, alpha={alpha_rad:.4} rad) with delta={delta_m:.4} m: |C-A| = {distance_m:.4} m outside [{reach_min_m:.4}, {reach_max_m:.4}] m"
)]
pub struct Unreachable {
    /// 1-based chain number, as in the paper.
    pub chain: usize,
    pub x_m: f64,
    pub y_m: f64,
    pub alpha_rad: f64,
    pub delta_m: f64,
    pub distance_m: f64,
    pub reach_min_m: f64,
    pub reach_max_m: f64,
}

/// The geometry of one chain (fixed by the profile).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ChainGeometry {
    /// a e(lambda_i): where guide i passes at delta = 0.
    pub guide_origin: [f64; 2],
    /// e(gamma_i)
    pub e_gamma: [f64; 2],
    /// e(eta_i): C_i = D - h R(alpha) e(eta_i)
    pub e_eta: [f64; 2],
    pub mode: f64,
    /// Column of this chain's prismatic axis in Theta, if unlocked.
    pub column: Option<usize>,
}

/// The manipulator: geometry, inertias and which prismatic axes are unlocked. Immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct Manipulator {
    pub(crate) chains: [ChainGeometry; CHAINS],
    unlocked: UnlockSet,
    pub(crate) n_theta: usize,
    pub(crate) h: f64,
    pub(crate) l1: f64,
    pub(crate) l2: f64,
    pub(crate) lc: f64,
    pub(crate) inv_l2: f64,
    pub(crate) m0: f64,
    pub(crate) m1: f64,
    pub(crate) s1: f64,
    pub(crate) i1_pivot: f64,
    pub(crate) m2: f64,
    pub(crate) s2: f64,
    pub(crate) i2_pivot: f64,
    pub(crate) me: f64,
    pub(crate) ie: f64,
    pub(crate) mu: f64,
    /// Revolute viscous (N.m s/rad) and Coulomb (N.m) friction after the gear.
    pub(crate) revolute_viscous: f64,
    pub(crate) revolute_coulomb: f64,
    /// Rotor inertia reflected to the joint: J g^2 at an arm (kg m^2), J (2 pi g / lead)^2 at
    /// a carriage (kg), so the motor torque of an axis gains it times the joint acceleration.
    pub(crate) rotor_revolute: f64,
    pub(crate) rotor_prismatic: f64,
    pub(crate) lead_m: f64,
    stroke_m: [f64; 2],
    locked_delta_m: [f64; 3],
}

impl Manipulator {
    pub fn new(profile: &Profile, unlocked: UnlockSet) -> Manipulator {
        let g = &profile.geometry;
        let n = &profile.inertia;
        let mut chains = [ChainGeometry {
            guide_origin: [0.0; 2],
            e_gamma: [0.0; 2],
            e_eta: [0.0; 2],
            mode: 1.0,
            column: None,
        }; CHAINS];
        let mut col = 3;
        for (i, c) in chains.iter_mut().enumerate() {
            c.guide_origin = [
                g.base_distance_m * g.lambda_rad[i].cos(),
                g.base_distance_m * g.lambda_rad[i].sin(),
            ];
            c.e_gamma = [g.gamma_rad[i].cos(), g.gamma_rad[i].sin()];
            c.e_eta = [g.eta_rad[i].cos(), g.eta_rad[i].sin()];
            c.mode = f64::from(g.working_mode[i]);
            if unlocked.contains(i + 1) {
                c.column = Some(col);
                col += 1;
            }
        }
        let pivot = |i_cm: f64, m: f64, s: f64| match n.inertia_reference {
            InertiaReference::CentreOfMass => i_cm + m * s * s,
            InertiaReference::Pivot => i_cm,
        };
        Manipulator {
            chains,
            unlocked,
            n_theta: col,
            h: g.platform_radius_m,
            l1: g.link1_m,
            l2: g.link2_m,
            lc: std::f64::consts::SQRT_2 * g.platform_radius_m,
            inv_l2: 1.0 / g.link2_m,
            m0: n.carriage_mass_kg,
            m1: n.link1_mass_kg,
            s1: n.link1_com_m,
            i1_pivot: pivot(n.link1_inertia_kg_m2, n.link1_mass_kg, n.link1_com_m),
            m2: n.link2_mass_kg,
            s2: n.link2_com_m,
            i2_pivot: pivot(n.link2_inertia_kg_m2, n.link2_mass_kg, n.link2_com_m),
            me: n.end_effector_mass_kg,
            ie: n.end_effector_inertia_kg_m2,
            mu: profile.friction.prismatic_viscous_n_s_per_m,
            revolute_viscous: profile.friction.revolute_viscous_nm_s_per_rad,
            revolute_coulomb: profile.friction.revolute_coulomb_nm,
            rotor_revolute: n.motor_rotor_inertia_kg_m2 * profile.motor.gear_ratio.powi(2),
            rotor_prismatic: n.motor_rotor_inertia_kg_m2
                * (std::f64::consts::TAU * profile.motor.gear_ratio
                    / profile.transmission.screw_lead_m)
                    .powi(2),
            lead_m: profile.transmission.screw_lead_m,
            stroke_m: g.stroke_m,
            locked_delta_m: g.locked_delta_m,
        }
    }

    pub fn unlocked(&self) -> UnlockSet {
        self.unlocked
    }
    /// 3 + M: the length of Theta.
    pub fn n_theta(&self) -> usize {
        self.n_theta
    }
    pub fn stroke_m(&self) -> [f64; 2] {
        self.stroke_m
    }
    pub fn locked_delta_m(&self) -> [f64; 3] {
        self.locked_delta_m
    }
    /// The characteristic length Lc = sqrt(2) h of eq. 23.
    pub fn characteristic_length_m(&self) -> f64 {
        self.lc
    }
    /// Names of the joints of Theta in order: theta1..3 then delta of the unlocked chains.
    pub fn joint_names(&self) -> Vec<String> {
        let mut names: Vec<String> = (1..=3).map(|i| format!("theta{i}")).collect();
        names.extend(self.unlocked.chains().map(|i| format!("delta{i}")));
        names
    }
    /// The chain (1-based) whose prismatic axis is Theta's column `col` (>= 3).
    pub fn chain_of_column(&self, col: usize) -> Option<usize> {
        self.chains
            .iter()
            .position(|c| c.column == Some(col))
            .map(|i| i + 1)
    }
    /// Guide i's point at stroke delta: A_i = a e(lambda_i) + delta e(gamma_i).
    pub fn guide_point(&self, chain: usize, delta_m: f64) -> [f64; 2] {
        let c = &self.chains[chain];
        [
            c.guide_origin[0] + delta_m * c.e_gamma[0],
            c.guide_origin[1] + delta_m * c.e_gamma[1],
        ]
    }
    pub fn platform_radius_m(&self) -> f64 {
        self.h
    }
    pub fn link_lengths_m(&self) -> [f64; 2] {
        [self.l1, self.l2]
    }
    /// Platform joint C_i for the pose x = [x, y, alpha].
    pub fn platform_joint(&self, chain: usize, x: &[f64; 3]) -> [f64; 2] {
        let (s, c) = x[2].sin_cos();
        let e = self.chains[chain].e_eta;
        // e(alpha + eta) = R(alpha) e(eta)
        let u = [c * e[0] - s * e[1], s * e[0] + c * e[1]];
        [x[0] - self.h * u[0], x[1] - self.h * u[1]]
    }
}

/// Per-call buffers: the chain states of one sample and the matrices derived from them.
/// One per thread; nothing allocates after `Workspace::new`. The batched evaluation keeps a
/// `Workspace<Lanes<N>>` of N samples on its stack.
#[derive(Debug, Clone, Default)]
pub struct Workspace<T = f64> {
    pub chains: [ChainState<T>; CHAINS],
    /// e(alpha + eta_i) and n(alpha + eta_i) for the current pose.
    pub(crate) e_ae: [[T; 2]; CHAINS],
    /// A of eq. 2 (row i: chain i).
    pub a: [[T; 3]; 3],
    /// det(A).
    pub det_a: T,
    /// tau_g of eq. 14 (generalised forces), then tau of eq. 22 (motor torques), Theta order.
    pub tau_g: [T; MAX_JOINTS],
    pub tau_nm: [T; MAX_JOINTS],
    /// Theta_dot in Theta order.
    pub theta_dot: [T; MAX_JOINTS],
}

impl Workspace {
    pub fn new() -> Workspace {
        Workspace::default()
    }
}
