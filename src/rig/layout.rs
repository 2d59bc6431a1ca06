//! The PDO layout and the SDO configuration sequence of one drive (see the module
//! documentation of `rig` for the layout table).

use super::axis::AxisConfig;
use super::{PROFILE_ACCELERATION_RPM_S, QUICK_STOP_DECELERATION_RPM_S, RigConfig};
use crate::canopen::epos::objects as obj;
use crate::canopen::epos::{DriveFamily, FamilyError};
use crate::canopen::heartbeat::consumer_entry;
use crate::canopen::pdo::{
    MappingEntry, PdoConfig, PdoId, PdoMapping, SdoWrite, sign_extend, transmission,
};
use crate::canopen::{NodeId, cia402::Mode};

/// TPDO1 inhibit time: 1 ms (in 100 µs), so a burst of buffer-status changes cannot flood the bus.
const TPDO1_INHIBIT_100US: u16 = 10;
/// TPDO1 event timer, ms.
const TPDO1_EVENT_TIMER_MS: u16 = 100;

/// COB-IDs and mappings of one drive.
#[derive(Clone, Debug)]
pub struct PdoLayout {
    pub drive: DriveFamily,
    pub rpdo1: PdoConfig,
    pub rpdo2: PdoConfig,
    pub rpdo3: PdoConfig,
    pub tpdo1: PdoConfig,
    pub tpdo2: PdoConfig,
}

fn mapping(entries: Vec<MappingEntry>) -> PdoMapping {
    PdoMapping::new(entries).expect("fixed layouts fit in a PDO")
}

fn cob(pdo: PdoId, node: NodeId) -> u16 {
    pdo.default_cob_id(node).expect("PDOs 1-4")
}

impl PdoLayout {
    pub fn new(node: NodeId, drive: DriveFamily) -> PdoLayout {
        let cfg = |pdo: PdoId, ty: u8, inhibit: Option<u16>, m: PdoMapping| PdoConfig {
            pdo,
            cob_id: cob(pdo, node),
            transmission_type: ty,
            inhibit_time_100us: inhibit,
            // The statusword TPDO also goes out every 100 ms: a lost change (homing
            // attained, a fault) is seen again instead of waited for.
            event_timer_ms: (pdo == PdoId::tpdo(1)).then_some(TPDO1_EVENT_TIMER_MS),
            mapping: m,
        };
        let ev = transmission::EVENT_PROFILE;
        let e = MappingEntry::new;
        let (trajectory, trajectory_type) = drive.trajectory_rpdo();
        PdoLayout {
            drive,
            rpdo1: cfg(
                PdoId::rpdo(1),
                ev,
                None,
                // Mode first: drives apply PDO entries in mapping order, so a controlword
                // always acts in the mode sent with it.
                mapping(vec![
                    e(obj::MODES_OF_OPERATION, 0, 8),
                    e(obj::CONTROLWORD, 0, 16),
                ]),
            ),
            rpdo2: cfg(PdoId::rpdo(2), trajectory_type, None, mapping(trajectory)),
            rpdo3: cfg(
                PdoId::rpdo(3),
                ev,
                None,
                mapping(vec![e(obj::TARGET_VELOCITY, 0, 32)]),
            ),
            tpdo1: cfg(
                PdoId::tpdo(1),
                ev,
                Some(TPDO1_INHIBIT_100US),
                mapping(drive.status_tpdo()),
            ),
            tpdo2: cfg(PdoId::tpdo(2), 1, Some(0), mapping(drive.feedback_tpdo())),
        }
    }

    /// RPDO1 frame: mode of operation, then controlword.
    pub fn controlword_frame(&self, controlword: u16, mode: Mode) -> crate::can::Frame {
        let m = mode.value().to_le_bytes()[0];
        let c = controlword.to_le_bytes();
        crate::can::Frame::data(self.rpdo1.cob_id, &[m, c[0], c[1]])
    }

    /// RPDO3 frame: target velocity (rpm).
    pub fn velocity_frame(&self, rpm: i32) -> crate::can::Frame {
        crate::can::Frame::data(self.rpdo3.cob_id, &rpm.to_le_bytes())
    }

    /// Decodes TPDO1: (statusword, buffer status if mapped). `None` if malformed.
    pub fn decode_tpdo1(&self, frame: &crate::can::Frame) -> Option<(u16, Option<u16>)> {
        let v = self.tpdo1.mapping.decode(frame).ok()?;
        Some((v[0] as u16, v.get(1).map(|&b| b as u16)))
    }

    /// Decodes TPDO2: (position qc, current mA). `None` if malformed.
    pub fn decode_tpdo2(&self, frame: &crate::can::Frame) -> Option<(i32, i32)> {
        let v = self.tpdo2.mapping.decode(frame).ok()?;
        let bits = self.tpdo2.mapping.entries()[1].bits;
        Some((sign_extend(v[0], 32) as i32, sign_extend(v[1], bits) as i32))
    }
}

