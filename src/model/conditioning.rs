//! Conditioning of the homogenised Jacobian A' (eq. 23-24).
//!
//! kappa = sigma_max / sigma_min of A' (A with its third column divided by Lc). Computed in
//! closed form: the largest eigenvalue l1 of S = A'^T A' by the trigonometric method (its cosine
//! of a third of an angle found as the root of a well-conditioned cubic, no libm call), then the
//! other two from the trace and det(S) = det(A')^2, so the smallest is taken from the
//! determinant (accurate near a singularity) rather than by cancellation.

use super::kinematics::TYPE_I_SIN;
use super::real::Real;
use super::{CHAINS, Manipulator, Workspace};

/// The pieces of kappa, for inspection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KappaParts<T = f64> {
    pub sigma_max: T,
    pub sigma_min: T,
    pub kappa: T,
}

/// kappa of the configuration in `ws`; +inf at a singularity of either type, never NaN.
#[inline]
pub fn kappa(m: &Manipulator, ws: &Workspace) -> f64 {
    if type_i_singular(ws, 0) {
        return f64::INFINITY;
    }
    kappa_of(&ws.a, m.lc).kappa
}

/// An arm of the configuration in lane `lane` of `ws` (0 for one sample) stretched straight or
/// folded (then kappa is +inf).
#[inline(always)]
pub(crate) fn type_i_singular<T: Real>(ws: &Workspace<T>, lane: usize) -> bool {
    ws.chains[..CHAINS]
        .iter()
        .any(|c| c.sin_bt.lanes()[lane].abs() < TYPE_I_SIN)
}

/// kappa of A' for a given A and characteristic length.
#[inline]
pub fn kappa_of(a: &[[f64; 3]; 3], lc: f64) -> KappaParts {
    kappa_lanes(a, lc)
}

/// kappa of one A or of several side by side (a lane's kappa is a single long chain of dependent
/// operations; lanes overlap). Branch-free until the end, where singular lanes are replaced.
/// Written for latency: the divisions that do not depend on A (1/Lc) or come early (1/|det|)
/// are off the chain.
#[inline(always)]
pub(crate) fn kappa_lanes<T: Real>(a: &[[T; 3]; 3], lc: f64) -> KappaParts<T> {
    let inv_lc = T::splat(1.0 / lc);
    let h = a.map(|row| [row[0], row[1], row[2] * inv_lc]);
    let det = h[0][0] * (h[1][1] * h[2][2] - h[1][2] * h[2][1])
        - h[0][1] * (h[1][0] * h[2][2] - h[1][2] * h[2][0])
        + h[0][2] * (h[1][0] * h[2][1] - h[1][1] * h[2][0]);
    let inv_abs_det = T::splat(1.0) / det.abs();
    // S = H^T H (symmetric).
    let col = |j: usize, k: usize| h[0][j] * h[0][k] + h[1][j] * h[1][k] + h[2][j] * h[2][k];
    let (s00, s11, s22, s01, s02, s12) = (
        col(0, 0),
        col(1, 1),
        col(2, 2),
        col(0, 1),
        col(0, 2),
        col(1, 2),
    );
    let tr = s00 + s11 + s22;
    let q = tr * T::splat(1.0 / 3.0);
    let p1 = s01 * s01 + s02 * s02 + s12 * s12;
    let (c00, c11, c22) = (s00 - q, s11 - q, s22 - q);
    let p2 = c00 * c00 + c11 * c11 + c22 * c22 + T::splat(2.0) * p1;
    // det(S - q I), the shifted matrix's determinant (no scaling by p needed).
    let det_c = c00 * (c11 * c22 - s12 * s12) - s01 * (s01 * c22 - s12 * s02)
        + s02 * (s01 * s12 - c11 * s02);
    let mut lmax = largest_eigenvalue(q, p2, det_c);
    // S = q I (to rounding): all three eigenvalues are q.
    for ((l, &p2), &q) in lmax.lanes_mut().iter_mut().zip(p2.lanes()).zip(q.lanes()) {
        if p2 <= f64::EPSILON * q * q * 1e-6 {
            *l = q;
        }
    }
    // The other two eigenvalues: sum = tr - lmax, product = det(S)/lmax = det^2/lmax. With
    // lmid the larger, X = lmax lmid = (u + sqrt(u^2 - 4 det^2 lmax)) / 2 where u = lmax sum, and
    // lmin = det^2 / X, so kappa = sqrt(lmax / lmin) = sqrt(lmax X) / |det|: no division here.
    let zero = T::splat(0.0);
    let u = lmax * (tr - lmax).max(zero);
    let d2 = det * det;
    let x = T::splat(0.5) * (u + (u * u - T::splat(4.0) * d2 * lmax).max(zero).sqrt());
    let kappa = (lmax * x).sqrt() * inv_abs_det;
    let sigma_max = lmax.sqrt();
    let mut parts = KappaParts {
        sigma_max,
        sigma_min: sigma_max / kappa,
        kappa: kappa.max(T::splat(1.0)),
    };
    for lane in 0..det.lanes().len() {
        let (det, tr, x, kappa) = (
            det.lanes()[lane],
            tr.lanes()[lane],
            x.lanes()[lane],
            kappa.lanes()[lane],
        );
        // |det| at rounding level of the entries: a singular A' (kappa beyond ~1e13).
        let singular_a = !(det.is_finite() && tr.is_finite())
            || tr == 0.0
            || det.abs() <= 1e-13 * tr * tr.sqrt();
        if singular_a || !(x > 0.0 && kappa.is_finite()) {
            let s = singular(tr);
            parts.sigma_max.lanes_mut()[lane] = s.sigma_max;
            parts.sigma_min.lanes_mut()[lane] = s.sigma_min;
            parts.kappa.lanes_mut()[lane] = s.kappa;
        }
    }
    parts
}

