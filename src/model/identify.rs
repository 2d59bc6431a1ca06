//! Dynamic parameter identification: the motor torques of eq. 12-22 (with the friction and
//! rotor terms) are linear in the inertial and friction parameters at a given joint motion,
//! tau = Y(q, q_dot, q_ddot) p. From measured joint positions and torques (Kt x current x
//! gear) this fits p by linear least squares on the identifiable (base) columns of Y.
//!
//! - Derivatives: a Savitzky-Golay fit (a local cubic over a centred window) gives position,
//!   velocity and acceleration at each sample, zero phase; the measured torques are smoothed
//!   by the same window (parallel filtering), so the low-pass bias is the same on both sides.
//! - Y's columns come from the model itself (`joint_motion_torques` with one parameter at 1
//!   and the others at 0), so the regressor is the model, not a second copy of it.
//! - Base parameters: column pivoted QR of Y with its columns scaled to unit norm; a column
//!   whose pivot falls below `rank_tolerance` of the first is a linear combination of the
//!   others (carriage and link-1 mass only ever appear summed) or not excited. It is held at
//!   its nominal value and the fitted columns absorb its share, as base parameters do.
//! - 95 % interval: 1.96 sigma from the residual variance times (Y^T Y)^-1 of the fitted columns.

use super::{JointMotionError, Manipulator, UnlockSet, Workspace, joint_motion_torques};
use crate::profile::{InertiaReference, Profile};
use nalgebra::{DMatrix, DVector};

/// The linear parameters, in regressor column order: (profile key, what the column holds).
/// First moments (m s) and pivot inertias are the linear forms of the `_com_m` and
/// `_inertia_kg_m2` keys; they are converted back when reported and written.
pub const PARAMETER_KEYS: [&str; 13] = [
    "inertia.carriage_mass_kg",
    "inertia.link1_mass_kg",
    "inertia.link1_com_m",
    "inertia.link1_inertia_kg_m2",
    "inertia.link2_mass_kg",
    "inertia.link2_com_m",
    "inertia.link2_inertia_kg_m2",
    "inertia.end_effector_mass_kg",
    "inertia.end_effector_inertia_kg_m2",
    "inertia.motor_rotor_inertia_kg_m2",
    "friction.prismatic_viscous_n_s_per_m",
    "friction.revolute_viscous_nm_s_per_rad",
    "friction.revolute_coulomb_nm",
];
const P: usize = PARAMETER_KEYS.len();

/// A run of measured joint states at a uniform period (one SYNC each).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointSeries {
    pub t_s: Vec<f64>,
    /// theta1..3 (rad), delta1..3 (m).
    pub position: Vec<[f64; 6]>,
    /// Motor torque after the gear (N.m; prismatic ones at the screw), joint order.
    pub torque_nm: Vec<[f64; 6]>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    /// Savitzky-Golay window: 2 h + 1 samples.
    pub half_window: usize,
    /// Polynomial order of the local fit (>= 2).
    pub order: usize,
    /// A column whose QR pivot is below this fraction of the first is not fitted.
    pub rank_tolerance: f64,
    /// Samples where no joint moves faster than this (rad/s or m/s) are left out (at rest
    /// the torques say nothing of the dynamics and Coulomb friction has no sign).
    pub min_speed: f64,
    /// The keys that may be fitted (of `PARAMETER_KEYS`); the others are held at nominal.
    pub fit: Vec<&'static str>,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            half_window: 10,
            order: 5,
            rank_tolerance: 0.05,
            min_speed: 1e-3,
            fit: DEFAULT_FIT.to_vec(),
        }
    }
}

