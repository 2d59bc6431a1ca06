//! Typed, validated configuration: rig profiles and end-effector tasks (TOML).
//!
//! Loading rejects unknown keys and checks ranges after parsing. Every error names the
//! file, line, column and field, and says what was expected.

pub mod edit;
mod locate;
mod rig;
mod task;

pub use locate::{Location, line_col};
pub use rig::{
    Axis, AxisKind, Bus, CostWeights, DriveFamily, Friction, Geometry, HoldMode, Inertia,
    InertiaReference, Limits, Motor, PlantOverrides, Profile, SimSettings, Transmission,
};
pub use task::{AlphaSpec, PathSpec, TaskFile, TimeLawSpec};

use std::fmt;
use std::path::{Path, PathBuf};

/// A profile or task file that could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConfigError {
    pub file: PathBuf,
    /// 1-based line and column of the offending key or value (0 when the file could not be read).
    pub line: usize,
    pub column: usize,
    /// Dotted path of the field, e.g. `geometry.link1_m` or `axis[2].node_id`.
    pub field: String,
    /// What was wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else if self.field.is_empty() {
            write!(
                f,
                "{}:{}:{}: {}",
                self.file.display(),
                self.line,
                self.column,
                self.message
            )
        } else {
            write!(
                f,
                "{}:{}:{}: field `{}`: {}",
                self.file.display(),
                self.line,
                self.column,
                self.field,
                self.message
            )
        }
    }
}

/// A range or consistency violation found after parsing, before it is located in the file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Invalid {
    pub field: String,
    pub message: String,
}

pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid {
        field: field.into(),
        message: message.into(),
    }
}

/// Parse TOML text into `T`, then validate; errors located in `src`.
pub(crate) fn parse_validated<T, V>(src: &str, file: &Path, validate: V) -> Result<T, ConfigError>
where
    T: serde::de::DeserializeOwned,
    V: FnOnce(&T) -> Result<(), Invalid>,
{
    let value: T = toml::from_str(src).map_err(|e| locate::from_toml_error(src, file, &e))?;
    validate(&value).map_err(|inv| locate::at_field(src, file, &inv.field, inv.message))?;
    Ok(value)
}

pub(crate) fn read_file(file: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(file).map_err(|e| ConfigError {
        file: file.to_path_buf(),
        line: 0,
        column: 0,
        field: String::new(),
        message: format!("cannot read file: {e}"),
    })
}

/// A number as typed, unless it is too long to read in full (then in scientific form).
pub fn readable(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-6..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Checks shared by profile and task validation.
pub(crate) fn finite(field: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("expected a finite number, got {}", readable(v)),
        ))
    }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), Invalid> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("expected a positive number, got {}", readable(v)),
        ))
    }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<(), Invalid> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("expected a number >= 0, got {}", readable(v)),
        ))
    }
}

pub(crate) fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    finite(field, v)?;
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("expected a value in [{lo}, {hi}], got {}", readable(v)),
        ))
    }
}

/// The prototype's shipped profile: `profiles/usp-3prrr.toml` of the working directory, else
/// of the source tree pkmctl was built from.
pub fn default_profile_path() -> std::path::PathBuf {
    let local = std::path::PathBuf::from("profiles/usp-3prrr.toml");
    if local.exists() {
        local
    } else {
        std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/profiles/usp-3prrr.toml"
        ))
    }
}
