//! The object dictionary of a simulated EPOS2 or EPOS4 (CANOPEN.md), with its power-on
//! defaults, and the write hook that refuses what a drive refuses. What differs between
//! the families (which objects exist, where actual values and homing parameters live,
//! which modes and homing methods the firmware takes) comes from
//! [`DriveFamily::firmware`]; this module only builds from it.

use crate::canopen::pdo::MappingEntry;
use crate::canopen::sdo::{AbortCode, Access, DataType, Entry, ObjectDictionary};
use crate::canopen::{NodeId, epos::objects as obj};
use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

pub use crate::canopen::epos::DriveFamily;

/// 0x1000: CiA 402 servo drive.
pub const DEVICE_TYPE_VALUE: u32 = 0x0002_0192;
/// 0x1018 sub2 of the simulated drives. Invented values (see `canopen::epos::identity`:
/// pkmctl does not decide the family from product codes).
pub const PRODUCT_CODE_EPOS2: u32 = 0x0000_2000;
pub const PRODUCT_CODE_EPOS4: u32 = 0x0000_4000;
const PRODUCT_CODES: [(DriveFamily, u32); 2] = [
    (DriveFamily::Epos2, PRODUCT_CODE_EPOS2),
    (DriveFamily::Epos4, PRODUCT_CODE_EPOS4),
];
/// The modes the simulated drives implement (profile position holds its position).
const SIMULATED_MODES: [i8; 5] = [1, 3, 6, 7, 8];
/// IPM buffer depth (0x60C4 sub1).
pub const IPM_BUFFER_SIZE: usize = 64;

/// Per-drive values the defaults depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdParams {
    pub node: NodeId,
    pub family: DriveFamily,
    /// 0x1018 sub1 (maxon unless a test wants another maker).
    pub vendor_id: u32,
    /// Encoder pulses per motor turn (0x2210 sub1); qc = 4 x encoder pulses.
    pub encoder_pulses: u32,
    /// 0x6065 default, qc.
    pub following_error_window_qc: u32,
    /// 0x6076 rated torque at the motor shaft, mN.m (where the family has it).
    pub rated_torque_mnm: u32,
}

/// An integer entry of `bits` (8, 16 or 32), signed or not, holding `value`.
fn integer(bits: u8, signed: bool, access: Access, value: i64) -> Entry {
    let dt = match (bits, signed) {
        (8, true) => DataType::I8,
        (8, false) => DataType::U8,
        (16, true) => DataType::I16,
        (16, false) => DataType::U16,
        (32, false) => DataType::U32,
        _ => DataType::I32,
    };
    Entry::new(dt, access, &value.to_le_bytes()[..usize::from(bits / 8)])
}

fn e(dt: DataType, access: Access, v: &[u8]) -> Entry {
    Entry::new(dt, access, v)
}

