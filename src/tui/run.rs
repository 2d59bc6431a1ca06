//! The terminal: raw mode and the alternate screen, the input thread, the loop that feeds keys
//! to `App::on_key` and snapshots to `draw`, and the ways out — quit, a lost terminal, SIGHUP,
//! SIGTERM or SIGINT, a panic — each of which stops motion before the terminal is given back.

use super::app::App;
use super::render::draw;
use crate::console::Command;
use crate::console::session::{SessionHandle, Snapshot};
use crossterm::event::{
    self, DisableMouseCapture, EnableMouseCapture, Event, KeyEvent, KeyboardEnhancementFlags,
    MouseEvent, PopKeyboardEnhancementFlags, PushKeyboardEnhancementFlags,
};
use crossterm::execute;
use crossterm::terminal::{
    EnterAlternateScreen, LeaveAlternateScreen, disable_raw_mode, enable_raw_mode,
};
use ratatui::Terminal;
use ratatui::backend::{Backend, CrosstermBackend};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

#[derive(Debug, Clone)]
pub struct TuiOptions {
    /// The tasks folder listed once at start (`profiles/tasks`).
    pub tasks_dir: PathBuf,
    /// Where `pkmctl-tui.log` (tracing) goes (`logs/`).
    pub log_dir: PathBuf,
}

impl TuiOptions {
    /// The tasks beside a profile, logs in `logs/`.
    pub fn for_profile(profile_path: &Path) -> TuiOptions {
        TuiOptions {
            tasks_dir: crate::profile::TaskFile::tasks_dir_of(profile_path),
            log_dir: PathBuf::from("logs"),
        }
    }
}

/// What reaches the loop from outside.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    Key(KeyEvent),
    /// A click or the wheel, where the terminal reports the mouse.
    Mouse(MouseEvent),
    Resize,
    /// The terminal is gone (read error, EOF, SIGHUP, SIGTERM): stop and leave.
    Lost(String),
}

/// How the loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exit {
    /// The session finished (quit).
    Quit,
    /// The terminal was lost; the session was e-stopped if moving and told to quit.
    Lost(String),
}

/// Run the console in this terminal until the operator quits or the terminal goes away.
/// Call on a tokio runtime (the session runs on it).
pub async fn run(handle: SessionHandle, opts: TuiOptions) -> anyhow::Result<()> {
    init_tracing(&opts.log_dir);
    let mut app = App::from_env(&opts.tasks_dir);
    let (tx, rx) = mpsc::unbounded_channel();
    // Signals before the terminal changes: a failure here leaves the terminal as it was.
    spawn_signal_forwarder(tx.clone())?;
    let enhanced = setup_terminal()?;
    let prev_hook = install_panic_hook(handle.clone(), enhanced);
    let stop = Arc::new(AtomicBool::new(false));
    spawn_input_thread(tx, stop.clone());
    let result = match Terminal::new(CrosstermBackend::new(std::io::stdout())) {
        Ok(mut terminal) => guard(&handle, drive(&mut terminal, &mut app, &handle, rx)).await,
        Err(e) => Err(e.into()),
    };
    stop.store(true, Ordering::SeqCst);
    if result.is_err() {
        // Whatever went wrong with the screen, the rig must not keep moving unwatched.
        leave(&handle, "the terminal failed").await;
    }
    restore_terminal(enhanced);
    // Give the panic hook back (ours would restore a terminal that is no longer ours).
    let _ = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| prev_hook(info)));
    match &result {
        Ok(Exit::Lost(why)) => tracing::warn!("terminal lost: {why}"),
        Ok(Exit::Quit) => tracing::info!("quit"),
        Err(e) => tracing::error!("tui: {e:#}"),
    }
    result.map(|_| ())
}

