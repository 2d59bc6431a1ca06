//! Generalised forces by the principle of virtual work (eq. 12-14), friction (eq. 21) and
//! force-to-torque conversion (eq. 22); the Jacobians J, K_ij of eq. 3-11 for inspection.
//!
//! The hot path never forms J = A^-1 B: every body's contribution K_ij^T p_ij is sparse except
//! through the platform, so the platform-side terms are gathered into one wrench W and mapped
//! once, J^T W = B^T (A^-T W), with a single 3x3 solve per sample.

use super::real::Real;
use super::vec2::{dot, perp, splat2};
use super::{CHAINS, MAX_JOINTS, Manipulator, PoseRates, Workspace};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Fill `ws.tau_g` (eq. 14, Theta order) from the chain states of `inverse_kinematics`.
/// Returns false where A is singular (then tau_g is +inf).
#[inline(always)]
pub fn generalised_forces(m: &Manipulator, x: &PoseRates, ws: &mut Workspace) -> bool {
    forces(m, x, ws);
    regular(ws.det_a)
}

/// A is regular: the platform wrench maps to the joints.
#[inline(always)]
pub(crate) fn regular(det_a: f64) -> bool {
    det_a != 0.0 && det_a.is_finite()
}

/// `generalised_forces` for one sample or several side by side.
#[inline(always)]
pub(crate) fn forces<T: Real>(m: &Manipulator, x: &PoseRates<T>, ws: &mut Workspace<T>) {
    let c = |v: f64| T::splat(v);
    let (l1, l2, h, inv_l2) = (c(m.l1), c(m.l2), c(m.h), c(m.inv_l2));
    let (m0, m1, m2, s1, s2) = (c(m.m0), c(m.m1), c(m.m2), c(m.s1), c(m.s2));
    let (m1s1, m2s2) = (c(m.m1 * m.s1), c(m.m2 * m.s2));
    let (i1, i2) = (c(m.i1_pivot), c(m.i2_pivot));
    let mut tau = [T::default(); MAX_JOINTS];
    // Platform wrench W = p_e + the platform-side part of every link-2 term.
    let mut w = [
        c(m.me) * x.x_ddot[0],
        c(m.me) * x.x_ddot[1],
        c(m.ie) * x.x_ddot[2],
    ];
    for i in 0..CHAINS {
        let s = &ws.chains[i];
        let g = &m.chains[i];
        let n_theta = perp(s.e_theta);
        let n_beta = perp(s.e_beta);

        // j = 0: the carriage, a point mass at A_i (only on an unlocked axis).
        // j = 1: link A_iB_i, pivot A_i, phi = theta_i (eq. 12).
        let f1 = [
            m1 * (s.a_ddot[0]
                + s1 * (s.theta_ddot * n_theta[0] - s.theta_dot * s.theta_dot * s.e_theta[0])),
            m1 * (s.a_ddot[1]
                + s1 * (s.theta_ddot * n_theta[1] - s.theta_dot * s.theta_dot * s.e_theta[1])),
        ];
        let t1 = m1s1 * dot(n_theta, s.a_ddot) + i1 * s.theta_ddot;
        // j = 2: link B_iC_i, pivot B_i, phi = beta_i.
        let f2 = [
            m2 * (s.b_ddot[0]
                + s2 * (s.beta_ddot * n_beta[0] - s.beta_dot * s.beta_dot * s.e_beta[0])),
            m2 * (s.b_ddot[1]
                + s2 * (s.beta_ddot * n_beta[1] - s.beta_dot * s.beta_dot * s.e_beta[1])),
        ];
        let t2 = m2s2 * dot(n_beta, s.b_ddot) + i2 * s.beta_ddot;
        let t2_l2 = t2 * inv_l2;

        // theta_i: link 1 turns with it; link 2's pivot B moves by l1 n(theta) per unit theta_dot,
        // and beta_dot loses n(beta).(l1 n(theta))/l2 = l1 cos(beta - theta)/l2 of it.
        tau[i] = tau[i] + (t1 + l1 * dot(n_theta, f2) - t2_l2 * l1 * s.cos_bt);
        if let Some(col) = g.column {
            let e = splat2(g.e_gamma);
            tau[col] = tau[col]
                + (m0 * dot(e, s.a_ddot) + dot(e, f1) + dot(e, f2) - t2_l2 * dot(n_beta, e));
        }
        // beta_dot = n(beta).(C_dot - B_dot)/l2 with C_dot = D_dot - h alpha_dot n(alpha + eta).
        let n_ae = perp(ws.e_ae[i]);
        w[0] = w[0] + t2_l2 * n_beta[0];
        w[1] = w[1] + t2_l2 * n_beta[1];
        w[2] = w[2] - t2_l2 * h * dot(n_ae, n_beta);
    }
    // J^T W = B^T A^-T W: solve A^T q = W by the adjugate.
    let cof = cofactors(&ws.a);
    // A^-T = cof / det, so q_i = sum_k cof[i][k] W_k / det.
    let inv_det = c(1.0) / ws.det_a;
    let mut q = [T::default(); 3];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi = (cof[i][0] * w[0] + cof[i][1] * w[1] + cof[i][2] * w[2]) * inv_det;
    }
    let l1l2 = c(m.l1 * m.l2);
    for i in 0..CHAINS {
        let s = &ws.chains[i];
        tau[i] = tau[i] + l1l2 * s.sin_bt * q[i];
        if let Some(col) = m.chains[i].column {
            tau[col] = tau[col] + l2 * dot(s.e_beta, splat2(m.chains[i].e_gamma)) * q[i];
        }
    }
    // Where A is singular, +inf.
    for (lane, &det) in ws.det_a.lanes().iter().enumerate() {
        if !regular(det) {
            for t in &mut tau {
                t.lanes_mut()[lane] = f64::INFINITY;
            }
        }
    }
    ws.tau_g = tau;
}