/// Builds the power-on object dictionary. `ipm_enabled` is shared with the drive so the
/// hook can refuse PVT records while the buffer is disabled.
pub fn build(p: &OdParams, ipm_enabled: Arc<AtomicBool>) -> ObjectDictionary {
    use Access::*;
    use DataType::*;
    let id = p.node.get();
    let id16 = u16::from(id);
    let fw = p.family.firmware();
    let has_mode = |m: i8| fw.modes.contains(&m);
    let mut od = ObjectDictionary::new();
    od.insert(
        obj::DEVICE_TYPE,
        0,
        e(U32, Const, &DEVICE_TYPE_VALUE.to_le_bytes()),
    );
    od.insert(obj::ERROR_REGISTER, 0, e(U8, ReadOnly, &[0]).mappable());
    let name = format!("{} (pkmctl sim)", fw.name);
    od.insert(
        obj::DEVICE_NAME,
        0,
        e(VisibleString, Const, name.as_bytes()),
    );
    od.insert(obj::CONSUMER_HEARTBEAT_TIME, 0, e(U8, ReadOnly, &[4]));
    for sub in 1..=4 {
        od.insert(
            obj::CONSUMER_HEARTBEAT_TIME,
            sub,
            Entry::zeroed(U32, ReadWrite),
        );
    }
    od.insert(
        obj::PRODUCER_HEARTBEAT_TIME,
        0,
        Entry::zeroed(U16, ReadWrite),
    );
    let product = PRODUCT_CODES
        .iter()
        .find(|(f, _)| *f == p.family)
        .map_or(0, |&(_, c)| c);
    od.insert(obj::IDENTITY, 0, e(U8, Const, &[4]));
    od.insert(obj::IDENTITY, 1, e(U32, Const, &p.vendor_id.to_le_bytes()));
    od.insert(obj::IDENTITY, 2, e(U32, Const, &product.to_le_bytes()));
    od.insert(
        obj::IDENTITY,
        3,
        e(U32, Const, &0x0001_0000u32.to_le_bytes()),
    );
    od.insert(
        obj::IDENTITY,
        4,
        e(U32, Const, &u32::from(id).to_le_bytes()),
    );

    // PDOs: EPOS2 defaults (CANOPEN.md): RPDO1-4 at 0x200/0x300/0x400/0x500 + id, TPDO1
    // valid at 0x180 + id, TPDO2-4 disabled.
    let trajectory = p.family.trajectory_rpdo().0;
    let rpdo_maps: [&[MappingEntry]; 4] = [
        &[MappingEntry::new(obj::CONTROLWORD, 0, 16)],
        &[
            MappingEntry::new(obj::CONTROLWORD, 0, 16),
            MappingEntry::new(obj::MODES_OF_OPERATION, 0, 8),
        ],
        &[
            MappingEntry::new(obj::CONTROLWORD, 0, 16),
            MappingEntry::new(obj::TARGET_VELOCITY, 0, 32),
        ],
        // The family's trajectory object.
        &trajectory,
    ];
    for (n, map) in rpdo_maps.iter().enumerate() {
        let n16 = n as u16;
        let cob = u32::from(0x200 + 0x100 * n16 + id16);
        od.insert(0x1400 + n16, 0, e(U8, ReadOnly, &[2]));
        od.insert(0x1400 + n16, 1, e(U32, ReadWrite, &cob.to_le_bytes()));
        od.insert(0x1400 + n16, 2, e(U8, ReadWrite, &[255]));
        insert_mapping(&mut od, 0x1600 + n16, map);
    }
    let tpdo_maps: [&[MappingEntry]; 4] = [
        &[MappingEntry::new(obj::STATUSWORD, 0, 16)],
        &[
            MappingEntry::new(obj::STATUSWORD, 0, 16),
            MappingEntry::new(obj::POSITION_ACTUAL, 0, 32),
        ],
        &[
            MappingEntry::new(obj::STATUSWORD, 0, 16),
            MappingEntry::new(obj::VELOCITY_ACTUAL, 0, 32),
        ],
        &[
            MappingEntry::new(obj::POSITION_ACTUAL, 0, 32),
            fw.actual.current,
        ],
    ];
    for (n, map) in tpdo_maps.iter().enumerate() {
        let n16 = n as u16;
        let mut cob = u32::from(0x180 + 0x100 * n16 + id16);
        if n > 0 {
            cob |= 1 << 31;
        }
        let ttype: u8 = if n == 0 { 255 } else { 1 };
        od.insert(0x1800 + n16, 0, e(U8, ReadOnly, &[5]));
        od.insert(0x1800 + n16, 1, e(U32, ReadWrite, &cob.to_le_bytes()));
        od.insert(0x1800 + n16, 2, e(U8, ReadWrite, &[ttype]));
        od.insert(0x1800 + n16, 3, Entry::zeroed(U16, ReadWrite));
        od.insert(0x1800 + n16, 5, Entry::zeroed(U16, ReadWrite));
        insert_mapping(&mut od, 0x1A00 + n16, map);
    }

    // CiA 402.
    od.insert(
        obj::ABORT_CONNECTION_OPTION,
        0,
        e(I16, ReadWrite, &fw.abort_connection_default.to_le_bytes()),
    );
    od.insert(
        obj::CONTROLWORD,
        0,
        Entry::zeroed(U16, ReadWrite).mappable(),
    );
    od.insert(obj::STATUSWORD, 0, Entry::zeroed(U16, ReadOnly).mappable());
    od.insert(
        obj::MODES_OF_OPERATION,
        0,
        Entry::zeroed(I8, ReadWrite).mappable(),
    );
    od.insert(
        obj::MODES_OF_OPERATION_DISPLAY,
        0,
        Entry::zeroed(I8, ReadOnly).mappable(),
    );
    od.insert(
        obj::POSITION_ACTUAL,
        0,
        Entry::zeroed(I32, ReadOnly).mappable(),
    );
    od.insert(
        obj::VELOCITY_ACTUAL,
        0,
        Entry::zeroed(I32, ReadOnly).mappable(),
    );
    let actual = fw.actual;
    let values = [
        actual.current,
        actual.current_averaged,
        actual.following_error,
        actual.velocity_averaged,
    ];
    for m in values.iter().chain(&actual.torque) {
        od.insert(
            m.index,
            m.sub,
            integer(m.bits, true, ReadOnly, 0).mappable(),
        );
        // A record (0x30D1, 0x30D3) has its sub 0: the highest sub-index.
        if m.sub > 0 && od.entry(m.index, 0).is_none() {
            od.insert(m.index, 0, e(U8, ReadOnly, &[2]));
        }
    }
    let few = p.following_error_window_qc.to_le_bytes();
    od.insert(
        obj::FOLLOWING_ERROR_WINDOW,
        0,
        e(U32, ReadWrite, &few).mappable(),
    );
    od.insert(obj::SOFTWARE_POSITION_LIMIT, 0, e(U8, ReadOnly, &[2]));
    od.insert(
        obj::SOFTWARE_POSITION_LIMIT,
        1,
        e(I32, ReadWrite, &i32::MIN.to_le_bytes()),
    );
    od.insert(
        obj::SOFTWARE_POSITION_LIMIT,
        2,
        e(I32, ReadWrite, &i32::MAX.to_le_bytes()),
    );
    let u32v = |v: u32| v.to_le_bytes();
    od.insert(
        obj::MAX_PROFILE_VELOCITY,
        0,
        e(U32, ReadWrite, &u32v(25_000)).mappable(),
    );
    od.insert(
        obj::PROFILE_ACCELERATION,
        0,
        e(U32, ReadWrite, &u32v(10_000)).mappable(),
    );
    od.insert(
        obj::PROFILE_DECELERATION,
        0,
        e(U32, ReadWrite, &u32v(10_000)).mappable(),
    );
    od.insert(
        obj::QUICK_STOP_DECELERATION,
        0,
        e(U32, ReadWrite, &u32v(10_000)).mappable(),
    );
    od.insert(
        obj::TARGET_VELOCITY,
        0,
        Entry::zeroed(I32, ReadWrite).mappable(),
    );
    // Homing.
    od.insert(obj::HOMING_METHOD, 0, e(I8, ReadWrite, &[7]).mappable());
    od.insert(obj::HOMING_SPEEDS, 0, e(U8, ReadOnly, &[2]));
    od.insert(obj::HOMING_SPEEDS, 1, e(U32, ReadWrite, &u32v(100)));
    od.insert(obj::HOMING_SPEEDS, 2, e(U32, ReadWrite, &u32v(10)));
    od.insert(obj::HOMING_ACCELERATION, 0, e(U32, ReadWrite, &u32v(1000)));
    let h = fw.homing;
    od.insert(h.home_offset, 0, Entry::zeroed(I32, ReadWrite));
    od.insert(
        h.current_threshold,
        0,
        integer(h.current_threshold_bits, false, ReadWrite, 500),
    );
    od.insert(h.home_position, 0, Entry::zeroed(I32, ReadWrite));
    od.insert(obj::ENCODER, 0, e(U8, ReadOnly, &[2]));
    od.insert(obj::ENCODER, 1, e(U32, ReadWrite, &u32v(p.encoder_pulses)));
    od.insert(obj::ENCODER, 2, e(U16, ReadWrite, &0u16.to_le_bytes()));
    od.insert(obj::MAX_ACCELERATION, 0, e(U32, ReadWrite, &u32v(u32::MAX)));
    // Motor data: the current limits (the subs pkmctl uses; a real drive has more).
    let c = fw.current_limits;
    od.insert(
        c.index,
        0,
        e(U8, ReadOnly, &[c.continuous_sub.max(c.output_sub)]),
    );
    od.insert(
        c.index,
        c.continuous_sub,
        integer(c.bits, false, ReadWrite, 5000),
    );
    od.insert(
        c.index,
        c.output_sub,
        integer(c.bits, false, ReadWrite, 10_000),
    );
    if has_mode(1) || has_mode(8) {
        od.insert(
            obj::TARGET_POSITION,
            0,
            Entry::zeroed(I32, ReadWrite).mappable(),
        );
    }
    if has_mode(7) {
        od.insert(
            obj::IPM_DATA_RECORD,
            0,
            Entry::zeroed(U64, WriteOnly).mappable(),
        );
        od.insert(obj::IPM_BUFFER_STATUS, 0, e(U8, ReadOnly, &[3]));
        od.insert(
            obj::IPM_BUFFER_STATUS,
            1,
            Entry::zeroed(U16, ReadOnly).mappable(),
        );
        od.insert(
            obj::IPM_BUFFER_STATUS,
            2,
            e(U16, ReadWrite, &4u16.to_le_bytes()),
        );
        od.insert(
            obj::IPM_BUFFER_STATUS,
            3,
            e(U16, ReadWrite, &60u16.to_le_bytes()),
        );
        od.insert(
            obj::INTERPOLATION_SUBMODE,
            0,
            e(I16, ReadWrite, &(-1i16).to_le_bytes()),
        );
        let cfg = obj::INTERPOLATION_DATA_CONFIG;
        od.insert(cfg, 0, e(U8, ReadOnly, &[6]));
        od.insert(cfg, 1, e(U32, ReadOnly, &u32v(IPM_BUFFER_SIZE as u32)));
        od.insert(cfg, 2, e(U32, ReadWrite, &u32v(IPM_BUFFER_SIZE as u32)));
        od.insert(cfg, 3, e(U8, ReadOnly, &[0]));
        od.insert(cfg, 4, Entry::zeroed(U16, ReadOnly).mappable());
        od.insert(cfg, 5, e(U8, ReadOnly, &[8]));
        od.insert(cfg, 6, Entry::zeroed(U8, WriteOnly));
    }
    if has_mode(8) {
        // 0 = no interpolation: each target applies at once (the master sets the cycle).
        let per = obj::INTERPOLATION_TIME_PERIOD;
        od.insert(per, 0, e(U8, ReadOnly, &[2]));
        od.insert(per, 1, e(U8, ReadWrite, &[0]));
        od.insert(per, 2, e(I8, ReadWrite, &(-3i8).to_le_bytes()));
    }
    if actual.torque.is_some() {
        od.insert(
            obj::RATED_TORQUE_EPOS4,
            0,
            e(U32, ReadOnly, &u32v(p.rated_torque_mnm)),
        );
    }
    if let Some(q) = fw.quick_stop_option {
        od.insert(
            obj::QUICK_STOP_OPTION,
            0,
            e(I16, ReadWrite, &q.to_le_bytes()),
        );
    }
    install_hook(&mut od, p.family, ipm_enabled);
    od
}

