//! `pkmctl identify LOG... [--profile P] [--json] [--write-profile OUT]`: the dynamic
//! parameters fitted to the measured joint states of session logs (`model::identify`).

use super::{BadInput, ProfileArg, exit, load_profile};
use anyhow::Context;
use clap::Args;
use pkmctl::model::identify::{IdentifyOptions, JointSeries, identify};
use pkmctl::profile::{AxisKind, Profile};
use pkmctl::record::{LogMessage, Topic, read_log};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// MCAP session logs (their /joint_state: measured positions and motor currents).
    #[arg(required_unless_present = "design_excitation")]
    pub logs: Vec<PathBuf>,
    #[command(flatten)]
    pub profile: ProfileArg,
    /// One JSON object: parameters (name, nominal, fitted, ci95), the RMS torque residual
    /// before and after, samples.
    #[arg(long)]
    pub json: bool,
    /// Write the profile with the fitted values here (comments and layout kept).
    #[arg(long, value_name = "OUT")]
    pub write_profile: Option<PathBuf>,
    /// Savitzky-Golay half window (samples) of the filtered derivatives.
    #[arg(long, default_value_t = IdentifyOptions::default().half_window)]
    pub half_window: usize,
    /// The keys that may be fitted, comma-separated, or `all`; by default friction, link 2,
    /// the rotors and the carriage (link 1 and the platform held: see model::identify).
    #[arg(long, value_delimiter = ',')]
    pub fit: Vec<String>,
    /// Instead of fitting: improve the Fourier task --task (default the shipped excitation)
    /// for the regressor's condition number on the 3RRR, and write it here.
    #[arg(long, value_name = "OUT")]
    pub design_excitation: Option<PathBuf>,
    /// The Fourier task the design starts from.
    #[arg(long, default_value = "profiles/tasks/excitation.toml")]
    pub task: PathBuf,
    /// Random-search steps of the design.
    #[arg(long, default_value_t = 60)]
    pub iterations: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `--fit`'s keys as the model names them.
fn fit_keys(asked: &[String]) -> anyhow::Result<Vec<&'static str>> {
    use pkmctl::model::identify::{DEFAULT_FIT, PARAMETER_KEYS};
    if asked.is_empty() {
        return Ok(DEFAULT_FIT.to_vec());
    }
    if asked.len() == 1 && asked[0] == "all" {
        return Ok(PARAMETER_KEYS.to_vec());
    }
    asked
        .iter()
        .map(|k| {
            PARAMETER_KEYS
                .iter()
                .find(|p| **p == k.trim())
                .copied()
                .ok_or_else(|| {
                    BadInput(format!(
                        "--fit: `{k}` is not a parameter; expected `all` or some of {}",
                        PARAMETER_KEYS.join(", ")
                    ))
                    .into()
                })
        })
        .collect()
}

/// The runs of a log's /joint_state at one SYNC period: a new run where the rig clock steps
/// back (a new connect) or jumps by more than 1.5 periods (a gap).
fn series_of(path: &Path, profile: &Profile) -> anyhow::Result<Vec<JointSeries>> {
    let log = read_log(path).with_context(|| format!("reading log {}", path.display()))?;
    let period_s = f64::from(profile.bus.sync_period_ms) / 1000.0;
    // Kt x gear, signed by each axis' direction: the motor current as joint torque.
    let mut nm_per_a = [0.0; 6];
    for (j, n) in nm_per_a.iter_mut().enumerate() {
        let (kind, chain) = if j < 3 {
            (AxisKind::Revolute, j as u8 + 1)
        } else {
            (AxisKind::Prismatic, j as u8 - 2)
        };
        let dir = profile
            .axis(kind, chain)
            .map_or(1.0, |a| f64::from(a.direction.signum()));
        *n = dir * profile.motor.torque_constant_nm_per_a * profile.motor.gear_ratio;
    }
    let mut runs: Vec<JointSeries> = Vec::new();
    let mut cur = JointSeries::default();
    let mut last_t: Option<f64> = None;
    for (m, msg) in log.on(Topic::JointState) {
        let LogMessage::JointState(js) = msg else {
            continue;
        };
        if js.position.len() < 6 || js.current.len() < 6 {
            continue;
        }
        // Older logs carry no rig clock: their log time stands in.
        let t = if js.t_s > 0.0 {
            js.t_s
        } else {
            m.log_time_ns as f64 * 1e-9
        };
        if let Some(lt) = last_t {
            let dt = t - lt;
            if dt <= 0.5 * period_s || dt > 1.5 * period_s {
                if dt > 0.0 && dt <= 0.5 * period_s {
                    continue; // a repeated sample
                }
                runs.push(std::mem::take(&mut cur));
            }
        }
        last_t = Some(t);
        cur.t_s.push(t);
        cur.position.push(std::array::from_fn(|j| js.position[j]));
        cur.torque_nm
            .push(std::array::from_fn(|j| js.current[j] * nm_per_a[j]));
    }
    runs.push(cur);
    runs.retain(|r| r.t_s.len() > 2);
    Ok(runs)
}

