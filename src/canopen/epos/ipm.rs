//! EPOS2 Interpolated Position Mode: the 0x20C1 PVT record and the 0x20C4 sub1 buffer status.

use crate::canopen::sdo::{i24_from_le, i24_to_le};
use std::fmt;

/// Largest velocity an INTEGER24 carries.
pub const PVT_VELOCITY_MAX_RPM: i32 = (1 << 23) - 1;
/// Largest segment time of the u8 time byte.
pub const PVT_TIME_MAX_MS: u32 = 255;

/// Why a PVT point cannot be a 0x20C1 record.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PvtError {
    #[error("PVT velocity {0} rpm outside the INTEGER24 range ±8388607")]
    VelocityOutOfRange(i32),
    #[error("PVT segment time {0} ms above 255 ms")]
    TimeOutOfRange(u32),
    #[error("PVT record of {0} bytes (8 expected)")]
    WrongLength(usize),
}

/// One 0x20C1 interpolation data record: bytes 0-3 position i32 (qc, absolute),
/// 4-6 velocity i24 (rpm), 7 time u8 (ms) — EPOS2 Firmware Specification 0x20C1.
/// `time_ms` is the duration of the segment that starts at this point; 0 ends the
/// trajectory (pkmctl's reading of the IPM application note; see [`super::DriveTrajectory`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PvtRecord {
    position_qc: i32,
    velocity_rpm: i32,
    time_ms: u8,
}

impl PvtRecord {
    pub fn new(position_qc: i32, velocity_rpm: i32, time_ms: u32) -> Result<PvtRecord, PvtError> {
        if velocity_rpm.unsigned_abs() > PVT_VELOCITY_MAX_RPM as u32 {
            return Err(PvtError::VelocityOutOfRange(velocity_rpm));
        }
        let time_ms = u8::try_from(time_ms).map_err(|_| PvtError::TimeOutOfRange(time_ms))?;
        Ok(PvtRecord {
            position_qc,
            velocity_rpm,
            time_ms,
        })
    }

    pub fn position_qc(&self) -> i32 {
        self.position_qc
    }
    pub fn velocity_rpm(&self) -> i32 {
        self.velocity_rpm
    }
    pub fn time_ms(&self) -> u8 {
        self.time_ms
    }

    pub fn to_bytes(&self) -> [u8; 8] {
        let p = self.position_qc.to_le_bytes();
        let v = i24_to_le(self.velocity_rpm).expect("checked in new");
        [p[0], p[1], p[2], p[3], v[0], v[1], v[2], self.time_ms]
    }

    /// The u64 value of 0x20C1 (little-endian of [`to_bytes`](Self::to_bytes)).
    pub fn to_u64(&self) -> u64 {
        u64::from_le_bytes(self.to_bytes())
    }

    pub fn from_bytes(b: &[u8]) -> Result<PvtRecord, PvtError> {
        let b: &[u8; 8] = b.try_into().map_err(|_| PvtError::WrongLength(b.len()))?;
        Ok(PvtRecord {
            position_qc: i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            velocity_rpm: i24_from_le(&[b[4], b[5], b[6]]),
            time_ms: b[7],
        })
    }
}

/// 0x20C4 sub1 interpolation buffer status (EPOS2 Firmware Specification).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BufferStatus(pub u16);

impl BufferStatus {
    fn bit(self, n: u8) -> bool {
        self.0 & (1 << n) != 0
    }
    pub fn underflow_warning(self) -> bool {
        self.bit(0)
    }
    pub fn overflow_warning(self) -> bool {
        self.bit(1)
    }
    pub fn velocity_warning(self) -> bool {
        self.bit(2)
    }
    pub fn acceleration_warning(self) -> bool {
        self.bit(3)
    }
    pub fn underflow_error(self) -> bool {
        self.bit(8)
    }
    pub fn overflow_error(self) -> bool {
        self.bit(9)
    }
    pub fn velocity_error(self) -> bool {
        self.bit(10)
    }
    pub fn acceleration_error(self) -> bool {
        self.bit(11)
    }
    /// Bits 8-13; any is an error (CANOPEN.md).
    pub fn error_bits(self) -> u16 {
        self.0 & 0x3F00
    }
    pub fn has_error(self) -> bool {
        self.error_bits() != 0
    }
    pub fn buffer_enabled(self) -> bool {
        self.bit(14)
    }
    pub fn ip_active(self) -> bool {
        self.bit(15)
    }
}

