//! EMCY (CiA 301 §7.2.7): decoding the drives' emergency messages, with the maxon
//! EPOS2 error codes named (EPOS2 Firmware Specification, "Error Code Definition"),
//! and building them for the simulator.

use super::{NodeId, node_from_cob};
use crate::can::Frame;
use std::fmt;

/// EMCY COB-ID base: 0x080 + node id (0x080 itself is SYNC).
pub const EMCY_BASE: u16 = 0x080;

/// Error register 0x1001 bits (CiA 301 §7.5.2.2).
pub mod error_register {
    pub const GENERIC: u8 = 1 << 0;
    pub const CURRENT: u8 = 1 << 1;
    pub const VOLTAGE: u8 = 1 << 2;
    pub const TEMPERATURE: u8 = 1 << 3;
    pub const COMMUNICATION: u8 = 1 << 4;
    pub const DEVICE_PROFILE: u8 = 1 << 5;
    pub const MANUFACTURER: u8 = 1 << 7;
}

/// Selected EPOS2 error codes.
pub mod codes {
    pub const RESET: u16 = 0x0000;
    pub const GENERIC: u16 = 0x1000;
    pub const OVER_CURRENT: u16 = 0x2310;
    pub const OVER_VOLTAGE: u16 = 0x3210;
    pub const UNDER_VOLTAGE: u16 = 0x3220;
    pub const OVER_TEMPERATURE: u16 = 0x4210;
    pub const HEARTBEAT: u16 = 0x8130;
    pub const CAN_PASSIVE: u16 = 0x8120;
    pub const CAN_BUS_OFF: u16 = 0x81FD;
    pub const PDO_LENGTH: u16 = 0x8210;
    pub const FOLLOWING_ERROR: u16 = 0x8611;
    pub const NEGATIVE_LIMIT: u16 = 0xFF06;
    pub const POSITIVE_LIMIT: u16 = 0xFF07;
    pub const SOFTWARE_POSITION_LIMIT: u16 = 0xFF09;
    pub const IPM_BUFFER: u16 = 0xFF0C;
}

/// The name of an error code: the EPOS2 name if known, else the CiA 301 class
/// (table 21) from the high byte, else from the high nibble.
pub fn error_name(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset / no error",
        0x1000 => "generic error",
        0x2310 => "over-current error",
        0x3210 => "over-voltage error",
        0x3220 => "under-voltage error",
        0x4210 => "over-temperature error",
        0x5113 => "supply voltage (+5 V) too low",
        0x6100 => "internal software error",
        0x7320 => "position sensor error",
        0x8110 | 0x8111 => "CAN overrun error (objects lost)",
        0x8120 => "CAN passive mode error",
        0x8130 => "heartbeat / life guard error",
        0x8150 => "CAN transmit COB-ID collision",
        0x81FD => "CAN bus off",
        0x81FE => "CAN Rx queue overflow",
        0x81FF => "CAN Tx queue overflow",
        0x8210 => "CAN PDO length error",
        0x8611 => "following error",
        0xFF01 => "hall sensor error",
        0xFF02 => "index processing error",
        0xFF03 => "encoder resolution error",
        0xFF04 => "hall sensor not found error",
        0xFF06 => "negative limit switch error",
        0xFF07 => "positive limit switch error",
        0xFF08 => "hall angle detection error",
        0xFF09 => "software position limit error",
        0xFF0A => "position sensor breach",
        0xFF0B => "system overloaded",
        0xFF0C => "interpolated position mode error (IPM buffer)",
        0xFF0D => "auto-tuning identification error",
        c => class_name(c),
    }
}

fn class_name(code: u16) -> &'static str {
    match code >> 8 {
        0x00 => "no error",
        0x10 => "generic error",
        0x20 => "current error",
        0x21 => "current error, device input side",
        0x22 => "current error inside the device",
        0x23 => "current error, device output side",
        0x30 => "voltage error",
        0x31 => "mains voltage error",
        0x32 => "voltage error inside the device",
        0x33 => "output voltage error",
        0x40 => "temperature error",
        0x41 => "ambient temperature error",
        0x42 => "device temperature error",
        0x50 => "device hardware error",
        0x60 => "device software error",
        0x61 => "internal software error",
        0x62 => "user software error",
        0x63 => "data set error",
        0x70 => "additional modules error",
        0x80 => "monitoring error",
        0x81 => "communication error",
        0x82 => "protocol error",
        0x90 => "external error",
        0xF0 => "additional functions error",
        0xFF => "device specific error",
        _ => match code >> 12 {
            0x1 => "generic error",
            0x2 => "current error",
            0x3 => "voltage error",
            0x4 => "temperature error",
            0x5 => "device hardware error",
            0x6 => "device software error",
            0x7 => "additional modules error",
            0x8 => "monitoring error",
            0x9 => "external error",
            0xF => "device specific error",
            _ => "unknown error class",
        },
    }
}

/// One emergency message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Emergency {
    pub node: NodeId,
    pub code: u16,
    /// The error register 0x1001 at the time of the error.
    pub register: u8,
    /// Manufacturer-specific bytes 3-7.
    pub vendor: [u8; 5],
}

