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
    #[command(flatten)]
    pub live: LiveArgs,
}

/// The live view in Foxglove (off by default).
#[derive(Args, Debug, Default)]
pub struct LiveArgs {
    /// Serve the log's topics live to the Foxglove app (WebSocket) at ADDR, e.g.
    /// 127.0.0.1:8765; loopback only unless --foxglove-public.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Allow --foxglove on a non-loopback address (anyone who reaches it sees the rig).
    #[arg(long, requires = "foxglove")]
    pub foxglove_public: bool,
}

impl LiveArgs {
    /// The live server, started on the current runtime (None without --foxglove).
    async fn start(&self) -> anyhow::Result<Option<pkmctl::record::LiveServer>> {
        let Some(addr) = self.foxglove else {
            return Ok(None);
        };
        match pkmctl::record::LiveServer::start(addr, self.foxglove_public).await {
            Ok(s) => {
                errln!("foxglove live view: ws://{}", s.addr());
                Ok(Some(s))
            }
            Err(e @ pkmctl::record::LiveError::NotLoopback(_)) => {
                Err(super::BadInput(e.to_string()).into())
            }
            Err(e) => Err(e.into()),
        }
    }
}

/// What stopped a script before its end.
const STDOUT_CLOSED: &str = "stdout closed (its reader went away)";

/// `pkmctl run` ([`super::EXIT_CODES`]): 0 when the script ran to its end; 2 for a script that
/// does not parse; 3 when a line failed (refused, an expectation not met, a motion that did
/// not finish); 4 when the rig ended faulted or e-stopped (a fault, an e-stop, a signal:
/// SIGINT, SIGTERM, SIGHUP, named in the log, or stdout closing while it moved); 1 when stdout
/// closed with nothing moving. With `--json` the last line is the result: `{"result": {...}}`.
pub fn run(a: RunArgs) -> anyhow::Result<i32> {
    let src = std::fs::read_to_string(&a.file)
        .map_err(|e| super::BadInput(format!("{}: cannot read script: {e}", a.file.display())))?;
    let lines = parse_script(&src, &a.file)?;
    let profile = super::load_profile(&a.profile.profile)?;
    // A bad --bus is refused here, before a session or a log exists.
    let bus_uri = pkmctl::wiring::bus_uri(a.bus.as_deref(), &profile)?;
    let rt = pkmctl::wiring::console_runtime()?;
    rt.block_on(async move {
        // Signals first: from here on SIGINT, SIGTERM and SIGHUP stop the rig, not the process.
        let signals = pkmctl::tui::terminal_signals()?;
        super::out::watch_stdout();
        let live = a.live.start().await?;
        let (handle, join) = spawn_session(SessionOptions {
            profile,
            profile_path: a.profile.profile.clone(),
            bus_uri,
            log_dir: Some(a.log_dir.clone()),
            script_path: Some(a.file.clone()),
            live,
        });
        let out: Output = Box::new(super::out::Stdout);
        let inner: Box<dyn Reporter> = if a.json {
            Box::new(JsonReporter::new(out))
        } else {
            Box::new(TextReporter::new(std::io::stderr().is_terminal(), out))
        };
        let mut rep = Counting::new(inner);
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
            r = run_script(&lines, &a.file, &handle, &mut rep) => match r {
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
        let snap = handle.snapshot();
        if let Some(p) = &snap.log_path {
            errln!("log: {}", p.display());
        }
        let code = run_exit_code(&result, snap.console.state);
        if let Err(e) = &result {
            errln!("pkmctl: {e}");
            let n = snap.log_lines.len();
            errln!("last session events:");
            for l in &snap.log_lines[n.saturating_sub(8)..] {
                errln!("  {l}");
            }
        }
        if a.json && !super::out::is_closed() {
            let v = serde_json::json!({ "result": {
                "ok": result.is_ok(),
                "state": snap.console.state.name(),
                "lines_passed": rep.passed,
                "lines_failed": rep.failed,
                "error": result.as_ref().err().map(|e| e.to_string()),
                "log": snap.log_path.as_ref().map(|p| p.display().to_string()),
                "exit_code": code,
            }});
            outln!("{v}")?;
        }
        Ok(code)
    })
}

/// The exit code of a finished run, by what the rig was left in: faulted or e-stopped (4) above
/// a failed line (3); a closed stdout with nothing moving is the run's own failure (1).
fn run_exit_code(result: &Result<(), ScriptError>, end: pkmctl::console::State) -> i32 {
    use pkmctl::console::State;
    match result {
        Ok(()) => super::exit::OK,
        Err(_) if matches!(end, State::Faulted | State::EStopped) => super::exit::STOPPED,
        Err(e) if e.message == STDOUT_CLOSED => super::exit::FAILED,
        Err(_) => super::exit::REFUSED,
    }
}

/// Counts the lines that passed and failed for the result line.
struct Counting {
    inner: Box<dyn Reporter>,
    passed: usize,
    failed: usize,
}

impl Counting {
    fn new(inner: Box<dyn Reporter>) -> Counting {
        Counting {
            inner,
            passed: 0,
            failed: 0,
        }
    }
}

impl Reporter for Counting {
    fn step(
        &mut self,
        line: &pkmctl::script::ScriptLine,
        ok: bool,
        detail: &str,
        snap: &pkmctl::console::session::Snapshot,
    ) {
        if ok {
            self.passed += 1;
        } else {
            self.failed += 1;
        }
        self.inner.step(line, ok, detail, snap);
    }
    fn text(&mut self, text: &str) {
        self.inner.text(text);
    }
    fn progress(&mut self, snap: &pkmctl::console::session::Snapshot) {
        self.inner.progress(snap);
    }
    fn event(&mut self, line: &pkmctl::script::ScriptLine, text: &str) {
        self.inner.event(line, text);
    }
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
    #[command(flatten)]
    pub live: LiveArgs,
}

/// Why the console cannot open here: it draws on a terminal and reads keys from one.
pub const NEEDS_A_TERMINAL: &str = "the TUI needs a terminal (stdin and stdout must both be one); \
     without one, run a script of console commands headless: `pkmctl run SCRIPT` \
     (examples in profiles/scripts/)";

pub fn tui(a: TuiArgs) -> anyhow::Result<i32> {
    if !(std::io::stdin().is_terminal() && std::io::stdout().is_terminal()) {
        return Err(super::BadInput(NEEDS_A_TERMINAL.into()).into());
    }
    let profile_path = a.profile.map_or_else(super::default_profile, |p| p.profile);
    let profile = super::load_profile(&profile_path)?;
    let bus_uri = pkmctl::wiring::bus_uri(a.bus.as_deref(), &profile)?;
    let rt = pkmctl::wiring::console_runtime()?;
    rt.block_on(async move {
        let live = a.live.start().await?;
        let (handle, join) = spawn_session(SessionOptions {
            profile,
            profile_path: profile_path.clone(),
            bus_uri,
            log_dir: Some(a.log_dir.clone()),
            script_path: None,
            live,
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
