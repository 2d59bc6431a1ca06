//! Walking an MCAP file record by record from any `Read + Seek`, one record in memory at a
//! time, past damage.
//!
//! A chunk whose CRC fails (or that does not decompress or parse) is skipped by its own
//! length, and the message index records after it say how many messages it held. A record
//! header that makes no sense (a damaged opcode or length) is skipped by finding the next
//! record: the next offset the summary's indexes name when the file has an intact summary,
//! else the next byte where a whole chunk (CRC checked), attachment, metadata or data-end
//! record parses. A writer killed mid-chunk leaves a chunk whose length is still the
//! placeholder: that is where the data ends, not damage.

use std::io::{self, Read, Seek, SeekFrom};

use mcap::records::{Record, Statistics, op};

/// Largest record we are willing to buffer: a guard against a corrupt length field.
/// Our chunks close at 1 MiB; a single plan message is far smaller than this.
pub(super) const RECORD_LENGTH_LIMIT: u64 = 64 << 20;

/// Footer record (opcode, length, 20-byte body) and the closing magic.
const FOOTER_AND_MAGIC: u64 = 9 + 20 + 8;

/// A stretch of the file that could not be read.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Damage {
    /// Byte offset of the damaged record.
    pub offset: u64,
    /// Bytes skipped from `offset` to where reading went on.
    pub skipped_bytes: u64,
    /// The chunk's number (1-based, in file order) when the damaged record is a chunk.
    pub chunk: Option<u64>,
    pub reason: String,
    /// Messages it held, from the message index records after it (None: not known).
    pub messages_lost: Option<u64>,
}

/// What the summary section says, when the file has an intact one.
#[derive(Debug, Default)]
pub(super) struct Summary {
    pub statistics: Option<Statistics>,
    /// Offsets where data-section records start (chunks, attachments, metadata), sorted.
    pub starts: Vec<u64>,
    /// Where the summary section starts (the data section ends before it).
    pub summary_start: u64,
    /// Schemas and channels repeated in the summary.
    pub records: Vec<Record<'static>>,
}

/// How the walk ended.
#[derive(Debug, Default)]
pub(super) struct Walked {
    pub complete: bool,
    pub truncated: Option<String>,
    pub damage: Vec<Damage>,
    pub chunks: u64,
    pub summary: Option<Summary>,
}

/// Not an MCAP file: the first bytes are not the magic.
#[derive(Debug)]
pub(super) enum WalkError {
    Io(io::Error),
    NotMcap,
}

impl From<io::Error> for WalkError {
    fn from(e: io::Error) -> Self {
        WalkError::Io(e)
    }
}

struct Input<'a> {
    inner: &'a mut dyn ReadSeek,
    /// Where the inner reader is.
    at: u64,
    len: Option<u64>,
}

pub(super) trait ReadSeek: Read + Seek {}
impl<T: Read + Seek> ReadSeek for T {}

impl Input<'_> {
    fn seek(&mut self, to: u64) -> io::Result<()> {
        if self.at != to {
            self.inner.seek(SeekFrom::Start(to))?;
            self.at = to;
        }
        Ok(())
    }

    /// Up to `n` bytes at `pos` (fewer at the end of the file); never allocates more than
    /// what is there when the length is known, and grows with the data otherwise.
    fn read_at(&mut self, pos: u64, n: u64) -> io::Result<Vec<u8>> {
        self.seek(pos)?;
        let n = match self.len {
            Some(len) => n.min(len.saturating_sub(pos)),
            None => n,
        };
        let mut buf = Vec::with_capacity(n.min(1 << 20) as usize);
        let got = (&mut *self.inner).take(n).read_to_end(&mut buf)?;
        self.at = pos + got as u64;
        Ok(buf)
    }

    /// Whether a record of `len` body bytes at `pos` can lie within the file.
    fn fits(&self, pos: u64, len: u64) -> bool {
        len <= RECORD_LENGTH_LIMIT
            && self
                .len
                .is_none_or(|l| pos.checked_add(9 + len).is_some_and(|end| end <= l))
    }
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    u32::from_le_bytes(a)
}

