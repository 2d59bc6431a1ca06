//! The drive family (EPOS2 or EPOS4): the one place that knows what pkmctl does
//! differently for each. The rig profile names it (`drive = "epos2"`), the rig builds
//! its PDO layout, configuration, homing and trajectory streaming from it, and the
//! simulator builds its object dictionary and firmware behaviour from it. Nothing
//! outside this module branches on the family.
//!
//! - EPOS2: Interpolated Position Mode (7), PVT records 0x20C1 on an event RPDO, the
//!   buffer status 0x20C4 sub1 beside the statusword; submode 0x60C0 = -1; the buffer is
//!   cleared and enabled (0x60C4 sub6 = 0, 1) before each stream; start 0x001F.
//! - EPOS4: cyclic synchronous position (8), one 0x607A target per SYNC on a synchronous
//!   RPDO; 0x60C2 sub1 = the SYNC period (the drive interpolates between targets); the
//!   target is set to the start before the mode is entered (a drive entering CSP follows
//!   whatever 0x607A holds); targets sampled a latency ahead; start 0x000F; no buffer;
//!   homing objects at 0x30B0-0x30B2, current 0x30D1 (averaged, sub1, in the feedback)
//!   (CANOPEN.md "EPOS4", EPOS4 Firmware Specification).
//!
//! Assumption, documented: 0x30B2 (EPOS4 current threshold for homing) is taken as
//! UNSIGNED32 mA, like the EPOS4's other currents; check against the firmware
//! specification of the drive on the rig.

use serde::{Deserialize, Serialize};

use super::objects as obj;
use super::stream::{CspStreamer, DriveTrajectory, IpmLevels, IpmStreamer, TrajectoryStreamer};
use super::{BufferStatus, StreamError};
use crate::canopen::cia402::{Mode, controlword as cw};
use crate::canopen::emcy::error_name;
use crate::canopen::pdo::{MappingEntry, SdoWrite, transmission};
use crate::canopen::sdo::AbortCode;

/// Which maxon EPOS a drive is, and so which trajectory interface it offers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveFamily {
    /// EPOS2: Interpolated Position Mode with PVT records.
    Epos2,
    /// EPOS4: cyclic synchronous position, one target per SYNC.
    Epos4,
}

/// Where a family keeps its homing parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HomingObjects {
    /// The actual position takes this value at the end of homing (i32, qc).
    pub home_position: u16,
    /// The distance moved away from the home edge (i32, qc).
    pub home_offset: u16,
    /// Current threshold for the current-threshold methods, mA (unsigned, `..._bits` wide).
    pub current_threshold: u16,
    pub current_threshold_bits: u8,
}

/// Where a family reports its actual values (each a signed integer of `bits`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActualValues {
    /// Current actual value, mA.
    pub current: MappingEntry,
    /// Current actual value averaged, mA.
    pub current_averaged: MappingEntry,
    /// Velocity actual value averaged, rpm.
    pub velocity_averaged: MappingEntry,
    /// Following error actual value, qc.
    pub following_error: MappingEntry,
    /// Torque actual value 0x6077 (per mille of the rated torque 0x6076), if the family has it.
    pub torque: Option<MappingEntry>,
}

/// Where a family keeps the motor's current limits (each an unsigned integer of `bits`,
/// mA): EPOS2 0x6410 motor data, sub1 continuous current limit, sub2 output current limit;
/// EPOS4 0x3001 motor data, sub1 nominal current, sub2 output current limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CurrentLimitObjects {
    pub index: u16,
    pub continuous_sub: u8,
    pub output_sub: u8,
    pub bits: u8,
}

