//! Joint trajectories in drive units: a plan resampled at the IPM record spacing, and
//! rest-to-rest moves.

use super::axis::AxisConfig;
use super::{MotionSpec, RigConfig, RigError};
use crate::canopen::epos::{DrivePoint, DriveTrajectory};
use crate::plan::Plan;

/// An axis' trajectory cannot be streamed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{axis}: {reason}")]
pub struct TrajectoryError {
    pub axis: String,
    pub reason: String,
}

impl From<TrajectoryError> for RigError {
    fn from(e: TrajectoryError) -> RigError {
        RigError::Trajectory {
            axis: e.axis,
            reason: e.reason,
        }
    }
}

/// Grid times 0, step, 2 step, ... and the end itself (the last segment may be shorter).
fn grid_ms(duration_ms: u32, step_ms: u32) -> Vec<u32> {
    let mut t: Vec<u32> = (0..=duration_ms / step_ms).map(|k| k * step_ms).collect();
    if *t.last().expect("t = 0") != duration_ms {
        t.push(duration_ms);
    }
    t
}

/// One knot of an axis' trajectory in joint units, before it becomes integers.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Knot {
    t_ms: u32,
    position: f64,
    velocity: f64,
    /// The acceleration the trajectory has here, and halfway to the next knot.
    acceleration: f64,
    acceleration_mid: f64,
}

/// Position candidates around the nearest qc, velocity candidates around the nearest rpm.
const QC_CANDIDATES: i32 = 1;
const RPM_CANDIDATES: i32 = 2;