/// The joints of `task` on the 3RRR (carriages at the locked delta) every SYNC, as a log
/// would hold them; None where a pose is out of reach.
fn task_series(profile: &Profile, tf: &pkmctl::profile::TaskFile) -> Option<JointSeries> {
    use pkmctl::model::{DeltaRates, Manipulator, Task, UnlockSet, Workspace, inverse_kinematics};
    let m = Manipulator::new(profile, UnlockSet::NONE);
    let task = Task::from_file(tf);
    let dt = f64::from(profile.bus.sync_period_ms) / 1000.0;
    let n = (task.duration_s / dt).round() as usize + 1;
    let d = DeltaRates {
        delta_m: m.locked_delta_m(),
        ..DeltaRates::default()
    };
    let mut ws = Workspace::new();
    let mut s = JointSeries::default();
    let mut last = [0.0; 3];
    for k in 0..n {
        let t = k as f64 * dt;
        inverse_kinematics(&m, &task.at(t), &d, &mut ws).ok()?;
        let mut q = [0.0; 6];
        for i in 0..3 {
            // Continuous angles: no jump at +-pi.
            let mut th = ws.chains[i].theta_rad();
            if k > 0 {
                th += std::f64::consts::TAU * ((last[i] - th) / std::f64::consts::TAU).round();
            }
            last[i] = th;
            q[i] = th;
        }
        q[3..].copy_from_slice(&d.delta_m);
        s.t_s.push(t);
        s.position.push(q);
        s.torque_nm.push([0.0; 6]);
    }
    Some(s)
}

