//! The CAN 2.0A frame as pkmctl sees it: 11-bit identifier, 0-8 data bytes,
//! data, remote or error frames.

use std::fmt;

/// What kind of frame this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameKind {
    Data,
    /// Remote transmission request: `len` bytes requested, no payload.
    Remote,
    /// An error frame as reported by a controller (SocketCAN error class in `error`).
    Error(CanError),
}

/// Bus errors a controller can report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CanError {
    BusOff,
    ErrorPassive,
    ErrorWarning,
    NoAck,
    Other(u32),
}

impl fmt::Display for CanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CanError::BusOff => write!(f, "bus-off"),
            CanError::ErrorPassive => write!(f, "error passive"),
            CanError::ErrorWarning => write!(f, "error warning"),
            CanError::NoAck => write!(f, "no acknowledge"),
            CanError::Other(c) => write!(f, "bus error 0x{c:08X}"),
        }
    }
}

/// Why a frame cannot be built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("CAN id 0x{0:X} does not fit in 11 bits")]
    IdOutOfRange(u32),
    #[error("CAN frame of {0} data bytes (at most 8)")]
    TooLong(usize),
}

/// One CAN frame. Copy, fixed size: no allocation on the bus path.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: u16,
    len: u8,
    data: [u8; 8],
    kind: FrameKind,
}

impl Frame {
    /// A data frame; fails if the id exceeds 11 bits or there are more than 8 bytes.
    pub fn new(id: u32, data: &[u8]) -> Result<Frame, FrameError> {
        if id > 0x7FF {
            return Err(FrameError::IdOutOfRange(id));
        }
        if data.len() > 8 {
            return Err(FrameError::TooLong(data.len()));
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Ok(Frame {
            id: id as u16,
            len: data.len() as u8,
            data: buf,
            kind: FrameKind::Data,
        })
    }

    /// A data frame from protocol code whose id and length are known to be valid.
    /// Panics only on a programming error (id > 0x7FF or more than 8 bytes).
    pub fn data(id: u16, data: &[u8]) -> Frame {
        Frame::new(u32::from(id), data).expect("protocol frame within CAN limits")
    }

    /// A remote frame requesting `len` bytes.
    pub fn remote(id: u32, len: u8) -> Result<Frame, FrameError> {
        if id > 0x7FF {
            return Err(FrameError::IdOutOfRange(id));
        }
        if len > 8 {
            return Err(FrameError::TooLong(len as usize));
        }
        Ok(Frame {
            id: id as u16,
            len,
            data: [0; 8],
            kind: FrameKind::Remote,
        })
    }

    /// An error frame as a controller reports it.
    pub fn error(err: CanError) -> Frame {
        Frame {
            id: 0,
            len: 0,
            data: [0; 8],
            kind: FrameKind::Error(err),
        }
    }

    pub fn id(&self) -> u16 {
        self.id
    }
    /// Data length code (for a remote frame, the requested length).
    pub fn len(&self) -> usize {
        self.len as usize
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The payload (empty for remote and error frames).
    pub fn payload(&self) -> &[u8] {
        match self.kind {
            FrameKind::Data => &self.data[..self.len as usize],
            _ => &[],
        }
    }
    pub fn kind(&self) -> FrameKind {
        self.kind
    }
    pub fn is_remote(&self) -> bool {
        self.kind == FrameKind::Remote
    }
    /// The same frame with payload bit `bit` (0 = LSB of byte 0) inverted; for
    /// fault injection. A bit beyond the payload leaves the frame unchanged.
    pub fn with_bit_flipped(mut self, bit: usize) -> Frame {
        if self.kind == FrameKind::Data && bit < self.len as usize * 8 {
            self.data[bit / 8] ^= 1 << (bit % 8);
        }
        self
    }

    pub fn error_kind(&self) -> Option<CanError> {
        match self.kind {
            FrameKind::Error(e) => Some(e),
            _ => None,
        }
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump style: `581#4B 41 60 00 27 06`, `701#R1`, `ERR#bus-off`.
impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FrameKind::Data => {
                write!(f, "{:03X}#", self.id)?;
                for (i, b) in self.payload().iter().enumerate() {
                    if i > 0 {
                        write!(f, " ")?;
                    }
                    write!(f, "{b:02X}")?;
                }
                Ok(())
            }
            FrameKind::Remote => write!(f, "{:03X}#R{}", self.id, self.len),
            FrameKind::Error(e) => write!(f, "ERR#{e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_frame_rejects_12_bit_id_and_nine_bytes() {
        assert_eq!(Frame::new(0x800, &[]), Err(FrameError::IdOutOfRange(0x800)));
        assert_eq!(Frame::new(0x1, &[0; 9]), Err(FrameError::TooLong(9)));
    }

    #[test]
    fn display_is_candump_style() {
        let f = Frame::new(0x581, &[0x4B, 0x41, 0x60, 0x00, 0x27, 0x06]).unwrap();
        assert_eq!(f.to_string(), "581#4B 41 60 00 27 06");
        assert_eq!(Frame::remote(0x701, 1).unwrap().to_string(), "701#R1");
    }
}
