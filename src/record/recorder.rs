//! The recorder: an MCAP writer on its own thread, fed by a bounded channel.
//!
//! Senders never wait on the disk: messages go through `try_send`, and a full queue
//! drops the message and counts it in [`RecorderStatus::dropped`]. The thread closes the
//! current chunk (so everything logged so far survives a killed process) on every
//! [`RecorderHandle::flush`] and at least once per `flush_interval` while there is
//! unflushed data. Write errors put the recorder in [`RecorderState::Failed`]; it then
//! drops what it is sent and never panics.

use std::fs::{self, File, OpenOptions};
use std::io;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, Weak};
use std::thread::{self, JoinHandle, ThreadId};
use std::time::Duration;

use super::file::Session;
pub use super::flush::{FlushPolicy, ManualClock, MonotonicClock, SystemClock};
use super::messages::LogMessage;
use super::naming::log_file_name;

/// Why the recorder cannot start, or why it refused or lost a message.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create log directory {}: {source}", path.display())]
    CreateDir {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("cannot create log file {}: {source}", path.display())]
    CreateFile {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("cannot start the recorder thread: {0}")]
    Spawn(#[source] io::Error),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("recorder queue full: message dropped")]
    QueueFull,
    #[error("recorder has stopped")]
    Stopped,
    #[error("recorder did not answer within {0:?}")]
    Timeout(Duration),
}

/// A failure to write the log file (disk full, I/O error, serialisation).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("cannot write log file {}: {message}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub message: String,
}

/// What the recorder is doing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecorderState {
    Recording,
    /// The summary and footer are written; later messages are dropped.
    Finished,
    /// Writing failed; later messages are dropped. The file holds what was flushed before.
    Failed(WriteError),
}

/// A snapshot of the recorder, for the console to show.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecorderStatus {
    pub path: PathBuf,
    pub state: RecorderState,
    /// Messages handed to the MCAP writer.
    pub written: u64,
    /// Messages dropped: queue full, or sent after finishing or failing.
    pub dropped: u64,
    /// Chunks closed by a flush (explicit or periodic).
    pub flushes: u64,
    /// Messages known durable (written before the last flush).
    pub flushed: u64,
}

/// Compression of the MCAP chunks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkCompression {
    None,
    Zstd,
    Lz4,
}

/// Recorder settings.
#[derive(Clone)]
pub struct RecorderOptions {
    /// The longest unflushed data may wait (default 1 s).
    pub flush_interval: Duration,
    /// Messages the queue holds before senders start dropping (default 16384).
    pub capacity: usize,
    pub compression: ChunkCompression,
    /// Target uncompressed chunk size (default 1 MiB); a full chunk closes by itself.
    pub chunk_size: u64,
    pub clock: Arc<dyn MonotonicClock>,
    /// A quota: the bytes every file written with these options may still take, shared and
    /// counted down as they are written (a caller may lower it at any time, to 0 for a full
    /// disk); past it writes fail as on a full disk (ENOSPC). None (the default): as much
    /// as the disk holds.
    pub quota_bytes: Option<Arc<AtomicU64>>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            flush_interval: Duration::from_secs(1),
            capacity: 16_384,
            compression: ChunkCompression::Zstd,
            chunk_size: 1024 * 1024,
            clock: Arc::new(SystemClock::default()),
            quota_bytes: None,
        }
    }
}

impl std::fmt::Debug for RecorderOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderOptions")
            .field("flush_interval", &self.flush_interval)
            .field("capacity", &self.capacity)
            .field("compression", &self.compression)
            .field("chunk_size", &self.chunk_size)
            .field("quota_bytes", &self.quota_bytes)
            .finish_non_exhaustive()
    }
}

enum Command {
    Message {
        log_time: u64,
        publish_time: u64,
        message: Box<LogMessage>,
    },
    Metadata {
        name: String,
        pairs: std::collections::BTreeMap<String, String>,
    },
    Attachment {
        log_time: u64,
        name: String,
        media_type: String,
        data: Vec<u8>,
    },
    Flush(Option<mpsc::Sender<Result<(), WriteError>>>),
    Finish(mpsc::Sender<Result<PathBuf, WriteError>>),
}

struct Shared {
    status: Mutex<RecorderStatus>,
    dropped: AtomicU64,
}

impl Shared {
    fn update(&self, f: impl FnOnce(&mut RecorderStatus)) {
        let mut s = self.status.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut s);
    }
}

struct Inner {
    tx: Mutex<Option<SyncSender<Command>>>,
    thread: Mutex<Option<JoinHandle<()>>>,
    thread_id: ThreadId,
    shared: Arc<Shared>,
    path: PathBuf,
}

