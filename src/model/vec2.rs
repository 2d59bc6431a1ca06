//! Two-vector helpers in the paper's notation: e(x) = [cos x, sin x], n(x) = [-sin x, cos x].

#[inline(always)]
pub(crate) fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The 2-D cross product a x b (z component): sin of the angle from a to b for unit vectors.
#[inline(always)]
pub(crate) fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// n of a unit vector e: e rotated by +90 degrees.
#[inline(always)]
pub(crate) fn perp(e: [f64; 2]) -> [f64; 2] {
    [-e[1], e[0]]
}

#[inline(always)]
pub(crate) fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

#[inline(always)]
pub(crate) fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline(always)]
pub(crate) fn scale(s: f64, a: [f64; 2]) -> [f64; 2] {
    [s * a[0], s * a[1]]
}