/// One parameter as a profile key: nominal (the profile's), fitted, and the half width of its
/// 95 % interval (0 and `fitted == nominal` where it was not identifiable).
#[derive(Debug, Clone, PartialEq)]
pub struct FittedParameter {
    pub name: &'static str,
    pub nominal: f64,
    pub fitted: f64,
    pub ci95: f64,
    pub identified: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// Every parameter key; only the identified ones differ from nominal.
    pub parameters: Vec<FittedParameter>,
    pub rms_residual_before_nm: f64,
    pub rms_residual_after_nm: f64,
    /// Joint samples used (each gives one row per moving axis).
    pub samples: usize,
    pub rows: usize,
    /// Condition number of the fitted (unit-norm) columns of the regressor.
    pub condition_number: f64,
}

impl Identification {
    /// The identified parameters only.
    pub fn identified(&self) -> impl Iterator<Item = &FittedParameter> {
        self.parameters.iter().filter(|p| p.identified)
    }
    /// The fitted value of a key.
    pub fn fitted(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.fitted)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error(
        "too few moving samples to fit: {got} rows for {params} parameters (log a motion of every axis, e.g. the excitation task)"
    )]
    TooFewSamples { got: usize, params: usize },
    #[error("no parameter is identifiable from these motions")]
    NothingIdentifiable,
}

/// The linear parameter vector of a profile (column order of `PARAMETER_KEYS`).
pub fn linear_parameters(profile: &Profile) -> [f64; P] {
    let n = &profile.inertia;
    let f = &profile.friction;
    let pivot = |i: f64, m: f64, s: f64| match n.inertia_reference {
        InertiaReference::CentreOfMass => i + m * s * s,
        InertiaReference::Pivot => i,
    };
    [
        n.carriage_mass_kg,
        n.link1_mass_kg,
        n.link1_mass_kg * n.link1_com_m,
        pivot(n.link1_inertia_kg_m2, n.link1_mass_kg, n.link1_com_m),
        n.link2_mass_kg,
        n.link2_mass_kg * n.link2_com_m,
        pivot(n.link2_inertia_kg_m2, n.link2_mass_kg, n.link2_com_m),
        n.end_effector_mass_kg,
        n.end_effector_inertia_kg_m2,
        n.motor_rotor_inertia_kg_m2,
        f.prismatic_viscous_n_s_per_m,
        f.revolute_viscous_nm_s_per_rad,
        f.revolute_coulomb_nm,
    ]
}

/// The profile keys' values of a linear parameter vector (inverse of `linear_parameters`).
pub fn key_values(profile: &Profile, p: &[f64; P]) -> [f64; P] {
    let reference = profile.inertia.inertia_reference;
    let com = |m: f64, ms: f64, nominal: f64| if m != 0.0 { ms / m } else { nominal };
    let s1 = com(p[1], p[2], profile.inertia.link1_com_m);
    let s2 = com(p[4], p[5], profile.inertia.link2_com_m);
    let inertia = |ip: f64, m: f64, s: f64| match reference {
        InertiaReference::CentreOfMass => ip - m * s * s,
        InertiaReference::Pivot => ip,
    };
    [
        p[0],
        p[1],
        s1,
        inertia(p[3], p[1], s1),
        p[4],
        s2,
        inertia(p[6], p[4], s2),
        p[7],
        p[8],
        p[9],
        p[10],
        p[11],
        p[12],
    ]
}

/// The manipulator whose torques are `sum_k p_k Y_k`: geometry of `base`, parameters `p`.
fn with_parameters(base: &Manipulator, p: &[f64; P], gear: f64) -> Manipulator {
    let mut m = base.clone();
    m.m0 = p[0];
    m.m1 = p[1];
    // The model holds s and m s as m * s: a unit first moment with zero mass is not
    // expressible, so the callers take the difference of two manipulators (see `columns`).
    m.s1 = if p[1] != 0.0 { p[2] / p[1] } else { 0.0 };
    m.i1_pivot = p[3];
    m.m2 = p[4];
    m.s2 = if p[4] != 0.0 { p[5] / p[4] } else { 0.0 };
    m.i2_pivot = p[6];
    m.me = p[7];
    m.ie = p[8];
    m.rotor_revolute = p[9] * gear * gear;
    m.rotor_prismatic = p[9] * (std::f64::consts::TAU * gear / m.lead_m).powi(2);
    m.mu = p[10];
    m.revolute_viscous = p[11];
    m.revolute_coulomb = p[12];
    m
}