/// Largest eigenvalue of the symmetric S = q I + p B with p = sqrt(p2 / 6), B = (S - q I) / p
/// traceless, r = det(B) / 2 = det(S - q I) / (2 p^3) in [-1, 1]: lmax = q + 2 p cos(acos(r) / 3)
/// (Smith 1961), without trigonometry. With t = cos(acos(r) / 2) = sqrt((1 + r) / 2) and
/// c = cos(acos(r) / 6), cos(acos(r) / 3) = 2 c^2 - 1 and c is the largest root of 4 c^3 - 3 c = t
/// (Chebyshev T3), in [cos(pi/6), 1] where the cubic's slope is at least 6: a polynomial in t
/// (error < 7e-7) and one Halley step give c to rounding, for every r (a near-double largest
/// eigenvalue included).
#[inline(always)]
fn largest_eigenvalue<T: Real>(q: T, p2: T, det_c: T) -> T {
    let k = |v: f64| T::splat(v);
    let p_sq = p2 * k(1.0 / 6.0);
    // 1 / p^3 = p / p_sq^2: the square root and the division run side by side.
    let p = p_sq.sqrt();
    let inv_p_sq = k(1.0) / p_sq;
    let r = (k(0.5) * det_c * (inv_p_sq * inv_p_sq) * p)
        .max(k(-1.0))
        .min(k(1.0));
    let t = (k(0.5) + k(0.5) * r).sqrt();
    // Chebyshev interpolant of cos(acos(t) / 3) on [0, 1], degree 5, in Estrin's form.
    let t2 = t * t;
    let c = (k(0.866_026_061_1) + k(0.166_618_856_5) * t)
        + t2 * (k(-0.047_525_013_9) + k(0.021_899_627_3) * t)
        + t2 * t2 * (k(-0.008_966_451_2) + k(0.001_947_301_6) * t);
    // Halley on g(c) = 4c^3 - 3c - t.
    let c2 = c * c;
    let g = (k(4.0) * c2 - k(3.0)) * c - t;
    let dg = k(12.0) * c2 - k(3.0);
    let c = c - k(2.0) * g * dg / (k(2.0) * dg * dg - k(24.0) * g * c);
    q + k(2.0) * p * (k(2.0) * c * c - k(1.0))
}

fn singular(tr: f64) -> KappaParts {
    KappaParts {
        sigma_max: if tr.is_finite() {
            tr.max(0.0).sqrt()
        } else {
            f64::INFINITY
        },
        sigma_min: 0.0,
        kappa: f64::INFINITY,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn svd_kappa(a: &[[f64; 3]; 3], lc: f64) -> f64 {
        let m = Matrix3::from_fn(|r, c| if c == 2 { a[r][c] / lc } else { a[r][c] });
        let s = m.singular_values();
        s.max() / s.min()
    }

    #[test]
    fn closed_form_kappa_matches_svd() {
        let mats = [
            [[0.2, 0.1, 0.003], [-0.1, 0.2, 0.01], [0.05, -0.2, -0.004]],
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [
                [0.23, -0.01, 0.0139],
                [0.1, 0.2, -0.0139],
                [-0.2, 0.1, 0.0005],
            ],
            [[3.0, 1.0, 0.5], [1.0, 2.0, 0.2], [0.5, 0.2, 1e-3]],
        ];
        for a in mats {
            let k = kappa_of(&a, 0.0848).kappa;
            let r = svd_kappa(&a, 0.0848);
            assert!((k - r).abs() / r < 1e-9, "kappa {k} vs svd {r}");
        }
    }

    #[test]
    fn near_singular_kappa_is_accurate_and_singular_is_infinite() {
        let eps = 1e-7;
        let a = [[1.0, 2.0, 0.1], [2.0, 4.0 + eps, 0.2], [0.3, 0.1, 0.05]];
        let k = kappa_of(&a, 0.0848).kappa;
        let r = svd_kappa(&a, 0.0848);
        assert!((k - r).abs() / r < 1e-5, "kappa {k} vs svd {r}");
        let s = [[1.0, 2.0, 0.1], [2.0, 4.0, 0.2], [0.3, 0.1, 0.05]];
        assert_eq!(kappa_of(&s, 0.0848).kappa, f64::INFINITY);
        assert_eq!(kappa_of(&[[0.0; 3]; 3], 0.0848).kappa, f64::INFINITY);
        let nan = [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(kappa_of(&nan, 0.0848).kappa, f64::INFINITY);
    }
}
