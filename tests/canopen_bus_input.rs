//! Frames from the bus are input: no state machine of `canopen` may panic on any frame
//! (any id, 0-8 bytes, data or remote). Property tests over random frames.

use pkmctl::can::Frame;
use pkmctl::canopen::NodeId;
use pkmctl::canopen::cia402::{DriveStateMachine, State};
use pkmctl::canopen::emcy::Emergency;
use pkmctl::canopen::epos::PvtRecord;
use pkmctl::canopen::heartbeat::{HeartbeatConsumer, parse_heartbeat};
use pkmctl::canopen::nmt::{NmtRequest, NmtSlave};
use pkmctl::canopen::pdo::{MappingEntry, PdoMapping};
use pkmctl::canopen::sdo::{Access, DataType, Entry, ObjectDictionary, SdoClient, SdoServer};
use proptest::prelude::*;
use std::time::Duration;

fn frame() -> impl Strategy<Value = Frame> {
    prop_oneof![
        // ids at node 1's SDO, heartbeat, EMCY and NMT COB-IDs, and anywhere
        (
            prop_oneof![
                Just(0x581u32),
                Just(0x601),
                Just(0x701),
                Just(0x081),
                Just(0x000),
                0u32..0x800
            ],
            proptest::collection::vec(any::<u8>(), 0..=8)
        )
            .prop_map(|(id, d)| Frame::new(id, &d).unwrap()),
        (0u32..0x800, 0u8..=8).prop_map(|(id, n)| Frame::remote(id, n).unwrap()),
    ]
}

fn od() -> ObjectDictionary {
    let mut od = ObjectDictionary::new();
    od.insert(0x6040, 0, Entry::zeroed(DataType::U16, Access::ReadWrite));
    od.insert(
        0x1008,
        0,
        Entry::new(DataType::VisibleString, Access::Const, b"EPOS2 70/10"),
    );
    od.insert(
        0x2100,
        0,
        Entry::new(DataType::Domain, Access::ReadWrite, &[]),
    );
    od
}

proptest! {
    #[test]
    fn sdo_client_survives_any_frame_sequence(
        frames in proptest::collection::vec(frame(), 1..20),
        upload in any::<bool>(),
    ) {
        let mut c = SdoClient::new(NodeId::new(1).unwrap(), Duration::from_millis(100));
        if upload {
            c.start_upload(0x1008, 0, Duration::ZERO).unwrap();
        } else {
            c.start_download(0x2100, 0, &[7; 20], Duration::ZERO).unwrap();
        }
        for (i, f) in frames.iter().enumerate() {
            let now = Duration::from_millis(i as u64);
            let _ = c.on_frame(f, now);
            let _ = c.poll(now);
        }
    }

    #[test]
    fn sdo_server_replies_only_as_node_1_with_8_bytes(
        frames in proptest::collection::vec(frame(), 1..20),
    ) {
        let mut s = SdoServer::new(NodeId::new(1).unwrap());
        let mut od = od();
        for f in &frames {
            if let Some(r) = s.on_frame(f, &mut od).and_then(|out| out.reply) {
                prop_assert_eq!(r.id(), 0x581);
                prop_assert_eq!(r.payload().len(), 8);
            }
        }
    }

    #[test]
    fn parsers_and_consumers_survive_any_frame(f in frame()) {
        let _ = NmtRequest::parse(&f);
        let _ = NmtSlave::new(NodeId::new(1).unwrap()).on_frame(&f);
        let _ = parse_heartbeat(&f);
        let mut hb = HeartbeatConsumer::new();
        hb.watch(NodeId::new(1).unwrap(), Duration::from_millis(10), Duration::ZERO);
        let _ = hb.on_frame(&f, Duration::ZERO);
        let _ = Emergency::parse(&f);
        let _ = PvtRecord::from_bytes(f.payload());
        let m = PdoMapping::new(vec![
            MappingEntry::new(0x6041, 0, 16),
            MappingEntry::new(0x20C4, 1, 16),
        ])
        .unwrap();
        if let Ok(v) = m.decode(&f) {
            prop_assert_eq!(m.encode(&v).unwrap(), f.payload().to_vec());
        }
    }

    #[test]
    fn drive_statusword_always_decodes_to_its_state(
        cws in proptest::collection::vec(any::<u16>(), 0..30),
        extra in any::<u16>(),
    ) {
        let mut d = DriveStateMachine::new();
        d.init_complete();
        for cw in cws {
            d.apply_controlword(cw);
            prop_assert_eq!(State::from_statusword(d.statusword(extra)), Ok(d.state()));
        }
    }
}
