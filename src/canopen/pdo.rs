//! PDOs (CiA 301 §7.2.2): mapping descriptions, the SDO writes that configure a PDO,
//! bit-packed little-endian encoding and decoding, EPOS2 default COB-IDs.

use super::NodeId;
use crate::can::Frame;

/// Receive (master → drive) or transmit (drive → master).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PdoKind {
    Rpdo,
    Tpdo,
}

/// A PDO number 1..=512 (EPOS2 has 1..=4 of each).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PdoId {
    pub kind: PdoKind,
    pub number: u16,
}

impl PdoId {
    pub fn rpdo(number: u16) -> PdoId {
        PdoId {
            kind: PdoKind::Rpdo,
            number,
        }
    }
    pub fn tpdo(number: u16) -> PdoId {
        PdoId {
            kind: PdoKind::Tpdo,
            number,
        }
    }

    /// Communication parameter index: 0x1400 + n - 1 (RPDO), 0x1800 + n - 1 (TPDO).
    pub fn communication_index(self) -> u16 {
        let base = match self.kind {
            PdoKind::Rpdo => 0x1400,
            PdoKind::Tpdo => 0x1800,
        };
        base + self.number.saturating_sub(1)
    }

    /// Mapping parameter index: 0x1600 + n - 1 (RPDO), 0x1A00 + n - 1 (TPDO).
    pub fn mapping_index(self) -> u16 {
        self.communication_index() + 0x200
    }

    /// The EPOS2 (CiA 301 predefined connection set) COB-ID for PDOs 1-4:
    /// RPDO 0x200/0x300/0x400/0x500 + id, TPDO 0x180/0x280/0x380/0x480 + id.
    pub fn default_cob_id(self, node: NodeId) -> Option<u16> {
        if !(1..=4).contains(&self.number) {
            return None;
        }
        let base = match self.kind {
            PdoKind::Rpdo => 0x100,
            PdoKind::Tpdo => 0x080,
        };
        Some(base + 0x100 * self.number + u16::from(node.get()))
    }
}

/// One mapped object: `index << 16 | sub << 8 | bits` in 0x1600+n / 0x1A00+n.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MappingEntry {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl MappingEntry {
    pub const fn new(index: u16, sub: u8, bits: u8) -> MappingEntry {
        MappingEntry { index, sub, bits }
    }

    pub fn to_u32(self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.sub) << 8) | u32::from(self.bits)
    }

    pub fn from_u32(v: u32) -> MappingEntry {
        MappingEntry {
            index: (v >> 16) as u16,
            sub: (v >> 8) as u8,
            bits: v as u8,
        }
    }
}

/// Errors building a mapping or encoding/decoding a PDO.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PdoError {
    #[error("mapping of {0} bits exceeds the 64 bits of a PDO")]
    TooManyBits(u32),
    #[error("mapping has {0} entries (1..=8)")]
    EntryCount(usize),
    #[error("mapping entry 0x{index:04X}:{sub} has {bits} bits (1..=64)")]
    BadEntryWidth { index: u16, sub: u8, bits: u8 },
    #[error("{got} values given for a mapping of {expected} entries")]
    ValueCount { expected: usize, got: usize },
    #[error("value 0x{value:X} of 0x{index:04X}:{sub} does not fit in {bits} bits")]
    ValueTooWide {
        index: u16,
        sub: u8,
        bits: u8,
        value: u64,
    },
    #[error("PDO 0x{cob_id:03X} has {got} bytes, its mapping needs {expected}")]
    LengthMismatch {
        cob_id: u16,
        expected: usize,
        got: usize,
    },
}

/// The objects a PDO carries, in order (bit-packed from bit 0 of byte 0).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PdoMapping {
    entries: Vec<MappingEntry>,
}

impl PdoMapping {
    /// 1..=8 entries (EPOS2 limit), each 1..=64 bits, at most 64 bits in all.
    pub fn new(entries: Vec<MappingEntry>) -> Result<PdoMapping, PdoError> {
        if entries.is_empty() || entries.len() > 8 {
            return Err(PdoError::EntryCount(entries.len()));
        }
        if let Some(e) = entries.iter().find(|e| e.bits == 0 || e.bits > 64) {
            return Err(PdoError::BadEntryWidth {
                index: e.index,
                sub: e.sub,
                bits: e.bits,
            });
        }
        let total: u32 = entries.iter().map(|e| u32::from(e.bits)).sum();
        if total > 64 {
            return Err(PdoError::TooManyBits(total));
        }
        Ok(PdoMapping { entries })
    }