/// For each column k, the manipulator(s) whose torque difference is Y_k.
fn columns(base: &Manipulator, gear: f64) -> Vec<(Manipulator, Option<Manipulator>)> {
    (0..P)
        .map(|k| {
            let mut p = [0.0; P];
            p[k] = 1.0;
            match k {
                // m s: (m = 1, m s = 1) minus (m = 1).
                2 | 5 => {
                    p[k - 1] = 1.0;
                    let mut q = [0.0; P];
                    q[k - 1] = 1.0;
                    (
                        with_parameters(base, &p, gear),
                        Some(with_parameters(base, &q, gear)),
                    )
                }
                _ => (with_parameters(base, &p, gear), None),
            }
        })
        .collect()
}

/// Savitzky-Golay weights: rows 0, 1, 2 give value, first and second derivative (per sample
/// step) at the window's centre; the fourth is the residual operator I - V V^+ (what the
/// local polynomial does not explain), row-major n x n.
fn savitzky_golay(h: usize, order: usize) -> [Vec<f64>; 4] {
    let n = 2 * h + 1;
    let v = DMatrix::from_fn(n, order + 1, |r, c| (r as f64 - h as f64).powi(c as i32));
    let pinv = (v.transpose() * &v)
        .try_inverse()
        .expect("a Vandermonde matrix of distinct points is regular")
        * v.transpose();
    let row = |k: usize, scale: f64| (0..n).map(|j| pinv[(k, j)] * scale).collect();
    let resid = DMatrix::<f64>::identity(n, n) - &v * &pinv;
    let resid = (0..n * n).map(|k| resid[(k / n, k % n)]).collect();
    [row(0, 1.0), row(1, 1.0), row(2, 2.0), resid]
}

/// One encoder quadcount in joint units (rad or m), theta1..3 then delta1..3.
fn quadcount(profile: &Profile) -> [f64; 6] {
    let m = &profile.motor;
    let per_turn = m.gear_ratio * f64::from(m.encoder_qc_per_rev);
    let rev = std::f64::consts::TAU / per_turn;
    let pri = profile.transmission.screw_lead_m / per_turn;
    [rev, rev, rev, pri, pri, pri]
}

/// A window whose positions leave more than this many quadcounts (RMS) unexplained by the
/// local polynomial holds a step (the first feedback before homing, a stop), not a motion.
const STEP_QC: f64 = 10.0;

/// The order in which columns are taken as base parameters when several are linearly
/// dependent (the mass of link 2 is a point mass at B_i, which link 1's mass, first moment
/// and inertia express, plus one at C_i, which the platform's mass and inertia express, and
/// the carriage and link 1 masses only appear summed): the least known on a real rig first.
const PREFERENCE: [usize; P] = [10, 11, 12, 4, 5, 6, 9, 0, 2, 3, 1, 7, 8];

/// The keys fitted by default: friction, link 2, the rotors and the carriage. Link 1 (10 g)
/// and the platform (a plate, weighed) are held: each is exactly what a point mass of link 2
/// at B_i or C_i would add, so fitting them beside link 2 leaves its mass undetermined.
pub const DEFAULT_FIT: [&str; 8] = [
    "friction.prismatic_viscous_n_s_per_m",
    "friction.revolute_viscous_nm_s_per_rad",
    "friction.revolute_coulomb_nm",
    "inertia.link2_mass_kg",
    "inertia.link2_com_m",
    "inertia.link2_inertia_kg_m2",
    "inertia.motor_rotor_inertia_kg_m2",
    "inertia.carriage_mass_kg",
];

/// One regressor row block per usable sample: (rows of Y, measured torques).
struct Rows {
    y: Vec<[f64; P]>,
    tau: Vec<f64>,
    samples: usize,
}

