//! Identity (0x1018) and the drive family (EPOS2 or EPOS4).
//!
//! Assumption, documented: pkmctl does not decide the family from 0x1018 sub2 product
//! codes (maxon publishes them per hardware variant and this code has no verified
//! table). The rig profile names the family and, optionally, the expected product
//! code; [`Identity::check`] compares. [`DriveFamily::from_ipm_probe`] gives an
//! independent check: an SDO upload of 0x20C4 sub1 succeeds on an EPOS2 and aborts with
//! 0x06020000 on an EPOS4, which has no IPM (CANOPEN.md, "EPOS4").

use crate::canopen::sdo::AbortCode;

/// CiA vendor id of maxon motor ag.
pub const MAXON_VENDOR_ID: u32 = 0x0000_00FB;

/// 0x1018 sub1-4.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Identity {
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    pub serial: u32,
}

/// The identity is not what the profile expects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum IdentityError {
    #[error("vendor id 0x{got:08X}, expected 0x{expected:08X} (maxon)")]
    Vendor { expected: u32, got: u32 },
    #[error("product code 0x{got:08X}, expected 0x{expected:08X}")]
    Product { expected: u32, got: u32 },
}

impl Identity {
    /// Checks the vendor is maxon and, if given, the product code.
    pub fn check(&self, expected_product: Option<u32>) -> Result<(), IdentityError> {
        if self.vendor_id != MAXON_VENDOR_ID {
            return Err(IdentityError::Vendor {
                expected: MAXON_VENDOR_ID,
                got: self.vendor_id,
            });
        }
        match expected_product {
            Some(p) if p != self.product_code => Err(IdentityError::Product {
                expected: p,
                got: self.product_code,
            }),
            _ => Ok(()),
        }
    }
}

/// Which trajectory interface a drive offers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DriveFamily {
    /// EPOS2: Interpolated Position Mode with PVT records.
    Epos2,
    /// EPOS4: cyclic synchronous position, one target per SYNC.
    Epos4,
}

impl DriveFamily {
    /// The family from the outcome of an SDO upload of 0x20C4 sub1; `None` if the
    /// outcome says nothing (any other abort).
    pub fn from_ipm_probe(result: Result<&[u8], AbortCode>) -> Option<DriveFamily> {
        match result {
            Ok(_) => Some(DriveFamily::Epos2),
            Err(AbortCode::NO_OBJECT) => Some(DriveFamily::Epos4),
            Err(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_check_wants_maxon_and_the_expected_product() {
        let id = Identity {
            vendor_id: 0xFB,
            product_code: 0x1234_0000,
            revision: 1,
            serial: 42,
        };
        assert_eq!(id.check(None), Ok(()));
        assert_eq!(id.check(Some(0x1234_0000)), Ok(()));
        assert!(matches!(
            id.check(Some(1)),
            Err(IdentityError::Product { .. })
        ));
        let other = Identity {
            vendor_id: 0x195,
            ..id
        };
        assert!(matches!(
            other.check(None),
            Err(IdentityError::Vendor { .. })
        ));
    }

    #[test]
    fn ipm_probe_tells_epos2_from_epos4() {
        assert_eq!(
            DriveFamily::from_ipm_probe(Ok(&[0, 0xC0])),
            Some(DriveFamily::Epos2)
        );
        assert_eq!(
            DriveFamily::from_ipm_probe(Err(AbortCode::NO_OBJECT)),
            Some(DriveFamily::Epos4)
        );
        assert_eq!(DriveFamily::from_ipm_probe(Err(AbortCode::TIMEOUT)), None);
    }
}