/// Random search on the Fourier coefficients for the smallest condition number of the
/// regressor, the nominal peak torque kept below 80 % of limits.torque_limit_nm and every
/// pose in reach.
fn design_excitation(a: &IdentifyArgs, profile: &Profile, out: &Path) -> anyhow::Result<i32> {
    use pkmctl::model::identify::regressor_condition;
    use pkmctl::profile::{PathSpec, TaskFile};
    let mut tf = TaskFile::load(&a.task)?;
    if !matches!(tf.path, PathSpec::Fourier { .. }) {
        return Err(BadInput(format!(
            "{}: expected a task of kind fourier",
            a.task.display()
        ))
        .into());
    }
    let options = IdentifyOptions {
        fit: fit_keys(&a.fit)?,
        ..IdentifyOptions::default()
    };
    let bound = 0.8 * profile.limits.torque_limit_nm;
    let score = |tf: &TaskFile| -> Option<f64> {
        let s = task_series(profile, tf)?;
        let (cond, peak) = regressor_condition(profile, &[s], &options).ok()?;
        (peak <= bound && cond.is_finite()).then_some(cond)
    };
    let Some(mut best) = score(&tf) else {
        return Err(BadInput(format!(
            "{}: the starting task is out of reach or above the torque bound {bound} N.m",
            a.task.display()
        ))
        .into());
    };
    let start = best;
    // xorshift64*: a fixed seed gives the same design.
    let mut state = a.seed.max(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut unit = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..a.iterations {
        let mut trial = tf.clone();
        if let PathSpec::Fourier { sine, cosine, .. } = &mut trial.path {
            for row in sine.iter_mut().chain(cosine.iter_mut()) {
                // 5 mm in x, y and 0.03 rad in alpha per step.
                row[0] += 0.005 * unit();
                row[1] += 0.005 * unit();
                row[2] += 0.03 * unit();
            }
        }
        if let Some(c) = score(&trial)
            && c < best
        {
            best = c;
            tf = trial;
        }
    }
    let PathSpec::Fourier {
        centre,
        sine,
        cosine,
    } = &tf.path
    else {
        unreachable!("checked above")
    };
    let rows = |r: &[[f64; 3]]| {
        r.iter()
            .map(|v| format!("[{:.4}, {:.4}, {:.4}]", v[0], v[1], v[2]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let text = format!(
        "# Excitation for `pkmctl identify`: a Fourier series in the path parameter, run rest-to-rest\n\
         # by the {law} law. Designed by `pkmctl identify --design-excitation` (seed {seed}, {it}\n\
         # steps) for the condition number of the regressor's base columns on the 3RRR: {start:.2} -> {best:.2}.\n\
         name = \"{name}\"\nduration_s = {dur}\ntime_law = \"{law}\"\n[path]\nkind = \"fourier\"\n\
         centre = [{:.4}, {:.4}, {:.4}]\nsine = [{}]\ncosine = [{}]\n",
        centre[0],
        centre[1],
        centre[2],
        rows(sine),
        rows(cosine),
        law = format!("{:?}", tf.time_law).to_lowercase(),
        seed = a.seed,
        it = a.iterations,
        name = tf.name,
        dur = tf.duration_s,
    );
    TaskFile::parse(&text, out)?;
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    outln!(
        "condition number {start:.2} -> {best:.2} in {} steps; wrote {}",
        a.iterations,
        out.display()
    )?;
    Ok(exit::OK)
}

pub fn identify_cmd(a: IdentifyArgs) -> anyhow::Result<i32> {
    let profile = load_profile(&a.profile.profile)?;
    if let Some(out) = &a.design_excitation {
        return design_excitation(&a, &profile, out);
    }
    let mut series = Vec::new();
    for log in &a.logs {
        series.extend(series_of(log, &profile)?);
    }
    let options = IdentifyOptions {
        half_window: a.half_window.max(2),
        fit: fit_keys(&a.fit)?,
        ..IdentifyOptions::default()
    };
    let id = identify(&profile, &series, &options).map_err(|e| BadInput(e.to_string()))?;
    if let Some(out) = &a.write_profile {
        let src = std::fs::read_to_string(&a.profile.profile)
            .with_context(|| format!("reading {}", a.profile.profile.display()))?;
        let values: Vec<(&str, f64)> = id.identified().map(|p| (p.name, p.fitted)).collect();
        let text = pkmctl::profile::edit::set_values(&src, &values)
            .map_err(|e| BadInput(format!("{}: {e}", a.profile.profile.display())))?;
        // What is written must load again (a fitted value out of its range is named).
        Profile::parse(&text, out)?;
        std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        // Structs, so the keys come in this order.
        #[derive(serde::Serialize)]
        struct Param {
            name: &'static str,
            nominal: f64,
            fitted: f64,
            ci95: f64,
        }
        #[derive(serde::Serialize)]
        struct Out {
            parameters: Vec<Param>,
            rms_residual_before_nm: f64,
            rms_residual_after_nm: f64,
            samples: usize,
        }
        let o = Out {
            parameters: id
                .identified()
                .map(|p| Param {
                    name: p.name,
                    nominal: p.nominal,
                    fitted: p.fitted,
                    ci95: p.ci95,
                })
                .collect(),
            rms_residual_before_nm: id.rms_residual_before_nm,
            rms_residual_after_nm: id.rms_residual_after_nm,
            samples: id.samples,
        };
        outln!("{}", serde_json::to_string(&o)?)?;
        return Ok(exit::OK);
    }
    outln!(
        "identified from {} samples ({} torque rows, {} runs); regressor condition number {:.1}",
        id.samples,
        id.rows,
        series.len(),
        id.condition_number
    )?;
    outln!(
        "{:<40} {:>14} {:>14} {:>12} {:>8}",
        "parameter",
        "nominal",
        "fitted",
        "ci95 +/-",
        "change"
    )?;
    for p in &id.parameters {
        if p.identified {
            let change = if p.nominal != 0.0 {
                format!("{:+.1} %", 100.0 * (p.fitted / p.nominal - 1.0))
            } else {
                "-".into()
            };
            outln!(
                "{:<40} {:>14.6e} {:>14.6e} {:>12.2e} {:>8}",
                p.name,
                p.nominal,
                p.fitted,
                p.ci95,
                change
            )?;
        } else {
            let why = if options.fit.contains(&p.name) {
                "not identifiable from these motions: held"
            } else {
                "held (not in --fit)"
            };
            outln!("{:<40} {:>14.6e} {:>14} ({why})", p.name, p.nominal, "-")?;
        }
    }
    outln!(
        "RMS torque residual: {:.5} N.m before, {:.5} N.m after",
        id.rms_residual_before_nm,
        id.rms_residual_after_nm
    )?;
    if let Some(out) = &a.write_profile {
        outln!("wrote {}", out.display())?;
    }
    Ok(exit::OK)
}
