//! The ongoing-spline scheme's natural cubic spline as fixed weights of its knots. The spline is
//! linear in the knot values and its knot system depends only on K and the sample's time, so
//! each sample's delta, rate and acceleration are one linear combination of the via points:
//! worked out once per sampling (`SplineBasis`), each evaluation is then a few multiply-adds
//! a chain where it solved the knots' tridiagonal system at every sample.

use crate::model::TimeLaw;

/// Knots of the richest spline (ongoing-spline:8: delta0, 8 via points, deltaf).
pub(crate) const MAX_POINTS: usize = 10;

/// One time's weights of each knot in a chain's delta, rate and acceleration. They are applied
/// to the knots' differences from the knot `seg` (the weights of a value sum to 1, of a rate or
/// acceleration to 0): a chain standing at one value then keeps it to the bit, with zero rate
/// and acceleration, so a chain at its stroke end never rounds past it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KnotWeights {
    points: usize,
    seg: usize,
    w: [[f64; 3]; MAX_POINTS],
}

impl KnotWeights {
    /// The weights of `points` knots (2..=10, equally spaced in the path parameter) at `t_s` of
    /// a task `duration_s` long, run by the quintic time law.
    pub(crate) fn new(points: usize, duration_s: f64, t_s: f64) -> KnotWeights {
        let t = duration_s;
        let (s, sd, sdd) = TimeLaw::Quintic.eval(t_s / t);
        let (sdot, sddot) = (sd / t, sdd / (t * t));
        let n = points.clamp(2, MAX_POINTS);
        let mut w = unit_responses(n, s);
        for wq in w.iter_mut().take(n) {
            let [y, dy, ddy] = *wq;
            *wq = [y, dy * sdot, ddy * sdot * sdot + dy * sddot];
        }
        let h = 1.0 / (n - 1) as f64;
        let seg = ((s.clamp(0.0, 1.0) / h) as usize).min(n - 2);
        KnotWeights { points: n, seg, w }
    }

    /// The knots' weights in this time's value, rate and acceleration (for the chain rule).
    pub(crate) fn weights(&self) -> &[[f64; 3]] {
        &self.w[..self.points]
    }

    /// Delta, rate and acceleration of the chain whose knot q is `y(q)`.
    #[inline(always)]
    pub(crate) fn apply(&self, y: impl Fn(usize) -> f64) -> (f64, f64, f64) {
        let base = y(self.seg);
        let (mut v, mut d, mut dd) = (0.0, 0.0, 0.0);
        for (q, wq) in self.w.iter().enumerate().take(self.points) {
            let e = y(q) - base;
            v += wq[0] * e;
            d += wq[1] * e;
            dd += wq[2] * e;
        }
        (base + v, d, dd)
    }
}

/// Every sample's [`KnotWeights`] for one spline and one sampling of a task.
#[derive(Debug, Clone)]
pub(crate) struct SplineBasis {
    points: usize,
    duration_s: f64,
    t_s: Vec<f64>,
    at: Vec<KnotWeights>,
}

impl SplineBasis {
    pub(crate) fn new(points: usize, duration_s: f64, t_s: &[f64]) -> SplineBasis {
        SplineBasis {
            points,
            duration_s,
            t_s: t_s.to_vec(),
            at: t_s
                .iter()
                .map(|&t| KnotWeights::new(points, duration_s, t))
                .collect(),
        }
    }

    /// Whether this basis is the one of `points` knots at these sample times.
    pub(crate) fn fits(&self, points: usize, duration_s: f64, t_s: &[f64]) -> bool {
        self.points == points && self.duration_s == duration_s && self.t_s == t_s
    }

    /// Sample k's weights.
    #[inline(always)]
    pub(crate) fn at(&self, k: usize) -> &KnotWeights {
        &self.at[k]
    }
}

/// Natural cubic spline through y at equally spaced knots on [0, 1]: value and derivatives at s.
/// At most 10 knots; no allocation.
pub(crate) fn natural_spline(y: &[f64], s: f64) -> (f64, f64, f64) {
    let n = y.len();
    if n == 2 {
        return (y[0] + (y[1] - y[0]) * s, y[1] - y[0], 0.0);
    }
    at_with(y, &second_derivatives(y), s)
}