/// What the firmware of a family offers, as far as pkmctl and its simulator use it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Firmware {
    /// As in the device name 0x1008.
    pub name: &'static str,
    /// Modes of operation 0x6060 the firmware accepts.
    pub modes: &'static [i8],
    /// Homing methods 0x6098 the firmware accepts.
    pub homing_methods: &'static [i8],
    pub homing: HomingObjects,
    pub actual: ActualValues,
    pub current_limits: CurrentLimitObjects,
    /// Abort connection option 0x6007: its default and the values accepted.
    pub abort_connection_default: i16,
    pub abort_connection_values: &'static [i16],
    /// Quick stop option 0x605A default, if the object exists (EPOS2 has none).
    pub quick_stop_option: Option<i16>,
}

const EPOS2: Firmware = Firmware {
    name: "EPOS2",
    modes: &[1, 3, 6, 7, -1, -2, -3, -5, -6],
    // CANOPEN.md "EPOS2 homing": 35 actual position, limit switches, home switch,
    // current threshold, index.
    homing_methods: &[35, 17, 18, 1, 2, 27, 23, 11, 7, -4, -3, -2, -1, 33, 34],
    homing: HomingObjects {
        home_position: obj::HOME_POSITION,
        home_offset: obj::HOME_OFFSET,
        current_threshold: obj::HOME_CURRENT_THRESHOLD,
        current_threshold_bits: 16,
    },
    actual: ActualValues {
        current: MappingEntry::new(obj::CURRENT_ACTUAL, 0, 16),
        current_averaged: MappingEntry::new(obj::CURRENT_ACTUAL_AVERAGED, 0, 16),
        velocity_averaged: MappingEntry::new(obj::VELOCITY_ACTUAL_AVERAGED, 0, 32),
        following_error: MappingEntry::new(obj::FOLLOWING_ERROR_ACTUAL, 0, 16),
        torque: None,
    },
    current_limits: CurrentLimitObjects {
        index: obj::MOTOR_DATA_EPOS2,
        continuous_sub: 1,
        output_sub: 2,
        bits: 16,
    },
    abort_connection_default: 1,
    abort_connection_values: &[0, 1, 2, 3],
    quick_stop_option: None,
};

const EPOS4: Firmware = Firmware {
    name: "EPOS4",
    modes: &[1, 3, 6, 8, 9, 10],
    // CiA 402 (2016) replaced 35 by 37 for "actual position"; the EPOS4 has 37 only.
    homing_methods: &[37, 17, 18, 1, 2, 27, 23, 11, 7, -4, -3, -2, -1, 33, 34],
    homing: HomingObjects {
        home_position: obj::HOME_POSITION_EPOS4,
        home_offset: obj::HOME_OFFSET_MOVE_DISTANCE_EPOS4,
        current_threshold: obj::HOME_CURRENT_THRESHOLD_EPOS4,
        current_threshold_bits: 32,
    },
    actual: ActualValues {
        current: MappingEntry::new(obj::CURRENT_ACTUAL_EPOS4, 2, 32),
        current_averaged: MappingEntry::new(obj::CURRENT_ACTUAL_EPOS4, 1, 32),
        velocity_averaged: MappingEntry::new(obj::VELOCITY_ACTUAL_AVERAGED_EPOS4, 1, 32),
        following_error: MappingEntry::new(obj::FOLLOWING_ERROR_ACTUAL_EPOS4, 0, 32),
        torque: Some(MappingEntry::new(obj::TORQUE_ACTUAL_EPOS4, 0, 16)),
    },
    current_limits: CurrentLimitObjects {
        index: obj::MOTOR_DATA_EPOS4,
        continuous_sub: 1,
        output_sub: 2,
        bits: 32,
    },
    abort_connection_default: 3,
    abort_connection_values: &[2, 3],
    quick_stop_option: Some(6),
};

/// The family cannot stream with these bus settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FamilyError {
    #[error(
        "the CSP cycle (bus.sync_period_ms = {0}) does not fit the EPOS4's 0x60C2 (1..=255 ms)"
    )]
    CyclePeriod(u16),
}

/// The object whose SDO upload tells the families apart: the IPM buffer status.
pub const IPM_PROBE: (u16, u8) = (obj::IPM_BUFFER_STATUS, obj::IPM_BUFFER_STATUS_SUB);