    pub fn entries(&self) -> &[MappingEntry] {
        &self.entries
    }

    pub fn bits(&self) -> u32 {
        self.entries.iter().map(|e| u32::from(e.bits)).sum()
    }

    /// Frame length in bytes.
    pub fn len_bytes(&self) -> usize {
        self.bits().div_ceil(8) as usize
    }

    /// Packs raw values (one per entry, two's complement for signed objects, see
    /// [`to_raw`]) little-endian from bit 0.
    pub fn encode(&self, values: &[u64]) -> Result<Vec<u8>, PdoError> {
        if values.len() != self.entries.len() {
            return Err(PdoError::ValueCount {
                expected: self.entries.len(),
                got: values.len(),
            });
        }
        let mut acc: u64 = 0;
        let mut shift = 0u32;
        for (e, &v) in self.entries.iter().zip(values) {
            if e.bits < 64 && v >> e.bits != 0 {
                return Err(PdoError::ValueTooWide {
                    index: e.index,
                    sub: e.sub,
                    bits: e.bits,
                    value: v,
                });
            }
            acc |= v << shift;
            shift += u32::from(e.bits);
        }
        Ok(acc.to_le_bytes()[..self.len_bytes()].to_vec())
    }

    /// The frame at `cob_id` carrying `values`.
    pub fn encode_frame(&self, cob_id: u16, values: &[u64]) -> Result<Frame, PdoError> {
        Ok(Frame::data(cob_id, &self.encode(values)?))
    }

    /// Unpacks raw values from a received PDO; the length must match the mapping
    /// exactly (a shorter PDO is what EPOS2 reports as EMCY 0x8210).
    pub fn decode(&self, frame: &Frame) -> Result<Vec<u64>, PdoError> {
        let p = frame.payload();
        if p.len() != self.len_bytes() {
            return Err(PdoError::LengthMismatch {
                cob_id: frame.id(),
                expected: self.len_bytes(),
                got: p.len(),
            });
        }
        let mut b = [0u8; 8];
        b[..p.len()].copy_from_slice(p);
        let acc = u64::from_le_bytes(b);
        let mut shift = 0u32;
        Ok(self
            .entries
            .iter()
            .map(|e| {
                let v = (acc >> shift) & mask(e.bits);
                shift += u32::from(e.bits);
                v
            })
            .collect())
    }
}

fn mask(bits: u8) -> u64 {
    if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

/// The raw `bits`-wide two's complement pattern of a signed value (for [`PdoMapping::encode`]).
pub fn to_raw(value: i64, bits: u8) -> u64 {
    (value as u64) & mask(bits)
}

/// Sign-extends a raw `bits`-wide value (from [`PdoMapping::decode`]).
pub fn sign_extend(raw: u64, bits: u8) -> i64 {
    if bits == 0 || bits >= 64 {
        return raw as i64;
    }
    let s = 64 - u32::from(bits);
    ((raw << s) as i64) >> s
}

/// One SDO write of a configuration sequence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SdoWrite {
    pub index: u16,
    pub sub: u8,
    pub data: Vec<u8>,
}

impl SdoWrite {
    fn new(index: u16, sub: u8, data: &[u8]) -> SdoWrite {
        SdoWrite {
            index,
            sub,
            data: data.to_vec(),
        }
    }
}

/// Transmission type values (CiA 301 §7.5.2.35).
pub mod transmission {
    /// Synchronous, acyclic.
    pub const SYNC_ACYCLIC: u8 = 0;
    /// Event-driven, manufacturer specific.
    pub const EVENT_MANUFACTURER: u8 = 254;
    /// Event-driven, device profile (EPOS2 IPM record RPDO).
    pub const EVENT_PROFILE: u8 = 255;
}

/// COB-ID bit 31: PDO not valid.
pub const COB_ID_INVALID: u32 = 1 << 31;

/// A complete PDO configuration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PdoConfig {
    pub pdo: PdoId,
    pub cob_id: u16,
    /// 0 acyclic sync, 1-240 every n SYNC, 254/255 event.
    pub transmission_type: u8,
    /// TPDO inhibit time in 100 µs units (written only for TPDOs).
    pub inhibit_time_100us: Option<u16>,
    /// TPDO event timer, ms (sub 5): the PDO is sent at least this often, so a lost frame
    /// is repeated. Written only for TPDOs.
    pub event_timer_ms: Option<u16>,
    pub mapping: PdoMapping,
}

