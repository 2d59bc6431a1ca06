//! `pkmctl run FILE`: the headless script mode. `pkmctl log FILE`: a log's summary.

use super::ProfileArg;
use clap::Args;
use pkmctl::console::session::SessionOptions;
use pkmctl::script::{
    JsonReporter, Output, Reporter, ScriptError, TextReporter, parse_script, run_script,
};
use pkmctl::wiring::spawn_session;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// The script.
    pub file: PathBuf,
    #[command(flatten)]
    pub profile: ProfileArg,
    /// Bus URI: sim (default), socketcan:IFACE, slcan:/dev/tty..., slcan+tcp:HOST:PORT.
    #[arg(long)]
    pub bus: Option<String>,
    /// Where logs are written.
    #[arg(long, default_value = "logs")]
    pub log_dir: PathBuf,
    /// JSON lines instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What stopped a script before its end.
const STDOUT_CLOSED: &str = "stdout closed (its reader went away)";

/// `pkmctl run`: 0 when the script ran to its end; 1 when it failed, or was stopped by a
/// signal (SIGINT, SIGTERM, SIGHUP: e-stopped, named in the log) or by its stdout closing
/// (e-stopped if anything moved); 2 for a script that does not parse.
pub fn run(a: RunArgs) -> anyhow::Result<i32> {
    let src = std::fs::read_to_string(&a.file)
        .map_err(|e| anyhow::anyhow!("{}: cannot read script: {e}", a.file.display()))?;
    let lines = match parse_script(&src, &a.file) {
        Ok(l) => l,
        Err(e) => {
            errln!("pkmctl: {e}");
            return Ok(2);
        }
    };
    let profile = super::load_profile(&a.profile.profile)?;
    // A bad --bus is refused here, before a session or a log exists.
    let bus_uri = pkmctl::wiring::bus_uri(a.bus.as_deref(), &profile)?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        // Signals first: from here on SIGINT, SIGTERM and SIGHUP stop the rig, not the process.
        let signals = pkmctl::tui::terminal_signals()?;
        super::out::watch_stdout();
        let (handle, join) = spawn_session(SessionOptions {
            profile,
            profile_path: a.profile.profile.clone(),
            bus_uri,
            log_dir: Some(a.log_dir.clone()),
        });
        let out: Output = Box::new(super::out::Stdout);
        let mut rep: Box<dyn Reporter> = if a.json {
            Box::new(JsonReporter::new(out))
        } else {
            Box::new(TextReporter::new(std::io::stderr().is_terminal(), out))
        };
        let stopped = |message: String| ScriptError {
            file: a.file.clone(),
            line: 0,
            column: 0,
            message,
        };
        let result = tokio::select! {
            biased;
            why = signals => {
                // e-stop with the signal as reason, then leave as after any failure.
                let reason = format!("operator terminal lost: {why}");
                handle.estop_because(&reason);
                let _ = handle
                    .wait_until(std::time::Duration::from_secs(5), |s| {
                        s.console.state == pkmctl::console::State::EStopped
                    })
                    .await;
                Err(stopped(reason))
            }
            () = super::out::closed() => Err(stopped(stop_for_closed_stdout(&handle).await)),
            r = run_script(&lines, &a.file, &handle, rep.as_mut()) => match r {
                // The last lines went nowhere: the run did not report its end.
                Ok(()) if super::out::is_closed() => {
                    Err(stopped(stop_for_closed_stdout(&handle).await))
                }
                r => r,
            },
        };
        // Leave safely whatever happened: quit stops motion and closes the log.
        let _ = handle.submit(pkmctl::console::Command::Quit).await;
        let _ = join.await;
        if let Some(p) = &handle.snapshot().log_path {
            errln!("log: {}", p.display());
        }
        match result {
            Ok(()) => Ok(0),
            Err(e) => {
                errln!("pkmctl: {e}");
                let snap = handle.snapshot();
                let n = snap.log_lines.len();
                errln!("last session events:");
                for l in &snap.log_lines[n.saturating_sub(8)..] {
                    errln!("  {l}");
                }
                Ok(1)
            }
        }
    })
}

