//! Evaluation of a whole trajectory: kinematics, dynamics and kappa at every sample, reduced to
//! the figures the cost and the preflight checks need. The per-sample loop allocates nothing
//! unless a trace is asked for.

use super::conditioning::{kappa_lanes, type_i_singular};
use super::dynamics::{forces, regular, torques};
use super::kinematics::solve_chains;
use super::real::{Lanes, Real};
use super::{DeltaRates, MAX_JOINTS, Manipulator, PoseRates, TaskSamples, Unreachable, Workspace};

/// A pose unreachable at a given sample of the task.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("at sample {sample} (t = {t_s:.4} s): {inner}")]
pub struct TrajectoryUnreachable {
    pub sample: usize,
    pub t_s: f64,
    pub inner: Unreachable,
}

/// What to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryInput {
    /// Count the unlocked prismatic axes' torque in the maximum (they move: ongoing schemes).
    /// In prepositioning they only hold, and their effort is reported apart.
    pub count_prismatic: bool,
}

/// Figures of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// max over samples of |tau| over the counted joints (N.m).
    pub max_torque_nm: f64,
    /// Its joint (index in Theta) and sample.
    pub max_torque_joint: usize,
    pub max_torque_sample: usize,
    pub max_kappa: f64,
    pub max_kappa_sample: usize,
    /// Largest |tau| of the uncounted (holding) prismatic axes.
    pub max_hold_nm: f64,
    /// Integral over the task of sum_i |tau_i omega_i| (J).
    pub energy_j: f64,
    /// Per joint of Theta: max |tau| (N.m) and max |rate| (rad/s or m/s).
    pub peak_torque_nm: [f64; MAX_JOINTS],
    pub peak_rate: [f64; MAX_JOINTS],
    /// A singularity was crossed between samples or touched (det A changed sign, or an arm
    /// stretched/folded): the trajectory is infeasible whatever kappa was sampled.
    pub singular: bool,
}

impl Evaluation {
    fn new() -> Evaluation {
        Evaluation {
            max_torque_nm: 0.0,
            max_torque_joint: 0,
            max_torque_sample: 0,
            max_kappa: 0.0,
            max_kappa_sample: 0,
            max_hold_nm: 0.0,
            energy_j: 0.0,
            peak_torque_nm: [0.0; MAX_JOINTS],
            peak_rate: [0.0; MAX_JOINTS],
            singular: false,
        }
    }
}

impl Evaluation {
    /// Sample k's kappa: the running maximum, and a singularity if infinite.
    #[inline]
    fn note_kappa(&mut self, k: usize, kap: f64) {
        if kap.is_infinite() {
            self.singular = true;
        }
        if kap > self.max_kappa || kap.is_nan() {
            self.max_kappa = if kap.is_nan() { f64::INFINITY } else { kap };
            self.max_kappa_sample = k;
        }
    }
}

/// Per-sample arrays, for plans and the `--trace` output.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    pub t_s: Vec<f64>,
    pub theta_rad: Vec<[f64; 3]>,
    pub theta_dot: Vec<[f64; 3]>,
    pub delta_m: Vec<[f64; 3]>,
    pub delta_dot: Vec<[f64; 3]>,
    /// Motor torques in Theta order; the first `n_theta` entries are meaningful.
    pub tau_nm: Vec<[f64; MAX_JOINTS]>,
    pub kappa: Vec<f64>,
    pub n_theta: usize,
    /// The figures alone: no joint angles or rates (`theta_rad`, `theta_dot` stay empty).
    figures_only: bool,
}

impl Trace {
    /// A trace of each sample's deltas, torques and kappa, without the joint angles and rates
    /// (what the gradient step linearises; an angle costs an atan2 per chain and sample).
    pub fn figures() -> Trace {
        Trace {
            figures_only: true,
            ..Trace::default()
        }
    }

    fn clear(&mut self, n: usize, n_theta: usize) {
        self.t_s.clear();
        self.theta_rad.clear();
        self.theta_dot.clear();
        self.delta_m.clear();
        self.delta_dot.clear();
        self.tau_nm.clear();
        self.kappa.clear();
        self.t_s.reserve(n);
        self.n_theta = n_theta;
    }

