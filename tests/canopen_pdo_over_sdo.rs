//! Master and simulated slave in one process (the lely/ros2_canopen pattern): the
//! console's SDO client installs a TPDO configuration on a drive's SDO server, then a
//! PDO built from the drive's values decodes on the console side.

use pkmctl::can::Frame;
use pkmctl::canopen::NodeId;
use pkmctl::canopen::pdo::{MappingEntry, PdoConfig, PdoId, PdoMapping, transmission};
use pkmctl::canopen::sdo::{
    Access, DataType, Entry, ObjectDictionary, SdoClient, SdoDone, SdoEvent, SdoServer,
};
use std::time::Duration;

fn drive_od() -> ObjectDictionary {
    let mut od = ObjectDictionary::new();
    // TPDO2 communication and mapping parameters (EPOS2 Firmware Specification 0x1801, 0x1A01)
    let cob = 0x8000_0282u32.to_le_bytes();
    od.insert(
        0x1801,
        1,
        Entry::new(DataType::U32, Access::ReadWrite, &cob),
    );
    od.insert(
        0x1801,
        2,
        Entry::new(DataType::U8, Access::ReadWrite, &[255]),
    );
    od.insert(0x1801, 3, Entry::zeroed(DataType::U16, Access::ReadWrite));
    od.insert(0x1A01, 0, Entry::zeroed(DataType::U8, Access::ReadWrite));
    for sub in 1..=8 {
        od.insert(0x1A01, sub, Entry::zeroed(DataType::U32, Access::ReadWrite));
    }
    let sw = 0x0437u16.to_le_bytes();
    od.insert(
        0x6041,
        0,
        Entry::new(DataType::U16, Access::ReadOnly, &sw).mappable(),
    );
    let bs = 0xC001u16.to_le_bytes();
    od.insert(
        0x20C4,
        1,
        Entry::new(DataType::U16, Access::ReadOnly, &bs).mappable(),
    );
    od
}

fn transfer(
    c: &mut SdoClient,
    s: &mut SdoServer,
    od: &mut ObjectDictionary,
    first: Frame,
) -> SdoEvent {
    let mut req = first;
    loop {
        let out = s.on_frame(&req, od).expect("request for node 2");
        let reply = out.reply.expect("reply");
        match c
            .on_frame(&reply, Duration::ZERO)
            .expect("response for client")
        {
            SdoEvent::Send(next) => req = next,
            end => return end,
        }
    }
}

#[test]
fn client_configures_tpdo_on_server_and_pdo_round_trips() {
    let node = NodeId::new(2).unwrap();
    let mapping = PdoMapping::new(vec![
        MappingEntry::new(0x6041, 0, 16),
        MappingEntry::new(0x20C4, 1, 16),
    ])
    .unwrap();
    let cfg = PdoConfig {
        pdo: PdoId::tpdo(2),
        cob_id: PdoId::tpdo(2).default_cob_id(node).unwrap(),
        transmission_type: transmission::EVENT_PROFILE,
        inhibit_time_100us: Some(10),
        event_timer_ms: None,
        mapping: mapping.clone(),
    };
    let mut c = SdoClient::new(node, Duration::from_millis(100));
    let (mut s, mut od) = (SdoServer::new(node), drive_od());
    for w in cfg.sdo_writes() {
        let req = c
            .start_download(w.index, w.sub, &w.data, Duration::ZERO)
            .unwrap();
        let end = transfer(&mut c, &mut s, &mut od, req);
        assert_eq!(end, SdoEvent::Done(SdoDone::Downloaded), "{w:?}");
    }
    assert_eq!(
        od.get_u32(0x1801, 1),
        Ok(0x282),
        "valid COB-ID, bit 31 clear"
    );
    assert_eq!(od.get_u16(0x1801, 3), Ok(10));
    assert_eq!(od.get_u8(0x1A01, 0), Ok(2));
    assert_eq!(od.get_u32(0x1A01, 2), Ok(0x20C4_0110));

    // the drive side builds the TPDO from its OD per the installed mapping
    let values: Vec<u64> = (1..=od.get_u8(0x1A01, 0).unwrap())
        .map(|sub| {
            let e = MappingEntry::from_u32(od.get_u32(0x1A01, sub).unwrap());
            u64::from(od.get_u16(e.index, e.sub).unwrap())
        })
        .collect();
    let cob = od.get_u32(0x1801, 1).unwrap() as u16;
    let tpdo = mapping.encode_frame(cob, &values).unwrap();
    assert_eq!(
        (tpdo.id(), tpdo.payload()),
        (0x282, &[0x37, 0x04, 0x01, 0xC0][..])
    );
    assert_eq!(mapping.decode(&tpdo).unwrap(), [0x0437, 0xC001]);
}