/// The knots as integer PVT points (qc, rpm), chosen so that the drive's cubic Hermite
/// spline through them has the trajectory's acceleration.
///
/// Rounding each knot to the nearest qc and rpm on its own is not enough: a record
/// fixes the spline's velocity at its knot, so an rpm of rounding at the motor moves
/// the mean acceleration of the segments on either side by +-1 rpm / h (a revolute
/// joint of the prototype: 0.030 rad/s over 50 ms = 0.6 rad/s^2, 3 rad/s^2 over 10 ms)
/// and half a qc moves the knot accelerations by up to 3 qc / h^2 (0.5 rad/s^2, 13
/// rad/s^2). The arms turn that into torque as the drive follows its spline, on the
/// real EPOS2 as in `sim`. So the rounding is chosen for the whole trajectory at once
/// (a shortest path over +-1 qc and +-2 rpm around the nearest values): least squared
/// acceleration error of the spline, integrated by Simpson's rule over each segment.
/// The first and the last knot are the nearest values (the trajectory starts and ends
/// at rest where it should).
fn quantise(axis: &AxisConfig, knots: &[Knot]) -> Result<Vec<DrivePoint>, TrajectoryError> {
    let units = axis.units;
    let out_of_range = |k: &Knot| TrajectoryError {
        axis: axis.label(),
        reason: format!(
            "point at {} ms ({} / {} per s) is outside the drive range",
            k.t_ms, k.position, k.velocity
        ),
    };
    let fits = |v: f64| {
        v.is_finite()
            && (f64::from(i32::MIN + QC_CANDIDATES + RPM_CANDIDATES)
                ..=f64::from(i32::MAX - QC_CANDIDATES - RPM_CANDIDATES))
                .contains(&v)
    };
    let last = knots.len().saturating_sub(1);
    // Candidates per knot: (qc, rpm).
    let mut cands: Vec<Vec<(i32, i32)>> = Vec::with_capacity(knots.len());
    for (i, k) in knots.iter().enumerate() {
        let qc = units.to_qc(k.position).round();
        let rpm = units.to_rpm(k.velocity).round();
        if !fits(qc) || !fits(rpm) {
            return Err(out_of_range(k));
        }
        let (qc, rpm) = (qc as i32, rpm as i32);
        if i == 0 || i == last {
            cands.push(vec![(qc, rpm)]);
            continue;
        }
        let mut c = Vec::new();
        for dq in -QC_CANDIDATES..=QC_CANDIDATES {
            for dv in -RPM_CANDIDATES..=RPM_CANDIDATES {
                c.push((qc + dq, rpm + dv));
            }
        }
        cands.push(c);
    }
    let qc_s_per_rpm = units.qc_per_motor_rev / 60.0;
    // A tie-break towards the nearest values, far below any acceleration error.
    let nearest_weight = 1e-6;
    let segment_cost = |k0: &Knot, k1: &Knot, c0: (i32, i32), c1: (i32, i32)| -> f64 {
        let h = f64::from(k1.t_ms - k0.t_ms) / 1000.0;
        let dp = f64::from(c1.0) - f64::from(c0.0);
        let (m0, m1) = (
            f64::from(c0.1) * qc_s_per_rpm * h,
            f64::from(c1.1) * qc_s_per_rpm * h,
        );
        let a0 = (6.0 * dp - 4.0 * m0 - 2.0 * m1) / (h * h);
        let a1 = (-6.0 * dp + 2.0 * m0 + 4.0 * m1) / (h * h);
        let e0 = a0 - units.to_qc(k0.acceleration);
        let e1 = a1 - units.to_qc(k1.acceleration);
        let em = 0.5 * (a0 + a1) - units.to_qc(k0.acceleration_mid);
        let dq = f64::from(c1.0) - units.to_qc(k1.position);
        let dv = (f64::from(c1.1) - units.to_rpm(k1.velocity)) * qc_s_per_rpm * h;
        let nearest = nearest_weight * (dq * dq + dv * dv) * 36.0 / (h * h * h * h);
        h / 6.0 * (e0 * e0 + 4.0 * em * em + e1 * e1) + h * nearest
    };
    // Shortest path: cost[j] of the best rounding up to this knot ending in candidate j.
    let mut cost = vec![0.0; cands[0].len()];
    let mut from: Vec<Vec<usize>> = vec![vec![0; cands[0].len()]];
    for i in 1..knots.len() {
        let mut next = vec![f64::INFINITY; cands[i].len()];
        let mut back = vec![0; cands[i].len()];
        for (j, &c1) in cands[i].iter().enumerate() {
            for (l, &c0) in cands[i - 1].iter().enumerate() {
                let c = cost[l] + segment_cost(&knots[i - 1], &knots[i], c0, c1);
                if c < next[j] {
                    next[j] = c;
                    back[j] = l;
                }
            }
        }
        cost = next;
        from.push(back);
    }
    let mut j = (0..cost.len())
        .min_by(|&a, &b| cost[a].total_cmp(&cost[b]))
        .unwrap_or(0);
    let mut points = vec![
        DrivePoint {
            t_ms: 0,
            position_qc: 0,
            velocity_rpm: 0,
        };
        knots.len()
    ];
    for i in (0..knots.len()).rev() {
        let (qc, rpm) = cands[i][j];
        points[i] = DrivePoint {
            t_ms: knots[i].t_ms,
            position_qc: qc,
            velocity_rpm: rpm,
        };
        j = from[i][j];
    }
    Ok(points)
}

fn build(axis: &AxisConfig, points: Vec<DrivePoint>) -> Result<DriveTrajectory, TrajectoryError> {
    let traj = DriveTrajectory::new(points).map_err(|e| TrajectoryError {
        axis: axis.label(),
        reason: e.to_string(),
    })?;
    // Range-check the PVT records now so a bad plan fails before anything moves.
    traj.pvt_records().map_err(|e| TrajectoryError {
        axis: axis.label(),
        reason: e.to_string(),
    })?;
    Ok(traj)
}

