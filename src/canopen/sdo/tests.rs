//! SDO golden-byte tests. Frame layouts: CiA 301 §7.2.4.3 (figures 31-46) as summarised
//! in CANOPEN.md; object values from the EPOS2 Firmware Specification.

use super::*;
use crate::canopen::node;
use std::sync::{Arc, Mutex};
use std::time::Duration;

const T0: Duration = Duration::ZERO;
const TIMEOUT: Duration = Duration::from_millis(100);

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn f(id: u16, b: &[u8]) -> Frame {
    Frame::data(id, b)
}

fn client() -> SdoClient {
    SdoClient::new(node(1), TIMEOUT)
}

/// An OD like an EPOS2's: device type, name, controlword, statusword, mode, IPM record.
fn epos_like_od() -> ObjectDictionary {
    let mut od = ObjectDictionary::new();
    // EPOS2 Firmware Specification: 0x1000 device type 0x00020192 (CiA 402 servo drive)
    od.insert(
        0x1000,
        0,
        Entry::new(DataType::U32, Access::Const, &0x0002_0192u32.to_le_bytes()),
    );
    od.insert(
        0x1008,
        0,
        Entry::new(DataType::VisibleString, Access::Const, b"EPOS2 70/10"),
    );
    od.insert(
        0x6040,
        0,
        Entry::zeroed(DataType::U16, Access::ReadWrite).mappable(),
    );
    od.insert(
        0x6041,
        0,
        Entry::new(DataType::U16, Access::ReadOnly, &0x0540u16.to_le_bytes()),
    );
    od.insert(0x6060, 0, Entry::zeroed(DataType::I8, Access::ReadWrite));
    od.insert(
        0x20C1,
        0,
        Entry::zeroed(DataType::U64, Access::WriteOnly).mappable(),
    );
    od.insert(0x1016, 0, Entry::new(DataType::U8, Access::Const, &[1]));
    od.insert(0x1016, 1, Entry::zeroed(DataType::U32, Access::ReadWrite));
    od
}

// ---------- abort codes ----------

#[test]
fn abort_code_display_gives_hex_and_cia301_meaning() {
    assert_eq!(
        AbortCode::NO_OBJECT.to_string(),
        "0x06020000: object does not exist in the object dictionary"
    );
    assert_eq!(
        AbortCode(0x0609_0011).to_string(),
        "0x06090011: sub-index does not exist"
    );
    assert_eq!(AbortCode::TIMEOUT.description(), "SDO protocol timed out");
    assert_eq!(
        AbortCode(0x0F00_FFC0).description(),
        "maxon: device is in wrong NMT state"
    );
    assert_eq!(
        AbortCode(0x0F12_3456).description(),
        "maxon: manufacturer-specific abort"
    );
    assert_eq!(AbortCode(0x0123_4567).description(), "unknown abort code");
}

#[test]
fn every_canopen_md_abort_code_has_a_specific_meaning() {
    for c in [
        0x0503_0000u32,
        0x0504_0000,
        0x0504_0001,
        0x0601_0001,
        0x0601_0002,
        0x0602_0000,
        0x0604_0041,
        0x0604_0042,
        0x0604_0043,
        0x0607_0010,
        0x0609_0011,
        0x0609_0030,
        0x0800_0000,
        0x0800_0020,
        0x0800_0022,
    ] {
        assert_ne!(
            AbortCode(c).description(),
            "unknown abort code",
            "0x{c:08X}"
        );
    }
}

// ---------- client ----------