fn write(index: u16, sub: u8, data: &[u8]) -> SdoWrite {
    SdoWrite {
        index,
        sub,
        data: data.to_vec(),
    }
}

/// `value` as the `bits / 8` little-endian bytes of an integer object.
fn bytes(value: i64, bits: u8) -> Vec<u8> {
    value.to_le_bytes()[..usize::from(bits / 8)].to_vec()
}

impl DriveFamily {
    /// What the family's firmware offers.
    pub fn firmware(self) -> &'static Firmware {
        match self {
            DriveFamily::Epos2 => &EPOS2,
            DriveFamily::Epos4 => &EPOS4,
        }
    }

    pub fn name(self) -> &'static str {
        self.firmware().name
    }

    /// The mode of operation trajectories stream in: IPM (EPOS2), CSP (EPOS4).
    pub fn streaming_mode(self) -> Mode {
        match self {
            DriveFamily::Epos2 => Mode::InterpolatedPosition,
            DriveFamily::Epos4 => Mode::CyclicSyncPosition,
        }
    }

    /// The family from the outcome of an SDO upload of [`IPM_PROBE`] (0x20C4 sub1):
    /// it succeeds on an EPOS2 and aborts with 0x06020000 on an EPOS4, which has no IPM
    /// (CANOPEN.md, "EPOS4"). `None` if the outcome says nothing (any other abort).
    pub fn from_ipm_probe(result: Result<&[u8], AbortCode>) -> Option<DriveFamily> {
        match result {
            Ok(_) => Some(DriveFamily::Epos2),
            Err(AbortCode::NO_OBJECT) => Some(DriveFamily::Epos4),
            Err(_) => None,
        }
    }

    // ---- PDO layout -------------------------------------------------------------------

    /// The trajectory RPDO: its mapping and transmission type. EPOS2: the PVT record,
    /// event-driven (the buffer takes it on arrival); EPOS4: the target, applied at the
    /// next SYNC.
    pub fn trajectory_rpdo(self) -> (Vec<MappingEntry>, u8) {
        match self {
            DriveFamily::Epos2 => (
                vec![MappingEntry::new(obj::IPM_DATA_RECORD, 0, 64)],
                transmission::EVENT_PROFILE,
            ),
            DriveFamily::Epos4 => (vec![MappingEntry::new(obj::TARGET_POSITION, 0, 32)], 1),
        }
    }

    /// The event TPDO: the statusword, and on an EPOS2 the IPM buffer status to refill on.
    pub fn status_tpdo(self) -> Vec<MappingEntry> {
        let sw = MappingEntry::new(obj::STATUSWORD, 0, 16);
        match self {
            DriveFamily::Epos2 => vec![
                sw,
                MappingEntry::new(obj::IPM_BUFFER_STATUS, obj::IPM_BUFFER_STATUS_SUB, 16),
            ],
            DriveFamily::Epos4 => vec![sw],
        }
    }

    /// The feedback TPDO sent at every SYNC: position actual, then the current. The EPOS4
    /// sends its averaged current: following integer targets linearly every cycle, its
    /// current ripples at the SYNC rate, and the sample at the SYNC would catch the ripple,
    /// not the torque of the motion (the EPOS2's PVT spline is smooth: its actual current).
    pub fn feedback_tpdo(self) -> Vec<MappingEntry> {
        let a = self.firmware().actual;
        let current = match self {
            DriveFamily::Epos2 => a.current,
            DriveFamily::Epos4 => a.current_averaged,
        };
        vec![MappingEntry::new(obj::POSITION_ACTUAL, 0, 32), current]
    }

    // ---- SDO sequences ------------------------------------------------------------------

    /// Family-specific configuration in pre-operational, after the common objects and
    /// before the PDOs: the PVT submode (EPOS2), the CSP cycle = the SYNC period (EPOS4).
    pub fn configuration_writes(self, sync_period_ms: u16) -> Result<Vec<SdoWrite>, FamilyError> {
        Ok(match self {
            DriveFamily::Epos2 => vec![write(
                obj::INTERPOLATION_SUBMODE,
                0,
                &obj::SUBMODE_PVT.to_le_bytes(),
            )],
            DriveFamily::Epos4 => {
                let ms = u8::try_from(sync_period_ms)
                    .ok()
                    .filter(|&m| m > 0)
                    .ok_or(FamilyError::CyclePeriod(sync_period_ms))?;
                vec![write(obj::INTERPOLATION_TIME_PERIOD, 1, &[ms])]
            }
        })
    }

    /// The homing parameters that live in family-specific objects: the current threshold
    /// (mA) and the home position (qc), in that order.
    pub fn homing_writes(self, current_threshold_ma: u16, home_position_qc: i32) -> Vec<SdoWrite> {
        let h = self.firmware().homing;
        vec![
            write(
                h.current_threshold,
                0,
                &bytes(i64::from(current_threshold_ma), h.current_threshold_bits),
            ),
            write(h.home_position, 0, &home_position_qc.to_le_bytes()),
        ]
    }

    /// The drive's own limits, written at connect and read back (defence in depth: the
    /// drive faults by itself whatever the master sends): software position limits 0x607D
    /// (sub1 min, sub2 max, qc), maximum acceleration 0x60C5 (rpm/s), and the motor's
    /// continuous and output current limits (mA) in the family's motor data object.
    pub fn limit_writes(
        self,
        position_limits_qc: [i32; 2],
        max_acceleration_rpm_s: u32,
        continuous_current_ma: u32,
        output_current_ma: u32,
    ) -> Vec<SdoWrite> {
        let c = self.firmware().current_limits;
        let current = |ma: u32| {
            let max = if c.bits >= 32 {
                u64::from(u32::MAX)
            } else {
                (1u64 << c.bits) - 1
            };
            bytes(u64::from(ma).min(max) as i64, c.bits)
        };
        vec![
            write(
                obj::SOFTWARE_POSITION_LIMIT,
                1,
                &position_limits_qc[0].to_le_bytes(),
            ),
            write(
                obj::SOFTWARE_POSITION_LIMIT,
                2,
                &position_limits_qc[1].to_le_bytes(),
            ),
            write(
                obj::MAX_ACCELERATION,
                0,
                &max_acceleration_rpm_s.to_le_bytes(),
            ),
            write(c.index, c.continuous_sub, &current(continuous_current_ma)),
            write(c.index, c.output_sub, &current(output_current_ma)),
        ]
    }

    /// Writes before an axis is enabled in the streaming mode. EPOS4: the target = the
    /// start, so entering CSP holds where the axis stands.
    pub fn writes_before_enable(self, start_qc: i32) -> Vec<SdoWrite> {
        match self {
            DriveFamily::Epos2 => Vec::new(),
            DriveFamily::Epos4 => vec![write(obj::TARGET_POSITION, 0, &start_qc.to_le_bytes())],
        }
    }

    /// Writes once enabled in the streaming mode, before the first record. EPOS2: clear
    /// and disable the IPM buffer (0x60C4 sub6 = 0), then enable it, empty (1).
    pub fn writes_before_streaming(self) -> Vec<SdoWrite> {
        match self {
            DriveFamily::Epos2 => vec![
                write(
                    obj::INTERPOLATION_DATA_CONFIG,
                    obj::IPM_BUFFER_CLEAR_SUB,
                    &[0],
                ),
                write(
                    obj::INTERPOLATION_DATA_CONFIG,
                    obj::IPM_BUFFER_CLEAR_SUB,
                    &[1],
                ),
            ],
            DriveFamily::Epos4 => Vec::new(),
        }
    }

    /// Writes after a stream was halted. EPOS2: clear the buffer of what is left.
    pub fn writes_after_halt(self) -> Vec<SdoWrite> {
        match self {
            DriveFamily::Epos2 => vec![write(
                obj::INTERPOLATION_DATA_CONFIG,
                obj::IPM_BUFFER_CLEAR_SUB,
                &[0],
            )],
            DriveFamily::Epos4 => Vec::new(),
        }
    }

    // ---- streaming -----------------------------------------------------------------------

    /// The streamer of `trajectory` on the trajectory RPDO `cob_id`: PVT records refilled
    /// from the buffer status (EPOS2), or the trajectory sampled every SYNC (EPOS4), each
    /// target the wait for the first SYNC (`first_sync_in_ms` after the start) and one and
    /// a half cycles ahead: the target sent after a SYNC is latched at the next, the drive
    /// starts towards it half a cycle later and stands on it a cycle after that.
    pub fn streamer(
        self,
        cob_id: u16,
        trajectory: &DriveTrajectory,
        sync_period_ms: u16,
        qc_per_rev: f64,
        first_sync_in_ms: f64,
    ) -> Result<Box<dyn TrajectoryStreamer + Send>, StreamError> {
        Ok(match self {
            DriveFamily::Epos2 => {
                Box::new(IpmStreamer::new(cob_id, trajectory, IpmLevels::default())?)
            }
            DriveFamily::Epos4 => Box::new(CspStreamer::new(
                cob_id,
                trajectory,
                u32::from(sync_period_ms),
                qc_per_rev,
                1.5 * f64::from(sync_period_ms) + first_sync_in_ms.max(0.0),
            )?),
        })
    }

    /// The controlword that starts the stream (sent on every axis back to back). IPM:
    /// bit 4 rising; CSP: the drive follows its targets once enabled.
    pub fn start_controlword(self) -> u16 {
        match self {
            DriveFamily::Epos2 => cw::IPM_START,
            DriveFamily::Epos4 => cw::ENABLE_OPERATION_CMD,
        }
    }

    /// SYNC periods from the last record sent to the drive standing on it: the last
    /// feedback (IPM), or the target latched at the next SYNC and reached one and a half
    /// cycles on (CSP).
    pub fn stream_latency_periods(self) -> u32 {
        match self {
            DriveFamily::Epos2 => 1,
            DriveFamily::Epos4 => 3,
        }
    }

    /// Whether a statusword confirms that the drive ended its trajectory and stands in
    /// operation enabled without error: IPM (EPOS2) bit 10 target reached with bit 12 (IP
    /// mode active) cleared, as the final record leaves it; CSP (EPOS4) bit 12 "follows
    /// the target" (the position then says where it stands). Bit 13 (following error)
    /// never confirms.
    pub fn confirms_trajectory_end(self, statusword: u16) -> bool {
        let enabled = statusword & 0x006F == 0x0027;
        let bit = |n: u16| statusword & (1 << n) != 0;
        enabled
            && !bit(13)
            && match self {
                DriveFamily::Epos2 => bit(10) && !bit(12),
                DriveFamily::Epos4 => bit(12),
            }
    }

    /// Whether a buffer status reported on the status TPDO is a fault, and how to name it.
    pub fn buffer_fault(self, status: u16) -> Option<String> {
        let b = BufferStatus(status);
        match self {
            DriveFamily::Epos2 => b
                .has_error()
                .then(|| format!("IPM buffer error, status {b}")),
            DriveFamily::Epos4 => None,
        }
    }

    /// The name of an EMCY error code of this family.
    pub fn error_name(self, code: u16) -> &'static str {
        match (self, code) {
            // 0xFF0C names the IPM buffer only on a drive that has one.
            (DriveFamily::Epos4, crate::canopen::emcy::codes::IPM_BUFFER) => {
                "device specific error"
            }
            _ => error_name(code),
        }
    }

    /// Frames per second and data bytes of what streaming one axis puts on the bus
    /// (`pkmctl bench`): PVT records every `record_ms` plus the buffer-status events of
    /// their refills (four per refill of 56 records: warnings set and cleared), or one
    /// target per SYNC.
    pub fn streaming_frames(self, sync_hz: f64, record_hz: f64) -> Vec<(f64, u32)> {
        match self {
            DriveFamily::Epos2 => vec![(record_hz, 8), (record_hz * 4.0 / 56.0, 4)],
            DriveFamily::Epos4 => vec![(sync_hz, 4)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::epos::DrivePoint;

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

    #[test]
    fn the_profile_names_a_family_in_lower_case() {
        #[derive(Deserialize)]
        struct A {
            drive: DriveFamily,
        }
        let a: A = toml::from_str("drive = \"epos4\"").unwrap();
        assert_eq!(a.drive, DriveFamily::Epos4);
        let e = toml::from_str::<A>("drive = \"epos3\"").err().unwrap();
        assert!(e.to_string().contains("expected `epos2` or `epos4`"), "{e}");
    }

    #[test]
    fn each_family_streams_in_its_mode_with_its_own_objects() {
        let (rp, ty) = DriveFamily::Epos2.trajectory_rpdo();
        assert_eq!((rp[0].index, rp[0].bits, ty), (0x20C1, 64, 255));
        let (rp, ty) = DriveFamily::Epos4.trajectory_rpdo();
        assert_eq!((rp[0].index, rp[0].bits, ty), (0x607A, 32, 1));
        assert_eq!(DriveFamily::Epos2.status_tpdo().len(), 2);
        assert_eq!(DriveFamily::Epos4.status_tpdo().len(), 1);
        // The EPOS2 reports its actual current, the EPOS4 its averaged one (module docs).
        let fb = DriveFamily::Epos2.feedback_tpdo();
        assert_eq!((fb[1].index, fb[1].sub, fb[1].bits), (0x6078, 0, 16));
        let fb = DriveFamily::Epos4.feedback_tpdo();
        assert_eq!((fb[1].index, fb[1].sub, fb[1].bits), (0x30D1, 1, 32));
        assert_eq!(
            DriveFamily::Epos2.streaming_mode(),
            Mode::InterpolatedPosition
        );
        assert_eq!(
            DriveFamily::Epos4.streaming_mode(),
            Mode::CyclicSyncPosition
        );
        assert_eq!(DriveFamily::Epos2.start_controlword(), 0x001F);
        assert_eq!(DriveFamily::Epos4.start_controlword(), 0x000F);
        for f in [DriveFamily::Epos2, DriveFamily::Epos4] {
            assert!(f.firmware().modes.contains(&f.streaming_mode().value()));
        }
        assert!(!EPOS4.modes.contains(&7) && !EPOS2.modes.contains(&8));
    }

    #[test]
    fn configuration_and_homing_writes_golden_bytes() {
        let w = DriveFamily::Epos2.configuration_writes(10).unwrap();
        assert_eq!(
            (w[0].index, w[0].sub, &w[0].data[..]),
            (0x60C0, 0, &[0xFF, 0xFF][..])
        );
        let w = DriveFamily::Epos4.configuration_writes(5).unwrap();
        assert_eq!(
            (w[0].index, w[0].sub, &w[0].data[..]),
            (0x60C2, 1, &[5][..])
        );
        assert_eq!(
            DriveFamily::Epos4.configuration_writes(300),
            Err(FamilyError::CyclePeriod(300))
        );
        let h = DriveFamily::Epos2.homing_writes(1500, -2);
        assert_eq!((h[0].index, &h[0].data[..]), (0x2080, &[0xDC, 0x05][..]));
        assert_eq!(
            (h[1].index, &h[1].data[..]),
            (0x2081, &[0xFE, 0xFF, 0xFF, 0xFF][..])
        );
        let h = DriveFamily::Epos4.homing_writes(1500, 7);
        assert_eq!(
            (h[0].index, &h[0].data[..]),
            (0x30B2, &[0xDC, 0x05, 0, 0][..])
        );
        assert_eq!((h[1].index, &h[1].data[..]), (0x30B0, &[7, 0, 0, 0][..]));
        let l = DriveFamily::Epos2.limit_writes([-10, 20], 50_000, 4820, 70_000);
        assert_eq!(
            (l[0].index, l[0].sub, &l[0].data[..]),
            (0x607D, 1, &[0xF6, 0xFF, 0xFF, 0xFF][..])
        );
        assert_eq!(
            (l[1].index, l[1].sub, &l[1].data[..]),
            (0x607D, 2, &[20, 0, 0, 0][..])
        );
        assert_eq!(
            (l[2].index, &l[2].data[..]),
            (0x60C5, &[0x50, 0xC3, 0, 0][..])
        );
        assert_eq!(
            (l[3].index, l[3].sub, &l[3].data[..]),
            (0x6410, 1, &[0xD4, 0x12][..])
        );
        // A u16 object saturates rather than wrapping.
        assert_eq!(
            (l[4].index, l[4].sub, &l[4].data[..]),
            (0x6410, 2, &[0xFF, 0xFF][..])
        );
        let l = DriveFamily::Epos4.limit_writes([0, 0], 1, 4820, 9640);
        assert_eq!(
            (l[3].index, l[3].sub, &l[3].data[..]),
            (0x3001, 1, &[0xD4, 0x12, 0, 0][..])
        );
        assert_eq!((l[4].index, l[4].sub, l[4].data.len()), (0x3001, 2, 4));
        assert_eq!(DriveFamily::Epos2.writes_before_streaming().len(), 2);
        assert!(DriveFamily::Epos4.writes_before_streaming().is_empty());
        let t = DriveFamily::Epos4.writes_before_enable(-3);
        assert_eq!(
            (t[0].index, &t[0].data[..]),
            (0x607A, &[0xFD, 0xFF, 0xFF, 0xFF][..])
        );
    }

    #[test]
    fn buffer_faults_are_an_ipm_matter() {
        // IPM: target reached, IP mode no longer active; CSP: follows the target.
        assert!(DriveFamily::Epos2.confirms_trajectory_end(0x0437));
        assert!(!DriveFamily::Epos2.confirms_trajectory_end(0x1437));
        assert!(!DriveFamily::Epos2.confirms_trajectory_end(0x0037));
        assert!(!DriveFamily::Epos2.confirms_trajectory_end(0x0408));
        assert!(DriveFamily::Epos4.confirms_trajectory_end(0x1037));
        assert!(!DriveFamily::Epos4.confirms_trajectory_end(0x3037));
        assert!(DriveFamily::Epos2.buffer_fault(0xC100).is_some());
        assert!(DriveFamily::Epos2.buffer_fault(0xC001).is_none());
        assert!(DriveFamily::Epos4.buffer_fault(0xC100).is_none());
        assert!(DriveFamily::Epos2.error_name(0xFF0C).contains("IPM"));
        assert!(!DriveFamily::Epos4.error_name(0xFF0C).contains("IPM"));
        assert_eq!(DriveFamily::Epos4.error_name(0x8611), "following error");
    }

    #[test]
    fn streamers_follow_the_family() {
        let pt = |t_ms, position_qc| DrivePoint {
            t_ms,
            position_qc,
            velocity_rpm: 0,
        };
        let t = DriveTrajectory::new(vec![pt(0, 0), pt(100, 1000)]).unwrap();
        let mut s = DriveFamily::Epos2
            .streamer(0x301, &t, 10, 4096.0, 3.0)
            .unwrap();
        assert_eq!(s.prime()[0].len(), 8, "PVT record");
        let mut s = DriveFamily::Epos4
            .streamer(0x301, &t, 10, 4096.0, 3.0)
            .unwrap();
        // 18 ms ahead: the first target is the trajectory at 18 ms, the last its end.
        let first = s.prime();
        let p18 = t.position_at(18.0, 4096.0).round() as i32;
        assert_eq!(first[0].payload(), p18.to_le_bytes());
        assert_eq!(s.remaining(), 10);
    }
}