impl PdoConfig {
    /// The SDO writes (in pre-operational) that install this configuration
    /// (CiA 301 §7.2.2.4, CANOPEN.md "PDO mapping"): invalidate the COB-ID (bit 31),
    /// transmission type, inhibit time (TPDO), count 0, entries, count, valid COB-ID.
    pub fn sdo_writes(&self) -> Vec<SdoWrite> {
        let comm = self.pdo.communication_index();
        let map = self.pdo.mapping_index();
        let cob = u32::from(self.cob_id);
        let mut w = vec![
            SdoWrite::new(comm, 1, &(cob | COB_ID_INVALID).to_le_bytes()),
            SdoWrite::new(comm, 2, &[self.transmission_type]),
        ];
        if let (PdoKind::Tpdo, Some(t)) = (self.pdo.kind, self.inhibit_time_100us) {
            w.push(SdoWrite::new(comm, 3, &t.to_le_bytes()));
        }
        if let (PdoKind::Tpdo, Some(t)) = (self.pdo.kind, self.event_timer_ms) {
            w.push(SdoWrite::new(comm, 5, &t.to_le_bytes()));
        }
        w.push(SdoWrite::new(map, 0, &[0]));
        for (i, e) in self.mapping.entries().iter().enumerate() {
            w.push(SdoWrite::new(map, i as u8 + 1, &e.to_u32().to_le_bytes()));
        }
        w.push(SdoWrite::new(map, 0, &[self.mapping.entries().len() as u8]));
        w.push(SdoWrite::new(comm, 1, &cob.to_le_bytes()));
        w
    }