fn build_rows(profile: &Profile, series: &[JointSeries], o: &IdentifyOptions) -> Rows {
    let [w0, w1, w2, wr] = savitzky_golay(o.half_window, o.order.max(2));
    let h = o.half_window;
    let qc = quadcount(profile);
    let nw = 2 * h + 1;
    let gear = profile.motor.gear_ratio;
    let mut rows = Rows {
        y: Vec::new(),
        tau: Vec::new(),
        samples: 0,
    };
    for s in series {
        let n = s.t_s.len().min(s.position.len()).min(s.torque_nm.len());
        if n < 2 * h + 1 {
            continue;
        }
        let dt = (s.t_s[n - 1] - s.t_s[0]) / (n - 1) as f64;
        if dt <= 0.0 || !dt.is_finite() {
            continue;
        }
        // A prismatic axis that never moves in this run was locked.
        let mut unlocked = UnlockSet::NONE;
        for i in 0..3 {
            let (lo, hi) = s.position[..n].iter().fold((f64::MAX, f64::MIN), |a, q| {
                (a.0.min(q[3 + i]), a.1.max(q[3 + i]))
            });
            if hi - lo > 1e-5 {
                unlocked = unlocked.with(i + 1, true);
            }
        }
        let base = Manipulator::new(profile, unlocked);
        let cols = columns(&base, gear);
        let active: Vec<usize> = (0..3)
            .chain((0..3).filter(|i| unlocked.contains(i + 1)).map(|i| 3 + i))
            .collect();
        let mut ws = Workspace::new();
        let mut guess = super::pose_of_joints(&base, s.position[h]).unwrap_or([0.0; 3]);
        for c in h..n - h {
            let win = c - h..=c + h;
            let mut q = [[0.0; 3]; 6];
            let mut tau = [0.0; 6];
            for j in 0..6 {
                for (k, idx) in win.clone().enumerate() {
                    let x = s.position[idx][j];
                    q[j][0] += w0[k] * x;
                    q[j][1] += w1[k] * x / dt;
                    q[j][2] += w2[k] * x / (dt * dt);
                    tau[j] += w0[k] * s.torque_nm[idx][j];
                }
            }
            let moving = (0..6).any(|j| q[j][1].abs() > o.min_speed);
            let step = (0..6).any(|j| {
                let mut sse = 0.0;
                for r in 0..nw {
                    let e: f64 = (0..nw)
                        .map(|k| wr[r * nw + k] * s.position[c - h + k][j])
                        .sum();
                    sse += e * e;
                }
                (sse / nw as f64).sqrt() > STEP_QC * qc[j]
            });
            if !moving || step {
                continue;
            }
            let mut block = vec![[0.0; P]; 6];
            let mut ok = true;
            for (k, (plus, minus)) in cols.iter().enumerate() {
                let t =
                    |m: &Manipulator, ws: &mut Workspace| joint_motion_torques(m, &q, guess, ws);
                let a = match t(plus, &mut ws) {
                    Ok(a) => a,
                    Err(JointMotionError::Assembly(_) | JointMotionError::Singular { .. }) => {
                        ok = false;
                        break;
                    }
                };
                let mut col = a.torque_nm;
                if let Some(minus) = minus {
                    match t(minus, &mut ws) {
                        Ok(b) => {
                            for (c, bj) in col.iter_mut().zip(b.torque_nm) {
                                *c -= bj;
                            }
                        }
                        Err(_) => {
                            ok = false;
                            break;
                        }
                    }
                }
                if k == 0 {
                    guess = a.pose;
                }
                for j in 0..6 {
                    block[j][k] = col[j];
                }
            }
            if !ok {
                continue;
            }
            rows.samples += 1;
            for &j in &active {
                rows.y.push(block[j]);
                rows.tau.push(tau[j]);
            }
        }
    }
    rows
}