/// The loop, over any backend (tests drive it with a TestBackend and a channel of inputs).
pub async fn drive<B>(
    terminal: &mut Terminal<B>,
    app: &mut App,
    handle: &SessionHandle,
    mut inputs: mpsc::UnboundedReceiver<Input>,
) -> anyhow::Result<Exit>
where
    B: Backend,
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let mut rx = handle.watch();
    let mut snap: Arc<Snapshot> = rx.borrow_and_update().clone();
    app.follow_selection(&snap);
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_tick = Instant::now();
    let mut last_draw: Option<Instant> = None;
    let mut dirty = true;
    let mut urgent = true;
    loop {
        // Keys redraw at once; snapshots (up to the rig's rate) at most every 33 ms.
        if dirty && (urgent || last_draw.is_none_or(|t| t.elapsed() >= Duration::from_millis(33))) {
            terminal.draw(|f| draw(f, app, &snap))?;
            last_draw = Some(Instant::now());
            dirty = false;
            urgent = false;
        }
        tokio::select! {
            biased;
            input = inputs.recv() => match input {
                Some(Input::Key(k)) => {
                    for cmd in app.on_key(k, &snap) {
                        tracing::debug!(?cmd, "key command");
                        handle.send(cmd);
                    }
                    dirty = true;
                    urgent = true;
                }
                Some(Input::Mouse(m)) => {
                    for cmd in app.on_mouse(m, &snap) {
                        handle.send(cmd);
                    }
                    dirty = true;
                    urgent = true;
                }
                Some(Input::Resize) => {
                    dirty = true;
                    urgent = true;
                }
                Some(Input::Lost(why)) => {
                    leave(handle, &format!("operator terminal lost: {why}")).await;
                    return Ok(Exit::Lost(why));
                }
                None => {
                    leave(handle, "operator terminal lost: input closed").await;
                    return Ok(Exit::Lost("input closed".into()));
                }
            },
            changed = rx.changed() => match changed {
                Ok(()) => {
                    snap = rx.borrow_and_update().clone();
                    dirty = true;
                }
                // The session has finished: nothing left to show.
                Err(_) => return Ok(Exit::Quit),
            },
            _ = tick.tick() => {
                let dt = last_tick.elapsed().as_secs_f64();
                last_tick = Instant::now();
                for cmd in app.tick(dt, &snap) {
                    handle.send(cmd);
                }
            }
        }
    }
}

/// Run the TUI loop `fut`; if it panics, e-stop (naming the panic), quit and wait for the
/// session to close its log before the panic goes on.
pub async fn guard<T>(handle: &SessionHandle, fut: impl Future<Output = T>) -> T {
    match CatchUnwind(Box::pin(fut)).await {
        Ok(v) => v,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            leave(handle, &format!("panic in the TUI: {msg}")).await;
            std::panic::resume_unwind(payload)
        }
    }
}

/// A future that turns a panic of the one inside into an `Err`.
struct CatchUnwind<F: Future>(std::pin::Pin<Box<F>>);

impl<F: Future> Future for CatchUnwind<F> {
    type Output = std::thread::Result<F::Output>;
    fn poll(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Self::Output> {
        let inner = self.0.as_mut();
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| inner.poll(cx))) {
            Ok(std::task::Poll::Pending) => std::task::Poll::Pending,
            Ok(std::task::Poll::Ready(v)) => std::task::Poll::Ready(Ok(v)),
            Err(p) => std::task::Poll::Ready(Err(p)),
        }
    }
}

/// e-stop (with `why`) if anything moves, quit, and wait (bounded) for the session to finish.
pub async fn leave(handle: &SessionHandle, why: &str) {
    let mut rx = handle.watch();
    if handle.snapshot().console.state.is_motion() {
        handle.estop_because(why);
    }
    handle.send(Command::Quit);
    let _ = tokio::time::timeout(Duration::from_secs(5), async {
        while rx.changed().await.is_ok() {}
    })
    .await;
}

fn spawn_input_thread(tx: mpsc::UnboundedSender<Input>, stop: Arc<AtomicBool>) {
    // crossterm's reads block; a thread polls so that it can stop when the loop ends.
    std::thread::spawn(move || {
        while !stop.load(Ordering::SeqCst) && !tx.is_closed() {
            match event::poll(Duration::from_millis(100)) {
                Ok(false) => {}
                Ok(true) => match event::read() {
                    Ok(Event::Key(k)) => {
                        let _ = tx.send(Input::Key(k));
                    }
                    Ok(Event::Mouse(m)) => {
                        let _ = tx.send(Input::Mouse(m));
                    }
                    Ok(Event::Resize(..)) => {
                        let _ = tx.send(Input::Resize);
                    }
                    Ok(_) => {}
                    Err(e) => {
                        let _ = tx.send(Input::Lost(format!("terminal read failed: {e}")));
                        return;
                    }
                },
                Err(e) => {
                    let _ = tx.send(Input::Lost(format!("terminal poll failed: {e}")));
                    return;
                }
            }
        }
    });
}

