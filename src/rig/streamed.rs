//! The torques of the motion the rig streams: the drives follow the splines of their PVT
//! records (or CSP targets), not the plan, so the prediction a run is held against is the
//! model along those splines (`model::joint_motion_torques`, as the simulated plant computes
//! them), beside the plan's own figures.

use super::{MotionSpec, RigConfig};
use crate::canopen::epos::{CspStreamer, DriveFamily, DriveTrajectory, loop_tick};
use crate::model::{
    JointMotionError, Manipulator, Workspace, joint_motion_torques, pose_of_joints,
};
use crate::plan::{Plan, TorqueAccumulator, TorqueFigures};
use rayon::prelude::*;
use serde::Serialize;

/// Where the streamed motion is evaluated: every millisecond (the plan's own density on the
/// paper line, 1001 samples a second).
const STEP_MS: f64 = 1.0;

/// The plan's torques beside those of the motion streamed for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StreamedPrediction {
    pub plan: TorqueFigures,
    pub streamed: TorqueFigures,
    /// streamed / plan.
    pub peak_ratio: f64,
    pub rms_ratio: f64,
}

impl StreamedPrediction {
    /// Its figures on one line: the plan's and the streamed motion's peak and RMS, the ratios.
    pub fn figures_line(&self) -> String {
        format!(
            "plan peak {:.4} rms {:.4} N.m, streamed peak {:.4} rms {:.4} N.m, ratios {:.4} {:.4}",
            self.plan.peak_nm,
            self.plan.rms_nm,
            self.streamed.peak_nm,
            self.streamed.rms_nm,
            self.peak_ratio,
            self.rms_ratio
        )
    }
}

/// Why the streamed motion has no torques.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamedError {
    #[error("the streamed joints do not assemble at {t_s:.3} s: {why}")]
    Assembly { t_s: f64, why: String },
}

/// The joints (position, velocity, acceleration; joint units) of `axes` at `t_ms` along
/// their PVT splines (what an EPOS2 follows); an axis without a trajectory stands at
/// `rest[j]`.
pub fn streamed_joints(
    cfg: &RigConfig,
    axes: &[Option<DriveTrajectory>; 6],
    rest: &[f64; 6],
    t_ms: f64,
) -> [[f64; 3]; 6] {
    std::array::from_fn(|j| match &axes[j] {
        Some(tr) => {
            let u = cfg.axes[j].units;
            tr.state_at(t_ms, u.qc_per_motor_rev).map(|x| u.from_qc(x))
        }
        None => [rest[j], 0.0, 0.0],
    })
}

/// The motion an EPOS4 makes of `tr` in CSP, every millisecond from 0 to `n_ms` (qc, qc/s,
/// qc/s^2): the integer targets the rig streams ([`CspStreamer`], one per SYNC period
/// `period_ms`, here at the plan's own phase: the rig's lead shifts the whole motion in
/// time, which moves neither peak nor RMS), joined linearly over the period with the
/// segment's slope as the velocity feed-forward, through the drive's position loop
/// (`canopen::epos::loop_tick`, the one the simulated drive runs: critically damped at
/// `bandwidth_hz`, no acceleration feed-forward in CSP, 1 ms ticks). So the prediction
/// carries the velocity step the drive takes at every target (the slope changes by the plan's
/// acceleration times the period, and by a whole count over the period where the
/// rounded targets step) and the loop's ringing on it, as the drive will.
fn csp_motion(
    tr: &DriveTrajectory,
    period_ms: u32,
    qc_per_rev: f64,
    bandwidth_hz: f64,
    n_ms: usize,
) -> Vec<[f64; 3]> {
    let targets: Vec<f64> = match CspStreamer::new(0, tr, period_ms.max(1), qc_per_rev, 0.0) {
        Ok(s) => s.targets().iter().map(|&p| f64::from(p)).collect(),
        Err(_) => vec![tr.position_at(0.0, qc_per_rev)],
    };
    let h_ms = f64::from(period_ms.max(1));
    // The demand (position, velocity) at `t` ms: on segment k from target k to k + 1.
    let demand = |t: f64| -> (f64, f64) {
        let k = ((t + 1e-9) / h_ms).floor().max(0.0) as usize;
        match (targets.get(k), targets.get(k + 1)) {
            (Some(&a), Some(&b)) => {
                let s = (t - k as f64 * h_ms) / h_ms;
                (a + (b - a) * s, (b - a) / (h_ms / 1000.0))
            }
            _ => (*targets.last().unwrap_or(&0.0), 0.0),
        }
    };
    let wn = std::f64::consts::TAU * bandwidth_hz;
    let (mut pos, mut vel) = (targets[0], 0.0);
    let mut out = Vec::with_capacity(n_ms + 1);
    out.push([pos, vel, 0.0]);
    for ms in 1..=n_ms {
        // The drive evaluates its demand at the tick's end; within the tick the loop sees
        // it move linearly. No acceleration feed-forward in CSP.
        let ((p0, v0), (p1, v1)) = (demand(ms as f64 - 1.0), demand(ms as f64));
        let a = loop_tick(
            &mut pos,
            &mut vel,
            [p0, v0, 0.0],
            [p1, v1, 0.0],
            wn,
            0.001,
            |_, _| {},
        );
        out.push([pos, vel, a]);
    }
    out
}

