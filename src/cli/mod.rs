//! Command-line front end: parses arguments (clap) and calls the library.

#[macro_use]
mod out;
mod bench;
mod compute;
mod run;
mod sim;

use clap::{Args, Parser, Subcommand};
use pkmctl::profile::{Profile, TaskFile};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "pkmctl",
    version = pkmctl::record::VERSION,
    about = "Operator console for kinematically redundant planar parallel manipulators (3PRRR)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate one trajectory: max torque, max kappa, cost.
    Evaluate(compute::EvaluateArgs),
    /// Optimise the redundant axes for a task and print the plan.
    Plan(compute::PlanArgs),
    /// The paper's Table 5 study: every machine and scheme, beside the paper's numbers.
    Study(compute::StudyArgs),
    /// Sweep w1/w2: the front of max torque against max kappa.
    Pareto(compute::ParetoArgs),
    /// Benchmarks: model, study, bus, tui, faults.
    Bench(bench::BenchArgs),
    /// Run a headless script of console commands on the rig (simulated by default).
    Run(run::RunArgs),
    /// Summarise an MCAP log: topics, counts, faults, predicted against measured torques.
    Log(run::LogArgs),
    /// The terminal console (the default with no command).
    Tui(run::TuiArgs),
    /// Serve the simulated rig on an slcan TCP hub for any CANopen master: --serve URI.
    Sim(sim::SimArgs),
}

/// Options every command that loads a profile shares.
#[derive(Args, Debug, Clone)]
pub struct ProfileArg {
    /// Rig profile (TOML).
    #[arg(long, default_value_os_t = default_profile())]
    pub profile: PathBuf,
}

/// `profiles/usp-3prrr.toml` of the working directory, else of the source tree.
pub fn default_profile() -> PathBuf {
    pkmctl::profile::default_profile_path()
}

/// The tasks folder beside a profile.
pub fn tasks_dir(profile: &Path) -> PathBuf {
    pkmctl::profile::TaskFile::tasks_dir_of(profile)
}

pub fn load_profile(path: &Path) -> anyhow::Result<Profile> {
    Ok(Profile::load(path)?)
}

pub fn load_task(name: &str, profile: &Path) -> anyhow::Result<pkmctl::model::Task> {
    let path = TaskFile::resolve_path(name, &tasks_dir(profile));
    let file = TaskFile::load(&path)?;
    Ok(pkmctl::model::Task::from_file(&file))
}

/// Exit codes: 0 ok, 1 failure, 2 bad input or an unreachable pose. A closed stdout (`| head`)
/// ends a command quietly with 0; `run` then stops its script (e-stopping what moves) with 1.
pub fn main() -> i32 {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Evaluate(a)) => compute::evaluate(a),
        Some(Command::Plan(a)) => compute::plan(a),
        Some(Command::Study(a)) => compute::study(a),
        Some(Command::Pareto(a)) => compute::pareto(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Run(a)) => run::run(a),
        Some(Command::Log(a)) => run::log(a),
        Some(Command::Tui(a)) => run::tui(a),
        Some(Command::Sim(a)) => sim::sim(a),
        None => run::tui(run::TuiArgs {
            log_dir: PathBuf::from("logs"),
            ..Default::default()
        }),
    };
    match result {
        Ok(code) => code,
        // The reader of our output has what it wanted (`| head`): stop quietly, as `ls` does.
        Err(e) if e.downcast_ref::<out::StdoutClosed>().is_some() => 0,
        Err(e) => {
            errln!("pkmctl: {}", error_text(&e));
            if e.downcast_ref::<pkmctl::profile::ConfigError>().is_some() {
                2
            } else {
                1
            }
        }
    }
}

/// An error and its causes, `: `-separated, each said once: an error whose message already
/// ends with its cause's (`cannot read F: Is a directory`) does not repeat it.
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.ends_with(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::error_text;
    use anyhow::Context;

    #[test]
    fn a_cause_already_in_its_error_message_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::IsADirectory, "Is a directory");
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read /etc: {source}")]
        struct Read {
            source: std::io::Error,
        }
        let e = anyhow::Error::new(Read { source: io }).context("reading log /etc");
        assert_eq!(
            error_text(&e),
            "reading log /etc: cannot read /etc: Is a directory"
        );
        let plain: anyhow::Result<()> = Err(anyhow::anyhow!("root cause")).context("outer");
        assert_eq!(error_text(&plain.unwrap_err()), "outer: root cause");
    }
}
