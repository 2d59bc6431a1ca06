//! What the faces of the console hold: a handle to send commands and watch the console, and
//! the snapshot they draw.

use super::{Command, Console, Refusal, State};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::{Notify, mpsc, oneshot, watch};

/// The e-stop line: a flag and a wake-up that jump every queue, and why.
#[derive(Default)]
pub(super) struct EStopLine {
    pub(super) raised: AtomicBool,
    pub(super) notify: Notify,
    pub(super) reason: std::sync::Mutex<Option<String>>,
}

/// What the faces of the console draw: the console and the session's own status.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub console: Console,
    /// Bumped on every change.
    pub version: u64,
    pub last_refusal: Option<Refusal>,
    pub bus_uri: String,
    pub log_path: Option<PathBuf>,
    /// "recording", "not recording", or the recorder's error.
    pub log_status: String,
    /// The last lines of the session log (commands, refusals, events), newest last.
    pub log_lines: Vec<String>,
}

pub(super) enum Input {
    Command(Command, Option<oneshot::Sender<Result<(), Refusal>>>),
    /// A line for the session log from the face (why it is leaving).
    Note(String),
}

/// The handle the TUI and the script mode hold. Cheap to clone.
#[derive(Clone)]
pub struct SessionHandle {
    pub(super) tx: mpsc::UnboundedSender<Input>,
    pub(super) estop: Arc<EStopLine>,
    pub(super) state: watch::Receiver<Arc<Snapshot>>,
}

impl SessionHandle {
    /// Send a command without waiting for the verdict. An e-stop jumps every queue.
    pub fn send(&self, cmd: Command) {
        if cmd == Command::EStop {
            self.estop.raised.store(true, Ordering::SeqCst);
            self.estop.notify.notify_one();
            return;
        }
        let _ = self.tx.send(Input::Command(cmd, None));
    }

    /// Send a command and wait for the console to accept or refuse it.
    pub async fn submit(&self, cmd: Command) -> Result<(), Refusal> {
        if cmd == Command::EStop {
            self.send(cmd);
            // The verdict of an e-stop is always yes; wait until the driver has applied it.
            let _ = self
                .wait_until(Duration::from_secs(5), |s| {
                    s.console.state == State::EStopped
                })
                .await;
            return Ok(());
        }
        let (tx, rx) = oneshot::channel();
        if self.tx.send(Input::Command(cmd.clone(), Some(tx))).is_err() {
            return Err(Refusal {
                command: cmd.name(),
                reason: "the session has ended".into(),
            });
        }
        rx.await.unwrap_or_else(|_| {
            Err(Refusal {
                command: cmd.name(),
                reason: "the session has ended".into(),
            })
        })
    }

    /// e-stop for a reason other than the operator's key (the terminal lost, SIGTERM, a
    /// panic): the same line as [`Command::EStop`], with the reason carried to the log.
    pub fn estop_because(&self, reason: &str) {
        *self.estop.reason.lock().unwrap_or_else(|e| e.into_inner()) = Some(reason.to_string());
        self.send(Command::EStop);
    }

    /// A warning line in the session log, from the face that holds this handle (why it is
    /// about to leave: its stdout closed ...).
    pub fn note(&self, text: &str) {
        let _ = self.tx.send(Input::Note(text.to_string()));
    }

    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.state.borrow().clone()
    }

    pub fn watch(&self) -> watch::Receiver<Arc<Snapshot>> {
        self.state.clone()
    }

    /// Wait until the console satisfies `pred`, or `timeout` passes (tokio time).
    pub async fn wait_until<F>(
        &self,
        timeout: Duration,
        mut pred: F,
    ) -> Result<Arc<Snapshot>, Arc<Snapshot>>
    where
        F: FnMut(&Snapshot) -> bool,
    {
        let mut rx = self.state.clone();
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let snap = rx.borrow_and_update().clone();
            if pred(&snap) {
                return Ok(snap);
            }
            match tokio::time::timeout_at(deadline, rx.changed()).await {
                Ok(Ok(())) => {}
                _ => return Err(self.snapshot()),
            }
        }
    }
}