/// How well a motion excites the fitted parameters: the condition number of the base columns
/// of the regressor (unit-norm columns, as fitted) and the peak nominal torque of the motion
/// (N.m), from joint positions as a log would hold them (`JointSeries`, torques unused).
/// The excitation design minimises the first under a bound on the second.
pub fn regressor_condition(
    profile: &Profile,
    series: &[JointSeries],
    o: &IdentifyOptions,
) -> Result<(f64, f64), IdentifyError> {
    let rows = build_rows(profile, series, o);
    let r = rows.y.len();
    if r < 2 * P {
        return Err(IdentifyError::TooFewSamples { got: r, params: P });
    }
    let nominal = linear_parameters(profile);
    let peak = rows
        .y
        .iter()
        .map(|row| {
            row.iter()
                .zip(&nominal)
                .map(|(a, b)| a * b)
                .sum::<f64>()
                .abs()
        })
        .fold(0.0, f64::max);
    let y = DMatrix::from_fn(r, P, |i, k| rows.y[i][k]);
    let norms: Vec<f64> = (0..P).map(|k| y.column(k).norm()).collect();
    let selected = base_columns(&y, &norms, o);
    if selected.is_empty() {
        return Err(IdentifyError::NothingIdentifiable);
    }
    let ys = DMatrix::from_fn(r, selected.len(), |i, j| {
        y[(i, selected[j])] / norms[selected[j]]
    });
    let sv = ys.singular_values();
    let (smax, smin) = (sv.max(), sv.min());
    Ok((
        if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        },
        peak,
    ))
}

/// The base columns: in the order of PREFERENCE, a column of `o.fit` whose part outside the
/// span of those taken before it is more than `rank_tolerance` of its norm (Gram-Schmidt).
fn base_columns(y: &DMatrix<f64>, norms: &[f64], o: &IdentifyOptions) -> Vec<usize> {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let mut selected: Vec<usize> = Vec::new();
    for &k in &PREFERENCE {
        if !o.fit.contains(&PARAMETER_KEYS[k]) || norms[k] == 0.0 || !norms[k].is_finite() {
            continue;
        }
        let mut v = y.column(k) / norms[k];
        for b in &basis {
            let d = b.dot(&v);
            v -= b * d;
        }
        let left = v.norm();
        if left > o.rank_tolerance {
            basis.push(v / left);
            selected.push(k);
        }
    }
    selected.sort_unstable();
    selected
}

