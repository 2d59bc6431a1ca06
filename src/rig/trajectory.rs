//! Joint trajectories in drive units: a plan resampled at the IPM record spacing, and
//! rest-to-rest moves.

use super::axis::AxisConfig;
use super::{MotionSpec, RigConfig, RigError};
use crate::canopen::epos::{DrivePoint, DriveTrajectory, PVT_TIME_MAX_MS};
use crate::plan::Plan;
use rayon::prelude::*;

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
        let (a0, a1) = segment_end_accelerations(h, c0, c1, qc_s_per_rpm);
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

/// One millisecond of an axis' trajectory in joint units: position, velocity, acceleration.
type Sample = [f64; 3];

/// Where one axis' knot times may lie (`t % step_ms == offset_ms`) and how much the
/// acceleration's peaks weigh in its cost: each variant is a different rounding of the same
/// trajectory, and the set of axes' variants with the least torque error is streamed.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Variant {
    step_ms: usize,
    offset_ms: usize,
    peak_weight: f64,
}

/// Every axis gets these: a 5 ms grid at its five offsets, with and without the peaks
/// weighted (measured on Table 5: from a 1 ms grid's single rounding, whose peak torques
/// came out 0.998 to 1.022 of the plan's, to within 1 %, in a quarter of the time).
fn variants() -> Vec<Variant> {
    let mut v = Vec::new();
    for peak_weight in [0.0, 10.0] {
        for offset_ms in 0..5 {
            v.push(Variant {
                step_ms: 5,
                offset_ms,
                peak_weight,
            });
        }
    }
    v
}

#[cfg(test)]
pub(super) fn record_window_ms_for_test(nominal_ms: u8) -> (u32, u32) {
    record_window_ms(nominal_ms)
}

/// The shortest and longest PVT record the plan's streams use, from the profile's nominal
/// record time `ipm_record_ms` (50 ms: 40 to 120 ms).
fn record_window_ms(nominal_ms: u8) -> (u32, u32) {
    let r = f64::from(nominal_ms.max(1));
    let lo = (0.8 * r).round().max(1.0) as u32;
    let hi = ((2.4 * r).round() as u32).clamp(lo + 1, PVT_TIME_MAX_MS);
    (lo, hi)
}