#[test]
fn client_expedited_upload_of_statusword_per_cia301_7_2_4_3_6() {
    let mut c = client();
    let req = c.start_upload(0x6041, 0, T0).unwrap();
    assert_eq!(req.id(), 0x601);
    assert_eq!(req.payload(), [0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
    // 0x4B: scs=2, n=2, e=1, s=1 -> 2 bytes
    let ev = c.on_frame(
        &f(0x581, &[0x4B, 0x41, 0x60, 0x00, 0x37, 0x04, 0, 0]),
        ms(1),
    );
    assert_eq!(
        ev,
        Some(SdoEvent::Done(SdoDone::Uploaded(vec![0x37, 0x04])))
    );
    assert!(!c.is_busy());
}

#[test]
fn client_expedited_upload_sizes_from_command_byte_43_47_4b_4f() {
    for (cmd, n) in [(0x43u8, 4usize), (0x47, 3), (0x4B, 2), (0x4F, 1)] {
        let mut c = client();
        c.start_upload(0x1000, 0, T0).unwrap();
        let ev = c.on_frame(&f(0x581, &[cmd, 0x00, 0x10, 0x00, 1, 2, 3, 4]), T0);
        assert_eq!(
            ev,
            Some(SdoEvent::Done(SdoDone::Uploaded(
                vec![1, 2, 3, 4][..n].to_vec()
            )))
        );
    }
}

#[test]
fn client_expedited_download_of_controlword_per_cia301_7_2_4_3_3() {
    let mut c = client();
    let req = c
        .start_download(0x6040, 0, &0x000Fu16.to_le_bytes(), T0)
        .unwrap();
    assert_eq!(req.payload(), [0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0, 0]);
    let ev = c.on_frame(&f(0x581, &[0x60, 0x40, 0x60, 0x00, 0, 0, 0, 0]), T0);
    assert_eq!(ev, Some(SdoEvent::Done(SdoDone::Downloaded)));
}

#[test]
fn client_expedited_download_commands_23_27_2b_2f() {
    for (len, cmd) in [(4usize, 0x23u8), (3, 0x27), (2, 0x2B), (1, 0x2F)] {
        let mut c = client();
        let req = c.start_download(0x2000, 1, &[9; 4][..len], T0).unwrap();
        assert_eq!(req.payload()[0], cmd);
    }
}

#[test]
fn client_segmented_upload_of_device_name_with_toggle() {
    let mut c = client();
    c.start_upload(0x1008, 0, T0).unwrap();
    // 0x41: segmented, size indicated = 11
    let ev = c.on_frame(&f(0x581, &[0x41, 0x08, 0x10, 0x00, 11, 0, 0, 0]), ms(1));
    assert_eq!(
        ev,
        Some(SdoEvent::Send(f(0x601, &[0x60, 0, 0, 0, 0, 0, 0, 0])))
    );
    // segment t=0, 7 bytes, not last: 0x00
    let ev = c.on_frame(&f(0x581, b"\x00EPOS2 7"), ms(2));
    assert_eq!(
        ev,
        Some(SdoEvent::Send(f(0x601, &[0x70, 0, 0, 0, 0, 0, 0, 0])))
    );
    // segment t=1, n=3 (4 bytes), c=1: 0x17
    let ev = c.on_frame(&f(0x581, b"\x170/10\0\0\0"), ms(3));
    assert_eq!(
        ev,
        Some(SdoEvent::Done(SdoDone::Uploaded(b"EPOS2 70/10".to_vec())))
    );
}

#[test]
fn client_segmented_upload_aborts_on_repeated_toggle() {
    let mut c = client();
    c.start_upload(0x1008, 0, T0).unwrap();
    c.on_frame(&f(0x581, &[0x41, 0x08, 0x10, 0x00, 11, 0, 0, 0]), T0);
    c.on_frame(&f(0x581, b"\x00EPOS2 7"), T0);
    // server repeats toggle 0
    let ev = c.on_frame(&f(0x581, b"\x070/10\0\0\0"), T0);
    let Some(SdoEvent::Aborted(a)) = ev else {
        panic!("{ev:?}")
    };
    assert_eq!(a.code, AbortCode::TOGGLE_BIT);
    assert_eq!(a.origin, AbortOrigin::Client);
    assert_eq!(
        a.send.unwrap().payload(),
        [0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x03, 0x05]
    );
    assert!(!c.is_busy());
}

#[test]
fn client_segmented_upload_aborts_when_data_exceeds_indicated_size() {
    let mut c = client();
    c.start_upload(0x1008, 0, T0).unwrap();
    c.on_frame(&f(0x581, &[0x41, 0x08, 0x10, 0x00, 5, 0, 0, 0]), T0);
    let ev = c.on_frame(&f(0x581, b"\x00EPOS2 7"), T0);
    assert!(matches!(
        ev,
        Some(SdoEvent::Aborted(SdoAbort {
            code: AbortCode::LENGTH_MISMATCH,
            ..
        }))
    ));
}

#[test]
fn client_segmented_download_of_ipm_record_0x20c1() {
    let rec = [0x10, 0x27, 0x00, 0x00, 0xE8, 0x03, 0x00, 0x0A];
    let mut c = client();
    let req = c.start_download(0x20C1, 0, &rec, T0).unwrap();
    // 0x21: segmented, size indicated = 8
    assert_eq!(req.payload(), [0x21, 0xC1, 0x20, 0x00, 8, 0, 0, 0]);
    let ev = c.on_frame(&f(0x581, &[0x60, 0xC1, 0x20, 0x00, 0, 0, 0, 0]), T0);
    // first segment: t=0, n=0, c=0
    assert_eq!(
        ev,
        Some(SdoEvent::Send(f(
            0x601,
            &[0x00, 0x10, 0x27, 0x00, 0x00, 0xE8, 0x03, 0x00]
        )))
    );
    let ev = c.on_frame(&f(0x581, &[0x20, 0, 0, 0, 0, 0, 0, 0]), T0);
    // second: t=1, n=6, c=1 -> 0x1D
    assert_eq!(
        ev,
        Some(SdoEvent::Send(f(0x601, &[0x1D, 0x0A, 0, 0, 0, 0, 0, 0])))
    );
    let ev = c.on_frame(&f(0x581, &[0x30, 0, 0, 0, 0, 0, 0, 0]), T0);
    assert_eq!(ev, Some(SdoEvent::Done(SdoDone::Downloaded)));
}

#[test]
fn client_segmented_download_aborts_on_wrong_ack_toggle() {
    let mut c = client();
    c.start_download(0x1008, 0, b"0123456789", T0).unwrap();
    c.on_frame(&f(0x581, &[0x60, 0x08, 0x10, 0x00, 0, 0, 0, 0]), T0);
    let ev = c.on_frame(&f(0x581, &[0x30, 0, 0, 0, 0, 0, 0, 0]), T0);
    assert!(matches!(
        ev,
        Some(SdoEvent::Aborted(SdoAbort {
            code: AbortCode::TOGGLE_BIT,
            ..
        }))
    ));
}

#[test]
fn client_reports_server_abort_with_decoded_code() {
    let mut c = client();
    c.start_upload(0x6099, 3, T0).unwrap();
    let ev = c.on_frame(
        &f(0x581, &[0x80, 0x99, 0x60, 0x03, 0x11, 0x00, 0x09, 0x06]),
        T0,
    );
    let Some(SdoEvent::Aborted(a)) = ev else {
        panic!("{ev:?}")
    };
    assert_eq!(
        (a.index, a.sub, a.code, a.origin),
        (0x6099, 3, AbortCode::NO_SUBINDEX, AbortOrigin::Server)
    );
    assert_eq!(a.send, None);
}

#[test]
fn client_times_out_with_abort_05040000_and_resets_deadline_per_frame() {
    let mut c = client();
    c.start_upload(0x1008, 0, T0).unwrap();
    assert_eq!(c.poll(ms(99)), None);
    c.on_frame(&f(0x581, &[0x41, 0x08, 0x10, 0x00, 11, 0, 0, 0]), ms(90));
    assert_eq!(c.poll(ms(150)), None, "deadline restarts on each response");
    let Some(SdoEvent::Aborted(a)) = c.poll(ms(190)) else {
        panic!()
    };
    assert_eq!(a.code, AbortCode::TIMEOUT);
    assert_eq!(
        a.send.unwrap().payload(),
        [0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05]
    );
    assert_eq!(c.poll(ms(500)), None);
    assert!(!c.is_busy());
}

#[test]
fn client_refuses_second_transfer_and_empty_download() {
    let mut c = client();
    c.start_upload(0x6041, 0, T0).unwrap();
    assert_eq!(
        c.start_upload(0x6064, 0, T0),
        Err(SdoClientError::Busy {
            index: 0x6041,
            sub: 0
        })
    );
    let mut c = client();
    assert_eq!(
        c.start_download(0x6040, 0, &[], T0),
        Err(SdoClientError::EmptyDownload)
    );
}

#[test]
fn client_ignores_other_nodes_stale_objects_and_idle_frames() {
    let mut c = client();
    assert_eq!(
        c.on_frame(&f(0x581, &[0x4B, 0x41, 0x60, 0, 0, 0, 0, 0]), T0),
        None
    );
    c.start_upload(0x6041, 0, T0).unwrap();
    assert_eq!(
        c.on_frame(&f(0x582, &[0x4B, 0x41, 0x60, 0, 0, 0, 0, 0]), T0),
        None
    );
    assert_eq!(
        c.on_frame(&f(0x581, &[0x4B, 0x64, 0x60, 0, 0, 0, 0, 0]), T0),
        None
    );
    assert!(c.is_busy());
}

#[test]
fn client_aborts_on_short_or_unexpected_response_without_panicking() {
    for bad in [&[][..], &[0x4B][..], &[0x4B, 0x41, 0x60, 0x00][..]] {
        let mut c = client();
        c.start_upload(0x6041, 0, T0).unwrap();
        let ev = c.on_frame(&f(0x581, bad), T0);
        assert!(
            matches!(
                ev,
                Some(SdoEvent::Aborted(SdoAbort {
                    code: AbortCode::BAD_COMMAND,
                    ..
                }))
            ),
            "{bad:?}"
        );
    }
    let mut c = client();
    c.start_upload(0x6041, 0, T0).unwrap();
    // a download response to an upload request
    let ev = c.on_frame(&f(0x581, &[0x60, 0x41, 0x60, 0x00, 0, 0, 0, 0]), T0);
    assert!(matches!(
        ev,
        Some(SdoEvent::Aborted(SdoAbort {
            code: AbortCode::BAD_COMMAND,
            ..
        }))
    ));
}

// ---------- server ----------

fn serve(s: &mut SdoServer, od: &mut ObjectDictionary, req: &[u8]) -> ServerOutput {
    s.on_frame(&f(0x601, req), od).expect("addressed to node 1")
}

#[test]
fn server_answers_expedited_upload_of_device_type() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let out = serve(&mut s, &mut od, &[0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0]);
    let r = out.reply.unwrap();
    assert_eq!(r.id(), 0x581);
    assert_eq!(
        r.payload(),
        [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]
    );
}

#[test]
fn server_answers_segmented_upload_with_toggle_and_last_flag() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let r = serve(&mut s, &mut od, &[0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0])
        .reply
        .unwrap();
    assert_eq!(r.payload(), [0x41, 0x08, 0x10, 0x00, 11, 0, 0, 0]);
    let r = serve(&mut s, &mut od, &[0x60, 0, 0, 0, 0, 0, 0, 0])
        .reply
        .unwrap();
    assert_eq!(r.payload(), b"\x00EPOS2 7");
    let r = serve(&mut s, &mut od, &[0x70, 0, 0, 0, 0, 0, 0, 0])
        .reply
        .unwrap();
    assert_eq!(r.payload(), b"\x170/10\0\0\0");
}

