//! Evaluation of a whole trajectory: kinematics, dynamics and kappa at every sample, reduced to
//! the figures the cost and the preflight checks need. The per-sample loop allocates nothing
//! unless a trace is asked for.

use super::conditioning::{kappa_of_quad, type_i_singular};
use super::{
    DeltaRates, MAX_JOINTS, Manipulator, TaskSamples, Unreachable, Workspace, generalised_forces,
    inverse_kinematics, kappa_of, motor_torques,
};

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
}

impl Trace {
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
}

/// Evaluate the task with the prismatic axes at `deltas(k)` for sample k.
pub fn evaluate_trajectory<F>(
    m: &Manipulator,
    samples: &TaskSamples,
    mut deltas: F,
    input: TrajectoryInput,
    ws: &mut Workspace,
    mut trace: Option<&mut Trace>,
) -> Result<Evaluation, TrajectoryUnreachable>
where
    F: FnMut(usize) -> DeltaRates,
{
    let n_theta = m.n_theta().min(MAX_JOINTS);
    if let Some(t) = trace.as_deref_mut() {
        t.clear(samples.len(), n_theta);
    }
    let mut ev = Evaluation::new();
    let mut prev_det = 0.0f64;
    let mut prev_power = 0.0;
    // Motor torque of a prismatic axis back to its force (eq. 22 inverted).
    let torque_to_force = 2.0 * std::f64::consts::PI / m.lead_m;
    // Samples whose kappa waits for the next ones: (k, A, Type-I singular).
    let mut held = [(0usize, [[0.0f64; 3]; 3], false); 3];
    let mut n_held = 0usize;
    for (k, x) in samples.points.iter().enumerate() {
        let d = deltas(k);
        inverse_kinematics(m, x, &d, ws).map_err(|inner| TrajectoryUnreachable {
            sample: k,
            t_s: samples.t_s[k],
            inner,
        })?;
        let regular = generalised_forces(m, x, ws);
        motor_torques(m, ws);
        if !regular || (k > 0 && prev_det * ws.det_a < 0.0) {
            ev.singular = true;
        }
        prev_det = ws.det_a;
        let type_i = type_i_singular(ws);
        // kappa of every sample. With a trace, at once; without, four samples at a time (the
        // held samples' A wait for the fourth), which runs the four computations side by side:
        // each is a long chain of dependent operations.
        let mut kap = f64::INFINITY;
        if trace.is_some() {
            if !type_i {
                kap = kappa_of(&ws.a, m.lc).kappa;
            }
            ev.note_kappa(k, kap);
        } else if n_held == 3 {
            let ks = kappa_of_quad([&held[0].1, &held[1].1, &held[2].1, &ws.a], m.lc);
            for (&(k0, _, type_i0), &ka) in held.iter().zip(&ks) {
                ev.note_kappa(k0, if type_i0 { f64::INFINITY } else { ka });
            }
            ev.note_kappa(k, if type_i { f64::INFINITY } else { ks[3] });
            n_held = 0;
        } else {
            held[n_held] = (k, ws.a, type_i);
            n_held += 1;
        }
        // Theta's revolute joints, always counted in the maximum, then its prismatic axes.
        let mut power = 0.0;
        for j in 0..3 {
            let tau = ws.tau_nm[j].abs();
            let rate = ws.theta_dot[j].abs();
            if tau > ev.peak_torque_nm[j] {
                ev.peak_torque_nm[j] = tau;
            }
            if rate > ev.peak_rate[j] {
                ev.peak_rate[j] = rate;
            }
            if tau > ev.max_torque_nm {
                ev.max_torque_nm = tau;
                ev.max_torque_joint = j;
                ev.max_torque_sample = k;
            }
            // Mechanical power at the joint: generalised force (with friction) times rate.
            power += (ws.tau_g[j] * ws.theta_dot[j]).abs();
        }
        for j in 3..n_theta {
            let tau = ws.tau_nm[j].abs();
            let rate = ws.theta_dot[j].abs();
            if tau > ev.peak_torque_nm[j] {
                ev.peak_torque_nm[j] = tau;
            }
            if rate > ev.peak_rate[j] {
                ev.peak_rate[j] = rate;
            }
            if input.count_prismatic {
                if tau > ev.max_torque_nm {
                    ev.max_torque_nm = tau;
                    ev.max_torque_joint = j;
                    ev.max_torque_sample = k;
                }
            } else if tau > ev.max_hold_nm {
                ev.max_hold_nm = tau;
            }
            power += (ws.tau_nm[j] * torque_to_force * ws.theta_dot[j]).abs();
        }
        if k > 0 {
            let dt = samples.t_s[k] - samples.t_s[k - 1];
            ev.energy_j += 0.5 * (power + prev_power) * dt;
        }
        prev_power = power;
        if let Some(t) = trace.as_deref_mut() {
            t.t_s.push(samples.t_s[k]);
            let c = &ws.chains;
            let mut th = [c[0].theta_rad(), c[1].theta_rad(), c[2].theta_rad()];
            // Joint angles are continuous over the task (atan2 wraps at +-pi): unwrap them.
            if let Some(prev) = t.theta_rad.last() {
                for i in 0..3 {
                    let d = th[i] - prev[i];
                    th[i] = prev[i] + (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
            }
            t.theta_rad.push(th);
            t.theta_dot
                .push([c[0].theta_dot, c[1].theta_dot, c[2].theta_dot]);
            t.delta_m.push(d.delta_m);
            t.delta_dot.push(d.delta_dot);
            t.tau_nm.push(ws.tau_nm);
            t.kappa.push(kap);
        }
    }
    for &(k0, a0, type_i0) in &held[..n_held] {
        let kap = if type_i0 {
            f64::INFINITY
        } else {
            kappa_of(&a0, m.lc).kappa
        };
        ev.note_kappa(k0, kap);
    }
    if ev.singular {
        ev.max_kappa = f64::INFINITY;
        if !ev.max_torque_nm.is_finite() || ev.max_torque_nm.is_nan() {
            ev.max_torque_nm = f64::INFINITY;
        }
    }
    if ev.max_torque_nm.is_nan() {
        ev.max_torque_nm = f64::INFINITY;
    }
    Ok(ev)
}