/// The PVT points of one axis, knot times and integers chosen together so that the drive's
/// spline has the trajectory's acceleration.
///
/// Why the times are free: the spline's mean acceleration over a segment is exactly
/// (v1 - v0) / h, and its velocities are whole rpm, so on a fixed grid every segment's mean
/// acceleration is off by up to half an rpm over h whatever integers are chosen (on the
/// prototype's arms 1 rpm over 50 ms is 0.6 rad/s^2 against peaks of 3.3 to 8.7 rad/s^2: the
/// +10 to +15 % of peak torque the fixed 50 ms grid streamed). The time byte belongs to each
/// record (CANOPEN.md, 0x20C1: position i32 qc, velocity i24 rpm, time u8 ms), so the knots
/// go where the trajectory's velocity is nearly a whole rpm, and the positions drift by
/// less than a qc so their differences fit too. A finer velocity unit is no lever we can
/// rely on: CANOPEN.md gives the record's velocity in rpm and says nothing of the velocity
/// notation index 0x608B applying to it, so the record stays in whole rpm.
///
/// A shortest path over (knot time, qc within +-1 of the nearest, rpm within +-1; +-2 rpm
/// measured no better): segments of `window` ms, cost the squared acceleration error of
/// the spline summed every ms (in closed form from prefix sums, weighted towards the
/// acceleration's peaks by `variant`), a tie-break towards the nearest values. The knot
/// times lie on the `variant`'s grid. The first and last points are the nearest values at
/// rest (start and end exact).
fn quantise_timed(
    axis: &AxisConfig,
    samples: &[Sample],
    window: (u32, u32),
    variant: Variant,
) -> Result<Vec<DrivePoint>, TrajectoryError> {
    let units = axis.units;
    let end = samples.len() - 1;
    let (h_min, h_max) = (window.0 as usize, window.1 as usize);
    let fits = |v: f64| {
        v.is_finite()
            && (f64::from(i32::MIN + QC_CANDIDATES + RPM_CANDIDATES)
                ..=f64::from(i32::MAX - QC_CANDIDATES - RPM_CANDIDATES))
                .contains(&v)
    };
    // Per ms: the trajectory in qc and rpm, and its acceleration in qc/s^2.
    let mut nearest = Vec::with_capacity(samples.len());
    for (t, s) in samples.iter().enumerate() {
        let (qc, rpm) = (units.to_qc(s[0]), units.to_rpm(s[1]));
        if !fits(qc.round()) || !fits(rpm.round()) {
            return Err(TrajectoryError {
                axis: axis.label(),
                reason: format!(
                    "point at {t} ms ({} / {} per s) is outside the drive range",
                    s[0], s[1]
                ),
            });
        }
        nearest.push((qc, rpm));
    }
    let acc: Vec<f64> = samples.iter().map(|s| units.to_qc(s[2])).collect();
    let (rq, rv) = (QC_CANDIDATES, 1);
    // A grid no coarser than the shortest record, so short records stay reachable.
    let step = variant.step_ms.min(h_min).max(1);
    let offset = variant.offset_ms % step;
    let amax = acc.iter().fold(0.0f64, |m, a| m.max(a.abs())).max(1e-9);
    let w = |t: usize| 1.0 + variant.peak_weight * (acc[t].abs() / amax).powi(4);
    let prefix = |f: &dyn Fn(usize) -> f64| {
        let mut out = Vec::with_capacity(samples.len() + 1);
        out.push(0.0);
        for t in 0..samples.len() {
            out.push(out[t] + f(t));
        }
        out
    };
    // Sums over ms t0..t1 of 1, (t - t0) and (t - t0)^2 follow from those of t, t^2.
    let s0 = prefix(&|t| w(t));
    let s1 = prefix(&|t| w(t) * t as f64);
    let s2 = prefix(&|t| w(t) * (t * t) as f64);
    let sa = prefix(&|t| w(t) * acc[t]);
    let sat = prefix(&|t| w(t) * acc[t] * t as f64);
    let saa = prefix(&|t| w(t) * acc[t] * acc[t]);
    let candidates = |t: usize| -> Vec<(i32, i32)> {
        let (qc, rpm) = (nearest[t].0.round() as i32, nearest[t].1.round() as i32);
        if t == 0 || t == end {
            return vec![(qc, if t == end { 0 } else { rpm })];
        }
        let mut c = Vec::with_capacity(15);
        for dq in -rq..=rq {
            for dv in -rv..=rv {
                c.push((qc + dq, rpm + dv));
            }
        }
        c
    };
    let qc_s_per_rpm = units.qc_per_motor_rev / 60.0;
    let nearest_weight = 1e-6;
    // best[t][j]: least cost of a path 0..t ending in candidate j of time t; from: (t0, j0).
    let cands: Vec<Vec<(i32, i32)>> = (0..=end).map(candidates).collect();
    let mut best: Vec<Vec<f64>> = cands.iter().map(|c| vec![f64::INFINITY; c.len()]).collect();
    let mut from: Vec<Vec<(usize, usize)>> = cands.iter().map(|c| vec![(0, 0); c.len()]).collect();
    best[0][0] = 0.0;
    // A segment's end accelerations are linear in its records: a0 = A0(c0) + B0(c1), a1 =
    // A1(c0) + B1(c1) (see `segment_end_accelerations`), and its error is a quadratic form in
    // (a0, a1) whose coefficients depend only on (t0, t1). So each pair of times costs 4 x 9
    // terms and a quadratic per pair of records, not the spline of every pair.
    let ends = |c: &[(i32, i32)], h: f64, m_from: f64, m_to: f64, sign: f64| -> Vec<[f64; 2]> {
        let k = qc_s_per_rpm * h / (h * h);
        c.iter()
            .map(|&(q, v)| {
                let (q, v) = (f64::from(q), f64::from(v));
                let six_q = sign * 6.0 * q / (h * h);
                [six_q - m_from * k * v, -six_q + m_to * k * v]
            })
            .collect()
    };
    for t1 in 1..=end {
        if t1 != end && t1 % step != offset {
            continue;
        }
        // The last segment may be shorter than the window (a short motion is one segment).
        let lo = if t1 == end { 1 } else { h_min };
        if t1 < lo {
            continue;
        }
        let first = t1.saturating_sub(h_max);
        for t0 in first..=t1 - lo {
            if (t0 != 0 && t0 % step != offset) || best[t0].iter().all(|c| c.is_infinite()) {
                continue;
            }
            let hn = (t1 - t0) as f64;
            let h = hn / 1000.0;
            // [A0, A1] of each record at t0 and [B0, B1] of each at t1.
            let from_t0 = ends(&cands[t0], h, 4.0, 2.0, -1.0);
            let to_t1 = ends(&cands[t1], h, 2.0, 4.0, 1.0);
            // sum over t = t0..t1 of (a0 + (a1 - a0) (t - t0) / hn - acc[t])^2, weighted:
            // p a0^2 + 2 q a0 a1 + r a1^2 - 2 u a0 - 2 v a1 + saa.
            let z = t0 as f64;
            let n = s0[t1] - s0[t0];
            let st = (s1[t1] - s1[t0] - z * n) / hn;
            let stt = (s2[t1] - s2[t0] - 2.0 * z * (s1[t1] - s1[t0]) + z * z * n) / (hn * hn);
            let s_a = sa[t1] - sa[t0];
            let s_as = (sat[t1] - sat[t0] - z * s_a) / hn;
            let (p, q, r) = (n - 2.0 * st + stt, st - stt, stt);
            let (u, v) = (s_a - s_as, s_as);
            let s_aa = saa[t1] - saa[t0];
            for (j1, &c1) in cands[t1].iter().enumerate() {
                let dq = f64::from(c1.0) - nearest[t1].0;
                let dv = (f64::from(c1.1) - nearest[t1].1) * qc_s_per_rpm * h;
                let tie = h * nearest_weight * (dq * dq + dv * dv) * 36.0 / (h * h * h * h);
                let [b0, b1] = to_t1[j1];
                for (j0, &[a0_, a1_]) in from_t0.iter().enumerate() {
                    let b = best[t0][j0];
                    if b.is_infinite() {
                        continue;
                    }
                    let (a0, a1) = (a0_ + b0, a1_ + b1);
                    let err = p * a0 * a0 + 2.0 * q * a0 * a1 + r * a1 * a1
                        - 2.0 * (u * a0 + v * a1)
                        + s_aa;
                    let c = b + err.max(0.0) / 1000.0 + tie;
                    if c < best[t1][j1] {
                        best[t1][j1] = c;
                        from[t1][j1] = (t0, j0);
                    }
                }
            }
        }
    }
    if best[end][0].is_infinite() {
        return Err(TrajectoryError {
            axis: axis.label(),
            reason: format!(
                "no PVT records of {} to {} ms reach the end at {end} ms",
                window.0, window.1
            ),
        });
    }
    let mut t = end;
    let mut j = 0;
    let mut points = Vec::new();
    loop {
        let (qc, rpm) = cands[t][j];
        points.push(DrivePoint {
            t_ms: t as u32,
            position_qc: qc,
            velocity_rpm: rpm,
        });
        if t == 0 {
            break;
        }
        (t, j) = from[t][j];
    }
    points.reverse();
    Ok(points)
}