/// Friction (eq. 21) and the force-to-torque conversion of the prismatic axes (eq. 22):
/// fills `ws.tau_nm` from `ws.tau_g`. Beyond the paper (all 0 in the shipped profile): the
/// arms' viscous and Coulomb friction, and every motor's rotor inertia reflected through its
/// gear (and screw), added where each axis' motor torque is formed.
#[inline(always)]
pub fn motor_torques(m: &Manipulator, ws: &mut Workspace) {
    torques(m, ws)
}

/// `motor_torques` for one sample or several side by side.
#[inline(always)]
pub(crate) fn torques<T: Real>(m: &Manipulator, ws: &mut Workspace<T>) {
    let k = T::splat(m.lead_m / (2.0 * std::f64::consts::PI));
    let mu = T::splat(m.mu);
    ws.tau_nm = ws.tau_g;
    let extra = m.revolute_viscous != 0.0
        || m.revolute_coulomb != 0.0
        || m.rotor_revolute != 0.0
        || m.rotor_prismatic != 0.0;
    for i in 0..CHAINS {
        if let Some(col) = m.chains[i].column {
            let mut f = ws.tau_g[col] + mu * ws.chains[i].delta_dot;
            if extra {
                f = f + T::splat(m.rotor_prismatic) * ws.chains[i].delta_ddot;
            }
            ws.tau_nm[col] = k * f;
        }
    }
    // Skipped when all are 0 so the paper's figures keep their bits.
    if extra {
        for i in 0..CHAINS {
            let s = &ws.chains[i];
            let mut sign = T::splat(0.0);
            for (o, &w) in sign.lanes_mut().iter_mut().zip(s.theta_dot.lanes()) {
                *o = if w > 0.0 {
                    1.0
                } else if w < 0.0 {
                    -1.0
                } else {
                    0.0
                };
            }
            ws.tau_nm[i] = ws.tau_nm[i]
                + T::splat(m.revolute_viscous) * s.theta_dot
                + T::splat(m.revolute_coulomb) * sign
                + T::splat(m.rotor_revolute) * s.theta_ddot;
        }
    }
    for t in ws.tau_nm.iter_mut() {
        t.set_where(f64::is_nan, f64::INFINITY);
    }
}

/// cof[i][j] = cofactor of a[i][j].
#[inline(always)]
fn cofactors<T: Real>(a: &[[T; 3]; 3]) -> [[T; 3]; 3] {
    [
        [
            a[1][1] * a[2][2] - a[1][2] * a[2][1],
            a[1][2] * a[2][0] - a[1][0] * a[2][2],
            a[1][0] * a[2][1] - a[1][1] * a[2][0],
        ],
        [
            a[0][2] * a[2][1] - a[0][1] * a[2][2],
            a[0][0] * a[2][2] - a[0][2] * a[2][0],
            a[0][1] * a[2][0] - a[0][0] * a[2][1],
        ],
        [
            a[0][1] * a[1][2] - a[0][2] * a[1][1],
            a[0][2] * a[1][0] - a[0][0] * a[1][2],
            a[0][0] * a[1][1] - a[0][1] * a[1][0],
        ],
    ]
}

/// K_ij of eq. 7-11 for one chain: rows [P_dot_x, P_dot_y, phi_dot] of each body per Theta_dot.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyJacobians {
    /// j = 0, the carriage (zero for a locked axis).
    pub k0: SMatrix<f64, 3, MAX_JOINTS>,
    /// j = 1, link A_iB_i.
    pub k1: SMatrix<f64, 3, MAX_JOINTS>,
    /// j = 2, link B_iC_i (its pivot B_i).
    pub k2: SMatrix<f64, 3, MAX_JOINTS>,
}

