//! Sans-I/O Lawicel (slcan) codec: commands to the adapter as bytes, and the
//! adapter's byte stream decoded incrementally into events.
//!
//! pkmctl is an 11-bit (CAN 2.0A) application: extended `T`/`R` frames seen on
//! the bus decode into [`DecodeErrorKind::ExtendedFrame`], which the transport
//! skips (another system's traffic, not ours) and the hub relays verbatim.

use std::fmt;

use crate::can::{Frame, FrameKind};

/// Longest line the encoder writes: `T` + 8 id + dlc + 16 data + `\r`.
pub const MAX_LINE: usize = 27;
/// Longest line the decoder accepts (an extended frame with a 4-digit timestamp
/// is 30 bytes); longer lines are reported as garbage, never buffered without bound.
pub const MAX_INPUT_LINE: usize = 64;
/// The adapter's error reply.
pub const BEL: u8 = 0x07;

/// The nine Lawicel bitrates, `S0`..`S8`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Bitrate {
    B10k,
    B20k,
    B50k,
    B100k,
    B125k,
    B250k,
    B500k,
    B800k,
    B1M,
}

impl Bitrate {
    pub const ALL: [Bitrate; 9] = [
        Bitrate::B10k,
        Bitrate::B20k,
        Bitrate::B50k,
        Bitrate::B100k,
        Bitrate::B125k,
        Bitrate::B250k,
        Bitrate::B500k,
        Bitrate::B800k,
        Bitrate::B1M,
    ];
    pub const LIST: &'static str = "10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k, 1M";

    /// The digit after `S`.
    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn bits_per_s(self) -> u32 {
        [
            10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000,
        ][self as usize]
    }

    pub fn from_bits_per_s(bps: u32) -> Option<Bitrate> {
        Bitrate::ALL.into_iter().find(|b| b.bits_per_s() == bps)
    }

    /// `500000`, `500k`, `1M`, `1000k` (case-insensitive suffix).
    pub fn parse(s: &str) -> Option<Bitrate> {
        let s = s.trim();
        let (digits, scale) = match s.as_bytes().last()? {
            b'k' | b'K' => (&s[..s.len() - 1], 1_000),
            b'm' | b'M' => (&s[..s.len() - 1], 1_000_000),
            _ => (s, 1),
        };
        let n: u32 = digits.parse().ok()?;
        Bitrate::from_bits_per_s(n.checked_mul(scale)?)
    }
}

impl fmt::Display for Bitrate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.bits_per_s() {
            1_000_000 => write!(f, "1M"),
            b => write!(f, "{}k", b / 1000),
        }
    }
}

/// A command from host to adapter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    SetBitrate(Bitrate),
    Open,
    ListenOnly,
    Close,
    Transmit(Frame),
}

/// One encoded line, on the stack.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Line {
    buf: [u8; MAX_LINE],
    len: u8,
}

impl Line {
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len as usize]
    }

    fn push(&mut self, b: u8) {
        self.buf[self.len as usize] = b;
        self.len += 1;
    }

    fn push_hex(&mut self, value: u32, digits: u32) {
        for i in (0..digits).rev() {
            self.push(HEX[((value >> (4 * i)) & 0xF) as usize]);
        }
    }
}

impl fmt::Debug for Line {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "\"{}\"", self.as_bytes().escape_ascii())
    }
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("an error frame cannot be transmitted")]
    ErrorFrame,
}

/// Encode a command, `\r` included.
pub fn encode(cmd: &Command) -> Result<Line, EncodeError> {
    let mut line = Line {
        buf: [0; MAX_LINE],
        len: 0,
    };
    match cmd {
        Command::SetBitrate(b) => {
            line.push(b'S');
            line.push(b'0' + b.code());
        }
        Command::Open => line.push(b'O'),
        Command::ListenOnly => line.push(b'L'),
        Command::Close => line.push(b'C'),
        Command::Transmit(frame) => {
            match frame.kind() {
                FrameKind::Data => line.push(b't'),
                FrameKind::Remote => line.push(b'r'),
                FrameKind::Error(_) => return Err(EncodeError::ErrorFrame),
            }
            line.push_hex(u32::from(frame.id()), 3);
            line.push(b'0' + frame.len() as u8);
            for &b in frame.payload() {
                line.push_hex(u32::from(b), 2);
            }
        }
    }
    line.push(b'\r');
    Ok(line)
}

