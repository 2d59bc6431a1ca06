//! Inverse kinematics (eq. 1) with rates and accelerations computed analytically
//! (MODEL.md: differentiate |C_i - B_i| = l2), and the matrix A of eq. 2.

use super::real::Real;
use super::vec2::{add, cross, dot, perp, scale, splat2, sub};
use super::{CHAINS, DeltaRates, Manipulator, PoseRates, Unreachable, Workspace};

/// |sin(beta_i - theta_i)| below this is a Type-I singularity (arm stretched or folded).
pub(crate) const TYPE_I_SIN: f64 = 1e-9;

/// One chain at one sample (or, with `T = Lanes<N>`, at N samples): points, link directions,
/// and their rates.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChainState<T = f64> {
    pub delta_m: T,
    pub delta_dot: T,
    pub delta_ddot: T,
    /// Joint points A_i (motor), B_i (elbow), C_i (platform).
    pub a_pt: [T; 2],
    pub b_pt: [T; 2],
    pub c_pt: [T; 2],
    /// e(theta_i), e(beta_i): unit vectors of links A_iB_i and B_iC_i.
    pub e_theta: [T; 2],
    pub e_beta: [T; 2],
    /// sin and cos of beta_i - theta_i.
    pub sin_bt: T,
    pub cos_bt: T,
    pub theta_dot: T,
    pub theta_ddot: T,
    pub beta_dot: T,
    pub beta_ddot: T,
    pub a_dot: [T; 2],
    pub a_ddot: [T; 2],
    pub b_dot: [T; 2],
    pub b_ddot: [T; 2],
    pub c_dot: [T; 2],
    pub c_ddot: [T; 2],
}

impl ChainState {
    /// theta_i (rad), from its unit vector; only computed when asked (an atan2).
    pub fn theta_rad(&self) -> f64 {
        self.e_theta[1].atan2(self.e_theta[0])
    }
    pub fn beta_rad(&self) -> f64 {
        self.e_beta[1].atan2(self.e_beta[0])
    }
    /// An arm stretched straight or folded (Type-I singularity).
    pub fn is_type_i_singular(&self) -> bool {
        self.sin_bt.abs() < TYPE_I_SIN
    }
}

/// Solve eq. 1 for every chain at pose `x` with the prismatic axes at `d`, and fill the chain
/// states (positions, rates, accelerations) and A of eq. 2 in `ws`. No allocation, no trigonometry
/// but one sin_cos: link directions are built from unit vectors; one square root per chain.
#[inline(always)]
pub fn inverse_kinematics(
    m: &Manipulator,
    x: &PoseRates,
    d: &DeltaRates,
    ws: &mut Workspace,
) -> Result<(), Unreachable> {
    solve_chains(m, x, d, ws).map_err(|(_, e)| e)
}