/// What the operator's console reports when it gets these signals.
pub const SIGHUP: &str = "SIGHUP (the terminal hung up)";
pub const SIGTERM: &str = "SIGTERM (asked to terminate)";
pub const SIGINT: &str = "SIGINT (interrupted: Ctrl-C)";

/// Listens for SIGHUP, SIGTERM and SIGINT from now on (none of them kills the process any
/// more); the future ends with the first, named as [`SIGHUP`], [`SIGTERM`] or [`SIGINT`]. The
/// TUI and the script mode both stop on it: e-stop, log closed, exit.
pub fn terminal_signals() -> std::io::Result<impl Future<Output = &'static str> + Send> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut hup = signal(SignalKind::hangup())?;
    let mut term = signal(SignalKind::terminate())?;
    let mut int = signal(SignalKind::interrupt())?;
    Ok(async move {
        tokio::select! {
            _ = hup.recv() => SIGHUP,
            _ = term.recv() => SIGTERM,
            _ = int.recv() => SIGINT,
        }
    })
}

fn spawn_signal_forwarder(tx: mpsc::UnboundedSender<Input>) -> anyhow::Result<()> {
    let signals = terminal_signals()?;
    tokio::spawn(async move {
        let _ = tx.send(Input::Lost(signals.await.into()));
    });
    Ok(())
}

/// Raw mode, alternate screen, mouse reports (tabs and scrolling by mouse; a terminal that has
/// none ignores the request), and key-release reports where the terminal has them (the jog
/// dead-man then stops on release, not on a timeout). Returns whether those were enabled.
fn setup_terminal() -> anyhow::Result<bool> {
    enable_raw_mode()?;
    let mut out = std::io::stdout();
    if let Err(e) = execute!(out, EnterAlternateScreen, EnableMouseCapture) {
        let _ = execute!(out, DisableMouseCapture, LeaveAlternateScreen);
        let _ = disable_raw_mode();
        return Err(e.into());
    }
    let enhanced = crossterm::terminal::supports_keyboard_enhancement().unwrap_or(false)
        && execute!(
            out,
            PushKeyboardEnhancementFlags(KeyboardEnhancementFlags::REPORT_EVENT_TYPES)
        )
        .is_ok();
    Ok(enhanced)
}

fn restore_terminal(enhanced: bool) {
    let mut out = std::io::stdout();
    if enhanced {
        let _ = execute!(out, PopKeyboardEnhancementFlags);
    }
    let _ = disable_raw_mode();
    let _ = execute!(
        out,
        DisableMouseCapture,
        LeaveAlternateScreen,
        crossterm::cursor::Show
    );
}

type Hook = Box<dyn Fn(&std::panic::PanicHookInfo<'_>) + Sync + Send + 'static>;

/// On a panic: e-stop if moving, give the terminal back, then the usual message.
fn install_panic_hook(handle: SessionHandle, enhanced: bool) -> Arc<Hook> {
    let prev: Arc<Hook> = Arc::new(std::panic::take_hook());
    let chained = prev.clone();
    std::panic::set_hook(Box::new(move |info| {
        if handle.snapshot().console.state.is_motion() {
            handle.estop_because("panic in the TUI");
        }
        restore_terminal(enhanced);
        chained(info);
    }));
    prev
}

/// tracing to logs/pkmctl-tui.log: the terminal belongs to ratatui, so nothing goes to stderr.
/// The level from RUST_LOG (one level: error, warn, info, debug, trace, off), info without it:
/// a level, not tracing's directive filter, which would pull a regex engine into the binary.
fn init_tracing(dir: &Path) {
    use tracing_subscriber::filter::LevelFilter;
    if std::fs::create_dir_all(dir).is_err() {
        return;
    }
    let Ok(file) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("pkmctl-tui.log"))
    else {
        return;
    };
    let filter = std::env::var("RUST_LOG")
        .ok()
        .and_then(|v| v.trim().parse::<LevelFilter>().ok())
        .unwrap_or(LevelFilter::INFO);
    // try_init: a subscriber set earlier (tests, the binary) stays.
    let _ = tracing_subscriber::fmt()
        .with_writer(std::sync::Mutex::new(file))
        .with_ansi(false)
        .with_max_level(filter)
        .try_init();
}
