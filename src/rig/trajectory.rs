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

fn drive_point(
    axis: &AxisConfig,
    t_ms: u32,
    position: f64,
    velocity: f64,
) -> Result<DrivePoint, TrajectoryError> {
    let qc = axis.units.to_qc(position).round();
    let rpm = axis.units.to_rpm(velocity).round();
    let fits = |v: f64| v.is_finite() && (f64::from(i32::MIN)..=f64::from(i32::MAX)).contains(&v);
    if !fits(qc) || !fits(rpm) {
        return Err(TrajectoryError {
            axis: axis.label(),
            reason: format!(
                "point at {t_ms} ms ({position} / {velocity} per s) is outside the drive range"
            ),
        });
    }
    Ok(DrivePoint {
        t_ms,
        position_qc: qc as i32,
        velocity_rpm: rpm as i32,
    })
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
    let samples: Vec<(u32, [f64; 6], [f64; 6])> = grid
        .iter()
        .map(|&ms| {
            let (p, v) = at(f64::from(ms) / 1000.0);
            (ms, p, v)
        })
        .collect();
    let mut axes: [Option<DriveTrajectory>; 6] = Default::default();
    for (j, axis) in rig.axes.iter().enumerate() {
        if !axis.active {
            continue;
        }
        let last = samples.len() - 1;
        let points = samples
            .iter()
            .enumerate()
            .map(|(i, (ms, p, v))| {
                // End at rest exactly: the zero-time record holds the final position.
                let vel = if i == last { 0.0 } else { v[j] };
                drive_point(axis, *ms, p[j], vel)
            })
            .collect::<Result<Vec<_>, _>>()?;
        axes[j] = Some(build(axis, points)?);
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
    let points = grid_ms(duration_ms, u32::from(record_ms.max(1)))
        .into_iter()
        .map(|ms| {
            let tau = (f64::from(ms) / 1000.0 / big_t).clamp(0.0, 1.0);
            let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
            let ds = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau);
            drive_point(axis, ms, from + (to - from) * s, (to - from) / big_t * ds)
        })
        .collect::<Result<Vec<_>, _>>()?;
    build(axis, points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_ends_on_the_duration() {
        assert_eq!(grid_ms(30, 10), [0, 10, 20, 30]);
        assert_eq!(grid_ms(25, 10), [0, 10, 20, 25]);
    }
}