fn insert_mapping(od: &mut ObjectDictionary, index: u16, map: &[MappingEntry]) {
    od.insert(
        index,
        0,
        Entry::new(DataType::U8, Access::ReadWrite, &[map.len() as u8]),
    );
    for sub in 1..=8u8 {
        let v = map.get(usize::from(sub) - 1).map_or(0, |m| m.to_u32());
        od.insert(
            index,
            sub,
            Entry::new(DataType::U32, Access::ReadWrite, &v.to_le_bytes()),
        );
    }
}

/// Refuses mapping entries that name no mappable object of the right size (RPDOs must
/// be writable, TPDOs readable), modes, homing methods and stop options the firmware
/// lacks, and PVT records to a disabled buffer.
fn install_hook(od: &mut ObjectDictionary, family: DriveFamily, ipm_enabled: Arc<AtomicBool>) {
    let fw = family.firmware();
    let mut rx = BTreeSet::new();
    let mut tx = BTreeSet::new();
    for ((index, sub), en) in od.iter() {
        if let (true, Some(n)) = (en.pdo_mappable, en.data_type.size()) {
            let m = MappingEntry::new(index, sub, (n * 8) as u8).to_u32();
            if en.access.writable() {
                rx.insert(m);
            }
            if en.access.readable() {
                tx.insert(m);
            }
        }
    }
    od.set_write_hook(Box::new(move |index, sub, data| {
        let u32_of = |d: &[u8]| {
            d.get(..4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        match (index, sub) {
            (0x1600..=0x1603 | 0x1A00..=0x1A03, 0) if data.first().is_some_and(|&n| n > 8) => {
                Err(AbortCode::INVALID_VALUE)
            }
            (0x1600..=0x1603, 1..=8) => match u32_of(data) {
                Some(0) => Ok(()),
                Some(v) if rx.contains(&v) => Ok(()),
                _ => Err(AbortCode::NOT_MAPPABLE),
            },
            (0x1A00..=0x1A03, 1..=8) => match u32_of(data) {
                Some(0) => Ok(()),
                Some(v) if tx.contains(&v) => Ok(()),
                _ => Err(AbortCode::NOT_MAPPABLE),
            },
            (obj::MODES_OF_OPERATION, 0) => {
                let ok = data
                    .first()
                    .map(|&b| b as i8)
                    .is_some_and(|m| fw.modes.contains(&m) && SIMULATED_MODES.contains(&m));
                ok.then_some(()).ok_or(AbortCode::INVALID_VALUE)
            }
            (obj::HOMING_METHOD, 0) => {
                let ok = data
                    .first()
                    .is_some_and(|&b| fw.homing_methods.contains(&(b as i8)));
                ok.then_some(()).ok_or(AbortCode::INVALID_VALUE)
            }
            (obj::ABORT_CONNECTION_OPTION, 0) => {
                let v = data.get(..2).map(|b| i16::from_le_bytes([b[0], b[1]]));
                let ok = v.is_some_and(|v| fw.abort_connection_values.contains(&v));
                ok.then_some(()).ok_or(AbortCode::INVALID_VALUE)
            }
            (obj::QUICK_STOP_OPTION, 0) => {
                let v = data.get(..2).map(|b| i16::from_le_bytes([b[0], b[1]]));
                let ok = v.is_some() && v == fw.quick_stop_option;
                ok.then_some(()).ok_or(AbortCode::INVALID_VALUE)
            }
            (obj::IPM_DATA_RECORD, 0) if !ipm_enabled.load(Ordering::Relaxed) => {
                Err(AbortCode::DEVICE_STATE)
            }
            (obj::INTERPOLATION_DATA_CONFIG, 6) if data.first().is_some_and(|&b| b > 1) => {
                Err(AbortCode::INVALID_VALUE)
            }
            _ => Ok(()),
        }
    }));
}

/// The communication objects (0x1000-0x1FFF) of `fresh`, copied into `od` (NMT reset
/// communication).
pub fn reset_communication(od: &mut ObjectDictionary, fresh: &ObjectDictionary) {
    let comm = fresh
        .iter()
        .filter(|((index, _), _)| (0x1000..=0x1FFF).contains(index));
    for ((index, sub), en) in comm {
        let _ = od.set_raw(index, sub, &en.value);
    }
}