/// Why a frame is not an EMCY.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EmcyError {
    #[error("frame id 0x{0:03X} is not an EMCY COB-ID (0x081..=0x0FF)")]
    NotEmcy(u16),
    #[error("EMCY of node {node} has {len} data bytes (8 expected)")]
    WrongLength { node: NodeId, len: usize },
}

impl Emergency {
    pub fn new(node: NodeId, code: u16, register: u8) -> Emergency {
        Emergency {
            node,
            code,
            register,
            vendor: [0; 5],
        }
    }

    /// Decodes an EMCY frame (CiA 301 §7.2.7.3.1: code u16 LE, register, 5 vendor bytes).
    pub fn parse(frame: &Frame) -> Result<Emergency, EmcyError> {
        let node = node_from_cob(frame.id(), EMCY_BASE).ok_or(EmcyError::NotEmcy(frame.id()))?;
        let p = frame.payload();
        if p.len() != 8 {
            return Err(EmcyError::WrongLength { node, len: p.len() });
        }
        Ok(Emergency {
            node,
            code: u16::from_le_bytes([p[0], p[1]]),
            register: p[2],
            vendor: [p[3], p[4], p[5], p[6], p[7]],
        })
    }

    pub fn to_frame(&self) -> Frame {
        let c = self.code.to_le_bytes();
        let v = self.vendor;
        Frame::data(
            self.node.cob(EMCY_BASE),
            &[c[0], c[1], self.register, v[0], v[1], v[2], v[3], v[4]],
        )
    }

    /// Code 0x0000: the node's errors were cleared.
    pub fn is_reset(&self) -> bool {
        self.code == 0
    }

    pub fn name(&self) -> &'static str {
        error_name(self.code)
    }
}

impl fmt::Display for Emergency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "node {} EMCY 0x{:04X} {} (error register 0x{:02X})",
            self.node,
            self.code,
            self.name(),
            self.register
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::node;

    #[test]
    fn parses_following_error_emcy_per_cia301_7_2_7() {
        // 0x8611 following error from node 2; error register 0x21 = generic + device profile
        let f = Frame::data(0x082, &[0x11, 0x86, 0x21, 0, 0, 0, 0, 0]);
        let e = Emergency::parse(&f).unwrap();
        assert_eq!(e.node, node(2));
        assert_eq!(e.code, 0x8611);
        assert_eq!(e.register, 0x21);
        assert_eq!(e.name(), "following error");
        assert!(!e.is_reset());
        assert_eq!(
            e.to_string(),
            "node 2 EMCY 0x8611 following error (error register 0x21)"
        );
    }

    #[test]
    fn build_and_parse_round_trip_with_vendor_bytes() {
        let mut e = Emergency::new(node(6), codes::IPM_BUFFER, error_register::GENERIC);
        e.vendor = [1, 2, 3, 4, 5];
        let f = e.to_frame();
        assert_eq!(f.id(), 0x086);
        assert_eq!(f.payload(), [0x0C, 0xFF, 0x01, 1, 2, 3, 4, 5]);
        assert_eq!(Emergency::parse(&f), Ok(e));
    }

    #[test]
    fn reset_emcy_has_code_zero() {
        let e = Emergency::parse(&Frame::data(0x081, &[0; 8])).unwrap();
        assert!(e.is_reset());
        assert_eq!(e.name(), "error reset / no error");
    }

    #[test]
    fn rejects_sync_id_other_ids_and_short_payloads() {
        assert_eq!(
            Emergency::parse(&Frame::data(0x080, &[])),
            Err(EmcyError::NotEmcy(0x080))
        );
        assert_eq!(
            Emergency::parse(&Frame::data(0x181, &[0; 8])),
            Err(EmcyError::NotEmcy(0x181))
        );
        assert_eq!(
            Emergency::parse(&Frame::data(0x081, &[0x11, 0x86])),
            Err(EmcyError::WrongLength {
                node: node(1),
                len: 2
            })
        );
    }

    // Names: EPOS2 Firmware Specification, "Error Code Definition" (as listed in the brief).
    #[test]
    fn names_epos2_error_codes() {
        let expected = [
            (0x2310, "over-current error"),
            (0x3210, "over-voltage error"),
            (0x3220, "under-voltage error"),
            (0x4210, "over-temperature error"),
            (0x5113, "supply voltage (+5 V) too low"),
            (0x7320, "position sensor error"),
            (0x8111, "CAN overrun error (objects lost)"),
            (0x8120, "CAN passive mode error"),
            (0x8130, "heartbeat / life guard error"),
            (0x81FD, "CAN bus off"),
            (0x8210, "CAN PDO length error"),
            (0xFF06, "negative limit switch error"),
            (0xFF07, "positive limit switch error"),
            (0xFF09, "software position limit error"),
            (0xFF0C, "interpolated position mode error (IPM buffer)"),
            (0xFF0D, "auto-tuning identification error"),
        ];
        for (code, name) in expected {
            assert_eq!(error_name(code), name, "0x{code:04X}");
        }
    }

    #[test]
    fn unknown_codes_get_cia301_class_from_high_byte_then_nibble() {
        assert_eq!(error_name(0x2399), "current error, device output side");
        assert_eq!(error_name(0x8199), "communication error");
        assert_eq!(error_name(0xFF55), "device specific error");
        assert_eq!(error_name(0x5A00), "device hardware error");
        assert_eq!(error_name(0xA000), "unknown error class");
    }
}