impl Drop for Inner {
    /// The last handle is gone: closing the channel makes the thread finish the file.
    fn drop(&mut self) {
        drop(self.tx.lock().unwrap_or_else(|e| e.into_inner()).take());
        if let Some(t) = self.thread.lock().unwrap_or_else(|e| e.into_inner()).take()
            && t.thread().id() != thread::current().id()
        {
            let _ = t.join();
        }
    }
}

/// The sending side of the recorder. Clone it freely; the file is finished when the
/// last clone is dropped (or on [`finish`](RecorderHandle::finish)).
#[derive(Clone)]
pub struct RecorderHandle {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for RecorderHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecorderHandle")
            .field("path", &self.inner.path)
            .finish_non_exhaustive()
    }
}

/// Builds and starts a recorder.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    machine: String,
    options: RecorderOptions,
}

impl Recorder {
    /// A recorder writing into `dir` (the log directory, e.g. `logs`) for `machine`.
    pub fn new(dir: impl Into<PathBuf>, machine: &str) -> Recorder {
        Recorder {
            dir: dir.into(),
            machine: machine.to_string(),
            options: RecorderOptions::default(),
        }
    }

    pub fn options(mut self, options: RecorderOptions) -> Recorder {
        self.options = options;
        self
    }

    /// Creates `dir/YYYYMMDD-HHMMSS-<machine>.mcap` (UTC of `wall_ns`; `-1`, `-2`, ... is
    /// appended if that name is taken) and starts the recorder thread.
    pub fn start(self, wall_ns: u64) -> Result<RecorderHandle, RecordError> {
        fs::create_dir_all(&self.dir).map_err(|source| RecordError::CreateDir {
            path: self.dir.clone(),
            source,
        })?;
        let name = log_file_name(wall_ns, &self.machine);
        let stem = name.trim_end_matches(".mcap");
        let mut n = 0;
        let (path, file) = loop {
            let path = if n == 0 {
                self.dir.join(&name)
            } else {
                self.dir.join(format!("{stem}-{n}.mcap"))
            };
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => break (path, f),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < 1000 => n += 1,
                Err(source) => return Err(RecordError::CreateFile { path, source }),
            }
        };
        start_on_file(path, file, self.options)
    }

    /// Records into exactly `path` (created or truncated); for tests and tools.
    pub fn start_at(path: &Path, options: RecorderOptions) -> Result<RecorderHandle, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::CreateFile {
            path: path.to_path_buf(),
            source,
        })?;
        start_on_file(path.to_path_buf(), file, options)
    }
}

fn start_on_file(
    path: PathBuf,
    file: File,
    options: RecorderOptions,
) -> Result<RecorderHandle, RecordError> {
    let shared = Arc::new(Shared {
        status: Mutex::new(RecorderStatus {
            path: path.clone(),
            state: RecorderState::Recording,
            written: 0,
            dropped: 0,
            flushes: 0,
            flushed: 0,
        }),
        dropped: AtomicU64::new(0),
    });
    let (tx, rx) = mpsc::sync_channel(options.capacity.max(1));
    let thread_shared = shared.clone();
    let thread_path = path.clone();
    let thread = thread::Builder::new()
        .name("pkmctl-recorder".into())
        .spawn(move || {
            let result = panic::catch_unwind(AssertUnwindSafe(|| {
                run(thread_path.clone(), file, options, rx, &thread_shared)
            }));
            if result.is_err() {
                thread_shared.update(|s| {
                    s.state = RecorderState::Failed(WriteError {
                        path: thread_path,
                        message: "recorder thread panicked".into(),
                    })
                });
            }
        })
        .map_err(RecordError::Spawn)?;
    Ok(RecorderHandle {
        inner: Arc::new(Inner {
            tx: Mutex::new(Some(tx)),
            thread_id: thread.thread().id(),
            thread: Mutex::new(Some(thread)),
            shared,
            path,
        }),
    })
}

