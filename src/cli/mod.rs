//! Command-line front end: parses arguments (clap) and calls the library.

#[macro_use]
mod out;
mod bench;
mod compute;
mod identify;
mod run;
mod sim;

use clap::{Args, Parser, Subcommand};
use pkmctl::profile::{Profile, TaskFile};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "pkmctl",
    version = pkmctl::record::VERSION,
    about = "Operator console for kinematically redundant planar parallel manipulators (3PRRR)",
    after_help = EXIT_CODES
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
    /// Fit the model's dynamic parameters to the measured joint states of session logs.
    Identify(identify::IdentifyArgs),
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
    /// Print a shell completion script: `pkmctl completions bash > /etc/bash_completion.d/pkmctl`.
    Completions(CompletionsArgs),
}

#[derive(Args, Debug)]
pub struct CompletionsArgs {
    /// The shell.
    pub shell: CompletionShell,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum CompletionShell {
    Bash,
    Zsh,
    Fish,
}

fn completions(a: CompletionsArgs) -> anyhow::Result<i32> {
    use clap::CommandFactory;
    use clap_complete::{Shell, generate};
    let shell = match a.shell {
        CompletionShell::Bash => Shell::Bash,
        CompletionShell::Zsh => Shell::Zsh,
        CompletionShell::Fish => Shell::Fish,
    };
    let mut script = Vec::new();
    generate(shell, &mut Cli::command(), "pkmctl", &mut script);
    out!("{}", String::from_utf8_lossy(&script))?;
    Ok(exit::OK)
}

/// The exit codes of every command: one table, printed by `--help` and kept in the README
/// (tests/cli_conventions.rs compares them).
pub const EXIT_CODES: &str = "\
Exit codes (every command):
  0  ok
  1  failed: an I/O or internal error; stdout closed under `run` with nothing moving
  2  bad input or usage: arguments, a profile, task, script or log that does not parse or
     validate, a pose out of reach, no feasible plan
  3  refused or failed: a command the console refused, an expectation not met, a motion
     that did not finish
  4  faulted or e-stopped: a drive fault, an e-stop, a signal or a closed stdout stopped
     the rig
With --json, an error is one JSON object on stdout: {\"error\": TEXT, \"exit_code\": N}.";

/// The codes of [`EXIT_CODES`].
pub mod exit {
    pub const OK: i32 = 0;
    pub const FAILED: i32 = 1;
    pub const BAD_INPUT: i32 = 2;
    pub const REFUSED: i32 = 3;
    pub const STOPPED: i32 = 4;
}

/// An error in what the operator gave (a flag's value, a file): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// `bail!` for bad input.
macro_rules! bad_input {
    ($($arg:tt)*) => {
        return Err($crate::cli::BadInput(format!($($arg)*)).into())
    };
}
pub(crate) use bad_input;

/// Bad input (exit 2) when any cause in the chain is one of the input errors.
fn is_bad_input(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<pkmctl::profile::ConfigError>()
            || c.is::<pkmctl::model::UnlockSetError>()
            || c.is::<pkmctl::resolve::SchemeParseError>()
            || c.is::<pkmctl::resolve::ObjectiveParseError>()
            || c.is::<pkmctl::wiring::BusUriError>()
            || c.is::<pkmctl::record::ReadError>()
            || c.is::<pkmctl::script::ScriptError>()
    })
}

/// `--json` anywhere before a `--`: errors are JSON too.
fn json_requested() -> bool {
    std::env::args_os()
        .skip(1)
        .take_while(|a| a != "--")
        .any(|a| a == "--json")
}

/// The error as `--json` prints it.
pub fn json_error(text: &str, code: i32) -> String {
    serde_json::json!({ "error": text, "exit_code": code }).to_string()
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

/// Exit codes: [`EXIT_CODES`]. A closed stdout (`| head`) ends a command quietly with 0; `run`
/// then stops its script (e-stopping what moves).
pub fn main() -> i32 {
    let json = json_requested();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if json && e.use_stderr() => {
            // A usage error: clap's text without its colours, as JSON.
            let text = e.render().to_string();
            let first = text
                .lines()
                .next()
                .unwrap_or("")
                .trim_start_matches("error: ");
            let _ = outln!("{}", json_error(first, exit::BAD_INPUT));
            return exit::BAD_INPUT;
        }
        // --help and --version (0) and usage errors (2), as clap prints them.
        Err(e) => e.exit(),
    };
    let result = match cli.command {
        Some(Command::Evaluate(a)) => compute::evaluate(a),
        Some(Command::Plan(a)) => compute::plan(a),
        Some(Command::Study(a)) => compute::study(a),
        Some(Command::Pareto(a)) => compute::pareto(a),
        Some(Command::Identify(a)) => identify::identify_cmd(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Run(a)) => run::run(a),
        Some(Command::Log(a)) => run::log(a),
        Some(Command::Tui(a)) => run::tui(a),
        Some(Command::Sim(a)) => sim::sim(a),
        Some(Command::Completions(a)) => completions(a),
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
            let code = if is_bad_input(&e) {
                exit::BAD_INPUT
            } else {
                exit::FAILED
            };
            if json {
                let _ = outln!("{}", json_error(&error_text(&e), code));
            } else {
                errln!("pkmctl: {}", error_text(&e));
            }
            code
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