#[test]
fn server_aborts_upload_segment_with_wrong_toggle() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    serve(&mut s, &mut od, &[0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]);
    let r = serve(&mut s, &mut od, &[0x70, 0, 0, 0, 0, 0, 0, 0])
        .reply
        .unwrap();
    assert_eq!(
        r.payload(),
        [0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x03, 0x05]
    );
}

#[test]
fn server_expedited_download_writes_and_reports_written() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let out = serve(&mut s, &mut od, &[0x2F, 0x60, 0x60, 0x00, 0x07, 0, 0, 0]);
    assert_eq!(
        out.reply.unwrap().payload(),
        [0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0]
    );
    assert_eq!(out.written, Some((0x6060, 0)));
    assert_eq!(od.get_i8(0x6060, 0), Ok(7));
}

#[test]
fn server_segmented_download_of_ipm_record() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let r = serve(&mut s, &mut od, &[0x21, 0xC1, 0x20, 0x00, 8, 0, 0, 0])
        .reply
        .unwrap();
    assert_eq!(r.payload(), [0x60, 0xC1, 0x20, 0x00, 0, 0, 0, 0]);
    let out = serve(&mut s, &mut od, &[0x00, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(out.reply.unwrap().payload(), [0x20, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(out.written, None);
    let out = serve(&mut s, &mut od, &[0x1D, 8, 0, 0, 0, 0, 0, 0]);
    assert_eq!(out.reply.unwrap().payload(), [0x30, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(out.written, Some((0x20C1, 0)));
    assert_eq!(od.get_raw(0x20C1, 0).unwrap(), [1, 2, 3, 4, 5, 6, 7, 8]);
}

fn abort_code_of(out: &ServerOutput) -> AbortCode {
    let p = out.reply.unwrap();
    let p = p.payload();
    assert_eq!(p[0], 0x80);
    AbortCode(u32::from_le_bytes([p[4], p[5], p[6], p[7]]))
}

#[test]
fn server_aborts_per_cia301_table_22() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let cases: [(&[u8], AbortCode); 7] = [
        (&[0x40, 0x34, 0x12, 0x00, 0, 0, 0, 0], AbortCode::NO_OBJECT),
        (
            &[0x40, 0x16, 0x10, 0x05, 0, 0, 0, 0],
            AbortCode::NO_SUBINDEX,
        ),
        (&[0x2B, 0x41, 0x60, 0x00, 0, 0, 0, 0], AbortCode::READ_ONLY),
        (&[0x2B, 0x00, 0x10, 0x00, 0, 0, 0, 0], AbortCode::READ_ONLY),
        (&[0x40, 0xC1, 0x20, 0x00, 0, 0, 0, 0], AbortCode::WRITE_ONLY),
        // 4 bytes written to a u16
        (
            &[0x23, 0x40, 0x60, 0x00, 0, 0, 0, 0],
            AbortCode::LENGTH_MISMATCH,
        ),
        // block download initiate (ccs 6) is not supported
        (
            &[0xC0, 0x40, 0x60, 0x00, 0, 0, 0, 0],
            AbortCode::BAD_COMMAND,
        ),
    ];
    for (req, code) in cases {
        let out = serve(&mut s, &mut od, req);
        assert_eq!(abort_code_of(&out), code, "{req:02X?}");
        assert_eq!(out.written, None);
        // the abort names the object of the request
        assert_eq!(out.reply.unwrap().payload()[1..4], req[1..4]);
    }
}

#[test]
fn server_aborts_segmented_download_with_wrong_declared_size() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let out = serve(&mut s, &mut od, &[0x21, 0xC1, 0x20, 0x00, 9, 0, 0, 0]);
    assert_eq!(abort_code_of(&out), AbortCode::LENGTH_MISMATCH);
}

#[test]
fn server_aborts_download_segment_toggle_error_and_stray_segments() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    serve(&mut s, &mut od, &[0x21, 0xC1, 0x20, 0x00, 8, 0, 0, 0]);
    let out = serve(&mut s, &mut od, &[0x10, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(abort_code_of(&out), AbortCode::TOGGLE_BIT);
    // no transfer running any more: a segment is a bad command
    let out = serve(&mut s, &mut od, &[0x00, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(abort_code_of(&out), AbortCode::BAD_COMMAND);
    let out = serve(&mut s, &mut od, &[0x60, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(abort_code_of(&out), AbortCode::BAD_COMMAND);
}

#[test]
fn server_ignores_other_ids_and_survives_short_frames() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    assert_eq!(
        s.on_frame(&f(0x602, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]), &mut od),
        None
    );
    assert_eq!(s.on_frame(&Frame::remote(0x601, 8).unwrap(), &mut od), None);
    for bad in [&[][..], &[0x40][..], &[0x40, 0x41, 0x60, 0x00][..]] {
        let out = serve(&mut s, &mut od, bad);
        assert_eq!(abort_code_of(&out), AbortCode::BAD_COMMAND);
    }
}

#[test]
fn server_client_abort_resets_transfer_without_reply() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    serve(&mut s, &mut od, &[0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]);
    let out = serve(&mut s, &mut od, &[0x80, 0x08, 0x10, 0x00, 0, 0, 4, 5]);
    assert_eq!(out.reply, None);
    let out = serve(&mut s, &mut od, &[0x60, 0, 0, 0, 0, 0, 0, 0]);
    assert_eq!(abort_code_of(&out), AbortCode::BAD_COMMAND);
}

#[test]
fn write_hook_sees_sdo_writes_and_can_reject_them() {
    let (mut s, mut od) = (SdoServer::new(node(1)), epos_like_od());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let seen2 = seen.clone();
    od.set_write_hook(Box::new(move |index, sub, data| {
        seen2.lock().unwrap().push((index, sub, data.to_vec()));
        // EPOS2 supports no mode 10 (CST): reject like a drive would
        if index == 0x6060 && data == [10] {
            Err(AbortCode::INVALID_VALUE)
        } else {
            Ok(())
        }
    }));
    serve(&mut s, &mut od, &[0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0, 0]);
    let out = serve(&mut s, &mut od, &[0x2F, 0x60, 0x60, 0x00, 10, 0, 0, 0]);
    assert_eq!(abort_code_of(&out), AbortCode::INVALID_VALUE);
    assert_eq!(od.get_i8(0x6060, 0), Ok(0), "rejected write not stored");
    assert_eq!(
        *seen.lock().unwrap(),
        vec![(0x6040, 0, vec![6, 0]), (0x6060, 0, vec![10])]
    );
}

// ---------- object dictionary ----------

#[test]
fn od_typed_access_checks_type_and_range() {
    let mut od = epos_like_od();
    od.insert(0x20C1, 1, Entry::zeroed(DataType::I24, Access::ReadWrite));
    od.set_u16(0x6040, 0, 0x001F).unwrap();
    assert_eq!(od.get_u16(0x6040, 0), Ok(0x001F));
    assert_eq!(od.get_raw(0x6040, 0).unwrap(), [0x1F, 0x00]);
    od.set_i24(0x20C1, 1, -2).unwrap();
    assert_eq!(od.get_raw(0x20C1, 1).unwrap(), [0xFE, 0xFF, 0xFF]);
    assert_eq!(od.get_i24(0x20C1, 1), Ok(-2));
    od.set_i24(0x20C1, 1, (1 << 23) - 1).unwrap();
    assert_eq!(od.get_i24(0x20C1, 1), Ok(8_388_607));
    assert!(matches!(
        od.set_i24(0x20C1, 1, 1 << 23),
        Err(OdError::OutOfRange { .. })
    ));
    assert!(matches!(
        od.get_u32(0x6040, 0),
        Err(OdError::TypeMismatch { .. })
    ));
    assert_eq!(
        od.get_u8(0x1234, 0),
        Err(OdError::NoObject { index: 0x1234 })
    );
    assert_eq!(
        od.get_u32(0x1016, 9),
        Err(OdError::NoSubindex {
            index: 0x1016,
            sub: 9
        })
    );
    assert!(matches!(
        od.set_raw(0x6040, 0, &[1]),
        Err(OdError::Length { .. })
    ));
}

// ---------- client against server ----------

fn run(c: &mut SdoClient, s: &mut SdoServer, od: &mut ObjectDictionary, first: Frame) -> SdoEvent {
    let mut req = first;
    for _ in 0..100 {
        let reply = s.on_frame(&req, od).unwrap().reply.unwrap();
        match c.on_frame(&reply, T0).unwrap() {
            SdoEvent::Send(next) => req = next,
            done => return done,
        }
    }
    panic!("transfer did not end")
}

#[test]
fn client_and_server_round_trip_lengths_1_to_40() {
    for len in 1..=40usize {
        let mut od = ObjectDictionary::new();
        od.insert(
            0x2100,
            0,
            Entry::new(DataType::OctetString, Access::ReadWrite, &[]),
        );
        let (mut c, mut s) = (client(), SdoServer::new(node(1)));
        let data: Vec<u8> = (0..len as u8).map(|b| b.wrapping_mul(37)).collect();
        let req = c.start_download(0x2100, 0, &data, T0).unwrap();
        assert_eq!(
            run(&mut c, &mut s, &mut od, req),
            SdoEvent::Done(SdoDone::Downloaded)
        );
        assert_eq!(od.get_raw(0x2100, 0).unwrap(), &data[..]);
        let req = c.start_upload(0x2100, 0, T0).unwrap();
        assert_eq!(
            run(&mut c, &mut s, &mut od, req),
            SdoEvent::Done(SdoDone::Uploaded(data))
        );
    }
}