fn run(
    path: PathBuf,
    file: File,
    options: RecorderOptions,
    rx: Receiver<Command>,
    shared: &Shared,
) {
    let clock = options.clock.clone();
    let mut policy = FlushPolicy::new(options.flush_interval, clock.now());
    let mut session = match Session::open(path.clone(), file, &options) {
        Ok(s) => Some(s),
        Err(e) => {
            shared.update(|s| s.state = RecorderState::Failed(e));
            None
        }
    };
    let mut failed: Option<WriteError> = None;
    let mut finished = false;

    let set_failed = |e: WriteError, failed: &mut Option<WriteError>| {
        shared.update(|s| s.state = RecorderState::Failed(e.clone()));
        *failed = Some(e);
    };

    loop {
        let wait = policy.wait(clock.now()).max(Duration::from_millis(1));
        let cmd = match rx.recv_timeout(wait) {
            Ok(cmd) => Some(cmd),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let active = !finished && failed.is_none();
        match cmd {
            Some(Command::Message {
                log_time,
                publish_time,
                message,
            }) => {
                if let (true, Some(s)) = (active, session.as_mut()) {
                    match s.write(log_time, publish_time, &message) {
                        Ok(()) => {
                            policy.on_write();
                            let written = s.written;
                            shared.update(|st| st.written = written);
                        }
                        Err(e) => {
                            s.abandon();
                            set_failed(e, &mut failed);
                        }
                    }
                } else {
                    shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
            Some(Command::Metadata { name, pairs }) => {
                if let (true, Some(s)) = (active, session.as_mut()) {
                    match s.metadata(&name, &pairs) {
                        Ok(()) => policy.on_write(),
                        Err(e) => {
                            s.abandon();
                            set_failed(e, &mut failed);
                        }
                    }
                }
            }
            Some(Command::Attachment {
                log_time,
                name,
                media_type,
                data,
            }) => {
                if let (true, Some(s)) = (active, session.as_mut()) {
                    match s.attach(log_time, &name, &media_type, &data) {
                        Ok(()) => policy.on_write(),
                        Err(e) => {
                            s.abandon();
                            set_failed(e, &mut failed);
                        }
                    }
                }
            }
            Some(Command::Flush(ack)) => {
                let result = match (&failed, session.as_mut()) {
                    (Some(e), _) => Err(e.clone()),
                    (None, Some(s)) if !finished => do_flush(s, &mut policy, &*clock, shared),
                    (None, Some(_)) => Ok(()),
                    (None, None) => Err(WriteError {
                        path: path.clone(),
                        message: "log file could not be opened".into(),
                    }),
                };
                if let Err(e) = &result
                    && failed.is_none()
                    && session.is_some()
                {
                    if let Some(s) = session.as_mut() {
                        s.abandon();
                    }
                    set_failed(e.clone(), &mut failed);
                }
                if let Some(ack) = ack {
                    let _ = ack.send(result);
                }
            }
            Some(Command::Finish(ack)) => {
                let result = finish(&mut session, &mut failed, &mut finished, &path, shared);
                let _ = ack.send(result);
            }
            None => {}
        }
        if !finished
            && failed.is_none()
            && policy.due(clock.now())
            && let Some(s) = session.as_mut()
            && let Err(e) = do_flush(s, &mut policy, &*clock, shared)
        {
            s.abandon();
            set_failed(e, &mut failed);
        }
    }
    let _ = finish(&mut session, &mut failed, &mut finished, &path, shared);
}

fn do_flush(
    s: &mut Session,
    policy: &mut FlushPolicy,
    clock: &dyn MonotonicClock,
    shared: &Shared,
) -> Result<(), WriteError> {
    s.flush()?;
    policy.on_flush(clock.now());
    let written = s.written;
    shared.update(|st| {
        st.flushes += 1;
        st.flushed = written;
    });
    Ok(())
}

fn finish(
    session: &mut Option<Session>,
    failed: &mut Option<WriteError>,
    finished: &mut bool,
    path: &Path,
    shared: &Shared,
) -> Result<PathBuf, WriteError> {
    if let Some(e) = failed {
        return Err(e.clone());
    }
    if *finished {
        return Ok(path.to_path_buf());
    }
    let Some(s) = session.as_mut() else {
        return Err(WriteError {
            path: path.to_path_buf(),
            message: "log file could not be opened".into(),
        });
    };
    match s.finish() {
        Ok(()) => {
            *finished = true;
            let written = s.written;
            shared.update(|st| {
                st.state = RecorderState::Finished;
                st.flushed = written;
            });
            Ok(path.to_path_buf())
        }
        Err(e) => {
            s.abandon();
            shared.update(|st| st.state = RecorderState::Failed(e.clone()));
            *failed = Some(e.clone());
            Err(e)
        }
    }
}

/// How long [`RecorderHandle::finish`] and [`RecorderHandle::flush_sync`] wait at most.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

impl RecorderHandle {
    /// The log file.
    pub fn path(&self) -> &Path {
        &self.inner.path
    }

    fn sender(&self) -> Option<SyncSender<Command>> {
        self.inner
            .tx
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn try_send(&self, cmd: Command) -> Result<(), RecordError> {
        let Some(tx) = self.sender() else {
            return Err(RecordError::Stopped);
        };
        match tx.try_send(cmd) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(RecordError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(RecordError::Stopped),
        }
    }

    /// Records `message` at `log_time_ns` (the session's wall clock, ns since the epoch;
    /// publish time is the same). Never blocks: a full queue drops the message.
    pub fn log(&self, log_time_ns: u64, message: impl Into<LogMessage>) -> Result<(), RecordError> {
        self.log_published(log_time_ns, log_time_ns, message)
    }

    /// Like [`log`](Self::log) with a separate publish time.
    pub fn log_published(
        &self,
        log_time_ns: u64,
        publish_time_ns: u64,
        message: impl Into<LogMessage>,
    ) -> Result<(), RecordError> {
        let r = self.try_send(Command::Message {
            log_time: log_time_ns,
            publish_time: publish_time_ns,
            message: Box::new(message.into()),
        });
        if r.is_err() {
            self.inner.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        r
    }

    /// Records a metadata record `name` with `pairs` (written between chunks; durable at the
    /// next flush). Never blocks.
    pub fn metadata(
        &self,
        name: &str,
        pairs: std::collections::BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.try_send(Command::Metadata {
            name: name.to_string(),
            pairs,
        })
    }

    /// Attaches a file's bytes under `name` (e.g. `profile.toml`, `plan.json`). Never blocks.
    pub fn attach(
        &self,
        log_time_ns: u64,
        name: &str,
        media_type: &str,
        data: Vec<u8>,
    ) -> Result<(), RecordError> {
        self.try_send(Command::Attachment {
            log_time: log_time_ns,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data,
        })
    }

    /// Asks the thread to close the current chunk (everything sent before is then
    /// durable). Never blocks; if the queue is full the periodic flush covers it.
    pub fn flush(&self) {
        let _ = self.try_send(Command::Flush(None));
    }

    /// Flushes and waits until the data is on disk, or the flush failed.
    pub fn flush_sync(&self) -> Result<(), RecordError> {
        let (ack, answer) = mpsc::channel();
        self.blocking_send(Command::Flush(Some(ack)))?;
        Self::await_answer(answer)?.map_err(RecordError::Write)
    }

    /// Writes the summary and footer and returns the file's path. Later messages are dropped.
    /// Waits for the queue ahead to be written (at most a few seconds).
    pub fn finish(&self) -> Result<PathBuf, RecordError> {
        let (ack, answer) = mpsc::channel();
        self.blocking_send(Command::Finish(ack))?;
        Self::await_answer(answer)?.map_err(RecordError::Write)
    }

    fn blocking_send(&self, cmd: Command) -> Result<(), RecordError> {
        if thread::current().id() == self.inner.thread_id {
            return Err(RecordError::Stopped);
        }
        let tx = self.sender().ok_or(RecordError::Stopped)?;
        tx.send(cmd).map_err(|_| RecordError::Stopped)
    }

    fn await_answer<T>(answer: mpsc::Receiver<T>) -> Result<T, RecordError> {
        answer.recv_timeout(ANSWER_TIMEOUT).map_err(|e| match e {
            RecvTimeoutError::Timeout => RecordError::Timeout(ANSWER_TIMEOUT),
            RecvTimeoutError::Disconnected => RecordError::Stopped,
        })
    }

    /// A snapshot of the recorder's state and counters.
    pub fn status(&self) -> RecorderStatus {
        let mut s = self
            .inner
            .shared
            .status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        s.dropped = self.inner.shared.dropped.load(Ordering::Relaxed);
        s
    }

    fn downgrade(&self) -> Weak<Inner> {
        Arc::downgrade(&self.inner)
    }
}

/// Installs a panic hook that flushes the log (everything sent so far is on disk) before the
/// previous hook runs. It does not finish the file: a panic caught by tokio in one task does
/// not end the session, which goes on recording; a panic that ends the process finishes the
/// file as the unwinding drops the last handle, and even without that the file reads back
/// to this flush. The hook holds the recorder weakly: it does not keep it alive.
pub fn install_panic_flush(handle: &RecorderHandle) {
    let weak = handle.downgrade();
    let previous = panic::take_hook();
    panic::set_hook(Box::new(move |info| {
        if let Some(inner) = weak.upgrade() {
            let handle = RecorderHandle { inner };
            let _ = handle.flush_sync();
        }
        previous(info);
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flush_policy_is_due_only_with_unflushed_data_after_the_interval() {
        let s = Duration::from_secs;
        let mut p = FlushPolicy::new(s(1), s(10));
        assert!(!p.due(s(20)), "nothing written, nothing to flush");
        p.on_write();
        assert!(!p.due(Duration::from_millis(10_999)));
        assert!(p.due(s(11)));
        assert_eq!(
            p.wait(Duration::from_millis(10_250)),
            Duration::from_millis(750)
        );
        p.on_flush(s(11));
        assert!(!p.due(s(13)));
        assert_eq!(p.wait(s(13)), s(1));
    }
}