    /// `next`'s samples after this trace's: traces of the figures (`Trace::figures`) of a run
    /// and of the run after it.
    pub fn append(&mut self, next: &Trace) {
        debug_assert!(self.figures_only && next.figures_only);
        self.n_theta = next.n_theta;
        self.t_s.extend_from_slice(&next.t_s);
        self.delta_m.extend_from_slice(&next.delta_m);
        self.delta_dot.extend_from_slice(&next.delta_dot);
        self.tau_nm.extend_from_slice(&next.tau_nm);
        self.kappa.extend_from_slice(&next.kappa);
    }

    /// Sample k's figures, after sample k - 1's; its joint angles and rates, where kept, from
    /// `joints`.
    fn push(
        &mut self,
        t_s: f64,
        joints: impl FnOnce() -> ([f64; 3], [f64; 3]),
        delta_m: [f64; 3],
        delta_dot: [f64; 3],
        tau_nm: [f64; MAX_JOINTS],
        kappa: f64,
    ) {
        if !self.figures_only {
            let (mut theta_rad, theta_dot) = joints();
            // Joint angles are continuous over the task (atan2 wraps at +-pi): unwrap them.
            if let Some(prev) = self.theta_rad.last() {
                for i in 0..3 {
                    let d = theta_rad[i] - prev[i];
                    theta_rad[i] = prev[i]
                        + (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
            }
            self.theta_rad.push(theta_rad);
            self.theta_dot.push(theta_dot);
        }
        self.t_s.push(t_s);
        self.delta_m.push(delta_m);
        self.delta_dot.push(delta_dot);
        self.tau_nm.push(tau_nm);
        self.kappa.push(kappa);
    }
}

/// What one sample adds to an `Evaluation`.
struct SampleFigures<'a> {
    tau_nm: &'a [f64; MAX_JOINTS],
    tau_g: &'a [f64; MAX_JOINTS],
    theta_dot: &'a [f64; MAX_JOINTS],
    det_a: f64,
    kappa: f64,
}

/// The running reduction of a run of consecutive samples, `start..end`, in sample order.
struct Reduction {
    ev: Evaluation,
    n_theta: usize,
    count_prismatic: bool,
    /// Motor torque of a prismatic axis back to its force (eq. 22 inverted).
    torque_to_force: f64,
    start: usize,
    /// One past the run's last sample.
    end: usize,
    prev_det: f64,
    prev_power: f64,
    /// det A and the power at sample `start` (the step from the run before it is the join's).
    first_det: f64,
    first_power: f64,
    /// A run from a later sample than 0: each step's energy, in order, to be summed onto the
    /// runs before it (as one run would, so a joined evaluation has the same bits).
    energy_steps_j: Vec<f64>,
    /// A sample's kappa was NaN (it takes the maximum's place whatever came before).
    nan_kappa: bool,
}

impl Reduction {
    fn new(m: &Manipulator, input: TrajectoryInput, start: usize, end: usize) -> Reduction {
        Reduction {
            ev: Evaluation::new(),
            n_theta: m.n_theta().min(MAX_JOINTS),
            count_prismatic: input.count_prismatic,
            torque_to_force: 2.0 * std::f64::consts::PI / m.lead_m,
            start,
            end,
            prev_det: 0.0,
            prev_power: 0.0,
            first_det: 0.0,
            first_power: 0.0,
            energy_steps_j: Vec::new(),
            nan_kappa: false,
        }
    }

    /// One step's energy, after the steps before it.
    #[inline(always)]
    fn add_energy(&mut self, step_j: f64) {
        if self.start == 0 {
            self.ev.energy_j += step_j;
        } else {
            self.energy_steps_j.push(step_j);
        }
    }