/// What the adapter said.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A received standard data or remote frame (`t`/`r`).
    Frame(Frame),
    /// A bare `\r`: the last command succeeded.
    Ack,
    /// `z\r`: a standard frame was queued for transmission.
    TransmitAck,
    /// `Z\r`: an extended frame was queued for transmission.
    TransmitAckExtended,
    /// BEL: the last command failed.
    Bell,
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("bad slcan line \"{line}\": {kind}")]
pub struct DecodeError {
    /// The offending line, escaped for printing (truncated if over-long).
    pub line: String,
    pub kind: DecodeErrorKind,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeErrorKind {
    #[error("line too short for a frame")]
    TooShort,
    #[error("not a hex digit at byte {at}")]
    BadHex { at: usize },
    #[error("data length code must be 0-8")]
    BadLength,
    #[error("{dlc} data bytes announced but {digits} hex digits follow")]
    LengthMismatch { dlc: u8, digits: usize },
    #[error("id 0x{0:X} does not fit in 11 bits")]
    IdOutOfRange(u32),
    #[error("extended (29-bit) frame 0x{id:08X}: pkmctl uses 11-bit ids only")]
    ExtendedFrame { id: u32 },
    #[error("line longer than {MAX_INPUT_LINE} bytes")]
    TooLong,
    #[error("unknown reply")]
    Unknown,
}

/// Incremental decoder of the adapter's stream: feed bytes, get events.
#[derive(Clone)]
pub struct Decoder {
    buf: [u8; MAX_INPUT_LINE],
    len: usize,
    overlong: bool,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder::new()
    }
}

impl Decoder {
    pub fn new() -> Decoder {
        Decoder {
            buf: [0; MAX_INPUT_LINE],
            len: 0,
            overlong: false,
        }
    }

    /// Feed one byte; an event or error completes on `\r` (or at once for BEL).
    pub fn push(&mut self, byte: u8) -> Option<Result<Event, DecodeError>> {
        match byte {
            b'\r' => {
                let result = if self.overlong {
                    Err(self.error(DecodeErrorKind::TooLong))
                } else {
                    parse_line(&self.buf[..self.len]).map_err(|kind| self.error(kind))
                };
                self.len = 0;
                self.overlong = false;
                Some(result)
            }
            // Some bridges end lines with "\r\n"; the newline carries nothing.
            b'\n' => None,
            BEL => Some(Ok(Event::Bell)),
            _ => {
                if self.len < MAX_INPUT_LINE {
                    self.buf[self.len] = byte;
                    self.len += 1;
                } else {
                    self.overlong = true;
                }
                None
            }
        }
    }

    /// Feed many bytes, calling `on_event` for each completed event or error.
    pub fn push_all(&mut self, bytes: &[u8], mut on_event: impl FnMut(Result<Event, DecodeError>)) {
        for &b in bytes {
            if let Some(e) = self.push(b) {
                on_event(e);
            }
        }
    }

    /// Bytes of an unfinished line held so far.
    pub fn pending(&self) -> usize {
        self.len
    }

    fn error(&self, kind: DecodeErrorKind) -> DecodeError {
        DecodeError {
            line: self.buf[..self.len].escape_ascii().to_string(),
            kind,
        }
    }
}

/// Decode one complete line from the adapter (without its `\r`).
pub fn parse_line(line: &[u8]) -> Result<Event, DecodeErrorKind> {
    let Some((&first, rest)) = line.split_first() else {
        return Ok(Event::Ack);
    };
    match first {
        b'z' if rest.is_empty() => Ok(Event::TransmitAck),
        b'Z' if rest.is_empty() => Ok(Event::TransmitAckExtended),
        b't' | b'r' => {
            let (id, dlc) = parse_header(rest, 3)?;
            if id > 0x7FF {
                return Err(DecodeErrorKind::IdOutOfRange(id));
            }
            let body = &rest[4..];
            if first == b'r' {
                // Optional 4-digit timestamp (adapter option `Z1`) after the header.
                check_tail(body, 0, dlc, 5)?;
                let frame = Frame::remote(id, dlc).map_err(|_| DecodeErrorKind::BadLength)?;
                return Ok(Event::Frame(frame));
            }
            check_tail(body, 2 * dlc as usize, dlc, 5)?;
            let mut data = [0u8; 8];
            for (i, byte) in data.iter_mut().take(dlc as usize).enumerate() {
                let at = 5 + 2 * i;
                *byte = (hex_digit(body[2 * i]).ok_or(DecodeErrorKind::BadHex { at })? << 4)
                    | hex_digit(body[2 * i + 1]).ok_or(DecodeErrorKind::BadHex { at: at + 1 })?;
            }
            let frame =
                Frame::new(id, &data[..dlc as usize]).map_err(|_| DecodeErrorKind::BadLength)?;
            Ok(Event::Frame(frame))
        }
        b'T' | b'R' => {
            let (id, dlc) = parse_header(rest, 8)?;
            let data_digits = if first == b'T' { 2 * dlc as usize } else { 0 };
            check_tail(&rest[9..], data_digits, dlc, 10)?;
            Err(DecodeErrorKind::ExtendedFrame { id })
        }
        _ => Err(DecodeErrorKind::Unknown),
    }
}

