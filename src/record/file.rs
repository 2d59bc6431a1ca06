//! The MCAP file of one recording: the writer, the quota that stands in for a full disk, and
//! the error text with its causes.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter};
use std::panic::{self, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::messages::{LogMessage, Topic};
use super::recorder::{ChunkCompression, RecorderOptions, WriteError};

/// An MCAP error with its causes (the I/O error itself, e.g. "No space left on device").
fn mcap_message(e: &mcap::McapError) -> String {
    let mut message = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        message.push_str(": ");
        message.push_str(&s.to_string());
        source = s.source();
    }
    message
}

type McapWriter = mcap::Writer<BufWriter<LogFile>>;

/// The log file, with the quota of [`RecorderOptions::quota_bytes`]: a write that would pass
/// it writes what fits and then fails with ENOSPC, as a full disk does.
struct LogFile {
    file: File,
    cap: Option<Arc<AtomicU64>>,
}

impl io::Write for LogFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let room = match &self.cap {
            Some(cap) => cap.load(Ordering::Relaxed),
            None => u64::MAX,
        };
        if room == 0 && !buf.is_empty() {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        let n = buf.len().min(usize::try_from(room).unwrap_or(usize::MAX));
        let n = self.file.write(&buf[..n])?;
        if let Some(cap) = &self.cap {
            let _ = cap.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |c| {
                Some(c.saturating_sub(n as u64))
            });
        }
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl io::Seek for LogFile {
    fn seek(&mut self, to: io::SeekFrom) -> io::Result<u64> {
        self.file.seek(to)
    }
}

pub(super) struct Session {
    path: PathBuf,
    writer: Option<McapWriter>,
    sync: Option<File>,
    channels: BTreeMap<Topic, u16>,
    sequence: u32,
    pub(super) written: u64,
}

impl Session {
    pub(super) fn fail(&self, e: impl std::fmt::Display) -> WriteError {
        WriteError {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    fn fail_mcap(&self, e: mcap::McapError) -> WriteError {
        WriteError {
            path: self.path.clone(),
            message: mcap_message(&e),
        }
    }

    pub(super) fn open(
        path: PathBuf,
        file: File,
        options: &RecorderOptions,
    ) -> Result<Session, WriteError> {
        let fail = |e: &mcap::McapError| WriteError {
            path: path.clone(),
            message: mcap_message(e),
        };
        let sync = file.try_clone().ok();
        let compression = match options.compression {
            ChunkCompression::None => None,
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("pkmctl ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            .create(BufWriter::new(LogFile {
                file,
                cap: options.quota_bytes.clone(),
            }))
            .map_err(|e| fail(&e))?;
        let mut channels = BTreeMap::new();
        for topic in Topic::ALL {
            let schema = writer
                .add_schema(
                    topic.schema_name(),
                    topic.schema_encoding(),
                    &topic.schema_data(),
                )
                .map_err(|e| fail(&e))?;
            let channel = writer
                .add_channel(
                    schema,
                    topic.name(),
                    topic.message_encoding(),
                    &BTreeMap::new(),
                )
                .map_err(|e| fail(&e))?;
            channels.insert(topic, channel);
        }
        // Schemas and channels first, in a chunk of their own, so a truncated file is readable.
        writer.flush().map_err(|e| fail(&e))?;
        Ok(Session {
            path,
            writer: Some(writer),
            sync,
            channels,
            sequence: 0,
            written: 0,
        })
    }

    pub(super) fn write(
        &mut self,
        log_time: u64,
        publish_time: u64,
        msg: &LogMessage,
    ) -> Result<(), WriteError> {
        let data = msg.encode().map_err(|e| self.fail(e))?;
        let channel_id = self.channels[&msg.topic()];
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        let Some(w) = self.writer.as_mut() else {
            return Err(self.fail("already finished"));
        };
        match w.write_to_known_channel(&header, &data) {
            Ok(()) => {
                self.written += 1;
                Ok(())
            }
            Err(e) => Err(self.fail_mcap(e)),
        }
    }

    /// A metadata record (key/value pairs under `name`), outside any chunk.
    pub(super) fn metadata(
        &mut self,
        name: &str,
        pairs: &BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        let Some(w) = self.writer.as_mut() else {
            return Err(self.fail("already finished"));
        };
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata: pairs.clone(),
        };
        w.write_metadata(&m).map_err(|e| self.fail_mcap(e))
    }

    /// An attachment (a file's bytes, with a name and media type), outside any chunk.
    pub(super) fn attach(
        &mut self,
        log_time: u64,
        name: &str,
        media_type: &str,
        data: &[u8],
    ) -> Result<(), WriteError> {
        let Some(w) = self.writer.as_mut() else {
            return Err(self.fail("already finished"));
        };
        let a = mcap::Attachment {
            log_time,
            create_time: log_time,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        w.attach(&a).map_err(|e| self.fail_mcap(e))
    }

    pub(super) fn flush(&mut self) -> Result<(), WriteError> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        if let Err(e) = w.flush() {
            return Err(self.fail_mcap(e));
        }
        if let Some(f) = &self.sync {
            f.sync_data().map_err(|e| self.fail(e))?;
        }
        Ok(())
    }

    pub(super) fn finish(&mut self) -> Result<(), WriteError> {
        let Some(mut w) = self.writer.take() else {
            return Ok(());
        };
        w.finish().map_err(|e| self.fail_mcap(e))?;
        let mut buf = w.into_inner();
        io::Write::flush(&mut buf).map_err(|e| self.fail(e))?;
        if let Some(f) = &self.sync {
            f.sync_all().map_err(|e| self.fail(e))?;
        }
        Ok(())
    }

    /// Drops the writer without writing more (after a failure), never panicking.
    pub(super) fn abandon(&mut self) {
        if let Some(w) = self.writer.take() {
            // into_inner skips the finish that Drop would attempt.
            let _ = panic::catch_unwind(AssertUnwindSafe(|| drop(w.into_inner())));
        }
    }
}
