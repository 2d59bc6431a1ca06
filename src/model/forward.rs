//! Forward kinematics: the platform pose X for given joint positions, by Newton iteration.
//!
//! With theta_i and delta_i fixed, B_i is known and each chain imposes |C_i(X) - B_i| = l2.
//! The derivative of the residual |C_i - B_i|^2 - l2^2 with respect to X is twice row i of A
//! (eq. 2) written with C_i - B_i in place of l2 e(beta_i): Newton's step solves the same
//! linear system as A dX = B0 dtheta at fixed delta. Pure, no allocation.

use super::vec2::{add, dot, perp, scale, sub};
use super::{CHAINS, DeltaRates, Manipulator, PoseRates, Workspace, inverse_kinematics};

/// Newton stops when the step is below this (m, m, rad).
pub const FORWARD_TOLERANCE: f64 = 1e-12;
/// Iterations before giving up; quadratic convergence needs far fewer from a close guess.
pub const FORWARD_MAX_ITERATIONS: usize = 50;

/// Why forward kinematics found no pose.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ForwardError {
    #[error("forward kinematics: joint positions or guess are not finite")]
    NonFinite,
    #[error(
        "forward kinematics: chains {chain_a} and {chain_b} cannot both reach the platform: elbows {distance_m:.4} m apart, at most {reach_m:.4} m"
    )]
    Unreachable {
        chain_a: usize,
        chain_b: usize,
        distance_m: f64,
        reach_m: f64,
    },
    #[error("forward kinematics: A is singular at iteration {iteration} (Type-II singularity)")]
    Singular { iteration: usize },
    #[error(
        "forward kinematics did not converge in {iterations} iterations (chain {worst_chain} off by {residual_m:.3e} m)"
    )]
    NotConverged {
        iterations: usize,
        worst_chain: usize,
        residual_m: f64,
    },
}

/// The pose X = [x, y, alpha] with the elbows at theta and the guides at delta (all three
/// deltas, locked ones at their fixed value), by Newton iteration from `guess`. The assembly
/// mode found is the one nearest the guess.
pub fn forward_kinematics(
    m: &Manipulator,
    theta: [f64; 3],
    delta: [f64; 3],
    guess: [f64; 3],
) -> Result<[f64; 3], ForwardError> {
    if theta
        .iter()
        .chain(delta.iter())
        .chain(guess.iter())
        .any(|v| !v.is_finite())
    {
        return Err(ForwardError::NonFinite);
    }
    let (l1, l2, h) = (m.l1, m.l2, m.h);
    let b: [[f64; 2]; CHAINS] = std::array::from_fn(|i| {
        let (s, c) = theta[i].sin_cos();
        add(m.guide_point(i, delta[i]), [l1 * c, l1 * s])
    });
    // Platform joints are h sqrt(3) apart: two elbows farther apart than 2 l2 + h sqrt(3)
    // cannot both reach it.
    let reach = 2.0 * l2 + h * 3f64.sqrt();
    for (i, j) in [(0, 1), (1, 2), (0, 2)] {
        let d = sub(b[i], b[j]);
        let dist = dot(d, d).sqrt();
        if dist > reach {
            return Err(ForwardError::Unreachable {
                chain_a: i + 1,
                chain_b: j + 1,
                distance_m: dist,
                reach_m: reach,
            });
        }
    }
    let mut x = guess;
    let mut worst = (1, f64::INFINITY);
    for iteration in 0..FORWARD_MAX_ITERATIONS {
        let mut jac = [[0.0; 3]; 3];
        let mut f = [0.0; 3];
        worst = (1, 0.0);
        for i in 0..CHAINS {
            let c = m.platform_joint(i, &x);
            let v = sub(c, b[i]);
            let dist = dot(v, v).sqrt();
            f[i] = dot(v, v) - l2 * l2;
            let err = (dist - l2).abs();
            if err > worst.1 {
                worst = (i + 1, err);
            }
            // dC/dalpha = -h n(alpha + eta_i); C - D = -h e(alpha + eta_i).
            let u = scale(-1.0 / h, sub(c, [x[0], x[1]]));
            jac[i] = [2.0 * v[0], 2.0 * v[1], -2.0 * h * dot(v, perp(u))];
        }
        let det = det3(&jac);
        if det.abs() < 1e-300 || !det.is_finite() {
            return Err(ForwardError::Singular { iteration });
        }
        let dx = solve3(&jac, det, [-f[0], -f[1], -f[2]]);
        for k in 0..3 {
            x[k] += dx[k];
        }
        let step = dx.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if !step.is_finite() {
            break;
        }
        if step < FORWARD_TOLERANCE {
            return Ok(x);
        }
    }
    Err(ForwardError::NotConverged {
        iterations: FORWARD_MAX_ITERATIONS,
        worst_chain: worst.0,
        residual_m: worst.1,
    })
}