/// Fit the profile's parameters to the measured runs.
pub fn identify(
    profile: &Profile,
    series: &[JointSeries],
    o: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    let rows = build_rows(profile, series, o);
    let r = rows.y.len();
    if r < 2 * P {
        return Err(IdentifyError::TooFewSamples { got: r, params: P });
    }
    let nominal = linear_parameters(profile);
    let y = DMatrix::from_fn(r, P, |i, k| rows.y[i][k]);
    let tau = DVector::from_vec(rows.tau.clone());
    let rms = |e: &DVector<f64>| (e.norm_squared() / e.len() as f64).sqrt();
    let p_nom = DVector::from_row_slice(&nominal);
    let before = rms(&(&tau - &y * &p_nom));

    // Column selection on the unit-norm columns (`base_columns`).
    let norms: Vec<f64> = (0..P).map(|k| y.column(k).norm()).collect();
    let mut selected = base_columns(&y, &norms, o);
    let scaled = DMatrix::from_fn(r, P, |i, k| {
        if norms[k] > 0.0 {
            y[(i, k)] / norms[k]
        } else {
            0.0
        }
    });
    // Fit; then hold at nominal, one at a time, the worst parameter that the data do not
    // support: a 95 % interval wider than the value itself (not told from 0), or a negative
    // mass, inertia or friction. What is left is significant and physical.
    let (fitted, ci, after, condition_number) = loop {
        if selected.is_empty() {
            return Err(IdentifyError::NothingIdentifiable);
        }
        let f = fit(&y, &scaled, &tau, &norms, &nominal, &selected)?;
        let keys = key_values(profile, &f.0);
        let worst = selected
            .iter()
            .map(|&k| {
                let bad = if f.0[k] < 0.0 || keys[k] < 0.0 {
                    f64::INFINITY
                } else {
                    f.1[k] / f.0[k].abs().max(1e-300)
                };
                (k, bad)
            })
            .filter(|&(_, bad)| bad > 1.0)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match worst {
            Some((k, _)) => selected.retain(|&c| c != k),
            None => break f,
        }
    };
    // Report as profile keys: first moments and pivot inertias converted back; their
    // intervals scaled by the same first-order factor (1/m for s = m s / m).
    let nom_keys = key_values(profile, &nominal);
    let fit_keys = key_values(profile, &fitted);
    let mut ci_keys = ci;
    for (k, m) in [(2, 1), (5, 4)] {
        if fitted[m] != 0.0 {
            ci_keys[k] = ci[k] / fitted[m].abs();
        }
    }
    // A key derived from several columns (s = m s / m, I = I_P - m s^2) moves with any of them.
    let identified = |k: usize| {
        let from: &[usize] = match k {
            2 => &[1, 2],
            3 => &[1, 2, 3],
            5 => &[4, 5],
            6 => &[4, 5, 6],
            _ => &[],
        };
        selected.contains(&k) || from.iter().any(|c| selected.contains(c))
    };
    let parameters = (0..P)
        .map(|k| FittedParameter {
            name: PARAMETER_KEYS[k],
            nominal: nom_keys[k],
            fitted: if identified(k) {
                fit_keys[k]
            } else {
                nom_keys[k]
            },
            ci95: ci_keys[k],
            identified: identified(k),
        })
        .collect();
    Ok(Identification {
        parameters,
        rms_residual_before_nm: before,
        rms_residual_after_nm: after,
        samples: rows.samples,
        rows: r,
        condition_number,
    })
}

/// Least squares on the `selected` columns (scaled to unit norm), the others held at
/// `nominal`: (fitted parameters, 95 % half intervals, RMS residual, condition number).
fn fit(
    y: &DMatrix<f64>,
    scaled: &DMatrix<f64>,
    tau: &DVector<f64>,
    norms: &[f64],
    nominal: &[f64; P],
    selected: &[usize],
) -> Result<([f64; P], [f64; P], f64, f64), IdentifyError> {
    let r = y.nrows();
    let ns = selected.len();
    // The held parameters' share moves to the right-hand side.
    let mut rhs = tau.clone();
    for (k, &v) in nominal.iter().enumerate() {
        if !selected.contains(&k) {
            rhs -= y.column(k) * v;
        }
    }
    let ys = DMatrix::from_fn(r, ns, |i, j| scaled[(i, selected[j])]);
    let svd = ys.clone().svd(true, true);
    let sv = &svd.singular_values;
    let (smax, smin) = (sv.max(), sv.min());
    let condition_number = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    let x = svd
        .solve(&rhs, 1e-12 * smax)
        .map_err(|_| IdentifyError::NothingIdentifiable)?;
    let mut fitted = *nominal;
    for (j, &k) in selected.iter().enumerate() {
        fitted[k] = x[j] / norms[k];
    }
    let resid = tau - y * DVector::from_row_slice(&fitted);
    let after = (resid.norm_squared() / r as f64).sqrt();
    let sigma2 = resid.norm_squared() / (r - ns).max(1) as f64;
    let cov = (ys.transpose() * &ys)
        .try_inverse()
        .unwrap_or_else(|| DMatrix::from_element(ns, ns, f64::INFINITY));
    let mut ci = [0.0; P];
    for (j, &k) in selected.iter().enumerate() {
        ci[k] = 1.96 * (sigma2 * cov[(j, j)]).sqrt() / norms[k];
    }
    Ok((fitted, ci, after, condition_number))
}