/// [`natural_spline`] with its second derivatives `mm` worked out (3..=10 knots).
fn at_with(y: &[f64], mm: &[f64; MAX_POINTS], s: f64) -> (f64, f64, f64) {
    let n = y.len();
    let h = 1.0 / (n - 1) as f64;
    let s = s.clamp(0.0, 1.0);
    let k = ((s / h) as usize).min(n - 2);
    // The segment as the chord plus the curvature terms.
    let u = ((s - k as f64 * h) / h).clamp(0.0, 1.0);
    let w = 1.0 - u;
    let chord = y[k + 1] - y[k];
    let val =
        y[k] + chord * u + h * h / 6.0 * (mm[k] * (w * w * w - w) + mm[k + 1] * (u * u * u - u));
    let der = chord / h + h / 6.0 * (mm[k + 1] * (3.0 * u * u - 1.0) - mm[k] * (3.0 * w * w - 1.0));
    let dd = mm[k] * w + mm[k + 1] * u;
    (val, der, dd)
}

/// The second derivatives M_i of the natural cubic spline through y (3..=10 knots equally
/// spaced on [0, 1]): M_0 = M_{n-1} = 0, the tridiagonal (1, 4, 1) system by the Thomas
/// algorithm.
fn second_derivatives(y: &[f64]) -> [f64; MAX_POINTS] {
    let n = y.len();
    let h = 1.0 / (n - 1) as f64;
    let mut mm = [0.0; MAX_POINTS];
    let mut c = [0.0; MAX_POINTS];
    let mut r = [0.0; MAX_POINTS];
    for i in 1..n - 1 {
        r[i] = 6.0 * (y[i + 1] - 2.0 * y[i] + y[i - 1]) / (h * h);
    }
    // Forward sweep over the interior unknowns 1..n-2.
    let mut b = 4.0;
    c[1] = 1.0 / b;
    r[1] /= b;
    for i in 2..n - 1 {
        b = 4.0 - c[i - 1];
        c[i] = 1.0 / b;
        r[i] = (r[i] - r[i - 1]) / b;
    }
    mm[n - 2] = r[n - 2];
    for i in (1..n - 2).rev() {
        mm[i] = r[i] - c[i] * mm[i + 1];
    }
    mm
}

/// Where the natural spline through y (2..=10 knots) may reach its extremes between the knots:
/// each segment's interior zeros of the derivative, and the quarter points of a segment on
/// which the spline stands still (every point of it is an extremum). Pushed onto `out` as
/// (path parameter s in (0, 1), the spline's value there), in order.
pub(crate) fn spline_extrema(y: &[f64], out: &mut Vec<(f64, f64)>) {
    let n = y.len();
    if n < 2 {
        return;
    }
    let h = 1.0 / (n - 1) as f64;
    let mm = if n > 2 {
        second_derivatives(y)
    } else {
        [0.0; MAX_POINTS]
    };
    for k in 0..n - 1 {
        let (a_m, b_m) = (mm[k], mm[k + 1]);
        let chord = y[k + 1] - y[k];
        // d(value)/du on the segment: a u^2 + b u + c (u in [0, 1]).
        let a = 0.5 * (b_m - a_m) * h * h;
        let b = a_m * h * h;
        let c = chord - (2.0 * a_m + b_m) * h * h / 6.0;
        // The place and the value there, as `natural_spline` works it out.
        let at = |u: f64| {
            let s = (k as f64 + u) * h;
            let v = if n > 2 {
                at_with(y, &mm, s).0
            } else {
                natural_spline(y, s).0
            };
            (s, v)
        };
        let scale = a.abs() + b.abs() + c.abs();
        if scale == 0.0 {
            out.extend([0.25, 0.5, 0.75].map(at));
            continue;
        }
        let mut roots = [f64::NAN; 2];
        if a.abs() <= 1e-12 * scale {
            if b != 0.0 {
                roots[0] = -c / b;
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                // The stable pair of roots.
                let q = -0.5 * (b + b.signum() * disc.sqrt());
                roots = [q / a, if q != 0.0 { c / q } else { f64::NAN }];
                if roots[0] > roots[1] {
                    roots.swap(0, 1);
                }
            }
        }
        for u in roots {
            if u > 0.0 && u < 1.0 {
                out.push(at(u));
            }
        }
    }
}