    #[inline(always)]
    fn add(&mut self, k: usize, samples: &TaskSamples, f: SampleFigures) {
        let first = k == self.start;
        let ev = &mut self.ev;
        if !regular(f.det_a) || (!first && self.prev_det * f.det_a < 0.0) {
            ev.singular = true;
        }
        if first {
            self.first_det = f.det_a;
        }
        self.prev_det = f.det_a;
        self.nan_kappa |= f.kappa.is_nan();
        ev.note_kappa(k, f.kappa);
        // Theta's revolute joints, always counted in the maximum, then its prismatic axes:
        // counted where they move (ongoing schemes), reported apart where they only hold.
        let mut power = 0.0;
        for j in 0..self.n_theta {
            let revolute = j < 3;
            let tau = f.tau_nm[j].abs();
            let rate = f.theta_dot[j].abs();
            if tau > ev.peak_torque_nm[j] {
                ev.peak_torque_nm[j] = tau;
            }
            if rate > ev.peak_rate[j] {
                ev.peak_rate[j] = rate;
            }
            if revolute || self.count_prismatic {
                if tau > ev.max_torque_nm {
                    ev.max_torque_nm = tau;
                    ev.max_torque_joint = j;
                    ev.max_torque_sample = k;
                }
            } else if tau > ev.max_hold_nm {
                ev.max_hold_nm = tau;
            }
            // Mechanical power at the joint: generalised force (with friction) times rate; a
            // prismatic axis's motor torque back to its force.
            power += if revolute {
                (f.tau_g[j] * f.theta_dot[j]).abs()
            } else {
                (f.tau_nm[j] * self.torque_to_force * f.theta_dot[j]).abs()
            };
        }
        if first {
            self.first_power = power;
        } else {
            let dt = samples.t_s[k] - samples.t_s[k - 1];
            self.add_energy(0.5 * (power + self.prev_power) * dt);
        }
        self.prev_power = power;
    }

    /// This run followed by `next`, the run from the sample after this one's last: the
    /// reduction one run over both would be, to the bit.
    fn then(mut self, next: Reduction, samples: &TaskSamples) -> Reduction {
        let (ev, r) = (&mut self.ev, &next.ev);
        if r.singular || self.prev_det * next.first_det < 0.0 {
            ev.singular = true;
        }
        // Of equal maxima the first sample's stands, as in one run.
        if r.max_kappa > ev.max_kappa || next.nan_kappa {
            ev.max_kappa = r.max_kappa;
            ev.max_kappa_sample = r.max_kappa_sample;
        }
        if r.max_torque_nm > ev.max_torque_nm {
            ev.max_torque_nm = r.max_torque_nm;
            ev.max_torque_joint = r.max_torque_joint;
            ev.max_torque_sample = r.max_torque_sample;
        }
        if r.max_hold_nm > ev.max_hold_nm {
            ev.max_hold_nm = r.max_hold_nm;
        }
        for j in 0..MAX_JOINTS {
            if r.peak_torque_nm[j] > ev.peak_torque_nm[j] {
                ev.peak_torque_nm[j] = r.peak_torque_nm[j];
            }
            if r.peak_rate[j] > ev.peak_rate[j] {
                ev.peak_rate[j] = r.peak_rate[j];
            }
        }
        let k = next.start;
        let dt = samples.t_s[k] - samples.t_s[k - 1];
        self.add_energy(0.5 * (next.first_power + self.prev_power) * dt);
        for &step_j in &next.energy_steps_j {
            self.add_energy(step_j);
        }
        self.nan_kappa |= next.nan_kappa;
        self.end = next.end;
        self.prev_det = next.prev_det;
        self.prev_power = next.prev_power;
        self
    }

    fn finish(self) -> Evaluation {
        let mut ev = self.ev;
        if ev.singular {
            ev.max_kappa = f64::INFINITY;
        }
        if ev.max_torque_nm.is_nan() {
            ev.max_torque_nm = f64::INFINITY;
        }
        ev
    }
}

/// kappa of lane `lane` of a configuration: +inf where an arm is stretched or folded.
#[inline(always)]
fn lane_kappa<T: Real>(ws: &Workspace<T>, kappa: &T, lane: usize) -> f64 {
    if type_i_singular(ws, lane) {
        f64::INFINITY
    } else {
        kappa.lanes()[lane]
    }
}

/// Evaluate the task with the prismatic axes at `deltas(k)` for sample k (called once per
/// sample, in order), [`LANES`] samples side by side, with a trace or without (see
/// `evaluate_batched`; the batches keep their workspace on the stack).
pub fn evaluate_trajectory<F>(
    m: &Manipulator,
    samples: &TaskSamples,
    deltas: F,
    input: TrajectoryInput,
    trace: Option<&mut Trace>,
) -> Result<Evaluation, TrajectoryUnreachable>
where
    F: FnMut(usize) -> DeltaRates,
{
    evaluate_run(m, samples, 0..samples.len(), deltas, input, trace).map(PartialEvaluation::finish)
}

/// The evaluation of a run of consecutive samples of a trajectory, to be joined with the
/// run after it ([`PartialEvaluation::then`]): runs evaluated apart (on several cores) and
/// joined in order give the evaluation of the whole, to the bit.
pub struct PartialEvaluation(Reduction);

impl PartialEvaluation {
    /// This run followed by `next`, the run from the sample after this one's last.
    pub fn then(self, next: PartialEvaluation, samples: &TaskSamples) -> PartialEvaluation {
        if next.0.end == next.0.start {
            return self;
        }
        if self.0.end == self.0.start {
            return next;
        }
        PartialEvaluation(self.0.then(next.0, samples))
    }

