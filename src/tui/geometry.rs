//! The geometry the workspace view draws: joint points of a configuration, the forward
//! kinematics of measured joints (Newton on the inverse kinematics), and the region where
//! kappa exceeds its limit on a coarse grid.

use crate::model::{DeltaRates, Manipulator, PoseRates, Workspace, inverse_kinematics, kappa};

/// The joint points of the three chains and the platform pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Configuration {
    pub pose: [f64; 3],
    pub delta_m: [f64; 3],
    /// A_i, B_i, C_i per chain.
    pub points: [[[f64; 2]; 3]; 3],
    pub kappa: f64,
}

/// Solve the inverse kinematics at a pose; None if a chain cannot reach it or a value is not
/// finite.
pub fn configuration(m: &Manipulator, pose: [f64; 3], delta_m: [f64; 3]) -> Option<Configuration> {
    if pose.iter().chain(delta_m.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let mut ws = Workspace::new();
    let x = PoseRates {
        x: pose,
        ..PoseRates::default()
    };
    let d = DeltaRates {
        delta_m,
        ..DeltaRates::default()
    };
    inverse_kinematics(m, &x, &d, &mut ws).ok()?;
    let mut points = [[[0.0; 2]; 3]; 3];
    for (i, c) in ws.chains.iter().enumerate() {
        points[i] = [c.a_pt, c.b_pt, c.c_pt];
    }
    Some(Configuration {
        pose,
        delta_m,
        points,
        kappa: kappa(m, &ws),
    })
}

/// The pose whose inverse kinematics gives the measured theta (Newton from `guess`, numeric
/// Jacobian). None if it does not converge: the view then says so instead of guessing.
pub fn forward_kinematics(
    m: &Manipulator,
    theta_rad: [f64; 3],
    delta_m: [f64; 3],
    guess: [f64; 3],
) -> Option<[f64; 3]> {
    // One forward kinematics for the whole crate: the model's.
    crate::model::forward_kinematics(m, theta_rad, delta_m, guess).ok()
}

/// Grid points (x, y) where kappa > limit (or a singularity) at one delta and alpha.
#[derive(Debug, Clone, PartialEq)]
pub struct KappaRegion {
    pub key: RegionKey,
    pub points: Vec<(f64, f64)>,
}

/// What a region was computed for, quantised so that measurement noise does not recompute it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RegionKey {
    delta_um: [i64; 3],
    alpha_mrad: i64,
    bounds_mm: [i64; 4],
    limit_milli: i64,
    grid: (usize, usize),
}

impl RegionKey {
    pub fn new(
        delta_m: [f64; 3],
        alpha: f64,
        bounds: [f64; 4],
        limit: f64,
        grid: (usize, usize),
    ) -> RegionKey {
        let q = |v: f64, s: f64| {
            if v.is_finite() {
                (v * s).round() as i64
            } else {
                i64::MIN
            }
        };
        RegionKey {
            delta_um: delta_m.map(|d| q(d, 1e4)),
            alpha_mrad: q(alpha, 1e3),
            bounds_mm: bounds.map(|b| q(b, 1e3)),
            limit_milli: q(limit, 1e3),
            grid,
        }
    }
}

impl KappaRegion {
    /// bounds = [x0, x1, y0, y1]; grid = (columns, rows).
    pub fn compute(
        m: &Manipulator,
        delta_m: [f64; 3],
        alpha: f64,
        bounds: [f64; 4],
        limit: f64,
        grid: (usize, usize),
    ) -> KappaRegion {
        let key = RegionKey::new(delta_m, alpha, bounds, limit, grid);
        let mut points = Vec::new();
        let (nx, ny) = grid;
        if nx >= 2 && ny >= 2 && bounds.iter().all(|b| b.is_finite()) && alpha.is_finite() {
            let mut ws = Workspace::new();
            let d = DeltaRates {
                delta_m,
                ..DeltaRates::default()
            };
            for iy in 0..ny {
                let y = bounds[2] + (bounds[3] - bounds[2]) * iy as f64 / (ny - 1) as f64;
                for ix in 0..nx {
                    let x = bounds[0] + (bounds[1] - bounds[0]) * ix as f64 / (nx - 1) as f64;
                    let p = PoseRates {
                        x: [x, y, alpha],
                        ..PoseRates::default()
                    };
                    if inverse_kinematics(m, &p, &d, &mut ws).is_ok()
                        && kappa_over(kappa(m, &ws), limit)
                    {
                        points.push((x, y));
                    }
                }
            }
        }
        KappaRegion { key, points }
    }
}

/// Above the limit, or not a number at all (a singular configuration counts as over).
fn kappa_over(k: f64, limit: f64) -> bool {
    k.is_nan() || k > limit
}
