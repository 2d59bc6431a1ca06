//! record: the session log. Every session that plans or moves the rig leaves an MCAP
//! file (JSON messages with JSON Schemas, Foxglove conventions) written by a recorder on
//! its own thread, and `pkmctl log FILE` reads it back, also when the writer was killed.
//!
//! - [`messages`]: one struct per topic and its schema.
//! - [`recorder`]: [`Recorder`] / [`RecorderHandle`], flushing, panic hook.
//! - [`live`]: [`LiveServer`], the Foxglove WebSocket server of the live view.
//! - [`reader`]: [`read_log`] of complete and truncated files.
//! - [`report`]: the text report, Table 5-style per execution, and [`log_command`].

pub mod export;
mod file;
mod flush;
pub mod live;
pub mod messages;
pub mod naming;
pub mod reader;
pub mod recorder;
pub mod report;
mod schemas;
mod walk;

pub use live::{LiveError, LiveServer};
pub use messages::*;

/// The git commit pkmctl was built from (`unknown` without git; `-dirty` with local changes).
pub const GIT_COMMIT: &str = env!("PKMCTL_GIT_COMMIT");
/// `0.1.0 (commit 1234abcd5678)`: `--version` and the logs' metadata.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("PKMCTL_GIT_COMMIT"),
    ")"
);
pub use reader::{
    AttachmentInfo, Damage, LogSummary, LoggedMessage, ReadError, TopicSummary, read_log,
    read_log_bytes, read_log_with,
};
pub use recorder::{
    ChunkCompression, FlushPolicy, ManualClock, MonotonicClock, RecordError, Recorder,
    RecorderHandle, RecorderOptions, RecorderState, RecorderStatus, SystemClock, WriteError,
    install_panic_flush,
};
pub use report::{ExecutionReport, ExecutionTally, JointPeak, LogOutput, log_command, report};