    /// The single write that disables a PDO (COB-ID with bit 31 set).
    pub fn disable_write(pdo: PdoId, cob_id: u16) -> SdoWrite {
        SdoWrite::new(
            pdo.communication_index(),
            1,
            &(u32::from(cob_id) | COB_ID_INVALID).to_le_bytes(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::node;

    #[test]
    fn epos2_default_cob_ids_per_canopen_md() {
        let n = node(3);
        let r: Vec<_> = (1..=4)
            .map(|i| PdoId::rpdo(i).default_cob_id(n).unwrap())
            .collect();
        let t: Vec<_> = (1..=4)
            .map(|i| PdoId::tpdo(i).default_cob_id(n).unwrap())
            .collect();
        assert_eq!(r, [0x203, 0x303, 0x403, 0x503]);
        assert_eq!(t, [0x183, 0x283, 0x383, 0x483]);
        assert_eq!(PdoId::rpdo(5).default_cob_id(n), None);
        assert_eq!(PdoId::rpdo(2).communication_index(), 0x1401);
        assert_eq!(PdoId::tpdo(3).mapping_index(), 0x1A02);
    }

    #[test]
    fn mapping_entry_is_index_sub_bits_per_cia301() {
        // statusword 16 bit: 0x60410010
        assert_eq!(MappingEntry::new(0x6041, 0, 16).to_u32(), 0x6041_0010);
        // IPM buffer status 0x20C4 sub1 16 bit: 0x20C40110
        assert_eq!(
            MappingEntry::from_u32(0x20C4_0110),
            MappingEntry::new(0x20C4, 1, 16)
        );
    }

    #[test]
    fn tpdo_config_sequence_invalidate_type_inhibit_zero_entries_count_validate() {
        // TPDO2 of node 1: statusword + IPM buffer status, event driven, 1 ms inhibit
        let cfg = PdoConfig {
            pdo: PdoId::tpdo(2),
            cob_id: 0x281,
            transmission_type: transmission::EVENT_PROFILE,
            inhibit_time_100us: Some(10),
            event_timer_ms: None,
            mapping: PdoMapping::new(vec![
                MappingEntry::new(0x6041, 0, 16),
                MappingEntry::new(0x20C4, 1, 16),
            ])
            .unwrap(),
        };
        let w = cfg.sdo_writes();
        let got: Vec<(u16, u8, Vec<u8>)> =
            w.into_iter().map(|w| (w.index, w.sub, w.data)).collect();
        assert_eq!(
            got,
            vec![
                (0x1801, 1, vec![0x81, 0x02, 0x00, 0x80]),
                (0x1801, 2, vec![0xFF]),
                (0x1801, 3, vec![0x0A, 0x00]),
                (0x1A01, 0, vec![0x00]),
                (0x1A01, 1, vec![0x10, 0x00, 0x41, 0x60]),
                (0x1A01, 2, vec![0x10, 0x01, 0xC4, 0x20]),
                (0x1A01, 0, vec![0x02]),
                (0x1801, 1, vec![0x81, 0x02, 0x00, 0x00]),
            ]
        );
    }

    #[test]
    fn rpdo_config_writes_no_inhibit_time() {
        let cfg = PdoConfig {
            pdo: PdoId::rpdo(3),
            cob_id: 0x401,
            transmission_type: transmission::EVENT_PROFILE,
            inhibit_time_100us: Some(10),
            event_timer_ms: None,
            mapping: PdoMapping::new(vec![MappingEntry::new(0x20C1, 0, 64)]).unwrap(),
        };
        let w = cfg.sdo_writes();
        assert_eq!(w.len(), 6);
        assert!(w.iter().all(|w| w.sub != 3 || w.index != 0x1402));
        assert_eq!(w[3].data, [0x40, 0x00, 0xC1, 0x20]);
    }

    #[test]
    fn mapping_validation() {
        assert_eq!(PdoMapping::new(vec![]), Err(PdoError::EntryCount(0)));
        assert_eq!(
            PdoMapping::new(vec![MappingEntry::new(0x6064, 0, 32); 3]),
            Err(PdoError::TooManyBits(96))
        );
        assert!(matches!(
            PdoMapping::new(vec![MappingEntry::new(0x6064, 0, 0)]),
            Err(PdoError::BadEntryWidth { .. })
        ));
    }

    #[test]
    fn encode_decode_bit_packed_little_endian() {
        // statusword 0x0637, position -2 (i32), 1-bit flag, 7-bit value 0x55
        let m = PdoMapping::new(vec![
            MappingEntry::new(0x6041, 0, 16),
            MappingEntry::new(0x6064, 0, 32),
            MappingEntry::new(0x2000, 1, 1),
            MappingEntry::new(0x2000, 2, 7),
        ])
        .unwrap();
        assert_eq!(m.len_bytes(), 7);
        let values = [0x0637, to_raw(-2, 32), 1, 0x55];
        let f = m.encode_frame(0x181, &values).unwrap();
        // bits 48.. : flag at bit 48, 0x55 at bits 49-55 -> byte 6 = 0x55 << 1 | 1 = 0xAB
        assert_eq!(f.payload(), [0x37, 0x06, 0xFE, 0xFF, 0xFF, 0xFF, 0xAB]);
        let back = m.decode(&f).unwrap();
        assert_eq!(back, values);
        assert_eq!(sign_extend(back[1], 32), -2);
    }

    #[test]
    fn encode_decode_reject_mismatches() {
        let m = PdoMapping::new(vec![MappingEntry::new(0x6040, 0, 16)]).unwrap();
        assert_eq!(
            m.encode(&[1, 2]),
            Err(PdoError::ValueCount {
                expected: 1,
                got: 2
            })
        );
        assert!(matches!(
            m.encode(&[0x1_0000]),
            Err(PdoError::ValueTooWide { .. })
        ));
        assert_eq!(
            m.decode(&Frame::data(0x201, &[1])),
            Err(PdoError::LengthMismatch {
                cob_id: 0x201,
                expected: 2,
                got: 1
            })
        );
        assert!(m.decode(&Frame::data(0x201, &[1, 2, 3])).is_err());
        assert!(m.decode(&Frame::remote(0x201, 2).unwrap()).is_err());
        let full = PdoMapping::new(vec![MappingEntry::new(0x20C1, 0, 64)]).unwrap();
        assert_eq!(full.encode(&[u64::MAX]).unwrap(), [0xFF; 8]);
    }

    #[test]
    fn sign_extend_and_to_raw_are_inverse() {
        for (v, bits) in [
            (-1i64, 8u8),
            (-8_388_608, 24),
            (8_388_607, 24),
            (-4, 3),
            (i64::MIN, 64),
        ] {
            assert_eq!(sign_extend(to_raw(v, bits), bits), v);
        }
    }
}