/// Why measured joints give no platform pose in the model's working modes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AssemblyError {
    #[error(
        "chain {} stands in the other working mode than geometry.working_mode (its arm passed \
         the stretched or folded position): the model cannot place the platform; bring the arm \
         back by hand",
        chain_list(.chains)
    )]
    OtherWorkingMode { chains: Vec<usize> },
    #[error("the joints do not assemble (forward kinematics)")]
    DoesNotAssemble,
}

fn chain_list(chains: &[usize]) -> String {
    chains
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(" and ")
}

/// delta1..3 of measured joints q (theta1..3, delta1..3), a locked axis at its locked delta.
pub fn held_deltas(m: &Manipulator, q: [f64; 6]) -> [f64; 3] {
    let mut delta = [q[3], q[4], q[5]];
    for c in 1..=3 {
        if !m.unlocked().contains(c) {
            delta[c - 1] = m.locked_delta_m()[c - 1];
        }
    }
    delta
}

/// Orientations tried at the workspace centre: Newton converges within about a third of a
/// radian, and after homing to the guide ends, say, the platform may have turned far.
const ORIENTATION_GUESSES: i32 = 12;
/// Positions tried on a ring of this fraction of the base radius (a task's poses lie well inside
/// the triangle of the guides), one towards each guide and one between each two.
const RING_FRACTION: f64 = 0.5;

/// Where forward kinematics starts when nothing better is known, from the geometry alone: the
/// workspace centre, a ring of positions at half the base radius, then a spread of orientations
/// at the centre.
pub fn pose_guesses(m: &Manipulator) -> Vec<[f64; 3]> {
    let c0 = m.chains[0].guide_origin;
    let a = c0[0].hypot(c0[1]);
    let lambda = c0[1].atan2(c0[0]);
    let r = RING_FRACTION * a;
    let mut out = vec![[0.0; 3]];
    out.extend((0..6).map(|k| {
        let phi = lambda + f64::from(k) * std::f64::consts::FRAC_PI_3;
        [r * phi.cos(), r * phi.sin(), 0.0]
    }));
    let half = ORIENTATION_GUESSES / 2;
    out.extend((1 - half..=half).map(|k| {
        [
            0.0,
            0.0,
            f64::from(k) * std::f64::consts::TAU / f64::from(ORIENTATION_GUESSES),
        ]
    }));
    out
}

/// The platform pose of joints `theta` with the axes at `delta`: forward kinematics from each of
/// `preferred` in turn (the last known pose, say), then from [`pose_guesses`], kept only if the
/// inverse kinematics gives the joint angles back (the same working modes as the model's). Where
/// the joints assemble only with an arm in the other working mode, the error names the chain.
pub fn assembled_pose(
    m: &Manipulator,
    theta: [f64; 3],
    delta: [f64; 3],
    preferred: &[[f64; 3]],
    ws: &mut Workspace,
) -> Result<[f64; 3], AssemblyError> {
    let mut other_mode: Option<Vec<usize>> = None;
    for g in preferred.iter().copied().chain(pose_guesses(m)) {
        let Ok(x) = forward_kinematics(m, theta, delta, g) else {
            continue;
        };
        let d = DeltaRates {
            delta_m: delta,
            ..DeltaRates::default()
        };
        let pose = PoseRates {
            x,
            ..PoseRates::default()
        };
        if inverse_kinematics(m, &pose, &d, ws).is_err() {
            continue;
        }
        let differ: Vec<usize> = (0..3)
            .filter(|&i| {
                let e = ws.chains[i].theta_rad() - theta[i];
                (e - (e / std::f64::consts::TAU).round() * std::f64::consts::TAU).abs() >= 1e-6
            })
            .map(|i| i + 1)
            .collect();
        if differ.is_empty() {
            return Ok(x);
        }
        other_mode.get_or_insert(differ);
    }
    Err(match other_mode {
        Some(chains) => AssemblyError::OtherWorkingMode { chains },
        None => AssemblyError::DoesNotAssemble,
    })
}