/// The plan resampled every `ipm_record_ms` into one trajectory per active axis
/// (locked prismatic axes get none: they never receive motion frames).
pub fn plan_trajectories(rig: &RigConfig, plan: &Plan) -> Result<MotionSpec, TrajectoryError> {
    let t = &plan.trace.t_s;
    let t0 = t.first().copied().unwrap_or(0.0);
    let duration_s = plan.duration_s() - t0;
    if t.len() < 2 || duration_s.is_nan() || duration_s <= 0.0 {
        return Err(TrajectoryError {
            axis: "plan".into(),
            reason: format!("{} samples over {duration_s} s", t.len()),
        });
    }
    let duration_ms = (duration_s * 1000.0).round() as u32;
    let grid = grid_ms(duration_ms, u32::from(rig.ipm_record_ms));
    // The plan's revolute angles are continuous (model::evaluate unwraps them).
    let unwrapped: Vec<[f64; 6]> = (0..t.len()).map(|k| plan.position(k)).collect();
    // Linear interpolation between the plan's dense samples.
    let at = |ts: f64| -> ([f64; 6], [f64; 6]) {
        let ts = t0 + ts;
        let k = t.partition_point(|&x| x <= ts).clamp(1, t.len() - 1) - 1;
        let (a, b) = (t[k], t[k + 1]);
        let s = if b > a {
            ((ts - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (p0, p1, v0, v1) = (
            unwrapped[k],
            unwrapped[k + 1],
            plan.velocity(k),
            plan.velocity(k + 1),
        );
        let mut p = [0.0; 6];
        let mut v = [0.0; 6];
        for j in 0..6 {
            p[j] = p0[j] + s * (p1[j] - p0[j]);
            v[j] = v0[j] + s * (v1[j] - v0[j]);
        }
        (p, v)
    };
    // The plan's acceleration: central differences of its velocity over one sample.
    let step_s = duration_s / (t.len() - 1) as f64;
    let acc = |ts: f64| -> [f64; 6] {
        let (lo, hi) = ((ts - step_s).max(0.0), (ts + step_s).min(duration_s));
        let (v0, v1) = (at(lo).1, at(hi).1);
        std::array::from_fn(|j| (v1[j] - v0[j]) / (hi - lo))
    };
    let last = grid.len() - 1;
    // The knots of all six axes at every grid time.
    let samples: Vec<[Knot; 6]> = grid
        .iter()
        .enumerate()
        .map(|(i, &ms)| {
            let ts = f64::from(ms) / 1000.0;
            let (p, v) = at(ts);
            let next = grid.get(i + 1).map_or(ts, |&n| f64::from(n) / 1000.0);
            let (a, a_mid) = (acc(ts), acc(0.5 * (ts + next)));
            std::array::from_fn(|j| Knot {
                t_ms: ms,
                position: p[j],
                // End at rest exactly: the zero-time record holds the final position.
                velocity: if i == last { 0.0 } else { v[j] },
                acceleration: a[j],
                acceleration_mid: a_mid[j],
            })
        })
        .collect();
    let mut axes: [Option<DriveTrajectory>; 6] = Default::default();
    for (j, axis) in rig.axes.iter().enumerate() {
        if !axis.active {
            continue;
        }
        let knots: Vec<Knot> = samples.iter().map(|k| k[j]).collect();
        axes[j] = Some(build(axis, quantise(axis, &knots)?)?);
    }
    Ok(MotionSpec {
        axes,
        duration_s: f64::from(duration_ms) / 1000.0,
        what: format!("plan {} ({})", plan.task, plan.machine_name()),
    })
}

/// A minimum-jerk rest-to-rest move from `from` to `to` (joint units) in `duration_s`.
pub fn rest_to_rest_trajectory(
    axis: &AxisConfig,
    from: f64,
    to: f64,
    duration_s: f64,
    record_ms: u8,
) -> Result<DriveTrajectory, TrajectoryError> {
    let duration_ms = (duration_s * 1000.0).round().max(1.0) as u32;
    let big_t = f64::from(duration_ms) / 1000.0;
    let grid = grid_ms(duration_ms, u32::from(record_ms.max(1)));
    let at = |ms: f64| {
        let tau = (ms / 1000.0 / big_t).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
        let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
        (
            from + (to - from) * s,
            (to - from) / big_t * ds,
            (to - from) / (big_t * big_t) * dds,
        )
    };
    let knots: Vec<Knot> = grid
        .iter()
        .enumerate()
        .map(|(i, &ms)| {
            let (position, velocity, acceleration) = at(f64::from(ms));
            let next = grid.get(i + 1).copied().unwrap_or(ms);
            Knot {
                t_ms: ms,
                position,
                velocity,
                acceleration,
                acceleration_mid: at(0.5 * f64::from(ms + next)).2,
            }
        })
        .collect();
    build(axis, quantise(axis, &knots)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::UnlockSet;

    /// Worst |acceleration| error (joint units/s^2) of the drive's PVT spline against `acc`.
    fn worst_spline_error(
        traj: &DriveTrajectory,
        units: crate::rig::AxisUnits,
        acc: impl Fn(f64) -> f64,
    ) -> f64 {
        let (qpr, h) = (units.qc_per_motor_rev, 0.25);
        (1..traj.duration_ms() * 4)
            .map(|k| {
                let ms = f64::from(k) / 4.0;
                let p = |t: f64| units.from_qc(traj.position_at(t, qpr));
                let a = (p(ms + h) - 2.0 * p(ms) + p(ms - h)) / (h * h / 1e6);
                (a - acc(ms)).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn pvt_rounding_keeps_the_spline_acceleration_closer_than_nearest_rounding() {
        let profile =
            crate::profile::Profile::load(std::path::Path::new("profiles/usp-3prrr.toml")).unwrap();
        let axes = super::super::axis::axes_from_profile(&profile, UnlockSet::ALL).unwrap();
        let axis = &axes[1];
        let (from, to, big_t) = (-0.4, 1.1, 0.8);
        let acc = |ms: f64| {
            let tau = ms / 1000.0 / big_t;
            (to - from) / (big_t * big_t) * 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        };
        let chosen = rest_to_rest_trajectory(axis, from, to, big_t, 50).unwrap();
        let nearest = DriveTrajectory::new(
            chosen
                .points()
                .iter()
                .map(|p| {
                    let tau = f64::from(p.t_ms) / 1000.0 / big_t;
                    let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                    let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
                    DrivePoint {
                        t_ms: p.t_ms,
                        position_qc: axis.units.to_qc(from + (to - from) * s).round() as i32,
                        velocity_rpm: axis.units.to_rpm((to - from) / big_t * ds).round() as i32,
                    }
                })
                .collect(),
        )
        .unwrap();
        let (e_chosen, e_nearest) = (
            worst_spline_error(&chosen, axis.units, acc),
            worst_spline_error(&nearest, axis.units, acc),
        );
        assert!(
            e_chosen < 0.8 * e_nearest,
            "{e_chosen} vs {e_nearest} rad/s^2"
        );
        for (c, n) in chosen.points().iter().zip(nearest.points()) {
            assert!(
                (c.position_qc - n.position_qc).abs() <= QC_CANDIDATES,
                "{c:?} {n:?}"
            );
            assert!(
                (c.velocity_rpm - n.velocity_rpm).abs() <= RPM_CANDIDATES,
                "{c:?} {n:?}"
            );
        }
        let (first, last) = (chosen.points()[0], *chosen.points().last().unwrap());
        assert_eq!(
            (first, last),
            (nearest.points()[0], *nearest.points().last().unwrap())
        );
    }

    #[test]
    fn grid_ends_on_the_duration() {
        assert_eq!(grid_ms(30, 10), [0, 10, 20, 30]);
        assert_eq!(grid_ms(25, 10), [0, 10, 20, 25]);
    }
}
