//! SDO abort codes (CiA 301 §7.2.4.3.17, table 22) and the maxon EPOS2 specific ones.

use std::fmt;

/// An SDO abort code. `Display`: `0x06020000: object does not exist in the object dictionary`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AbortCode(pub u32);

impl AbortCode {
    pub const TOGGLE_BIT: AbortCode = AbortCode(0x0503_0000);
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    pub const BAD_COMMAND: AbortCode = AbortCode(0x0504_0001);
    pub const INVALID_BLOCK_SIZE: AbortCode = AbortCode(0x0504_0002);
    pub const INVALID_SEQUENCE: AbortCode = AbortCode(0x0504_0003);
    pub const CRC_ERROR: AbortCode = AbortCode(0x0504_0004);
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    pub const UNSUPPORTED_ACCESS: AbortCode = AbortCode(0x0601_0000);
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    pub const NOT_MAPPABLE: AbortCode = AbortCode(0x0604_0041);
    pub const PDO_LENGTH: AbortCode = AbortCode(0x0604_0042);
    pub const INCOMPATIBLE_PARAMETER: AbortCode = AbortCode(0x0604_0043);
    pub const INTERNAL_INCOMPATIBILITY: AbortCode = AbortCode(0x0604_0047);
    pub const HARDWARE_ERROR: AbortCode = AbortCode(0x0606_0000);
    pub const LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    pub const LENGTH_TOO_HIGH: AbortCode = AbortCode(0x0607_0012);
    pub const LENGTH_TOO_LOW: AbortCode = AbortCode(0x0607_0013);
    pub const NO_SUBINDEX: AbortCode = AbortCode(0x0609_0011);
    pub const INVALID_VALUE: AbortCode = AbortCode(0x0609_0030);
    pub const VALUE_TOO_HIGH: AbortCode = AbortCode(0x0609_0031);
    pub const VALUE_TOO_LOW: AbortCode = AbortCode(0x0609_0032);
    pub const MAX_BELOW_MIN: AbortCode = AbortCode(0x0609_0036);
    pub const RESOURCE_NOT_AVAILABLE: AbortCode = AbortCode(0x060A_0023);
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    pub const STORE: AbortCode = AbortCode(0x0800_0020);
    pub const STORE_LOCAL_CONTROL: AbortCode = AbortCode(0x0800_0021);
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);
    pub const NO_DICTIONARY: AbortCode = AbortCode(0x0800_0023);
    pub const NO_DATA: AbortCode = AbortCode(0x0800_0024);
    // maxon EPOS2 Firmware Specification, "SDO abort codes" (vendor range >= 0x0F000000).
    pub const EPOS_WRONG_NMT_STATE: AbortCode = AbortCode(0x0F00_FFC0);
    pub const EPOS_ILLEGAL_COMMAND: AbortCode = AbortCode(0x0F00_FFBF);
    pub const EPOS_PASSWORD_INCORRECT: AbortCode = AbortCode(0x0F00_FFBE);
    pub const EPOS_NOT_IN_SERVICE_MODE: AbortCode = AbortCode(0x0F00_FFBC);
    pub const EPOS_WRONG_CAN_ID: AbortCode = AbortCode(0x0F00_FFB9);

    /// What the code means; unknown codes are described by their range.
    pub fn description(self) -> &'static str {
        match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write only object",
            0x0601_0002 => "attempt to write a read only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => {
                "the number and length of the objects to be mapped would exceed PDO length"
            }
            0x0604_0043 => "general parameter incompatibility reason",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "invalid value for parameter",
            0x0609_0031 => "value of parameter written too high",
            0x0609_0032 => "value of parameter written too low",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => {
                "data cannot be transferred or stored to the application because of local control"
            }
            0x0800_0022 => {
                "data cannot be transferred or stored to the application because of the present device state"
            }
            0x0800_0023 => {
                "object dictionary dynamic generation fails or no object dictionary is present"
            }
            0x0800_0024 => "no data available",
            0x0F00_FFC0 => "maxon: device is in wrong NMT state",
            0x0F00_FFBF => "maxon: illegal command",
            0x0F00_FFBE => "maxon: password incorrect",
            0x0F00_FFBC => "maxon: device is not in service mode",
            0x0F00_FFB9 => "maxon: wrong CAN id",
            c if c >= 0x0F00_0000 => "maxon: manufacturer-specific abort",
            _ => "unknown abort code",
        }
    }
}

impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:08X}: {}", self.0, self.description())
    }
}

impl std::error::Error for AbortCode {}