fn w(index: u16, sub: u8, data: &[u8]) -> SdoWrite {
    SdoWrite {
        index,
        sub,
        data: data.to_vec(),
    }
}

/// The SDO writes that configure one drive in pre-operational: heartbeat producer
/// and consumer (watching the master), quick stop on master loss, following error
/// window, ramps, the family's own objects, the PDO layout (unused PDOs disabled).
/// Fails where the family cannot stream with the profile's bus settings.
pub fn configuration_writes(
    rig: &RigConfig,
    axis: &AxisConfig,
) -> Result<Vec<SdoWrite>, FamilyError> {
    let mut out = vec![
        w(
            obj::PRODUCER_HEARTBEAT_TIME,
            0,
            &rig.heartbeat_period_ms.to_le_bytes(),
        ),
        w(
            obj::CONSUMER_HEARTBEAT_TIME,
            1,
            &consumer_entry(
                NodeId::new(rig.master_node_id).unwrap_or(axis.node),
                rig.heartbeat_timeout_ms,
            )
            .to_le_bytes(),
        ),
        w(
            obj::ABORT_CONNECTION_OPTION,
            0,
            &obj::ABORT_CONNECTION_QUICK_STOP.to_le_bytes(),
        ),
        w(
            obj::FOLLOWING_ERROR_WINDOW,
            0,
            &axis.following_error_qc.to_le_bytes(),
        ),
        w(obj::MAX_PROFILE_VELOCITY, 0, &axis.max_rpm.to_le_bytes()),
        w(
            obj::QUICK_STOP_DECELERATION,
            0,
            &QUICK_STOP_DECELERATION_RPM_S.to_le_bytes(),
        ),
        w(
            obj::PROFILE_ACCELERATION,
            0,
            &PROFILE_ACCELERATION_RPM_S.to_le_bytes(),
        ),
        w(
            obj::PROFILE_DECELERATION,
            0,
            &PROFILE_ACCELERATION_RPM_S.to_le_bytes(),
        ),
    ];
    out.extend(axis.drive.configuration_writes(rig.sync_period_ms)?);
    let layout = PdoLayout::new(axis.node, axis.drive);
    for p in [
        &layout.rpdo1,
        &layout.rpdo2,
        &layout.rpdo3,
        &layout.tpdo1,
        &layout.tpdo2,
    ] {
        out.extend(p.sdo_writes());
    }
    for pdo in [PdoId::rpdo(4), PdoId::tpdo(3), PdoId::tpdo(4)] {
        out.push(PdoConfig::disable_write(pdo, cob(pdo, axis.node)));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canopen::cia402::Mode;

    #[test]
    fn layout_uses_epos2_default_cob_ids_and_packs_controlword_with_mode() {
        let l = PdoLayout::new(NodeId::new(4).unwrap(), DriveFamily::Epos2);
        assert_eq!(
            [
                l.rpdo1.cob_id,
                l.rpdo2.cob_id,
                l.rpdo3.cob_id,
                l.tpdo1.cob_id,
                l.tpdo2.cob_id
            ],
            [0x204, 0x304, 0x404, 0x184, 0x284]
        );
        let f = l.controlword_frame(0x001F, Mode::InterpolatedPosition);
        assert_eq!(f.payload(), [0x07, 0x1F, 0x00]);
        let f = l.controlword_frame(0x0002, Mode::Homing);
        assert_eq!(f.payload(), [0x06, 0x02, 0x00]);
        assert_eq!(l.velocity_frame(-2).payload(), [0xFE, 0xFF, 0xFF, 0xFF]);
        let t1 = crate::can::Frame::data(0x184, &[0x37, 0x06, 0x01, 0xC0]);
        assert_eq!(l.decode_tpdo1(&t1), Some((0x0637, Some(0xC001))));
        let t2 = crate::can::Frame::data(0x284, &[0xFE, 0xFF, 0xFF, 0xFF, 0x18, 0xFC]);
        assert_eq!(l.decode_tpdo2(&t2), Some((-2, -1000)));
        let l4 = PdoLayout::new(NodeId::new(4).unwrap(), DriveFamily::Epos4);
        let t2 = crate::can::Frame::data(0x284, &[1, 0, 0, 0, 0x18, 0xFC, 0xFF, 0xFF]);
        assert_eq!(l4.decode_tpdo2(&t2), Some((1, -1000)));
        let t1 = crate::can::Frame::data(0x184, &[0x37, 0x16]);
        assert_eq!(l4.decode_tpdo1(&t1), Some((0x1637, None)));
        assert_eq!(
            l4.rpdo2.transmission_type, 1,
            "CSP targets apply at the next SYNC"
        );
        assert_eq!(
            l.decode_tpdo2(&crate::can::Frame::data(0x284, &[1, 2])),
            None
        );
    }
}