/// The platform pose of measured joints q (theta1..3, delta1..3; a locked axis at its locked
/// delta), from the geometry's guesses.
pub fn pose_of_joints(m: &Manipulator, q: [f64; 6]) -> Result<[f64; 3], AssemblyError> {
    let mut ws = Workspace::new();
    assembled_pose(m, [q[0], q[1], q[2]], held_deltas(m, q), &[], &mut ws)
}

fn det3(a: &[[f64; 3]; 3]) -> f64 {
    a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
}

/// Cramer's rule; `det` = det(a), non-zero.
fn solve3(a: &[[f64; 3]; 3], det: f64, r: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| {
        let mut ak = *a;
        for row in 0..3 {
            ak[row][k] = r[row];
        }
        det3(&ak) / det
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DeltaRates, PoseRates, UnlockSet, Workspace, inverse_kinematics};
    use crate::profile::Profile;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_6};
    use std::path::Path;

    fn machine() -> Manipulator {
        let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        Manipulator::new(&p, UnlockSet::from_chains(&[1, 2, 3]).unwrap())
    }

    fn ik(m: &Manipulator, x: [f64; 3], delta: [f64; 3]) -> [f64; 3] {
        let mut ws = Workspace::new();
        let pose = PoseRates {
            x,
            ..PoseRates::default()
        };
        let d = DeltaRates {
            delta_m: delta,
            ..DeltaRates::default()
        };
        inverse_kinematics(m, &pose, &d, &mut ws).unwrap();
        std::array::from_fn(|i| ws.chains[i].theta_rad())
    }

    #[test]
    fn forward_kinematics_round_trips_inverse_kinematics() {
        let m = machine();
        for (x, delta) in [
            ([-0.0208, 0.1182, 0.0], [0.0, 0.0, 0.0]),
            ([0.0104, -0.0591, 0.0], [0.0, 0.0, 0.0]),
            ([0.03, 0.02, 0.2], [0.1, -0.05, 0.08]),
            ([-0.05, -0.02, -0.15], [-0.1, 0.12, 0.0]),
        ] {
            let theta = ik(&m, x, delta);
            let guess = [x[0] + 0.01, x[1] - 0.01, x[2] + 0.05];
            let got = forward_kinematics(&m, theta, delta, guess).unwrap();
            for k in 0..3 {
                assert!((got[k] - x[k]).abs() < 1e-10, "{got:?} vs {x:?}");
            }
        }
    }

    #[test]
    fn forward_kinematics_reports_unreachable_and_non_finite() {
        let m = machine();
        // Elbows pointing straight away from each other on the guide ends.
        let far = forward_kinematics(
            &m,
            [FRAC_PI_2, -FRAC_PI_6, 7.0 * FRAC_PI_6],
            [0.3, 0.3, 0.3],
            [0.0; 3],
        );
        assert!(
            matches!(far, Err(ForwardError::Unreachable { .. })),
            "{far:?}"
        );
        assert_eq!(
            forward_kinematics(&m, [f64::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]),
            Err(ForwardError::NonFinite)
        );
    }

    #[test]
    fn assembled_pose_places_poses_from_the_geometry_alone() {
        let m = machine();
        let guesses = pose_guesses(&m);
        // The centre, a ring towards and between the guides, and turns of the platform.
        assert_eq!(guesses.len(), 1 + 6 + 12);
        assert!((guesses[1][1] - 0.13).abs() < 1e-12, "{:?}", guesses[1]);
        for (x, delta) in [
            ([-0.0208, 0.1182, 0.0], [0.0, 0.0, 0.0]),
            ([-0.0208, 0.1182, 0.6], [0.0, 0.0, 0.0]),
            ([0.0104, -0.0591, 0.0], [0.0, 0.0, 0.0]),
            ([0.03, 0.02, 0.2], [0.1, -0.05, 0.08]),
            ([-0.05, -0.02, -0.15], [-0.1, 0.12, 0.0]),
        ] {
            let theta = ik(&m, x, delta);
            let got = assembled_pose(&m, theta, delta, &[], &mut Workspace::new()).unwrap();
            for k in 0..3 {
                assert!((got[k] - x[k]).abs() < 1e-9, "{got:?} vs {x:?}");
            }
        }
    }

    #[test]
    fn held_deltas_put_locked_axes_at_their_locked_stroke() {
        let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        let m = Manipulator::new(&p, UnlockSet::from_chains(&[2]).unwrap());
        let q = [0.1, 0.2, 0.3, 0.04, 0.05, 0.06];
        let locked = p.geometry.locked_delta_m;
        assert_eq!(held_deltas(&m, q), [locked[0], 0.05, locked[2]]);
    }
}
