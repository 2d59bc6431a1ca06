//! `pkmctl run FILE`: the headless script mode. `pkmctl log FILE`: a log's summary.

use super::ProfileArg;
use clap::Args;
use pkmctl::console::session::SessionOptions;
use pkmctl::script::{JsonReporter, Reporter, TextReporter, parse_script, run_script};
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

pub fn run(a: RunArgs) -> anyhow::Result<i32> {
    let src = std::fs::read_to_string(&a.file)
        .map_err(|e| anyhow::anyhow!("{}: cannot read script: {e}", a.file.display()))?;
    let lines = match parse_script(&src, &a.file) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("pkmctl: {e}");
            return Ok(2);
        }
    };
    let profile = super::load_profile(&a.profile.profile)?;
    let bus_uri = a.bus.clone().unwrap_or_else(|| profile.bus.uri.clone());
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let (handle, join) = spawn_session(SessionOptions {
            profile,
            profile_path: a.profile.profile.clone(),
            bus_uri,
            log_dir: Some(a.log_dir.clone()),
        });
        let mut text = TextReporter {
            tty: std::io::stderr().is_terminal(),
        };
        let mut json = JsonReporter;
        let rep: &mut dyn Reporter = if a.json { &mut json } else { &mut text };
        // SIGHUP (the SSH session dropped) or SIGTERM: e-stop with the signal as reason, then
        // leave as after any failure (quit stops motion and closes the log).
        let signals = pkmctl::tui::terminal_signals()?;
        let result = tokio::select! {
            r = run_script(&lines, &a.file, &handle, rep) => r,
            why = signals => {
                let reason = format!("operator terminal lost: {why}");
                handle.estop_because(&reason);
                let _ = handle
                    .wait_until(std::time::Duration::from_secs(5), |s| {
                        s.console.state == pkmctl::console::State::EStopped
                    })
                    .await;
                Err(pkmctl::script::ScriptError {
                    file: a.file.clone(),
                    line: 0,
                    column: 0,
                    message: reason,
                })
            }
        };
        // Leave safely whatever happened: quit stops motion and closes the log.
        let _ = handle.submit(pkmctl::console::Command::Quit).await;
        let _ = join.await;
        if let Some(p) = &handle.snapshot().log_path {
            eprintln!("log: {}", p.display());
        }
        match result {
            Ok(()) => Ok(0),
            Err(e) => {
                eprintln!("pkmctl: {e}");
                let snap = handle.snapshot();
                let n = snap.log_lines.len();
                eprintln!("last session events:");
                for l in &snap.log_lines[n.saturating_sub(8)..] {
                    eprintln!("  {l}");
                }
                Ok(1)
            }
        }
    })
}

#[derive(Args, Debug)]
pub struct LogArgs {
    /// An MCAP log written by pkmctl (complete or cut short).
    pub file: PathBuf,
    #[arg(long)]
    pub json: bool,
}

pub fn log(a: LogArgs) -> anyhow::Result<i32> {
    print!("{}", pkmctl::record::log_command(&a.file, a.json)?);
    Ok(0)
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
    let bus_uri = a.bus.clone().unwrap_or_else(|| profile.bus.uri.clone());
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
            eprintln!("log: {}", p.display());
        }
        r.map(|_| 0)
    })
}