    /// The figures of the samples so far (the whole trajectory once every run is joined).
    pub fn finish(self) -> Evaluation {
        self.0.finish()
    }
}

/// [`evaluate_trajectory`] of the samples in `run` alone: `deltas(k)` is called for each k
/// of the run, in order; the trace, if asked for, gets the run's samples.
pub fn evaluate_run<F>(
    m: &Manipulator,
    samples: &TaskSamples,
    run: std::ops::Range<usize>,
    deltas: F,
    input: TrajectoryInput,
    trace: Option<&mut Trace>,
) -> Result<PartialEvaluation, TrajectoryUnreachable>
where
    F: FnMut(usize) -> DeltaRates,
{
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        return unsafe { evaluate_batched_avx2(m, samples, run, deltas, input, trace) };
    }
    evaluate_batched::<LANES, F>(m, samples, run, deltas, input, trace)
}

/// Samples computed side by side by `evaluate_batched`.
const LANES: usize = 4;

/// How the batched evaluation runs on this processor, for the benchmarks.
pub fn batched_evaluation() -> String {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        return format!("{LANES} samples side by side, AVX2");
    }
    format!("{LANES} samples side by side, portable (no AVX2 found)")
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn evaluate_batched_avx2<F>(
    m: &Manipulator,
    samples: &TaskSamples,
    run: std::ops::Range<usize>,
    deltas: F,
    input: TrajectoryInput,
    trace: Option<&mut Trace>,
) -> Result<PartialEvaluation, TrajectoryUnreachable>
where
    F: FnMut(usize) -> DeltaRates,
{
    evaluate_batched::<LANES, F>(m, samples, run, deltas, input, trace)
}