/// Every axis' joint state (joint units) every millisecond from 0 to `n_ms`: the PVT
/// splines (EPOS2), or the CSP motion of the targets (EPOS4, [`csp_motion`]).
fn motion_table(
    cfg: &RigConfig,
    axes: &[Option<DriveTrajectory>; 6],
    rest: &[f64; 6],
    n_ms: usize,
) -> [Vec<[f64; 3]>; 6] {
    std::array::from_fn(|j| {
        let u = cfg.axes[j].units;
        match &axes[j] {
            Some(tr) if cfg.axes[j].drive == DriveFamily::Epos4 => csp_motion(
                tr,
                u32::from(cfg.sync_period_ms),
                u.qc_per_motor_rev,
                cfg.position_loop_bandwidth_hz,
                n_ms,
            )
            .into_iter()
            .map(|x| x.map(|v| u.from_qc(v)))
            .collect(),
            Some(tr) => (0..=n_ms)
                .map(|ms| {
                    tr.state_at(ms as f64, u.qc_per_motor_rev)
                        .map(|x| u.from_qc(x))
                })
                .collect(),
            None => vec![[rest[j], 0.0, 0.0]; n_ms + 1],
        }
    })
}

/// The model's torques along `axes` every millisecond over `counted` joints, and (with a
/// plan) the largest |streamed - planned| torque at the same instant. A CSP motion is
/// evaluated three periods past the end too: the loop rings on the last targets.
fn evaluate_streams(
    m: &Manipulator,
    cfg: &RigConfig,
    axes: &[Option<DriveTrajectory>; 6],
    duration_ms: u32,
    counted: &[bool; 6],
    plan: Option<&Plan>,
) -> Result<(TorqueFigures, f64), StreamedError> {
    let locked = m.locked_delta_m();
    let rest = [0.0, 0.0, 0.0, locked[0], locked[1], locked[2]];
    let mut ws = Workspace::new();
    let mut acc = TorqueAccumulator::default();
    let csp = cfg
        .axes
        .iter()
        .zip(axes)
        .any(|(a, t)| t.is_some() && a.drive == DriveFamily::Epos4);
    let tail_ms = if csp {
        3 * u32::from(cfg.sync_period_ms)
    } else {
        0
    };
    let n = (f64::from(duration_ms + tail_ms) / STEP_MS).round() as usize;
    let columns = motion_table(cfg, axes, &rest, n);
    let table: Vec<[[f64; 3]; 6]> = (0..=n)
        .map(|k| std::array::from_fn(|j| columns[j][k]))
        .collect();
    let q0 = table[0];
    let mut guess = pose_of_joints(m, std::array::from_fn(|j| q0[j][0])).map_err(|e| {
        StreamedError::Assembly {
            t_s: 0.0,
            why: e.to_string(),
        }
    })?;
    let mut worst = 0.0f64;
    for (k, q) in table.iter().enumerate() {
        let t_ms = k as f64 * STEP_MS;
        match joint_motion_torques(m, q, guess, &mut ws) {
            Ok(r) => {
                guess = r.pose;
                acc.add(t_ms / 1000.0, &r.torque_nm, counted);
                if let Some(plan) = plan {
                    let planned = plan_torque_at(plan, m, t_ms / 1000.0);
                    for j in (0..6).filter(|&j| counted[j]) {
                        worst = worst.max((r.torque_nm[j] - planned[j]).abs());
                    }
                }
            }
            Err(JointMotionError::Assembly(e)) => {
                return Err(StreamedError::Assembly {
                    t_s: t_ms / 1000.0,
                    why: e.to_string(),
                });
            }
            // A singular pose on the way: the plan's own preflight refuses those.
            Err(JointMotionError::Singular { pose }) => guess = pose,
        }
    }
    Ok((acc.figures(), worst))
}

