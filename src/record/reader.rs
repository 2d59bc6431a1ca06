//! Reading a pkmctl log back, complete, truncated or damaged.
//!
//! The file is walked record by record from a buffered reader ([`super::walk`]): one chunk
//! is in memory at a time. A chunk counts only once it is complete and its CRC checks; a
//! damaged chunk is skipped, listed in [`LogSummary::damage`] with the messages it held, and
//! reading goes on with the next. A writer killed mid-chunk leaves a chunk whose length is
//! still the placeholder, which is where reading stops: everything up to the writer's last
//! flush is returned.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use super::messages::{FaultMsg, LogMessage, Topic};
pub use super::walk::Damage;
use super::walk::{ReadSeek, WalkError, Walked, walk};

/// Why a log cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not an MCAP file (bad magic)", path.display())]
    NotMcap { path: PathBuf },
}

/// One topic of a log.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub count: u64,
}

/// One message read back. `message` is `None` for a topic pkmctl does not know or a body
/// that does not decode (counted in [`LogSummary::decode_errors`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedMessage {
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub sequence: u32,
    pub topic: String,
    pub message: Option<LogMessage>,
}

/// What a log holds.
#[derive(Clone, Debug, PartialEq)]
pub struct LogSummary {
    pub path: PathBuf,
    /// The MCAP library that wrote it.
    pub library: String,
    /// The footer and closing magic are present.
    pub complete: bool,
    /// Why reading stopped before the end of the data, for a truncated or damaged file.
    pub truncated: Option<String>,
    /// Topics in channel order, with message counts.
    pub topics: Vec<TopicSummary>,
    pub message_count: u64,
    /// Earliest and latest log time (ns), if there are messages.
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub faults: Vec<FaultMsg>,
    /// All messages, in file order.
    pub messages: Vec<LoggedMessage>,
    /// Messages that did not decode, and the first such error.
    pub decode_errors: u64,
    pub first_decode_error: Option<String>,
    /// Damaged stretches skipped, in file order.
    pub damage: Vec<Damage>,
    /// Chunks read (intact or not), and the count the summary gives for a complete file.
    pub chunks: u64,
    pub chunks_expected: Option<u64>,
    /// Messages the summary's statistics count (a complete file), to tell what was lost.
    pub messages_expected: Option<u64>,
    /// The metadata records, in file order: (name, key/value pairs).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// The attachments (their contents are not kept).
    pub attachments: Vec<AttachmentInfo>,
}

/// One attachment of a log.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct AttachmentInfo {
    pub name: String,
    pub media_type: String,
    pub size_bytes: u64,
    pub log_time_ns: u64,
}

impl LogSummary {
    /// Time from the first to the last message, in seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Messages lost to damage: against the summary's count when there is one, else the sum
    /// of what the message indexes of damaged chunks say (None: nothing known to be lost).
    pub fn messages_lost(&self) -> Option<u64> {
        if let Some(expected) = self.messages_expected {
            return Some(expected.saturating_sub(self.message_count));
        }
        let known: Vec<u64> = self.damage.iter().filter_map(|d| d.messages_lost).collect();
        (!known.is_empty()).then(|| known.iter().sum())
    }

    /// Whether reading had to skip damaged data (not merely a cut-short end).
    pub fn is_damaged(&self) -> bool {
        !self.damage.is_empty()
    }

    /// The value of a metadata key (`pkmctl` record first, then any record).
    pub fn metadata_value(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find_map(|(_, m)| m.get(key))
            .map(String::as_str)
    }

    /// Messages of one topic, decoded.
    pub fn on(&self, topic: Topic) -> impl Iterator<Item = (&LoggedMessage, &LogMessage)> {
        self.messages
            .iter()
            .filter(move |m| m.topic == topic.name())
            .filter_map(|m| m.message.as_ref().map(|d| (m, d)))
    }
}

#[derive(Default)]
struct Schema {
    name: String,
    encoding: String,
}

struct Channel {
    topic: String,
    schema_id: u16,
    message_encoding: String,
}

/// What the records read so far say.
#[derive(Default)]
struct State {
    library: String,
    schemas: BTreeMap<u16, Schema>,
    channels: BTreeMap<u16, Channel>,
    counts: BTreeMap<u16, u64>,
    message_count: u64,
    start: Option<u64>,
    end: Option<u64>,
    faults: Vec<FaultMsg>,
    decode_errors: u64,
    first_decode_error: Option<String>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<AttachmentInfo>,
}

impl State {
    fn apply(&mut self, record: Record<'_>, visit: &mut impl FnMut(LoggedMessage, &[u8])) {
        match record {
            Record::Header(h) => self.library = h.library,
            Record::Schema { header, .. } => {
                self.schemas.insert(
                    header.id,
                    Schema {
                        name: header.name,
                        encoding: header.encoding,
                    },
                );
            }
            Record::Channel(c) => {
                self.channels.insert(
                    c.id,
                    Channel {
                        topic: c.topic,
                        schema_id: c.schema_id,
                        message_encoding: c.message_encoding,
                    },
                );
            }
            Record::Message { header, data } => {
                let m = self.message(&header, &data);
                visit(m, &data);
            }
            Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            Record::Attachment { header, data, .. } => self.attachments.push(AttachmentInfo {
                name: header.name,
                media_type: header.media_type,
                size_bytes: data.len() as u64,
                log_time_ns: header.log_time,
            }),
            _ => {}
        }
    }