/// Evaluate the samples of `run` with the prismatic axes at `deltas(k)` for sample k (called
/// once per sample, in order), `N` samples side by side: vector instructions for `N` =
/// [`LANES`] (AVX2 where the processor has it, chosen at run time), one sample at a time for
/// `N` = 1. Every `N` runs the same generic code, so they agree to the bit. The trace, if
/// asked for, gets every sample of the run in order.
#[inline(always)]
fn evaluate_batched<const N: usize, F>(
    m: &Manipulator,
    samples: &TaskSamples,
    run: std::ops::Range<usize>,
    mut deltas: F,
    input: TrajectoryInput,
    mut trace: Option<&mut Trace>,
) -> Result<PartialEvaluation, TrajectoryUnreachable>
where
    F: FnMut(usize) -> DeltaRates,
{
    type L<const N: usize> = Lanes<N>;
    let n = run.end.min(samples.len());
    let mut red = Reduction::new(m, input, run.start.min(n), n);
    let mut ws = Workspace::<L<N>>::default();
    if let Some(t) = trace.as_deref_mut() {
        t.clear(n - red.start, m.n_theta().min(MAX_JOINTS));
    }
    let mut k0 = red.start;
    while k0 < n {
        let valid = (n - k0).min(N);
        // Gather N samples; a short last batch repeats its last sample.
        let mut x = PoseRates::<L<N>>::default();
        let mut d = DeltaRates::<L<N>>::default();
        for lane in 0..N {
            let k = k0 + lane.min(valid - 1);
            let p = &samples.points[k];
            let dk = if lane < valid {
                deltas(k)
            } else {
                DeltaRates {
                    delta_m: d.delta_m.map(|v| v.0[valid - 1]),
                    delta_dot: d.delta_dot.map(|v| v.0[valid - 1]),
                    delta_ddot: d.delta_ddot.map(|v| v.0[valid - 1]),
                }
            };
            for j in 0..3 {
                x.x[j].0[lane] = p.x[j];
                x.x_dot[j].0[lane] = p.x_dot[j];
                x.x_ddot[j].0[lane] = p.x_ddot[j];
                d.delta_m[j].0[lane] = dk.delta_m[j];
                d.delta_dot[j].0[lane] = dk.delta_dot[j];
                d.delta_ddot[j].0[lane] = dk.delta_ddot[j];
            }
        }
        solve_chains(m, &x, &d, &mut ws).map_err(|(lane, inner)| TrajectoryUnreachable {
            sample: k0 + lane,
            t_s: samples.t_s[k0 + lane],
            inner,
        })?;
        forces(m, &x, &mut ws);
        torques(m, &mut ws);
        let kappa = kappa_lanes(&ws.a, m.lc).kappa;
        for lane in 0..valid {
            let pick = |v: &[L<N>; MAX_JOINTS]| v.map(|l| l.0[lane]);
            let tau_nm = pick(&ws.tau_nm);
            let kap = lane_kappa(&ws, &kappa, lane);
            red.add(
                k0 + lane,
                samples,
                SampleFigures {
                    tau_nm: &tau_nm,
                    tau_g: &pick(&ws.tau_g),
                    theta_dot: &pick(&ws.theta_dot),
                    det_a: ws.det_a.0[lane],
                    kappa: kap,
                },
            );
            if let Some(t) = trace.as_deref_mut() {
                let c = &ws.chains;
                let at = |v: &L<N>| v.0[lane];
                let theta = |i: usize| at(&c[i].e_theta[1]).atan2(at(&c[i].e_theta[0]));
                t.push(
                    samples.t_s[k0 + lane],
                    || {
                        let rate = |i: usize| at(&c[i].theta_dot);
                        ([theta(0), theta(1), theta(2)], [rate(0), rate(1), rate(2)])
                    },
                    [d.delta_m[0], d.delta_m[1], d.delta_m[2]].map(|v| at(&v)),
                    [d.delta_dot[0], d.delta_dot[1], d.delta_dot[2]].map(|v| at(&v)),
                    tau_nm,
                    kap,
                );
            }
        }
        k0 += valid;
    }
    Ok(PartialEvaluation(red))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{UnlockSet, task::Task};
    use crate::profile::{Profile, TaskFile};
    use std::path::Path;

    fn fixture(n: usize) -> (Profile, TaskSamples) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles");
        let p = Profile::load(&dir.join("usp-3prrr.toml")).unwrap();
        let task = Task::from_file(&TaskFile::load(&dir.join("tasks/paper-line.toml")).unwrap());
        (p, task.sample(n))
    }

    /// The deltas of an ongoing scheme: every axis moves (a locked one is not read).
    fn moving(samples: &TaskSamples, k: usize) -> DeltaRates {
        let (d0, df) = ([0.036, 0.142, 0.29], [0.0876, 0.0905, 0.25]);
        // The ongoing scheme's quintic (resolve builds on model, so it is written out here).
        let inv_t = 1.0 / samples.duration_s();
        let (s, sd, sdd) = crate::model::TimeLaw::Quintic.eval(samples.t_s[k] * inv_t);
        DeltaRates {
            delta_m: std::array::from_fn(|i| d0[i] + (df[i] - d0[i]) * s),
            delta_dot: std::array::from_fn(|i| (df[i] - d0[i]) * sd * inv_t),
            delta_ddot: std::array::from_fn(|i| (df[i] - d0[i]) * sdd * inv_t * inv_t),
        }
    }

    /// `moving`'s deltas with the axes `unlocked` leaves locked held where they lock.
    fn held(m: &Manipulator, unlocked: UnlockSet, samples: &TaskSamples, k: usize) -> DeltaRates {
        let mut d = moving(samples, k);
        for i in 0..3 {
            if !unlocked.contains(i + 1) {
                d.delta_m[i] = m.locked_delta_m()[i];
                d.delta_dot[i] = 0.0;
                d.delta_ddot[i] = 0.0;
            }
        }
        d
    }

    #[test]
    fn batched_traced_and_one_sample_evaluations_agree_to_the_bit_for_every_unlock_set_and_length()
    {
        for n in [2, 3, 4, 5, 6, 7, 1001, 1002, 1003] {
            let (p, samples) = fixture(n);
            for unlocked in UnlockSet::all_subsets() {
                let m = Manipulator::new(&p, unlocked);
                let input = TrajectoryInput {
                    count_prismatic: unlocked.len() % 2 == 1,
                };
                let deltas = |k| held(&m, unlocked, &samples, k);
                let mut trace = Trace::default();
                let traced =
                    evaluate_trajectory(&m, &samples, deltas, input, Some(&mut trace)).unwrap();
                let dispatched = evaluate_trajectory(&m, &samples, deltas, input, None).unwrap();
                // The portable (SSE2) body, whatever the processor.
                let portable =
                    evaluate_batched::<LANES, _>(&m, &samples, 0..n, deltas, input, None)
                        .unwrap()
                        .finish();
                // One sample at a time, traced.
                let mut one_trace = Trace::default();
                let one = evaluate_batched::<1, _>(
                    &m,
                    &samples,
                    0..n,
                    deltas,
                    input,
                    Some(&mut one_trace),
                )
                .unwrap()
                .finish();
                assert_eq!(traced, dispatched, "{unlocked:?} at {n} samples");
                assert_eq!(traced, portable, "{unlocked:?} at {n} samples");
                assert_eq!(traced, one, "{unlocked:?} at {n} samples");
                assert_eq!(trace, one_trace, "{unlocked:?} at {n} samples");
                assert_eq!(trace.kappa.len(), samples.len());
                // A real trajectory: it moves and stays regular (two samples are its two rests).
                if n > 2 {
                    assert!(traced.max_torque_nm > 0.0, "{unlocked:?} at {n} samples");
                }
                assert!(traced.max_kappa.is_finite(), "{unlocked:?} at {n} samples");
            }
        }
    }

    /// Runs evaluated apart and joined in order are the whole trajectory's evaluation, to the
    /// bit (energy included: its steps are summed in sample order), and their figure traces
    /// appended are its trace, wherever the runs are cut.
    #[test]
    fn runs_joined_in_order_are_the_whole_evaluation_to_the_bit() {
        for n in [2, 3, 5, 8, 101, 1001] {
            let (p, samples) = fixture(n);
            for unlocked in [UnlockSet::NONE, UnlockSet::ALL] {
                let m = Manipulator::new(&p, unlocked);
                let input = TrajectoryInput {
                    count_prismatic: unlocked.len() % 2 == 1,
                };
                let deltas = |k| held(&m, unlocked, &samples, k);
                let mut whole_trace = Trace::figures();
                let whole = evaluate_run(&m, &samples, 0..n, deltas, input, Some(&mut whole_trace))
                    .unwrap()
                    .finish();
                assert!(whole.energy_j > 0.0 || n == 2);
                for cuts in [
                    vec![0],
                    vec![1],
                    vec![n / 2],
                    vec![n - 1],
                    vec![n],
                    vec![1, n / 2, n - 1],
                ] {
                    let mut bounds = vec![0];
                    bounds.extend(cuts.iter().copied());
                    bounds.push(n);
                    let mut joined: Option<PartialEvaluation> = None;
                    let mut trace = Trace::figures();
                    for w in bounds.windows(2) {
                        let mut part_trace = Trace::figures();
                        let part = evaluate_run(
                            &m,
                            &samples,
                            w[0]..w[1],
                            deltas,
                            input,
                            Some(&mut part_trace),
                        )
                        .unwrap();
                        trace.append(&part_trace);
                        joined = Some(match joined {
                            None => part,
                            Some(j) => j.then(part, &samples),
                        });
                    }
                    let joined = joined.unwrap().finish();
                    assert_eq!(joined, whole, "{unlocked:?} at {n} samples cut at {cuts:?}");
                    assert_eq!(
                        joined.energy_j.to_bits(),
                        whole.energy_j.to_bits(),
                        "{unlocked:?} at {n} samples cut at {cuts:?}"
                    );
                    assert_eq!(
                        trace, whole_trace,
                        "{unlocked:?} at {n} samples cut at {cuts:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn batched_evaluation_names_the_first_unreachable_sample_inside_a_batch() {
        let (p, samples) = fixture(101);
        let m = Manipulator::new(&p, UnlockSet::ALL);
        let input = TrajectoryInput {
            count_prismatic: true,
        };
        // From sample 6 (the third of the second batch of four) chain 2's carriage is far away.
        let deltas = |k| {
            let mut d = moving(&samples, k);
            if k >= 6 {
                d.delta_m[1] = 5.0;
            }
            d
        };
        let mut trace = Trace::default();
        let traced =
            evaluate_trajectory(&m, &samples, deltas, input, Some(&mut trace)).unwrap_err();
        let batched = evaluate_trajectory(&m, &samples, deltas, input, None).unwrap_err();
        assert_eq!(traced, batched);
        assert_eq!((batched.sample, batched.inner.chain), (6, 2));
    }
}
