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
    #[arg(required = true)]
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

pub fn identify_cmd(a: IdentifyArgs) -> anyhow::Result<i32> {
    let profile = load_profile(&a.profile.profile)?;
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