/// The plan's predicted torques at `t_s` from its start, linear between its samples.
fn plan_torque_at(plan: &Plan, m: &Manipulator, t_s: f64) -> [f64; 6] {
    let t = &plan.trace.t_s;
    if t.len() < 2 {
        return plan.torque_nm(0, m);
    }
    let ts = t[0] + t_s;
    let k = t.partition_point(|&x| x <= ts).clamp(1, t.len() - 1) - 1;
    let s = if t[k + 1] > t[k] {
        ((ts - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (a, b) = (plan.torque_nm(k, m), plan.torque_nm(k + 1, m));
    std::array::from_fn(|j| a[j] + s * (b[j] - a[j]))
}

/// The model's torques along `spec` every millisecond, over `counted` joints.
pub fn streamed_torques(
    m: &Manipulator,
    cfg: &RigConfig,
    spec: &MotionSpec,
    counted: &[bool; 6],
) -> Result<TorqueFigures, StreamedError> {
    let duration_ms = (spec.duration_s * 1000.0).round() as u32;
    evaluate_streams(m, cfg, &spec.axes, duration_ms, counted, None).map(|r| r.0)
}

/// Of each axis' candidate streams (`options[j]`, none for an axis that does not move), the
/// set whose streamed motion is nearest the plan in torque: peak and RMS ratios nearest 1,
/// then the least instantaneous error. One axis at a time, twice round (coordinate descent
/// from every axis' first option): the torques couple the axes through the platform, so an
/// axis' best rounding depends on the others'.
pub(super) fn choose_streams(
    cfg: &RigConfig,
    plan: &Plan,
    mut options: [Vec<DriveTrajectory>; 6],
    duration_ms: u32,
) -> [Option<DriveTrajectory>; 6] {
    let m = &cfg.manipulator;
    let counted = plan.counted_joints();
    let planned = plan.torque_figures(m);
    let score = |axes: &[Option<DriveTrajectory>; 6]| -> f64 {
        match evaluate_streams(m, cfg, axes, duration_ms, &counted, Some(plan)) {
            Ok((f, worst)) if planned.peak_nm > 0.0 && planned.rms_nm > 0.0 => {
                let peak = (f.peak_nm / planned.peak_nm - 1.0).abs();
                let rms = (f.rms_nm / planned.rms_nm - 1.0).abs();
                peak.max(rms) + 0.1 * worst / planned.peak_nm
            }
            Ok(_) => 0.0,
            Err(_) => f64::INFINITY,
        }
    };
    let mut pick = [0usize; 6];
    let current = |pick: &[usize; 6], options: &[Vec<DriveTrajectory>; 6]| {
        std::array::from_fn(|j| options[j].get(pick[j]).cloned())
    };
    let mut best = score(&current(&pick, &options));
    // An axis whose options were scored against the others' present picks would score the
    // same again: skipped (so a second round costs only what the first changed).
    let mut changes = 0usize;
    let mut scored_at: [Option<usize>; 6] = [None; 6];
    for _round in 0..2 {
        for j in 0..6 {
            if scored_at[j] == Some(changes) {
                continue;
            }
            // Every other option of axis j, scored on both cores, the least taken in order.
            let trials: Vec<[usize; 6]> = (0..options[j].len())
                .filter(|&v| v != pick[j])
                .map(|v| {
                    let mut trial = pick;
                    trial[j] = v;
                    trial
                })
                .collect();
            let scores: Vec<f64> = trials
                .par_iter()
                .map(|trial| score(&current(trial, &options)))
                .collect();
            let was = pick;
            for (trial, c) in trials.into_iter().zip(scores) {
                if c < best {
                    best = c;
                    pick = trial;
                }
            }
            if pick != was {
                changes += 1;
            }
            scored_at[j] = Some(changes);
        }
    }
    std::array::from_fn(|j| {
        let n = options[j].len();
        (n > 0).then(|| options[j].swap_remove(pick[j]))
    })
}

/// The plan's figures and those of `spec`, the motion streamed for it.
pub fn streamed_prediction(
    m: &Manipulator,
    cfg: &RigConfig,
    plan: &Plan,
    spec: &MotionSpec,
) -> Result<StreamedPrediction, StreamedError> {
    let planned = plan.torque_figures(m);
    let streamed = streamed_torques(m, cfg, spec, &plan.counted_joints())?;
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    Ok(StreamedPrediction {
        plan: planned,
        streamed,
        peak_ratio: ratio(streamed.peak_nm, planned.peak_nm),
        rms_ratio: ratio(streamed.rms_nm, planned.rms_nm),
    })
}

/// Why `p` may not be executed: its streamed peak above `ratio_limit` times the plan's, by
/// more than 1 % of the nominal torque `torque_limit_nm`, in a motion whose streamed peak
/// reaches 5 % of it. Below either the excess is noise on tiny torques (a slow move to the
/// start: a soak run once saw 0.0161 N.m streamed against 0.0074 planned, 2 % of nominal),
/// not a reason to refuse.
pub fn refusal(p: &StreamedPrediction, ratio_limit: f64, torque_limit_nm: f64) -> Option<String> {
    let excess = p.streamed.peak_nm - p.plan.peak_nm;
    let loaded = p.streamed.peak_nm >= 0.05 * torque_limit_nm;
    (p.peak_ratio > ratio_limit && excess > 0.01 * torque_limit_nm && loaded).then(|| {
        format!(
            "the streamed motion's peak torque {:.4} N.m is {:.3} of the plan's {:.4} N.m, above limits.streamed_torque_ratio_limit = {ratio_limit}",
            p.streamed.peak_nm, p.peak_ratio, p.plan.peak_nm
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::table5_plans;
    use crate::profile::Profile;
    use crate::rig::plan_trajectories;
    use std::path::Path;

    /// Each Table 5 row's plan on the profile at `path`: its rig, streamed trajectories and
    /// their prediction.
    fn table5_predictions(path: &str) -> Vec<(String, RigConfig, MotionSpec, StreamedPrediction)> {
        let profile = Profile::load(Path::new(path)).unwrap();
        table5_plans(&profile)
            .into_iter()
            .map(|(name, plan)| {
                let cfg = RigConfig::new(&profile, plan.unlocked).unwrap();
                let spec = plan_trajectories(&cfg, &plan).unwrap();
                let p = streamed_prediction(&cfg.manipulator, &cfg, &plan, &spec).unwrap();
                (name, cfg, spec, p)
            })
            .collect()
    }

    /// The motion the drives are streamed for each Table 5 row has the plan's peak and RMS
    /// torques within 2 % (the model along the PVT splines the drives follow; the simulated
    /// plant computes the same, noise apart). The fixed 50 ms grid of rounded records gave
    /// peaks 1.10 to 1.15 of the plan's.
    #[test]
    fn the_streamed_motion_of_every_table5_row_has_the_plans_torques_within_2_percent() {
        for (name, _, spec, p) in table5_predictions("profiles/usp-3prrr.toml") {
            eprintln!("{name:28} {}", p.figures_line());
            assert!((p.peak_ratio - 1.0).abs() < 0.02, "{name}: {p:?}");
            assert!((p.rms_ratio - 1.0).abs() < 0.02, "{name}: {p:?}");
            // Every record fits the drive: times within the byte, the last one ends it.
            for tr in spec.axes.iter().flatten() {
                let records = tr.pvt_records().unwrap();
                assert_eq!(records.last().unwrap().time_ms(), 0);
                assert!(
                    records[..records.len() - 1]
                        .iter()
                        .all(|r| (1..=255).contains(&r.time_ms()))
                );
            }
        }
    }

    /// EPOS4 (CSP): the prediction runs the targets through the drive's loop, so it carries
    /// the velocity steps at every SYNC target and the loop's ringing on them; on every
    /// Table 5 row it is 6.7 to 9.2 times the plan's peak at 10 ms, so the preflight refuses
    /// at the default limit. (The simulated drives' averaged current 0x30D1 sub1, what the
    /// EPOS4 feedback carries, measures 1.6 to 2.2 times the plan's: tests/stream_fidelity.)
    #[test]
    fn the_epos4_prediction_of_every_table5_row_carries_the_csp_steps_and_is_refused() {
        for (name, cfg, _, p) in table5_predictions("profiles/usp-3prrr-epos4.toml") {
            eprintln!("{name:28} {}", p.figures_line());
            let why = refusal(&p, cfg.streamed_torque_ratio_limit, cfg.torque_limit_nm);
            assert!(p.peak_ratio > 1.05 && why.is_some(), "{name}: {p:?}");
        }
    }

    #[test]
    fn a_streamed_peak_above_the_limit_is_refused_naming_the_key() {
        let fig = |peak_nm| TorqueFigures {
            peak_nm,
            rms_nm: 0.1,
            ..TorqueFigures::default()
        };
        let p = |plan: f64, streamed: f64| StreamedPrediction {
            plan: fig(plan),
            streamed: fig(streamed),
            peak_ratio: streamed / plan,
            rms_ratio: 1.0,
        };
        let why = refusal(&p(0.20, 0.23), 1.05, 0.82).unwrap();
        assert!(
            why.contains("0.2300 N.m is 1.150 of the plan's 0.2000 N.m")
                && why.contains("limits.streamed_torque_ratio_limit = 1.05"),
            "{why}"
        );
        assert_eq!(
            refusal(&p(0.20, 0.209), 1.05, 0.82),
            None,
            "within the limit"
        );
        // 1.5 times a tiny torque: an excess of 0.005 N.m, below 1 % of 0.82 N.m.
        assert_eq!(refusal(&p(0.01, 0.015), 1.05, 0.82), None);
        // Twice a tiny torque: an excess of 1 % of 0.82 N.m in a motion that stays under 5 %
        // of it (a move to the start); the same excess at 5 % is refused.
        assert_eq!(refusal(&p(0.0074, 0.0161), 1.05, 0.82), None);
        assert!(refusal(&p(0.032, 0.042), 1.05, 0.82).is_some());
    }

    #[test]
    fn the_record_window_follows_the_nominal_record_time() {
        assert_eq!(
            super::super::trajectory::record_window_ms_for_test(50),
            (40, 120)
        );
        assert_eq!(
            super::super::trajectory::record_window_ms_for_test(10),
            (8, 24)
        );
        assert_eq!(
            super::super::trajectory::record_window_ms_for_test(255),
            (204, 255)
        );
        // Short nominal records (test profiles use 10 ms; 2 ms here) still stream a plan.
        let profile = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        let (_, plan) = table5_plans(&profile).swap_remove(0);
        let mut cfg = RigConfig::new(&profile, plan.unlocked).unwrap();
        cfg.ipm_record_ms = 2;
        let spec = plan_trajectories(&cfg, &plan).unwrap();
        for tr in spec.axes.iter().flatten() {
            let records = tr.pvt_records().unwrap();
            assert!(
                records[..records.len() - 1]
                    .iter()
                    .all(|r| (1..=5).contains(&r.time_ms()))
            );
        }
    }

    /// The execution streams the preflight's records only for the plan and rig configuration
    /// they were computed for; for any other it computes its own.
    #[test]
    fn prepared_records_serve_only_their_plan_on_their_rig_configuration() {
        let profile = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        let plans = table5_plans(&profile);
        let (a, b) = (&plans[0].1, &plans[1].1);
        let prepared = crate::rig::PreparedMotion::new(&profile, a).unwrap();
        let cfg = RigConfig::new(&profile, a.unlocked).unwrap();
        let spec = plan_trajectories(&cfg, a).unwrap();
        assert_eq!(prepared.spec.axes, spec.axes);
        assert!(prepared.serves(a, &cfg));
        assert!(!prepared.serves(b, &RigConfig::new(&profile, b.unlocked).unwrap()));
        let mut other = profile.clone();
        other.limits.streamed_torque_ratio_limit = 1.2;
        assert!(!prepared.serves(a, &RigConfig::new(&other, a.unlocked).unwrap()));
    }
}