/// stdout has closed under a run: nobody reads what the rig does any more. e-stop if anything
/// moves, and say why in the log either way; the caller quits.
async fn stop_for_closed_stdout(handle: &pkmctl::console::session::SessionHandle) -> String {
    handle.note(STDOUT_CLOSED);
    if handle.snapshot().console.state.is_motion() {
        handle.estop_because(STDOUT_CLOSED);
        let _ = handle
            .wait_until(std::time::Duration::from_secs(5), |s| {
                s.console.state == pkmctl::console::State::EStopped
            })
            .await;
    }
    STDOUT_CLOSED.to_string()
}

#[derive(Args, Debug)]
pub struct LogArgs {
    /// An MCAP log written by pkmctl (complete, cut short or damaged).
    pub file: PathBuf,
    /// The report as JSON; with --topic, the topic's messages as JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Export one topic's messages as rows (with --csv or --json) instead of the report.
    #[arg(long, value_name = "TOPIC")]
    pub topic: Option<String>,
    /// With --topic: CSV (a log_time_ns column, then the message's fields flattened).
    #[arg(long, requires = "topic", conflicts_with = "json")]
    pub csv: bool,
}

/// `pkmctl log`: 0 for a readable log (complete or cut short by a killed writer); 1 when
/// damaged data had to be skipped (after printing everything else) or it cannot be read.
pub fn log(a: LogArgs) -> anyhow::Result<i32> {
    use pkmctl::record::export::{ExportFormat, export_topic};
    let note = if let Some(topic) = &a.topic {
        let format = if a.csv {
            ExportFormat::Csv
        } else {
            ExportFormat::JsonLines
        };
        let mut out = std::io::BufWriter::with_capacity(64 << 10, super::out::Stdout);
        let exported = match export_topic(&a.file, topic, format, &mut out) {
            Err(_) if super::out::is_closed() => return Err(super::out::StdoutClosed.into()),
            r => r?,
        };
        pkmctl::record::report::damage_note(&exported.summary)
    } else {
        let o = pkmctl::record::log_command(&a.file, a.json)?;
        out!("{}", o.text)?;
        o.damage_note
    };
    match note {
        Some(n) => {
            errln!("pkmctl: {n}");
            Ok(1)
        }
        None => Ok(0),
    }
}

#[derive(Args, Debug, Default)]
pub struct TuiArgs {
    #[command(flatten)]
    pub profile: Option<ProfileArg>,
    /// Bus URI: sim (default), socketcan:IFACE, slcan:/dev/tty..., slcan+tcp:HOST:PORT.
    #[arg(long)]
    pub bus: Option<String>,
    /// Where logs are written.
    #[arg(long, default_value = "logs")]
    pub log_dir: PathBuf,
}

pub fn tui(a: TuiArgs) -> anyhow::Result<i32> {
    let profile_path = a.profile.map_or_else(super::default_profile, |p| p.profile);
    let profile = super::load_profile(&profile_path)?;
    let bus_uri = pkmctl::wiring::bus_uri(a.bus.as_deref(), &profile)?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let (handle, join) = spawn_session(SessionOptions {
            profile,
            profile_path: profile_path.clone(),
            bus_uri,
            log_dir: Some(a.log_dir.clone()),
        });
        let mut opts = pkmctl::tui::TuiOptions::for_profile(&profile_path);
        opts.log_dir = a.log_dir.clone();
        let r = pkmctl::tui::run(handle.clone(), opts).await;
        // Whatever ended the TUI, the session stops motion and closes its log before we exit.
        handle.send(pkmctl::console::Command::Quit);
        let _ = join.await;
        if let Some(p) = &handle.snapshot().log_path {
            errln!("log: {}", p.display());
        }
        r.map(|_| 0)
    })
}