/// The records of one complete chunk record (`opcode`, length and body), or why it is
/// unusable. The chunk is decompressed and its CRC checked before any record of it is
/// parsed, so a damaged chunk yields nothing rather than garbage (or a huge allocation).
pub(super) fn chunk_records(record: &[u8]) -> Result<Vec<Record<'static>>, String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT as usize),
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

/// Whether an attachment body is long enough for the fields its header announces (the mcap
/// parser slices before it checks, and would panic on a short one).
fn attachment_fits(body: &[u8]) -> bool {
    let Some(name_len) = body.get(16..20).map(le_u32) else {
        return false;
    };
    let media_at = 20 + name_len as usize;
    let Some(media_len) = body.get(media_at..media_at + 4).map(le_u32) else {
        return false;
    };
    let data_len_at = media_at + 4 + media_len as usize;
    let Some(data_len) = body.get(data_len_at..data_len_at + 8).map(le_u64) else {
        return false;
    };
    let data_at = data_len_at + 8;
    (body.len() as u64).checked_sub(data_at as u64 + 4) == Some(data_len)
}

/// A top-level record, parsed; an error for one that does not.
fn parse_top(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    if opcode == op::ATTACHMENT && !attachment_fits(body) {
        return Err("attachment lengths do not add up".into());
    }
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// The summary of a complete file: footer, then the summary section with its CRC checked.
fn read_summary(input: &mut Input<'_>) -> io::Result<Option<Summary>> {
    let Some(len) = input.len else {
        return Ok(None);
    };
    if len < 8 + FOOTER_AND_MAGIC {
        return Ok(None);
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    let tail = input.read_at(footer_at, FOOTER_AND_MAGIC)?;
    if tail.len() as u64 != FOOTER_AND_MAGIC
        || tail[0] != op::FOOTER
        || le_u64(&tail[1..9]) != 20
        || &tail[29..] != mcap::MAGIC
    {
        return Ok(None);
    }
    let summary_start = le_u64(&tail[9..17]);
    let summary_crc = le_u32(&tail[25..29]);
    if summary_start < 8 || summary_start > footer_at {
        return Ok(None);
    }
    if footer_at - summary_start > RECORD_LENGTH_LIMIT {
        return Ok(None);
    }
    let section = input.read_at(summary_start, footer_at - summary_start)?;
    if summary_crc != 0 {
        let mut h = crc32fast::Hasher::new();
        h.update(&section);
        h.update(&tail[..25]);
        if h.finalize() != summary_crc {
            return Ok(None);
        }
    }
    let mut summary = Summary {
        summary_start,
        ..Summary::default()
    };
    let mut rest = &section[..];
    while rest.len() >= 9 {
        let (opcode, n) = (rest[0], le_u64(&rest[1..9]));
        if n > (rest.len() - 9) as u64 {
            break;
        }
        let body = &rest[9..9 + n as usize];
        rest = &rest[9 + n as usize..];
        let Ok(record) = parse_top(opcode, body) else {
            continue;
        };
        match record {
            Record::ChunkIndex(c) => summary.starts.push(c.chunk_start_offset),
            Record::AttachmentIndex(a) => summary.starts.push(a.offset),
            Record::MetadataIndex(m) => summary.starts.push(m.offset),
            Record::Statistics(s) => summary.statistics = Some(s),
            r @ (Record::Schema { .. } | Record::Channel(_)) => {
                summary.records.push(r.into_owned())
            }
            _ => {}
        }
    }
    summary.starts.sort_unstable();
    summary.starts.dedup();
    Ok(Some(summary))
}

/// Whether a record that reading can go on from starts at `pos` (used after damage).
fn resumes_at(input: &mut Input<'_>, pos: u64) -> io::Result<bool> {
    let head = input.read_at(pos, 9)?;
    if head.len() < 9 {
        return Ok(false);
    }
    let (opcode, len) = (head[0], le_u64(&head[1..9]));
    if !matches!(
        opcode,
        op::CHUNK | op::ATTACHMENT | op::METADATA | op::DATA_END
    ) || !input.fits(pos, len)
    {
        return Ok(false);
    }
    if opcode == op::DATA_END {
        return Ok(len == 4);
    }
    if opcode == op::CHUNK {
        // The fixed header must add up before the body is read: times, size, a CRC (ours are
        // never 0, which means "none"), a known compression, and the compressed size.
        let fixed = input.read_at(pos + 9, len.min(40))?;
        if fixed.len() < 32 || le_u32(&fixed[24..28]) == 0 {
            return Ok(false);
        }
        let clen = u64::from(le_u32(&fixed[28..32]));
        if clen > 8 || len < 40 + clen {
            return Ok(false);
        }
    }
    let record = input.read_at(pos, 9 + len)?;
    if record.len() as u64 != 9 + len {
        return Ok(false);
    }
    Ok(match opcode {
        op::CHUNK => chunk_records(&record).is_ok(),
        op::ATTACHMENT => {
            matches!(parse_top(opcode, &record[9..]), Ok(Record::Attachment { crc, .. }) if crc != 0)
        }
        _ => parse_top(opcode, &record[9..]).is_ok(),
    })
}

/// The next offset after `from` where reading can go on: from the summary's indexes if
/// there are any, else by scanning.
fn resync(input: &mut Input<'_>, summary: Option<&Summary>, from: u64) -> io::Result<Option<u64>> {
    if let Some(s) = summary {
        let next = s.starts.iter().copied().find(|&o| o >= from);
        return Ok(Some(next.unwrap_or(s.summary_start)));
    }
    const WINDOW: u64 = 64 << 10;
    let mut at = from;
    loop {
        let window = input.read_at(at, WINDOW)?;
        if window.is_empty() {
            return Ok(None);
        }
        for (i, &b) in window.iter().enumerate() {
            if matches!(b, op::CHUNK | op::ATTACHMENT | op::METADATA | op::DATA_END)
                && resumes_at(input, at + i as u64)?
            {
                return Ok(Some(at + i as u64));
            }
        }
        at += window.len() as u64;
    }
}

/// Walks `inner` and hands every readable record (top-level, and those of intact chunks) to
/// `sink`; chunks and messages are never all in memory.
pub(super) fn walk(
    inner: &mut dyn ReadSeek,
    sink: &mut dyn FnMut(Record<'_>),
) -> Result<Walked, WalkError> {
    let mut magic = [0u8; 8];
    let mut got = 0;
    while got < magic.len() {
        match inner.read(&mut magic[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    if got < magic.len() || magic[..] != *mcap::MAGIC {
        return Err(WalkError::NotMcap);
    }
    // The length, where the file has one (a regular file or memory; not a pipe).
    let len = inner
        .seek(SeekFrom::End(0))
        .ok()
        .filter(|&l| l >= 8)
        .filter(|_| inner.seek(SeekFrom::Start(8)).is_ok());
    let mut input = Input { inner, at: 8, len };
    let summary = read_summary(&mut input)?;
    if let Some(s) = &summary {
        for r in &s.records {
            sink(clone_record(r));
        }
    }
    let mut out = Walked::default();
    let mut pos = 8u64;
    let mut in_summary = false;
    // The damage entry of the chunk whose message indexes are being read.
    let mut lost_chunk: Option<usize> = None;
    loop {
        if !in_summary && summary.as_ref().is_some_and(|s| pos >= s.summary_start) {
            in_summary = true;
        }
        let head = input.read_at(pos, 9)?;
        if head.len() < 9 {
            out.truncated = Some(match (head.is_empty(), in_summary) {
                (true, true) => "ends in the summary section (no footer)".to_string(),
                (true, false) => "ends without a footer".to_string(),
                (false, _) => format!("partial record header at byte {pos}"),
            });
            break;
        }
        let (opcode, len) = (head[0], le_u64(&head[1..9]));
        if opcode != op::MESSAGE_INDEX {
            lost_chunk = None;
        }
        if in_summary {
            if opcode == op::FOOTER && len == 20 {
                let tail = input.read_at(pos + 9 + 20, 8)?;
                out.complete = tail == mcap::MAGIC;
                if !out.complete {
                    out.truncated = Some("footer not followed by the closing magic".into());
                }
                break;
            }
            if !input.fits(pos, len) {
                out.truncated = Some(format!("bad record in the summary section at byte {pos}"));
                break;
            }
            pos += 9 + len;
            continue;
        }
        if opcode == op::CHUNK && len == u64::MAX {
            out.truncated = Some(format!(
                "the writer stopped inside the chunk at byte {pos} (its length was never written)"
            ));
            break;
        }
        let known = (op::HEADER..=op::DATA_END).contains(&opcode);
        if !known || !input.fits(pos, len) {
            let reason = format!("bad record header (opcode 0x{opcode:02X}, length {len})");
            match resync(&mut input, summary.as_ref(), pos + 1)? {
                Some(next) => {
                    out.damage.push(Damage {
                        offset: pos,
                        skipped_bytes: next - pos,
                        chunk: None,
                        reason,
                        messages_lost: None,
                    });
                    pos = next;
                    continue;
                }
                None => {
                    out.truncated =
                        Some(format!("{reason} at byte {pos}, nothing readable after it"));
                    break;
                }
            }
        }
        let record = input.read_at(pos, 9 + len)?;
        if record.len() as u64 != 9 + len {
            out.truncated = Some(format!("partial record at byte {pos}"));
            break;
        }
        let at = pos;
        pos += 9 + len;
        let body = &record[9..];
        match opcode {
            op::CHUNK => {
                out.chunks += 1;
                match chunk_records(&record) {
                    Ok(records) => records.into_iter().for_each(&mut *sink),
                    Err(reason) => {
                        lost_chunk = Some(out.damage.len());
                        out.damage.push(Damage {
                            offset: at,
                            skipped_bytes: 9 + len,
                            chunk: Some(out.chunks),
                            reason,
                            messages_lost: Some(0),
                        });
                    }
                }
            }
            op::MESSAGE_INDEX => {
                if let (Some(i), Ok(Record::MessageIndex(m))) =
                    (lost_chunk, parse_top(opcode, body))
                    && let Some(n) = out.damage[i].messages_lost.as_mut()
                {
                    *n += m.records.len() as u64;
                }
            }
            op::DATA_END => in_summary = true,
            op::FOOTER => {
                let tail = input.read_at(pos, 8)?;
                out.complete = tail == mcap::MAGIC;
                if !out.complete {
                    out.truncated = Some("footer not followed by the closing magic".into());
                }
                break;
            }
            op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::ATTACHMENT | op::METADATA => {
                match parse_top(opcode, body) {
                    Ok(r) => sink(r),
                    Err(e) => out.damage.push(Damage {
                        offset: at,
                        skipped_bytes: 9 + len,
                        chunk: None,
                        reason: format!("bad record (opcode 0x{opcode:02X}): {e}"),
                        messages_lost: Some(u64::from(opcode == op::MESSAGE)),
                    }),
                }
            }
            _ => {}
        }
    }
    out.summary = summary;
    Ok(out)
}

/// A copy of a schema or channel record (the only kinds the summary keeps).
fn clone_record(r: &Record<'static>) -> Record<'static> {
    match r {
        Record::Schema { header, data } => Record::Schema {
            header: header.clone(),
            data: data.clone(),
        },
        Record::Channel(c) => Record::Channel(c.clone()),
        _ => Record::Unknown {
            opcode: 0,
            data: std::borrow::Cow::Borrowed(&[]),
        },
    }
}
