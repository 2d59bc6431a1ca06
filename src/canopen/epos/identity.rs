//! Identity (0x1018).
//!
//! Assumption, documented: pkmctl does not decide the family from 0x1018 sub2 product
//! codes (maxon publishes them per hardware variant and this code has no verified
//! table). The rig profile names the family and, optionally, the expected product
//! code; [`Identity::check`] compares. [`DriveFamily::from_ipm_probe`](super::DriveFamily::from_ipm_probe)
//! gives an independent check of the family.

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
}
