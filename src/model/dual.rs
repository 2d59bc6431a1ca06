//! Forward-mode dual numbers over the model's number trait: a value with its exact partial
//! derivatives along `N` directions, carried through every operation by the chain rule. The
//! kinematics, dynamics and kappa are generic over [`Real`], so run on `Dual<N>` they give each
//! sample's torques and kappa with their derivatives, exactly (to rounding), with no second
//! body of code.
//!
//! [`sample_gradient`] seeds the nine prismatic quantities of a sample (delta, its rate and its
//! acceleration for each chain) as the directions; the optimiser chains them to its decision
//! variables (a scheme's deltas are linear in them).

use super::conditioning::{kappa_lanes, type_i_singular};
use super::dynamics::{forces, torques};
use super::kinematics::solve_chains;
use super::real::Real;
use super::{DeltaRates, MAX_JOINTS, Manipulator, PoseRates, Unreachable, Workspace};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A value and its partial derivatives along N directions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<const N: usize> {
    pub v: f64,
    pub d: [f64; N],
}

impl<const N: usize> Default for Dual<N> {
    #[inline(always)]
    fn default() -> Self {
        Dual {
            v: 0.0,
            d: [0.0; N],
        }
    }
}

impl<const N: usize> Dual<N> {
    /// The independent variable of direction `dir`, at value v.
    pub fn variable(v: f64, dir: usize) -> Self {
        let mut d = [0.0; N];
        d[dir] = 1.0;
        Dual { v, d }
    }
    /// v with derivative f'(v) = `slope` times self's derivative.
    #[inline(always)]
    fn chain(self, v: f64, slope: f64) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x *= slope;
        }
        Dual { v, d }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(&o.d) {
            *a += b;
        }
        Dual { v: self.v + o.v, d }
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(&o.d) {
            *a -= b;
        }
        Dual { v: self.v - o.v, d }
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(&o.d) {
            *a = *a * o.v + self.v * b;
        }
        Dual { v: self.v * o.v, d }
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(&o.d) {
            *a = (*a - v * b) * inv;
        }
        Dual { v, d }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.chain(-self.v, -1.0)
    }
}

impl<const N: usize> Real for Dual<N> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Dual { v, d: [0.0; N] }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, 0.5 / r)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        if self.v < 0.0 { -self } else { self }
    }
    /// As `f64::max` on the values (a NaN operand yields the other one), with the derivative
    /// of the operand chosen.
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if self.v.is_nan() || o.v > self.v {
            o
        } else {
            self
        }
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        if self.v.is_nan() || o.v < self.v {
            o
        } else {
            self
        }
    }
    /// One lane: the value (the model's checks for reach and singularity read values only).
    #[inline(always)]
    fn lanes(&self) -> &[f64] {
        std::slice::from_ref(&self.v)
    }
    #[inline(always)]
    fn lanes_mut(&mut self) -> &mut [f64] {
        std::slice::from_mut(&mut self.v)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
}

/// Directions of [`sample_gradient`]: `3 q + i` is chain i's delta (q = 0), rate (q = 1) or
/// acceleration (q = 2).
pub const DELTA_DIRECTIONS: usize = 9;

/// One sample's motor torques and kappa with their derivatives along [`DELTA_DIRECTIONS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleGradient {
    /// Theta order; the first `n_theta` entries are meaningful.
    pub tau_nm: [f64; MAX_JOINTS],
    pub dtau_nm: [[f64; DELTA_DIRECTIONS]; MAX_JOINTS],
    /// +inf where an arm is stretched or folded (then its derivative is meaningless).
    pub kappa: f64,
    pub dkappa: [f64; DELTA_DIRECTIONS],
    pub det_a: f64,
}

