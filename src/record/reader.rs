//! Reading a pkmctl log back, complete or truncated.
//!
//! The file is walked record by record. A chunk counts only once it is complete and its
//! records all parse (its CRC is checked): a writer killed mid-chunk leaves a chunk whose
//! length is still the placeholder, which is where reading stops. Everything before it,
//! that is everything up to the writer's last flush, is returned.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::{Record, op};

use super::messages::{FaultMsg, LogMessage, Topic};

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
}

impl LogSummary {
    /// Time from the first to the last message, in seconds.
    pub fn duration_s(&self) -> f64 {
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Messages of one topic, decoded.
    pub fn on(&self, topic: Topic) -> impl Iterator<Item = (&LoggedMessage, &LogMessage)> {
        self.messages
            .iter()
            .filter(move |m| m.topic == topic.name())
            .filter_map(|m| m.message.as_ref().map(|d| (m, d)))
    }
}

/// Reads a log file; see [`read_log_bytes`].
pub fn read_log(path: &Path) -> Result<LogSummary, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_log_bytes(path, &bytes)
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

/// Records from one chunk or from the top level, applied only when complete.
#[derive(Default)]
struct State {
    library: String,
    schemas: BTreeMap<u16, Schema>,
    channels: BTreeMap<u16, Channel>,
    raw: Vec<(mcap::records::MessageHeader, Vec<u8>)>,
}

impl State {
    fn apply(&mut self, record: Record<'_>) {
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
            Record::Message { header, data } => self.raw.push((header, data.into_owned())),
            _ => {}
        }
    }
}

/// Largest record we are willing to buffer: a guard against a corrupt length field.
/// Our chunks close at 1 MiB; a single plan message is far smaller than this.
const RECORD_LENGTH_LIMIT: usize = 64 << 20;

/// The records of one complete chunk record (`opcode`, length and body), or why it is
/// unusable. The chunk is decompressed and its CRC checked before any record of it is
/// parsed, so a damaged chunk yields nothing rather than garbage (or a huge allocation).
fn chunk_records(record: &[u8]) -> Result<Vec<Record<'static>>, String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT),
    );
    let mut input = record;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("bad chunk: {e}"))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                let r = mcap::parse_record(opcode, data).map_err(|e| format!("bad chunk: {e}"))?;
                out.push(r.into_owned());
            }
        }
    }
    Ok(out)
}

/// Reads a log from memory. Never fails on damaged content: reading stops at the first
/// incomplete or corrupt record and [`LogSummary::truncated`] says why. Only a file that
/// is not MCAP at all is an error.
pub fn read_log_bytes(path: &Path, bytes: &[u8]) -> Result<LogSummary, ReadError> {
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut state = State::default();
    let mut pos = mcap::MAGIC.len();
    let mut truncated = None;
    let mut in_summary = false;
    let mut complete = false;
    loop {
        let rest = &bytes[pos..];
        if rest.is_empty() {
            truncated = Some(if in_summary {
                "ends in the summary section (no footer)".to_string()
            } else {
                "ends without a footer".to_string()
            });
            break;
        }
        if rest.len() < 9 {
            truncated = Some(format!("partial record header at byte {pos}"));
            break;
        }
        let opcode = rest[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&rest[1..9]);
        let len = u64::from_le_bytes(len_bytes);
        if opcode == 0 || len > (rest.len() - 9) as u64 {
            truncated = Some(format!(
                "incomplete record (opcode 0x{opcode:02x}, {len} bytes) at byte {pos}"
            ));
            break;
        }
        let body = &rest[9..9 + len as usize];
        let record_at = pos;
        pos += 9 + len as usize;
        if in_summary && opcode != op::FOOTER {
            continue;
        }
        match opcode {
            op::CHUNK => match chunk_records(&rest[..9 + len as usize]) {
                Ok(records) => records.into_iter().for_each(|r| state.apply(r)),
                Err(e) => {
                    truncated = Some(format!("{e} at byte {record_at}"));
                    break;
                }
            },
            op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                match mcap::parse_record(opcode, body) {
                    Ok(r) => state.apply(r),
                    Err(e) => {
                        truncated = Some(format!("bad record at byte {record_at}: {e}"));
                        break;
                    }
                }
            }
            op::DATA_END => in_summary = true,
            op::FOOTER => {
                complete = &bytes[pos..] == mcap::MAGIC;
                if !complete {
                    truncated = Some("footer not followed by the closing magic".into());
                }
                break;
            }
            _ => {}
        }
    }
    Ok(summarise(path, state, complete, truncated))
}

fn summarise(path: &Path, state: State, complete: bool, truncated: Option<String>) -> LogSummary {
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut messages = Vec::with_capacity(state.raw.len());
    let mut faults = Vec::new();
    let mut decode_errors = 0;
    let mut first_decode_error = None;
    let (mut start, mut end) = (None::<u64>, None::<u64>);
    for (header, data) in state.raw {
        *counts.entry(header.channel_id).or_default() += 1;
        start = Some(start.map_or(header.log_time, |s| s.min(header.log_time)));
        end = Some(end.map_or(header.log_time, |e| e.max(header.log_time)));
        let channel = state.channels.get(&header.channel_id);
        let topic = channel.map_or_else(
            || format!("<channel {}>", header.channel_id),
            |c| c.topic.clone(),
        );
        let message = match Topic::from_name(&topic) {
            Some(t) => match LogMessage::decode(t, &data) {
                Ok(m) => Some(m),
                Err(e) => {
                    decode_errors += 1;
                    first_decode_error.get_or_insert_with(|| format!("{topic}: {e}"));
                    None
                }
            },
            None => None,
        };
        if let Some(LogMessage::Fault(f)) = &message {
            faults.push(f.clone());
        }
        messages.push(LoggedMessage {
            log_time_ns: header.log_time,
            publish_time_ns: header.publish_time,
            sequence: header.sequence,
            topic,
            message,
        });
    }
    let topics = state
        .channels
        .iter()
        .map(|(id, c)| {
            let schema = state.schemas.get(&c.schema_id);
            TopicSummary {
                topic: c.topic.clone(),
                schema_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
                schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                message_encoding: c.message_encoding.clone(),
                count: counts.get(id).copied().unwrap_or(0),
            }
        })
        .collect();
    LogSummary {
        path: path.to_path_buf(),
        library: state.library,
        complete,
        truncated: if complete { None } else { truncated },
        topics,
        message_count: messages.len() as u64,
        start_ns: start,
        end_ns: end,
        faults,
        messages,
        decode_errors,
        first_decode_error,
    }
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
        bytes.extend_from_slice(&[op::CHUNK, 40, 0, 0, 0, 0, 0, 0, 0]);
        bytes.extend_from_slice(&[0xff; 40]);
        let s = read_log_bytes(Path::new("x.mcap"), &bytes).unwrap();
        assert!(!s.complete);
        assert!(s.truncated.unwrap().contains("bad chunk"));
        assert_eq!(s.message_count, 0);
        // Every prefix reads without panicking.
        for n in 8..bytes.len() {
            let _ = read_log_bytes(Path::new("x.mcap"), &bytes[..n]).unwrap();
        }
    }
}