/// A, B, J of eq. 2-3 and the body Jacobians; columns beyond `n_theta` are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Jacobians {
    pub a: Matrix3<f64>,
    pub b: SMatrix<f64, 3, MAX_JOINTS>,
    /// J = A^-1 B, or None at a Type-II singularity.
    pub j: Option<SMatrix<f64, 3, MAX_JOINTS>>,
    pub bodies: [BodyJacobians; CHAINS],
    pub n_theta: usize,
}

/// The Jacobians at the configuration held in `ws` (after `inverse_kinematics`). For inspection
/// and tests; the hot path does not need them.
pub fn jacobians(m: &Manipulator, ws: &Workspace) -> Jacobians {
    let a = Matrix3::from_fn(|r, c| ws.a[r][c]);
    let mut b = SMatrix::<f64, 3, MAX_JOINTS>::zeros();
    for i in 0..CHAINS {
        let s = &ws.chains[i];
        b[(i, i)] = m.l1 * m.l2 * s.sin_bt;
        if let Some(col) = m.chains[i].column {
            b[(i, col)] = m.l2 * dot(s.e_beta, m.chains[i].e_gamma);
        }
    }
    let j = a.try_inverse().map(|ai| ai * b);
    let zero = SMatrix::<f64, 3, MAX_JOINTS>::zeros();
    let bodies = std::array::from_fn(|i| {
        let s = &ws.chains[i];
        let g = &m.chains[i];
        let n_theta = perp(s.e_theta);
        let n_beta = perp(s.e_beta);
        let (mut k0, mut k1, mut k2) = (zero, zero, zero);
        k1[(2, i)] = 1.0;
        k2[(0, i)] = m.l1 * n_theta[0];
        k2[(1, i)] = m.l1 * n_theta[1];
        if let Some(col) = g.column {
            for k in [&mut k0, &mut k1, &mut k2] {
                k[(0, col)] = g.e_gamma[0];
                k[(1, col)] = g.e_gamma[1];
            }
        }
        // G_i2 (eq. 11): beta_dot = n(beta).([I | -h n(alpha+eta)] J Theta_dot - H_i2 Theta_dot) / l2.
        if let Some(j) = &j {
            let n_ae = perp(ws.e_ae[i]);
            let row = Vector3::new(n_beta[0], n_beta[1], -m.h * dot(n_ae, n_beta)) / m.l2;
            let through_platform = row.transpose() * j;
            for c in 0..MAX_JOINTS {
                let h_col = [k2[(0, c)], k2[(1, c)]];
                k2[(2, c)] = through_platform[c] - dot(n_beta, h_col) / m.l2;
            }
        }
        BodyJacobians { k0, k1, k2 }
    });
    Jacobians {
        a,
        b,
        j,
        bodies,
        n_theta: m.n_theta,
    }
}

/// Kinetic energy rate dT/dt from the body velocities and accelerations, computed without any
/// Jacobian (an independent check of eq. 14: with no friction, tau_g . Theta_dot = dT/dt).
pub fn kinetic_energy_rate(m: &Manipulator, x: &PoseRates, ws: &Workspace) -> f64 {
    let mut p = m.me * (x.x_dot[0] * x.x_ddot[0] + x.x_dot[1] * x.x_ddot[1])
        + m.ie * x.x_dot[2] * x.x_ddot[2];
    // A body with pivot velocity v, acceleration a, angle phi: mass centre velocity
    // v + s phi_dot n(phi), acceleration a + s phi_ddot n - s phi_dot^2 e; inertia about its mass centre.
    let body =
        |mass: f64, s: f64, i_cm: f64, v: [f64; 2], a: [f64; 2], e: [f64; 2], w: f64, wd: f64| {
            let n = perp(e);
            let vc = [v[0] + s * w * n[0], v[1] + s * w * n[1]];
            let ac = [
                a[0] + s * (wd * n[0] - w * w * e[0]),
                a[1] + s * (wd * n[1] - w * w * e[1]),
            ];
            mass * dot(vc, ac) + i_cm * w * wd
        };
    for i in 0..CHAINS {
        let s = &ws.chains[i];
        if m.chains[i].column.is_some() {
            p += m.m0 * dot(s.a_dot, s.a_ddot);
        }
        p += body(
            m.m1,
            m.s1,
            m.i1_pivot - m.m1 * m.s1 * m.s1,
            s.a_dot,
            s.a_ddot,
            s.e_theta,
            s.theta_dot,
            s.theta_ddot,
        );
        p += body(
            m.m2,
            m.s2,
            m.i2_pivot - m.m2 * m.s2 * m.s2,
            s.b_dot,
            s.b_ddot,
            s.e_beta,
            s.beta_dot,
            s.beta_ddot,
        );
    }
    p
}
