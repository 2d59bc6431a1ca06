//! End-effector task files: a path, a time law and a duration.

use super::{ConfigError, Invalid, finite, in_range, invalid, non_negative, positive};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    pub name: String,
    pub duration_s: f64,
    #[serde(default)]
    pub time_law: TimeLawSpec,
    /// Trapezoidal law only: fraction of the time spent accelerating (and as much decelerating).
    #[serde(default)]
    pub accel_fraction: Option<f64>,
    pub path: PathSpec,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeLawSpec {
    #[default]
    Quintic,
    Cubic,
    Trapezoidal,
}

/// Alpha held fixed (`alpha_rad = 0.1`) or moving linearly (`alpha_rad = [0.0, 0.1]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AlphaSpec {
    Fixed(f64),
    Linear([f64; 2]),
}

impl AlphaSpec {
    pub fn ends(&self) -> [f64; 2] {
        match *self {
            AlphaSpec::Fixed(a) => [a, a],
            AlphaSpec::Linear(a) => a,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PathSpec {
    /// Pose to pose; the time law runs the fraction of the line.
    Line {
        from: [f64; 2],
        to: [f64; 2],
        alpha_rad: AlphaSpec,
    },
    /// The time law runs the angle from `start_rad` over `sweep_rad`.
    Arc {
        centre: [f64; 2],
        radius_m: f64,
        start_rad: f64,
        sweep_rad: f64,
        alpha_rad: AlphaSpec,
    },
    /// An excitation path for identification: a finite Fourier series in the path parameter
    /// p in [0, 1] run by the time law, pose(p) = centre + sum_k sine[k] sin(2 pi k p) +
    /// cosine[k] (1 - cos(2 pi k p)) ([x, y, alpha] each, harmonic k = 1, 2, ...): it starts
    /// and ends at `centre`, at rest by the rest-to-rest time law.
    Fourier {
        centre: [f64; 3],
        sine: Vec<[f64; 3]>,
        #[serde(default)]
        cosine: Vec<[f64; 3]>,
    },
    /// Rest-to-rest segments through `poses` ([x, y, alpha]), resting `rest_s` at each inner pose.
    Waypoints {
        poses: Vec<[f64; 3]>,
        #[serde(default)]
        rest_s: f64,
    },
}

impl TaskFile {
    pub fn load(path: &Path) -> Result<TaskFile, ConfigError> {
        let src = super::read_file(path)?;
        TaskFile::parse(&src, path)
    }

    pub fn parse(src: &str, file: &Path) -> Result<TaskFile, ConfigError> {
        super::parse_validated(src, file, TaskFile::validate)
    }

    /// Where a profile's tasks live: `tasks/` beside it.
    pub fn tasks_dir_of(profile_path: &Path) -> PathBuf {
        profile_path
            .parent()
            .map_or_else(|| PathBuf::from("tasks"), |p| p.join("tasks"))
    }

    /// `name` as a task of `tasks_dir` (`paper-line` -> tasks_dir/paper-line.toml), or a path.
    pub fn resolve_path(name_or_path: &str, tasks_dir: &Path) -> PathBuf {
        let p = Path::new(name_or_path);
        if p.exists() || name_or_path.contains('/') || name_or_path.ends_with(".toml") {
            p.to_path_buf()
        } else {
            tasks_dir.join(format!("{name_or_path}.toml"))
        }
    }

    fn validate(&self) -> Result<(), Invalid> {
        if self.name.trim().is_empty() {
            return Err(invalid("name", "expected a non-empty task name"));
        }
        positive("duration_s", self.duration_s)?;
        // A millisecond is below any drive's cycle; a day is beyond any run on this rig.
        if !(1e-3..=86_400.0).contains(&self.duration_s) {
            return Err(invalid(
                "duration_s",
                format!(
                    "expected a duration in [0.001, 86400] s, got {}",
                    super::readable(self.duration_s)
                ),
            ));
        }
        match (self.time_law, self.accel_fraction) {
            (TimeLawSpec::Trapezoidal, Some(f)) => in_range("accel_fraction", f, 1e-3, 0.5)?,
            (TimeLawSpec::Trapezoidal, None) => {}
            (_, Some(_)) => {
                return Err(invalid(
                    "accel_fraction",
                    "only the trapezoidal time law takes accel_fraction",
                ));
            }
            _ => {}
        }
        let alpha = |a: &AlphaSpec| -> Result<(), Invalid> {
            let [a0, a1] = a.ends();
            finite("path.alpha_rad", a0)?;
            finite("path.alpha_rad", a1)
        };
        match &self.path {
            PathSpec::Line {
                from,
                to,
                alpha_rad,
            } => {
                for i in 0..2 {
                    finite(&format!("path.from[{i}]"), from[i])?;
                    finite(&format!("path.to[{i}]"), to[i])?;
                }
                alpha(alpha_rad)?;
            }
            PathSpec::Arc {
                centre,
                radius_m,
                start_rad,
                sweep_rad,
                alpha_rad,
            } => {
                finite("path.centre[0]", centre[0])?;
                finite("path.centre[1]", centre[1])?;
                positive("path.radius_m", *radius_m)?;
                finite("path.start_rad", *start_rad)?;
                finite("path.sweep_rad", *sweep_rad)?;
                alpha(alpha_rad)?;
            }
            PathSpec::Fourier {
                centre,
                sine,
                cosine,
            } => {
                for (j, v) in centre.iter().enumerate() {
                    finite(&format!("path.centre[{j}]"), *v)?;
                }
                if sine.is_empty() || sine.len() > 8 || cosine.len() > 8 {
                    return Err(invalid(
                        "path.sine",
                        format!(
                            "expected 1 to 8 harmonics (and at most 8 cosine ones), got {} and {}",
                            sine.len(),
                            cosine.len()
                        ),
                    ));
                }
                for (name, rows) in [("path.sine", sine), ("path.cosine", cosine)] {
                    for (k, r) in rows.iter().enumerate() {
                        for (j, v) in r.iter().enumerate() {
                            finite(&format!("{name}[{k}][{j}]"), *v)?;
                        }
                    }
                }
            }
            PathSpec::Waypoints { poses, rest_s } => {
                if poses.len() < 2 {
                    return Err(invalid(
                        "path.poses",
                        format!("expected at least 2 poses, got {}", poses.len()),
                    ));
                }
                for (k, p) in poses.iter().enumerate() {
                    for (j, v) in p.iter().enumerate() {
                        finite(&format!("path.poses[{k}]"), *v).map_err(|mut e| {
                            e.message = format!("component {j}: {}", e.message);
                            e
                        })?;
                    }
                }
                non_negative("path.rest_s", *rest_s)?;
                let rests = (poses.len() - 2) as f64 * rest_s;
                if rests >= self.duration_s {
                    return Err(invalid(
                        "path.rest_s",
                        format!(
                            "rests take {rests} s, expected less than duration_s ({})",
                            self.duration_s
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