    fn message(&mut self, header: &mcap::records::MessageHeader, data: &[u8]) -> LoggedMessage {
        *self.counts.entry(header.channel_id).or_default() += 1;
        self.message_count += 1;
        self.start = Some(
            self.start
                .map_or(header.log_time, |s| s.min(header.log_time)),
        );
        self.end = Some(self.end.map_or(header.log_time, |e| e.max(header.log_time)));
        let topic = self.channels.get(&header.channel_id).map_or_else(
            || format!("<channel {}>", header.channel_id),
            |c| c.topic.clone(),
        );
        let message = match Topic::from_name(&topic) {
            Some(t) => match LogMessage::decode(t, data) {
                Ok(m) => Some(m),
                Err(e) => {
                    self.decode_errors += 1;
                    self.first_decode_error
                        .get_or_insert_with(|| format!("{topic}: {e}"));
                    None
                }
            },
            None => None,
        };
        if let Some(LogMessage::Fault(f)) = &message {
            self.faults.push(f.clone());
        }
        LoggedMessage {
            log_time_ns: header.log_time,
            publish_time_ns: header.publish_time,
            sequence: header.sequence,
            topic,
            message,
        }
    }

    fn summarise(self, path: &Path, walked: Walked) -> LogSummary {
        let topics = self
            .channels
            .iter()
            .map(|(id, c)| {
                let schema = self.schemas.get(&c.schema_id);
                TopicSummary {
                    topic: c.topic.clone(),
                    schema_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
                    schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                    message_encoding: c.message_encoding.clone(),
                    count: self.counts.get(id).copied().unwrap_or(0),
                }
            })
            .collect();
        let stats = walked.summary.as_ref().and_then(|s| s.statistics.as_ref());
        LogSummary {
            path: path.to_path_buf(),
            library: self.library,
            complete: walked.complete,
            truncated: if walked.complete {
                None
            } else {
                walked.truncated
            },
            topics,
            message_count: self.message_count,
            start_ns: self.start,
            end_ns: self.end,
            faults: self.faults,
            messages: Vec::new(),
            decode_errors: self.decode_errors,
            first_decode_error: self.first_decode_error,
            damage: walked.damage,
            chunks: walked.chunks,
            chunks_expected: stats.map(|s| u64::from(s.chunk_count)),
            messages_expected: stats.map(|s| s.message_count),
            metadata: self.metadata,
            attachments: self.attachments,
        }
    }
}

/// Reads a log file (all its messages in memory); see [`read_log_with`].
pub fn read_log(path: &Path) -> Result<LogSummary, ReadError> {
    let mut messages = Vec::new();
    let mut summary = read_log_with(path, |m, _| messages.push(m))?;
    summary.messages = messages;
    Ok(summary)
}

/// Reads a log file chunk by chunk, handing each message to `visit` with its body, and
/// returns the summary without the messages ([`LogSummary::messages`] is empty): memory does
/// not grow with the file. Damaged chunks are skipped and listed in [`LogSummary::damage`].
pub fn read_log_with(
    path: &Path,
    visit: impl FnMut(LoggedMessage, &[u8]),
) -> Result<LogSummary, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut input = std::io::BufReader::with_capacity(256 << 10, file);
    read_from(path, &mut input, visit)
}

/// Reads a log from memory; see [`read_log_with`]. Never fails on damaged content: damaged
/// chunks are skipped, reading stops at an incomplete record and [`LogSummary::truncated`]
/// says why. Only a file that is not MCAP at all is an error.
pub fn read_log_bytes(path: &Path, bytes: &[u8]) -> Result<LogSummary, ReadError> {
    let mut messages = Vec::new();
    let mut summary = read_from(path, &mut std::io::Cursor::new(bytes), |m, _| {
        messages.push(m)
    })?;
    summary.messages = messages;
    Ok(summary)
}

fn read_from(
    path: &Path,
    input: &mut dyn ReadSeek,
    mut visit: impl FnMut(LoggedMessage, &[u8]),
) -> Result<LogSummary, ReadError> {
    let mut state = State::default();
    let walked = walk(input, &mut |r| state.apply(r, &mut visit)).map_err(|e| match e {
        WalkError::NotMcap => ReadError::NotMcap {
            path: path.to_path_buf(),
        },
        WalkError::Io(source) => ReadError::Io {
            path: path.to_path_buf(),
            source,
        },
    })?;
    Ok(state.summarise(path, walked))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_that_is_not_mcap_is_a_clear_error() {
        let e = read_log_bytes(Path::new("x.mcap"), b"hello world").unwrap_err();
        assert!(e.to_string().contains("not an MCAP file"), "{e}");
        let e = read_log_bytes(Path::new("x.mcap"), b"").unwrap_err();
        assert!(matches!(e, ReadError::NotMcap { .. }));
    }

    #[test]
    fn garbage_after_the_magic_is_reported_not_panicked_on() {
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.extend_from_slice(&[mcap::records::op::CHUNK, 40, 0, 0, 0, 0, 0, 0, 0]);
        bytes.extend_from_slice(&[0xff; 40]);
        let s = read_log_bytes(Path::new("x.mcap"), &bytes).unwrap();
        assert!(!s.complete);
        assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
        assert!(s.damage[0].reason.contains("bad chunk"), "{:?}", s.damage);
        assert_eq!(s.damage[0].chunk, Some(1));
        assert_eq!(s.message_count, 0);
        // Every prefix reads without panicking.
        for n in 8..bytes.len() {
            let _ = read_log_bytes(Path::new("x.mcap"), &bytes[..n]).unwrap();
        }
    }
}