/// `inverse_kinematics` for one sample or several side by side; an unreachable pose names the
/// first lane (sample) where a chain fails.
///
/// The three chains are independent and each is a long chain of dependent operations, so they
/// are computed in lockstep (every step for chains 1, 2, 3, then the next step): the processor
/// overlaps the chains' latencies.
#[inline(always)]
pub(crate) fn solve_chains<T: Real>(
    m: &Manipulator,
    x: &PoseRates<T>,
    d: &DeltaRates<T>,
    ws: &mut Workspace<T>,
) -> Result<(), (usize, Unreachable)> {
    let (l1, l2, h) = (T::splat(m.l1), T::splat(m.l2), T::splat(m.h));
    let inv_l2 = T::splat(m.inv_l2);
    let l1l1_m_l2l2 = T::splat(m.l1 * m.l1 - m.l2 * m.l2);
    let four_l1l1 = T::splat(4.0 * m.l1 * m.l1);
    let (inv_2l1, inv_2l2) = (T::splat(0.5 / m.l1), T::splat(0.5 * m.inv_l2));
    let minus_two_l2 = T::splat(-(2.0 * m.l2));
    let (one, two) = (T::splat(1.0), T::splat(2.0));
    let (sa, ca) = x.x[2].sin_cos();
    let pos = [x.x[0], x.x[1]];
    let vel = [x.x_dot[0], x.x_dot[1]];
    let acc = [x.x_ddot[0], x.x_ddot[1]];
    let (ad, add_) = (x.x_dot[2], x.x_ddot[2]);
    // Joint points and their rates; v = C - A and what eq. 1 needs of it.
    let mut v = [[T::default(); 2]; CHAINS];
    let mut dist2 = [T::default(); CHAINS];
    let mut cn = [T::default(); CHAINS];
    let mut radicand = [T::default(); CHAINS];
    for i in 0..CHAINS {
        let g = &m.chains[i];
        let e_eta: [T; 2] = splat2(g.e_eta);
        let e_gamma: [T; 2] = splat2(g.e_gamma);
        // e(alpha + eta_i) = R(alpha) e(eta_i)
        let u = [ca * e_eta[0] - sa * e_eta[1], sa * e_eta[0] + ca * e_eta[1]];
        let nu = perp(u);
        ws.e_ae[i] = u;
        let s = &mut ws.chains[i];
        s.delta_m = d.delta_m[i];
        s.delta_dot = d.delta_dot[i];
        s.delta_ddot = d.delta_ddot[i];
        s.a_pt = add(splat2(g.guide_origin), scale(d.delta_m[i], e_gamma));
        s.a_dot = scale(d.delta_dot[i], e_gamma);
        s.a_ddot = scale(d.delta_ddot[i], e_gamma);
        s.c_pt = sub(pos, scale(h, u));
        s.c_dot = sub(vel, scale(h * ad, nu));
        s.c_ddot = add(sub(acc, scale(h * add_, nu)), scale(h * ad * ad, u));
        // With d = |v|: 2 l1 d cos(acos c) = d^2 + l1^2 - l2^2 =: cn, and
        // 2 l1 d sin(acos c) = m sqrt(4 l1^2 d^2 - cn^2) =: sq. Reachable iff the radicand is
        // >= 0 (|c| <= 1).
        v[i] = sub(s.c_pt, s.a_pt);
        dist2[i] = dot(v[i], v[i]);
        cn[i] = dist2[i] + l1l1_m_l2l2;
        radicand[i] = four_l1l1 * dist2[i] - cn[i] * cn[i];
    }
    for lane in 0..radicand[0].lanes().len() {
        for i in 0..CHAINS {
            // Negative, or NaN (a pose or delta that is not finite).
            let r = radicand[i].lanes()[lane];
            if r.is_nan() || r < 0.0 {
                return Err((
                    lane,
                    Unreachable {
                        chain: i + 1,
                        x_m: x.x[0].lanes()[lane],
                        y_m: x.x[1].lanes()[lane],
                        alpha_rad: x.x[2].lanes()[lane],
                        delta_m: d.delta_m[i].lanes()[lane],
                        distance_m: dist2[i].lanes()[lane].sqrt(),
                        reach_min_m: (m.l1 - m.l2).abs(),
                        reach_max_m: m.l1 + m.l2,
                    },
                ));
            }
        }
    }
    let mut inv_den = [T::default(); CHAINS];
    for i in 0..CHAINS {
        let s = &mut ws.chains[i];
        let sq = T::splat(m.chains[i].mode) * radicand[i].sqrt();
        let inv_d2 = one / dist2[i];
        // e(theta) = R(acos c) v / d = (cn v + sq n(v)) / (2 l1 d^2), and C - B = v - l1 e(theta)
        // = ((2 d^2 - cn) v - sq n(v)) / (2 d^2), of length l2.
        let (vi, nv) = (v[i], perp(v[i]));
        let cm = two * dist2[i] - cn[i];
        let kt = inv_d2 * inv_2l1;
        let kb = inv_d2 * inv_2l2;
        s.e_theta = [
            (cn[i] * vi[0] + sq * nv[0]) * kt,
            (cn[i] * vi[1] + sq * nv[1]) * kt,
        ];
        s.e_beta = [
            (cm * vi[0] - sq * nv[0]) * kb,
            (cm * vi[1] - sq * nv[1]) * kb,
        ];
        s.b_pt = add(s.a_pt, scale(l1, s.e_theta));
        // l2 sin(beta - theta) = cross(e(theta), v) = -sq / (2 l1), and
        // l2 cos(beta - theta) = e(theta).v - l1 = cn / (2 l1) - l1 (the law of cosines).
        s.sin_bt = -sq * inv_2l1 * inv_l2;
        s.cos_bt = (cn[i] * inv_2l1 - l1) * inv_l2;
        // 1 / (l1 sin(beta - theta)) = -2 l2 / sq
        inv_den[i] = minus_two_l2 / sq;
    }
    for (s, &inv_den) in ws.chains.iter_mut().zip(&inv_den) {
        let n_theta = perp(s.e_theta);
        let n_beta = perp(s.e_beta);
        let w = sub(s.c_dot, s.a_dot);
        s.theta_dot = dot(s.e_beta, w) * inv_den;
        s.b_dot = add(s.a_dot, scale(l1 * s.theta_dot, n_theta));
        // n(beta).(C_dot - B_dot) with B_dot - A_dot = l1 theta_dot n(theta) and
        // n(beta).n(theta) = cos(beta - theta): beta_dot without waiting for B_dot.
        s.beta_dot = (dot(n_beta, w) - l1 * s.theta_dot * s.cos_bt) * inv_l2;
    }
    for (s, &inv_den) in ws.chains.iter_mut().zip(&inv_den) {
        let n_theta = perp(s.e_theta);
        let n_beta = perp(s.e_beta);
        let wd = sub(s.c_ddot, s.a_ddot);
        let l1_theta_dot2 = l1 * s.theta_dot * s.theta_dot;
        s.theta_ddot =
            (dot(s.e_beta, wd) + l1_theta_dot2 * s.cos_bt + l2 * s.beta_dot * s.beta_dot) * inv_den;
        s.b_ddot = sub(
            add(s.a_ddot, scale(l1 * s.theta_ddot, n_theta)),
            scale(l1_theta_dot2, s.e_theta),
        );
        // n(beta).(C_ddot - B_ddot), B_ddot - A_ddot = l1 theta_ddot n(theta) - l1 theta_dot^2
        // e(theta), n(beta).e(theta) = -sin(beta - theta): again without waiting for B_ddot.
        s.beta_ddot =
            (dot(n_beta, wd) - l1 * s.theta_ddot * s.cos_bt - l1_theta_dot2 * s.sin_bt) * inv_l2;
    }
    let minus_l2_h = T::splat(-m.l2 * m.h);
    for i in 0..CHAINS {
        let s = &ws.chains[i];
        // Row i of A (eq. 2): l2 [cos b, sin b, -h sin(b - eta - alpha)]; sin(b - (alpha+eta)) = cross(u, e_beta).
        ws.a[i] = [
            l2 * s.e_beta[0],
            l2 * s.e_beta[1],
            minus_l2_h * cross(ws.e_ae[i], s.e_beta),
        ];
    }
    let a = &ws.a;
    ws.det_a = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    // Theta_dot in Theta order.
    ws.theta_dot = [T::default(); super::MAX_JOINTS];
    for i in 0..CHAINS {
        ws.theta_dot[i] = ws.chains[i].theta_dot;
        if let Some(col) = m.chains[i].column {
            ws.theta_dot[col] = ws.chains[i].delta_dot;
        }
    }
    Ok(())
}
