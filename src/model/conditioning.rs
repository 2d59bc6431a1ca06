//! Conditioning of the homogenised Jacobian A' (eq. 23-24).
//!
//! kappa = sigma_max / sigma_min of A' (A with its third column divided by Lc). Computed in
//! closed form: the largest eigenvalue l1 of S = A'^T A' by the trigonometric method, then the
//! other two from the trace and det(S) = det(A')^2, so the smallest is taken from the
//! determinant (accurate near a singularity) rather than by cancellation.

use super::{CHAINS, Manipulator, Workspace};

/// The pieces of kappa, for inspection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KappaParts {
    pub sigma_max: f64,
    pub sigma_min: f64,
    pub kappa: f64,
}

/// kappa of the configuration in `ws`; +inf at a singularity of either type, never NaN.
#[inline]
pub fn kappa(m: &Manipulator, ws: &Workspace) -> f64 {
    if ws.chains[..CHAINS].iter().any(|c| c.is_type_i_singular()) {
        return f64::INFINITY;
    }
    kappa_of(&ws.a, m.lc).kappa
}

/// kappa of A' for a given A and characteristic length.
#[inline]
pub fn kappa_of(a: &[[f64; 3]; 3], lc: f64) -> KappaParts {
    let mut h = *a;
    for row in h.iter_mut() {
        row[2] /= lc;
    }
    let det = h[0][0] * (h[1][1] * h[2][2] - h[1][2] * h[2][1])
        - h[0][1] * (h[1][0] * h[2][2] - h[1][2] * h[2][0])
        + h[0][2] * (h[1][0] * h[2][1] - h[1][1] * h[2][0]);
    // S = H^T H (symmetric).
    let col = |j: usize, k: usize| h[0][j] * h[0][k] + h[1][j] * h[1][k] + h[2][j] * h[2][k];
    let (s00, s11, s22) = (col(0, 0), col(1, 1), col(2, 2));
    let (s01, s02, s12) = (col(0, 1), col(0, 2), col(1, 2));
    let tr = s00 + s11 + s22;
    // |det| at rounding level of the entries: a singular A' (kappa beyond ~1e13).
    if !(det.is_finite() && tr.is_finite()) || tr == 0.0 || det.abs() <= 1e-13 * tr * tr.sqrt() {
        return singular(tr);
    }
    let q = tr / 3.0;
    let p1 = s01 * s01 + s02 * s02 + s12 * s12;
    let p2 = (s00 - q).powi(2) + (s11 - q).powi(2) + (s22 - q).powi(2) + 2.0 * p1;
    let lmax = if p2 <= f64::EPSILON * q * q * 1e-6 {
        q
    } else {
        largest_root(
            tr,
            s00 * s11 - s01 * s01 + s00 * s22 - s02 * s02 + s11 * s22 - s12 * s12,
            det * det,
            q + 2.0 * (p2 / 6.0).sqrt(),
        )
        .unwrap_or_else(|| trig_largest(q, p2, [s00, s11, s22, s01, s02, s12]))
    };
    // The other two eigenvalues: sum = tr - lmax, product = det(S)/lmax.
    let sum = (tr - lmax).max(0.0);
    let prod = det * det / lmax;
    let disc = (sum * sum - 4.0 * prod).max(0.0).sqrt();
    let lmid = 0.5 * (sum + disc);
    let lmin = if lmid > 0.0 { prod / lmid } else { 0.0 };
    if lmin <= 0.0 || !lmin.is_finite() {
        return singular(tr);
    }
    let sigma_max = lmax.sqrt();
    let sigma_min = lmin.sqrt();
    KappaParts {
        sigma_max,
        sigma_min,
        kappa: (sigma_max / sigma_min).max(1.0),
    }
}

/// Largest root of x^3 - c1 x^2 + c2 x - c3 (three real roots) by Newton from an upper bound:
/// monotone convergence on the convex right flank, no trigonometry. None if slow (a near-double
/// largest root), then the trigonometric method decides.
fn largest_root(c1: f64, c2: f64, c3: f64, upper: f64) -> Option<f64> {
    let mut x = upper;
    for _ in 0..16 {
        let f = ((x - c1) * x + c2) * x - c3;
        let df = (3.0 * x - 2.0 * c1) * x + c2;
        if df <= 0.0 {
            return None;
        }
        let step = f / df;
        x -= step;
        if step.abs() <= 1e-13 * x.abs() {
            return Some(x);
        }
    }
    None
}

/// Largest eigenvalue of the symmetric S by the trigonometric method (Smith 1961).
fn trig_largest(q: f64, p2: f64, s: [f64; 6]) -> f64 {
    let [s00, s11, s22, s01, s02, s12] = s;
    let p = (p2 / 6.0).sqrt();
    let (b00, b11, b22) = ((s00 - q) / p, (s11 - q) / p, (s22 - q) / p);
    let (b01, b02, b12) = (s01 / p, s02 / p, s12 / p);
    let det_b = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02);
    let r = (det_b / 2.0).clamp(-1.0, 1.0);
    q + 2.0 * p * (r.acos() / 3.0).cos()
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