/// The torques and kappa at pose `x` with the prismatic axes at `d`, with their exact
/// derivatives with respect to every chain's delta, delta rate and delta acceleration: the
/// same code as the evaluation, run on dual numbers.
pub fn sample_gradient(
    m: &Manipulator,
    x: &PoseRates,
    d: &DeltaRates,
) -> Result<SampleGradient, Unreachable> {
    type D = Dual<DELTA_DIRECTIONS>;
    let xs = PoseRates::<D> {
        x: x.x.map(D::splat),
        x_dot: x.x_dot.map(D::splat),
        x_ddot: x.x_ddot.map(D::splat),
    };
    let ds = DeltaRates::<D> {
        delta_m: std::array::from_fn(|i| D::variable(d.delta_m[i], i)),
        delta_dot: std::array::from_fn(|i| D::variable(d.delta_dot[i], 3 + i)),
        delta_ddot: std::array::from_fn(|i| D::variable(d.delta_ddot[i], 6 + i)),
    };
    let mut ws = Workspace::<D>::default();
    solve_chains(m, &xs, &ds, &mut ws).map_err(|(_, e)| e)?;
    forces(m, &xs, &mut ws);
    torques(m, &mut ws);
    let kappa = kappa_lanes(&ws.a, m.lc).kappa;
    let singular = type_i_singular(&ws, 0);
    Ok(SampleGradient {
        tau_nm: ws.tau_nm.map(|t| t.v),
        dtau_nm: ws.tau_nm.map(|t| t.d),
        kappa: if singular { f64::INFINITY } else { kappa.v },
        dkappa: kappa.d,
        det_a: ws.det_a.v,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kappa;
    use crate::model::{UnlockSet, generalised_forces, inverse_kinematics, motor_torques};
    use crate::profile::{Profile, TaskFile};
    use std::path::Path;

    /// The f64 model at one sample: torques and kappa.
    fn plain(m: &Manipulator, x: &PoseRates, d: &DeltaRates) -> ([f64; MAX_JOINTS], f64) {
        let mut ws = Workspace::new();
        inverse_kinematics(m, x, d, &mut ws).unwrap();
        generalised_forces(m, x, &mut ws);
        motor_torques(m, &mut ws);
        (ws.tau_nm, kappa(m, &ws))
    }

    fn component(d: &mut DeltaRates, dir: usize) -> &mut f64 {
        let (q, i) = (dir / 3, dir % 3);
        match q {
            0 => &mut d.delta_m[i],
            1 => &mut d.delta_dot[i],
            _ => &mut d.delta_ddot[i],
        }
    }

    /// Exact derivatives: the dual numbers' against central differences of the f64 model, for
    /// every unlock set, at samples along the paper's line with moving prismatic axes.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn dual_derivatives_of_torques_and_kappa_match_central_differences() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles");
        let p = Profile::load(&dir.join("usp-3prrr.toml")).unwrap();
        let task = crate::model::Task::from_file(
            &TaskFile::load(&dir.join("tasks/paper-line.toml")).unwrap(),
        );
        let samples = task.sample(11);
        let mut checked = 0;
        for unlocked in UnlockSet::all_subsets() {
            let m = Manipulator::new(&p, unlocked);
            for (k, x) in samples.points.iter().enumerate().skip(1).step_by(3) {
                let s = k as f64 / 10.0;
                let d = DeltaRates {
                    delta_m: [0.03 + 0.04 * s, 0.12 - 0.05 * s, 0.25 + 0.02 * s],
                    delta_dot: [0.04, -0.05, 0.02],
                    delta_ddot: [0.3, -0.2, 0.1],
                };
                let g = sample_gradient(&m, x, &d).unwrap();
                let (tau, kap) = plain(&m, x, &d);
                // The values are the f64 model's.
                for j in 0..m.n_theta() {
                    assert!((g.tau_nm[j] - tau[j]).abs() <= 1e-12 * (1.0 + tau[j].abs()));
                }
                assert!((g.kappa - kap).abs() <= 1e-10 * kap);
                for dir in 0..DELTA_DIRECTIONS {
                    let h = if dir < 3 { 1e-6 } else { 1e-5 };
                    let (mut up, mut down) = (d, d);
                    *component(&mut up, dir) += h;
                    *component(&mut down, dir) -= h;
                    let (tu, ku) = plain(&m, x, &up);
                    let (td, kd) = plain(&m, x, &down);
                    for j in 0..m.n_theta() {
                        let fd = (tu[j] - td[j]) / (2.0 * h);
                        let ex = g.dtau_nm[j][dir];
                        assert!(
                            (fd - ex).abs() <= 1e-6 * (1.0 + ex.abs()),
                            "{unlocked:?} sample {k} tau{j} d/d{dir}: dual {ex} vs fd {fd}"
                        );
                    }
                    let fd = (ku - kd) / (2.0 * h);
                    assert!(
                        (fd - g.dkappa[dir]).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "{unlocked:?} sample {k} kappa d/d{dir}: dual {} vs fd {fd}",
                        g.dkappa[dir]
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 100);
    }
}