/// Each knot's weight in the value, slope and curvature (in s) of the natural spline of
/// `points` knots (2..=10) at s: the spline through that knot at 1 and the others at 0.
pub(crate) fn unit_responses(points: usize, s: f64) -> [[f64; 3]; MAX_POINTS] {
    let mut unit = [0.0; MAX_POINTS];
    let mut w = [[0.0; 3]; MAX_POINTS];
    for (q, wq) in w.iter_mut().enumerate().take(points) {
        unit[q] = 1.0;
        let (y, dy, ddy) = natural_spline(&unit[..points], s);
        unit[q] = 0.0;
        *wq = [y, dy, ddy];
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weights give the spline solved directly, at every K and across the task, and a
    /// chain standing at one value keeps it to the bit.
    #[test]
    fn the_knot_weights_give_the_spline_solved_at_each_time() {
        for points in 3..=MAX_POINTS {
            let y: Vec<f64> = (0..points)
                .map(|q| 0.1 * ((q as f64) * 1.3).sin() - 0.02 * q as f64)
                .collect();
            for k in 0..=40 {
                let t_s = 1.7 * f64::from(k) / 40.0;
                let (s, sd, sdd) = TimeLaw::Quintic.eval(t_s / 1.7);
                let (sdot, sddot) = (sd / 1.7, sdd / (1.7 * 1.7));
                let (v, d, dd) = natural_spline(&y, s);
                let want = (v, d * sdot, dd * sdot * sdot + d * sddot);
                let got = KnotWeights::new(points, 1.7, t_s).apply(|q| y[q]);
                assert!((got.0 - want.0).abs() < 1e-14, "{points} at {t_s}");
                assert!((got.1 - want.1).abs() < 1e-12, "{points} at {t_s}");
                assert!((got.2 - want.2).abs() < 1e-10, "{points} at {t_s}");
                let flat = KnotWeights::new(points, 1.7, t_s).apply(|_| 0.3);
                assert_eq!(flat, (0.3, 0.0, 0.0));
            }
        }
    }

    /// The extrema found are where the derivative vanishes, and no sample of a fine grid lies
    /// beyond the largest and smallest of them and the knots.
    #[test]
    fn the_extrema_bound_the_spline_between_its_knots() {
        for points in 2..=MAX_POINTS {
            for trial in 0..20 {
                let y: Vec<f64> = (0..points)
                    .map(|q| (0.7 * q as f64 + 1.9 * f64::from(trial)).sin() * 0.1)
                    .collect();
                let mut at = Vec::new();
                spline_extrema(&y, &mut at);
                let mut hi = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mut lo = y.iter().copied().fold(f64::INFINITY, f64::min);
                for &(s, value) in &at {
                    let (v, d, _) = natural_spline(&y, s);
                    assert!((v - value).abs() < 1e-15, "{points} knots: value at {s}");
                    assert!(
                        d.abs() < 1e-9,
                        "{points} knots, trial {trial}: slope {d} at {s}"
                    );
                    hi = hi.max(v);
                    lo = lo.min(v);
                }
                for k in 0..=4000 {
                    let (v, ..) = natural_spline(&y, f64::from(k) / 4000.0);
                    assert!(v <= hi + 1e-12 && v >= lo - 1e-12, "{points} knots at {k}");
                }
            }
        }
        // A spline standing still on a segment: its quarter points.
        let mut at = Vec::new();
        spline_extrema(&[0.3, 0.3, 0.3], &mut at);
        let places: Vec<f64> = at.iter().map(|a| a.0).collect();
        assert_eq!(places, vec![0.125, 0.25, 0.375, 0.625, 0.75, 0.875]);
        assert!(at.iter().all(|a| a.1 == 0.3));
    }
}
