//! Two-vector helpers in the paper's notation: e(x) = [cos x, sin x], n(x) = [-sin x, cos x].
//! Generic over the number type: one sample (f64) or several side by side (`Lanes`).

use super::real::Real;

#[inline(always)]
pub(crate) fn dot<T: Real>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

/// The 2-D cross product a x b (z component): sin of the angle from a to b for unit vectors.
#[inline(always)]
pub(crate) fn cross<T: Real>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[1] - a[1] * b[0]
}

/// n of a unit vector e: e rotated by +90 degrees.
#[inline(always)]
pub(crate) fn perp<T: Real>(e: [T; 2]) -> [T; 2] {
    [-e[1], e[0]]
}

#[inline(always)]
pub(crate) fn add<T: Real>(a: [T; 2], b: [T; 2]) -> [T; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

#[inline(always)]
pub(crate) fn sub<T: Real>(a: [T; 2], b: [T; 2]) -> [T; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

#[inline(always)]
pub(crate) fn scale<T: Real>(s: T, a: [T; 2]) -> [T; 2] {
    [s * a[0], s * a[1]]
}

/// A constant two-vector of the geometry, the same in every lane.
#[inline(always)]
pub(crate) fn splat2<T: Real>(a: [f64; 2]) -> [T; 2] {
    [T::splat(a[0]), T::splat(a[1])]
}