/// The profile with the fitted keys set (those not identified keep their values).
pub fn apply(profile: &Profile, id: &Identification) -> Profile {
    let mut p = profile.clone();
    for f in id.identified() {
        let (section, key) = f.name.split_once('.').unwrap_or(("", f.name));
        let n = &mut p.inertia;
        let fr = &mut p.friction;
        let slot = match (section, key) {
            ("inertia", "carriage_mass_kg") => &mut n.carriage_mass_kg,
            ("inertia", "link1_mass_kg") => &mut n.link1_mass_kg,
            ("inertia", "link1_com_m") => &mut n.link1_com_m,
            ("inertia", "link1_inertia_kg_m2") => &mut n.link1_inertia_kg_m2,
            ("inertia", "link2_mass_kg") => &mut n.link2_mass_kg,
            ("inertia", "link2_com_m") => &mut n.link2_com_m,
            ("inertia", "link2_inertia_kg_m2") => &mut n.link2_inertia_kg_m2,
            ("inertia", "end_effector_mass_kg") => &mut n.end_effector_mass_kg,
            ("inertia", "end_effector_inertia_kg_m2") => &mut n.end_effector_inertia_kg_m2,
            ("inertia", "motor_rotor_inertia_kg_m2") => &mut n.motor_rotor_inertia_kg_m2,
            ("friction", "prismatic_viscous_n_s_per_m") => &mut fr.prismatic_viscous_n_s_per_m,
            ("friction", "revolute_viscous_nm_s_per_rad") => &mut fr.revolute_viscous_nm_s_per_rad,
            ("friction", "revolute_coulomb_nm") => &mut fr.revolute_coulomb_nm,
            _ => continue,
        };
        *slot = f.fitted;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The regressor is the model: Y p of a profile's parameters is its own motor torques,
    /// with friction and rotor terms on, and `key_values` undoes `linear_parameters`.
    #[test]
    fn the_regressor_times_the_parameters_is_the_models_torque() {
        let mut p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
        p.friction.revolute_viscous_nm_s_per_rad = 0.02;
        p.friction.revolute_coulomb_nm = 0.01;
        p.inertia.motor_rotor_inertia_kg_m2 = 8e-5;
        let m = Manipulator::new(&p, UnlockSet::ALL);
        let pose =
            crate::model::pose_of_joints(&m, [0.0736, -3.0693, 1.978, 0.0, 0.0, 0.0]).unwrap();
        let q: [[f64; 3]; 6] = [
            [0.0736, 0.4, -2.0],
            [-3.0693, -0.3, 1.5],
            [1.978, 0.25, 0.7],
            [0.0, 0.01, 0.2],
            [0.0, -0.02, -0.1],
            [0.0, 0.03, 0.3],
        ];
        let mut ws = Workspace::new();
        let want = joint_motion_torques(&m, &q, pose, &mut ws)
            .unwrap()
            .torque_nm;
        let lin = linear_parameters(&p);
        let mut got = [0.0; 6];
        for (k, (plus, minus)) in columns(&m, p.motor.gear_ratio).iter().enumerate() {
            let mut col = joint_motion_torques(plus, &q, pose, &mut ws)
                .unwrap()
                .torque_nm;
            if let Some(minus) = minus {
                let b = joint_motion_torques(minus, &q, pose, &mut ws)
                    .unwrap()
                    .torque_nm;
                for (c, bj) in col.iter_mut().zip(b) {
                    *c -= bj;
                }
            }
            for j in 0..6 {
                got[j] += col[j] * lin[k];
            }
        }
        for j in 0..6 {
            assert!(
                (got[j] - want[j]).abs() < 1e-9,
                "joint {j}: {got:?} vs {want:?}"
            );
        }
        let keys = key_values(&p, &lin);
        assert!((keys[2] - p.inertia.link1_com_m).abs() < 1e-12);
        assert!((keys[6] - p.inertia.link2_inertia_kg_m2).abs() < 1e-12);
    }
}