/// The plan as one trajectory per active axis (locked prismatic axes get none: they never
/// receive motion frames), its PVT records timed by [`quantise_timed`]: of each axis'
/// roundings (its [`variants`]), the ones whose streamed motion has the least torque error
/// against the plan (`streamed::choose_streams`).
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
    let duration_ms = (duration_s * 1000.0).round().max(1.0) as u32;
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
    // All six axes every ms.
    let per_ms: Vec<[Sample; 6]> = (0..=duration_ms)
        .map(|ms| {
            let ts = f64::from(ms) / 1000.0;
            let (p, v) = at(ts);
            let a = acc(ts);
            std::array::from_fn(|j| [p[j], v[j], a[j]])
        })
        .collect();
    let window = record_window_ms(rig.ipm_record_ms);
    let variants = variants();
    let mut options: [Vec<DriveTrajectory>; 6] = Default::default();
    for (j, axis) in rig.axes.iter().enumerate() {
        if !axis.active {
            continue;
        }
        let samples: Vec<Sample> = per_ms.iter().map(|k| k[j]).collect();
        // The roundings are independent: on both cores, their results (errors too) taken in
        // the variants' order, so the records do not depend on the threads.
        let built: Vec<_> = variants
            .par_iter()
            .map(|&v| build(axis, quantise_timed(axis, &samples, window, v)?))
            .collect();
        for b in built {
            options[j].push(b?);
        }
    }
    let axes = super::streamed::choose_streams(rig, plan, options, duration_ms);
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

/// The accelerations (qc/s^2) at both ends of the cubic Hermite segment of `h_s` seconds
/// between the records (qc, rpm) `c0` and `c1`: the spline a drive follows through them.
fn segment_end_accelerations(
    h_s: f64,
    c0: (i32, i32),
    c1: (i32, i32),
    qc_s_per_rpm: f64,
) -> (f64, f64) {
    let dp = f64::from(c1.0) - f64::from(c0.0);
    let (m0, m1) = (
        f64::from(c0.1) * qc_s_per_rpm * h_s,
        f64::from(c1.1) * qc_s_per_rpm * h_s,
    );
    let a0 = (6.0 * dp - 4.0 * m0 - 2.0 * m1) / (h_s * h_s);
    let a1 = (-6.0 * dp + 2.0 * m0 + 4.0 * m1) / (h_s * h_s);
    (a0, a1)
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