impl fmt::Display for BufferStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names = [
            (self.underflow_warning(), "underflow warning"),
            (self.overflow_warning(), "overflow warning"),
            (self.velocity_warning(), "velocity warning"),
            (self.acceleration_warning(), "acceleration warning"),
            (self.underflow_error(), "underflow error"),
            (self.overflow_error(), "overflow error"),
            (self.velocity_error(), "velocity error"),
            (self.acceleration_error(), "acceleration error"),
            (self.0 & 0x3000 != 0, "other error"),
            (self.buffer_enabled(), "enabled"),
            (self.ip_active(), "IP active"),
        ];
        write!(f, "0x{:04X}", self.0)?;
        let set: Vec<&str> = names.iter().filter(|(b, _)| *b).map(|(_, n)| *n).collect();
        if !set.is_empty() {
            write!(f, " ({})", set.join(", "))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Layout: EPOS2 Firmware Specification 0x20C1 / CANOPEN.md "EPOS2 Interpolated Position Mode".
    #[test]
    fn pvt_record_bytes_position_i32_velocity_i24_time_u8() {
        let r = PvtRecord::new(10_000, 1000, 10).unwrap();
        assert_eq!(
            r.to_bytes(),
            [0x10, 0x27, 0x00, 0x00, 0xE8, 0x03, 0x00, 0x0A]
        );
        let r = PvtRecord::new(-1, -2, 255).unwrap();
        assert_eq!(
            r.to_bytes(),
            [0xFF, 0xFF, 0xFF, 0xFF, 0xFE, 0xFF, 0xFF, 0xFF]
        );
        assert_eq!(r.to_u64(), 0xFFFF_FFFE_FFFF_FFFF);
        assert_eq!(PvtRecord::from_bytes(&r.to_bytes()), Ok(r));
    }

    #[test]
    fn pvt_record_range_errors() {
        assert!(PvtRecord::new(0, 8_388_607, 0).is_ok());
        assert!(PvtRecord::new(0, -8_388_607, 0).is_ok());
        assert_eq!(
            PvtRecord::new(0, 8_388_608, 1),
            Err(PvtError::VelocityOutOfRange(8_388_608))
        );
        assert_eq!(
            PvtRecord::new(0, i32::MIN, 1),
            Err(PvtError::VelocityOutOfRange(i32::MIN))
        );
        assert_eq!(
            PvtRecord::new(0, 0, 256),
            Err(PvtError::TimeOutOfRange(256))
        );
        assert_eq!(
            PvtRecord::from_bytes(&[0; 7]),
            Err(PvtError::WrongLength(7))
        );
    }

    #[test]
    fn buffer_status_bits_per_epos2_0x20c4() {
        let s = BufferStatus(0xC001);
        assert!(s.underflow_warning() && s.buffer_enabled() && s.ip_active());
        assert!(!s.overflow_warning() && !s.has_error());
        let e = BufferStatus(0x4100);
        assert!(e.underflow_error() && e.has_error() && !e.ip_active());
        assert!(
            BufferStatus(0x2000).has_error(),
            "bits 12-13 count as errors"
        );
        assert_eq!(BufferStatus(0x0A02).error_bits(), 0x0A00);
        assert_eq!(
            BufferStatus(0xC002).to_string(),
            "0xC002 (overflow warning, enabled, IP active)"
        );
    }
}
