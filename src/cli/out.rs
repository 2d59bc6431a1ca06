//! stdout and stderr for every command. `println!` panics when its reader has gone
//! (`pkmctl bench model | head`: EPIPE); here a closed stdout ends a command quietly, as `ls |
//! head` ends: [`StdoutClosed`] goes up to `main`, which exits 0 without a word. `pkmctl run`
//! watches for it too (a rig may be moving): see [`closed`].

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::Notify;

static CLOSED: AtomicBool = AtomicBool::new(false);
static CLOSED_NOTIFY: Notify = Notify::const_new();

/// stdout's reader went away. Not a failure of the command: `main` exits quietly with 0.
#[derive(Debug, thiserror::Error)]
#[error("stdout closed by its reader")]
pub struct StdoutClosed;

fn mark_closed() {
    if !CLOSED.swap(true, Ordering::SeqCst) {
        CLOSED_NOTIFY.notify_one();
    }
}

/// Whether stdout has been found closed.
pub fn is_closed() -> bool {
    CLOSED.load(Ordering::SeqCst)
}

/// Ends once stdout is found closed: by a write that met a broken pipe, or (see
/// [`watch_stdout`]) by the pipe itself reporting that its reader is gone.
pub async fn closed() {
    while !is_closed() {
        CLOSED_NOTIFY.notified().await;
    }
    // Leave the wake-up for any other waiter.
    CLOSED_NOTIFY.notify_one();
}

/// stdout as a writer: a broken pipe marks stdout closed, and every later write fails at once
/// with the same error. Writes are line-buffered (std's stdout); `flush` sends the rest.
pub struct Stdout;

fn noted(r: std::io::Result<()>) -> std::io::Result<()> {
    r.inspect_err(|e| {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            mark_closed();
        }
    })
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if is_closed() {
            return Err(std::io::ErrorKind::BrokenPipe.into());
        }
        noted(std::io::stdout().lock().write_all(buf)).map(|()| buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if is_closed() {
            return Err(std::io::ErrorKind::BrokenPipe.into());
        }
        noted(std::io::stdout().lock().flush())
    }
}

/// Write to stdout and flush; a closed stdout is [`StdoutClosed`], any other failure says so.
/// The text is formatted first: one write, not one per fragment of a long JSON trace.
pub fn write(args: std::fmt::Arguments<'_>) -> anyhow::Result<()> {
    let text = std::fmt::format(args);
    match Stdout
        .write_all(text.as_bytes())
        .and_then(|()| Stdout.flush())
    {
        Ok(()) => Ok(()),
        Err(_) if is_closed() => Err(StdoutClosed.into()),
        Err(e) => Err(anyhow::anyhow!("cannot write to stdout: {e}")),
    }
}

/// Write to stderr, never panicking: with stderr gone there is nobody left to tell.
pub fn write_err(args: std::fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(args);
}

/// Watch stdout, when it is a pipe or a socket, for its reader going away while nothing is
/// written (a script waiting on a move): a thread waits in poll(2) for POLLERR/POLLHUP, which
/// a pipe reports once its last reader has closed, and marks stdout closed.
pub fn watch_stdout() {
    // SAFETY: fstat on fd 1 with a zeroed stat buffer of the right type.
    let kind = unsafe {
        let mut st: libc::stat = std::mem::zeroed();
        if libc::fstat(libc::STDOUT_FILENO, &mut st) != 0 {
            return;
        }
        st.st_mode & libc::S_IFMT
    };
    if kind != libc::S_IFIFO && kind != libc::S_IFSOCK {
        return;
    }
    std::thread::Builder::new()
        .name("stdout-watch".into())
        .spawn(|| {
            loop {
                let mut fd = libc::pollfd {
                    fd: libc::STDOUT_FILENO,
                    events: 0,
                    revents: 0,
                };
                // SAFETY: one valid pollfd; events 0 waits for POLLERR/POLLHUP/POLLNVAL only.
                let n = unsafe { libc::poll(&mut fd, 1, -1) };
                if n > 0 && fd.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0 {
                    mark_closed();
                    return;
                }
                if n < 0
                    && std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted
                {
                    return;
                }
            }
        })
        .map(drop)
        .unwrap_or_default();
}

/// `println!` for commands: `outln!(...)?` ends the command quietly on a closed stdout.
macro_rules! outln {
    () => {
        $crate::cli::out::write(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::cli::out::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` for commands, as [`outln!`].
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::out::write(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics.
macro_rules! errln {
    () => {
        $crate::cli::out::write_err(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::cli::out::write_err(format_args!("{}\n", format_args!($($arg)*)))
    };
}