/// `id_digits` hex id then one dlc digit; offsets in errors count the type letter.
fn parse_header(rest: &[u8], id_digits: usize) -> Result<(u32, u8), DecodeErrorKind> {
    if rest.len() < id_digits + 1 {
        return Err(DecodeErrorKind::TooShort);
    }
    let mut id = 0u32;
    for (i, &c) in rest[..id_digits].iter().enumerate() {
        id = (id << 4) | u32::from(hex_digit(c).ok_or(DecodeErrorKind::BadHex { at: i + 1 })?);
    }
    let dlc = match rest[id_digits] {
        c @ b'0'..=b'8' => c - b'0',
        _ => return Err(DecodeErrorKind::BadLength),
    };
    Ok((id, dlc))
}

/// The body after the header must be exactly the data digits, optionally
/// followed by a 4-digit timestamp; every byte must be hex.
fn check_tail(
    body: &[u8],
    data_digits: usize,
    dlc: u8,
    offset: usize,
) -> Result<(), DecodeErrorKind> {
    if body.len() != data_digits && body.len() != data_digits + 4 {
        return Err(DecodeErrorKind::LengthMismatch {
            dlc,
            digits: body.len(),
        });
    }
    match body.iter().position(|&c| hex_digit(c).is_none()) {
        Some(i) => Err(DecodeErrorKind::BadHex { at: offset + i }),
        None => Ok(()),
    }
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn enc(cmd: Command) -> Vec<u8> {
        encode(&cmd).unwrap().as_bytes().to_vec()
    }

    fn decode(bytes: &[u8]) -> Vec<Result<Event, DecodeError>> {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        d.push_all(bytes, |e| out.push(e));
        out
    }

    fn err(line: &str, kind: DecodeErrorKind) -> Result<Event, DecodeError> {
        Err(DecodeError {
            line: line.into(),
            kind,
        })
    }

    #[test]
    fn bitrate_commands_are_s0_to_s8() {
        let lines: Vec<Vec<u8>> = Bitrate::ALL
            .iter()
            .map(|&b| enc(Command::SetBitrate(b)))
            .collect();
        let expected: Vec<Vec<u8>> = (0..9).map(|n| format!("S{n}\r").into_bytes()).collect();
        assert_eq!(lines, expected);
        assert_eq!(Bitrate::B10k.bits_per_s(), 10_000);
        assert_eq!(Bitrate::B800k.bits_per_s(), 800_000);
        assert_eq!(Bitrate::parse("1M"), Some(Bitrate::B1M));
        assert_eq!(Bitrate::parse("1000k"), Some(Bitrate::B1M));
        assert_eq!(Bitrate::parse("250000"), Some(Bitrate::B250k));
        assert_eq!(Bitrate::parse("300k"), None);
        assert_eq!(Bitrate::parse("99999999999M"), None);
        assert_eq!(Bitrate::parse(""), None);
        assert_eq!(Bitrate::B125k.to_string(), "125k");
    }

    #[test]
    fn open_close_listen_commands() {
        assert_eq!(enc(Command::Open), b"O\r");
        assert_eq!(enc(Command::Close), b"C\r");
        assert_eq!(enc(Command::ListenOnly), b"L\r");
    }

    #[test]
    fn transmit_encodes_standard_data_and_remote_frames() {
        // SDO upload request of 0x6041 to node 1, as in CiA 301.
        let sdo = Frame::data(0x601, &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
        assert_eq!(enc(Command::Transmit(sdo)), b"t60184041600000000000\r");
        assert_eq!(enc(Command::Transmit(Frame::data(0x080, &[]))), b"t0800\r");
        assert_eq!(
            enc(Command::Transmit(Frame::data(0x7FF, &[0xAB]))),
            b"t7FF1AB\r"
        );
        assert_eq!(
            enc(Command::Transmit(Frame::remote(0x701, 1).unwrap())),
            b"r7011\r"
        );
        assert_eq!(
            encode(&Command::Transmit(Frame::error(
                crate::can::CanError::BusOff
            ))),
            Err(EncodeError::ErrorFrame)
        );
    }

    #[test]
    fn decoder_yields_frames_and_acks_across_split_reads() {
        let stream = b"t18124DD2\rz\r\rZ\rr7011\r\x07t0800\r";
        let expected = vec![
            Ok(Event::Frame(Frame::data(0x181, &[0x4D, 0xD2]))),
            Ok(Event::TransmitAck),
            Ok(Event::Ack),
            Ok(Event::TransmitAckExtended),
            Ok(Event::Frame(Frame::remote(0x701, 1).unwrap())),
            Ok(Event::Bell),
            Ok(Event::Frame(Frame::data(0x080, &[]))),
        ];
        assert_eq!(decode(stream), expected);
        // The same stream one byte at a time gives the same events.
        let mut d = Decoder::new();
        let one_by_one: Vec<_> = stream.iter().filter_map(|&b| d.push(b)).collect();
        assert_eq!(one_by_one, expected);
        assert_eq!(d.pending(), 0);
    }

    #[test]
    fn decoder_accepts_lowercase_hex_crlf_and_timestamps() {
        assert_eq!(
            decode(b"t1a11ff\r\n"),
            vec![Ok(Event::Frame(Frame::data(0x1A1, &[0xFF])))]
        );
        // Adapters with timestamps on (`Z1`) append 4 hex digits of milliseconds.
        assert_eq!(
            decode(b"t1812ABCD1234\rr70111234\r"),
            vec![
                Ok(Event::Frame(Frame::data(0x181, &[0xAB, 0xCD]))),
                Ok(Event::Frame(Frame::remote(0x701, 1).unwrap())),
            ]
        );
    }

    #[test]
    fn bad_lines_are_typed_errors_naming_the_line() {
        assert_eq!(
            decode(b"t12\r"),
            vec![err("t12", DecodeErrorKind::TooShort)]
        );
        assert_eq!(
            decode(b"t1G10\r"),
            vec![err("t1G10", DecodeErrorKind::BadHex { at: 2 })]
        );
        assert_eq!(
            decode(b"t1819\r"),
            vec![err("t1819", DecodeErrorKind::BadLength)]
        );
        assert_eq!(
            decode(b"t18120\r"),
            vec![err(
                "t18120",
                DecodeErrorKind::LengthMismatch { dlc: 2, digits: 1 }
            )]
        );
        assert_eq!(
            decode(b"t80000\r"),
            vec![err("t80000", DecodeErrorKind::IdOutOfRange(0x800))]
        );
        assert_eq!(
            decode(b"t1811x0\r"),
            vec![err("t1811x0", DecodeErrorKind::BadHex { at: 5 })]
        );
        assert_eq!(
            decode(b"hello\r"),
            vec![err("hello", DecodeErrorKind::Unknown)]
        );
        assert_eq!(
            decode(b"\xff\x00\r"),
            vec![err("\\xff\\x00", DecodeErrorKind::Unknown)]
        );
        let msg = decode(b"t12\r").remove(0).unwrap_err().to_string();
        assert_eq!(msg, "bad slcan line \"t12\": line too short for a frame");
    }

    #[test]
    fn extended_frames_are_reported_not_decoded() {
        assert_eq!(
            decode(b"T1234567821122\rR123456780\r"),
            vec![
                err(
                    "T1234567821122",
                    DecodeErrorKind::ExtendedFrame { id: 0x1234_5678 }
                ),
                err(
                    "R123456780",
                    DecodeErrorKind::ExtendedFrame { id: 0x1234_5678 }
                ),
            ]
        );
    }

    #[test]
    fn overlong_garbage_is_one_error_and_the_decoder_recovers() {
        let mut stream = vec![b'x'; 1000];
        stream.extend_from_slice(b"\rt0800\r");
        let out = decode(&stream);
        assert_eq!(out.len(), 2);
        let e = out[0].clone().unwrap_err();
        assert_eq!(
            (e.kind, e.line.len()),
            (DecodeErrorKind::TooLong, MAX_INPUT_LINE)
        );
        assert_eq!(out[1], Ok(Event::Frame(Frame::data(0x080, &[]))));
    }

    proptest::proptest! {
        #[test]
        fn any_bytes_decode_without_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..512)) {
            let mut d = Decoder::new();
            d.push_all(&bytes, |_| {});
            proptest::prop_assert!(d.pending() <= MAX_INPUT_LINE);
        }

        #[test]
        fn every_standard_frame_round_trips(id in 0u16..=0x7FF, data in proptest::collection::vec(proptest::num::u8::ANY, 0..=8), remote: bool) {
            let frame = if remote {
                Frame::remote(u32::from(id), data.len() as u8).unwrap()
            } else {
                Frame::data(id, &data)
            };
            let line = encode(&Command::Transmit(frame)).unwrap();
            proptest::prop_assert_eq!(decode(line.as_bytes()), vec![Ok(Event::Frame(frame))]);
        }
    }
}
