//! Bad input from the bus, where `tests/canopen_bus_input.rs` and the slcan unit tests are thin:
//! slcan lines that look almost right and streams split anywhere; SDO transfers between a
//! client and a server over a link that drops, corrupts and injects frames; PDO mappings of
//! every shape. No panic, typed errors, and the transfer always ends.

use pkmctl::can::Frame;
use pkmctl::can::slcan::codec::{Command, Decoder, Event, encode, parse_line};
use pkmctl::canopen::NodeId;
use pkmctl::canopen::pdo::{MappingEntry, PdoError, PdoMapping, sign_extend, to_raw};
use pkmctl::canopen::sdo::{
    Access, DataType, Entry, ObjectDictionary, SdoClient, SdoDone, SdoEvent, SdoServer,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use std::time::Duration;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0xB05_1A7A),
        ..Config::default()
    }
}

// ---- slcan ----------------------------------------------------------------------------------

const ENDS: &[&[u8]] = &[b"\r", b"\r\n", b"", b"\n\r"];

/// A line that is nearly a frame: a type letter, then hex digits, sometimes a wrong character.
fn slcan_line() -> impl Strategy<Value = Vec<u8>> {
    (
        proptest::sample::select(&b"tTrRzZFVNa\x07"[..]),
        proptest::collection::vec(
            prop_oneof![
                8 => proptest::sample::select(&b"0123456789ABCDEFabcdef"[..]),
                1 => any::<u8>(),
            ],
            0..24,
        ),
        proptest::sample::select(ENDS),
    )
        .prop_map(|(t, body, end)| {
            let mut l = vec![t];
            l.extend(body);
            l.extend_from_slice(end);
            l
        })
}

fn decode_all(bytes: &[u8]) -> Vec<String> {
    let mut d = Decoder::new();
    let mut out = Vec::new();
    d.push_all(bytes, |e| out.push(format!("{e:?}")));
    out
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn near_frame_slcan_lines_decode_to_frames_that_round_trip_or_typed_errors(
        lines in proptest::collection::vec(slcan_line(), 1..12)
    ) {
        let stream: Vec<u8> = lines.concat();
        let mut d = Decoder::new();
        let mut frames = Vec::new();
        d.push_all(&stream, |e| {
            match e {
                Ok(Event::Frame(f)) => frames.push(f),
                Ok(_) => {}
                // every error names its kind and shows the line
                Err(err) => assert!(err.to_string().starts_with("bad slcan line")),
            }
        });
        for f in frames {
            // what was accepted is a well-formed standard frame that encodes back to itself
            prop_assert!(f.id() <= 0x7FF && f.len() <= 8);
            let line = encode(&Command::Transmit(f)).unwrap();
            let bytes = line.as_bytes();
            prop_assert_eq!(parse_line(&bytes[..bytes.len() - 1]), Ok(Event::Frame(f)));
        }
    }

    #[test]
    fn a_stream_split_anywhere_decodes_as_the_whole(
        lines in proptest::collection::vec(slcan_line(), 1..8),
        cuts in proptest::collection::vec(any::<prop::sample::Index>(), 0..6),
    ) {
        let stream: Vec<u8> = lines.concat();
        let whole = decode_all(&stream);
        let mut at: Vec<usize> = cuts.iter().map(|i| i.index(stream.len() + 1)).collect();
        at.sort_unstable();
        let mut d = Decoder::new();
        let mut pieces = Vec::new();
        let mut from = 0;
        for a in at.into_iter().chain([stream.len()]) {
            d.push_all(&stream[from..a], |e| pieces.push(format!("{e:?}")));
            from = a;
        }
        prop_assert_eq!(whole, pieces);
    }

    #[test]
    fn parse_line_of_any_bytes_is_an_event_or_a_typed_error(b in proptest::collection::vec(any::<u8>(), 0..80)) {
        match parse_line(&b) {
            Ok(Event::Frame(f)) => prop_assert!(f.id() <= 0x7FF),
            Ok(_) => {}
            Err(kind) => prop_assert!(!kind.to_string().is_empty()),
        }
    }
}

// ---- SDO over a bad link -----------------------------------------------------------------------

fn od() -> ObjectDictionary {
    let mut od = ObjectDictionary::new();
    od.insert(
        0x2100,
        0,
        Entry::new(DataType::Domain, Access::ReadWrite, &[]),
    );
    od.insert(0x6040, 0, Entry::zeroed(DataType::U16, Access::ReadWrite));
    od.insert(0x607A, 0, Entry::zeroed(DataType::I32, Access::ReadWrite));
    od.insert(
        0x1008,
        0,
        Entry::new(DataType::VisibleString, Access::Const, b"EPOS2 70/10"),
    );
    od
}

/// What the link does to one frame.
#[derive(Debug, Clone)]
enum Fault {
    Pass,
    Drop,
    FlipBit(usize),
    /// Deliver a random frame at the same id before the real one.
    Inject(Vec<u8>),
    Duplicate,
    Truncate(usize),
}

fn fault() -> impl Strategy<Value = Fault> {
    prop_oneof![
        12 => Just(Fault::Pass),
        1 => Just(Fault::Drop),
        1 => (0usize..64).prop_map(Fault::FlipBit),
        1 => proptest::collection::vec(any::<u8>(), 0..=8).prop_map(Fault::Inject),
        1 => Just(Fault::Duplicate),
        1 => (0usize..8).prop_map(Fault::Truncate),
    ]
}

fn through(f: Frame, fault: &Fault) -> Vec<Frame> {
    match fault {
        Fault::Pass => vec![f],
        Fault::Drop => vec![],
        Fault::FlipBit(b) => vec![f.with_bit_flipped(b % (8 * f.len().max(1)))],
        Fault::Inject(d) => vec![Frame::data(f.id(), d), f],
        Fault::Duplicate => vec![f, f],
        Fault::Truncate(n) => vec![Frame::data(f.id(), &f.payload()[..(*n).min(f.len())])],
    }
}

/// Run one transfer to its end; `None` if it did not end within the step budget.
fn run_transfer(
    client: &mut SdoClient,
    server: &mut SdoServer,
    od: &mut ObjectDictionary,
    first: Frame,
    faults: &[Fault],
) -> Option<Result<SdoDone, String>> {
    let mut now = Duration::ZERO;
    let mut to_server = vec![first];
    let mut k = 0;
    for _ in 0..400 {
        let mut to_client = Vec::new();
        for f in to_server.drain(..) {
            let fl = faults.get(k).cloned().unwrap_or(Fault::Pass);
            k += 1;
            for g in through(f, &fl) {
                if let Some(r) = server.on_frame(&g, od).and_then(|o| o.reply) {
                    assert_eq!(r.payload().len(), 8, "server replies are 8 bytes");
                    to_client.push(r);
                }
            }
        }
        for f in to_client {
            let fl = faults.get(k).cloned().unwrap_or(Fault::Pass);
            k += 1;
            for g in through(f, &fl) {
                match client.on_frame(&g, now) {
                    Some(SdoEvent::Send(s)) => to_server.push(s),
                    Some(SdoEvent::Done(d)) => return Some(Ok(d)),
                    Some(SdoEvent::Aborted(a)) => return Some(Err(a.to_string())),
                    None => {}
                }
            }
        }
        now += Duration::from_millis(10);
        match client.poll(now) {
            Some(SdoEvent::Send(s)) => to_server.push(s),
            Some(SdoEvent::Done(d)) => return Some(Ok(d)),
            Some(SdoEvent::Aborted(a)) => return Some(Err(a.to_string())),
            None => {}
        }
        if !client.is_busy() {
            return Some(Err("idle".into()));
        }
    }
    None
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn sdo_transfers_over_a_bad_link_always_end_and_a_clean_link_delivers(
        data in proptest::collection::vec(any::<u8>(), 1..40),
        faults in proptest::collection::vec(fault(), 0..30),
        target in prop_oneof![Just(0x2100u16), Just(0x6040), Just(0x607A), Just(0x1008), Just(0x1234)],
    ) {
        let node = NodeId::new(1).unwrap();
        let mut client = SdoClient::new(node, Duration::from_millis(50));
        let mut server = SdoServer::new(node);
        let mut od = od();
        let clean = faults.iter().all(|f| matches!(f, Fault::Pass));

        let first = client.start_download(target, 0, &data, Duration::ZERO).unwrap();
        let down = run_transfer(&mut client, &mut server, &mut od, first, &faults);
        prop_assert!(down.is_some(), "download did not end");
        prop_assert!(!client.is_busy());
        if clean && target == 0x2100 {
            prop_assert_eq!(down.unwrap(), Ok(SdoDone::Downloaded));
        }

        let first = client.start_upload(target, 0, Duration::ZERO).unwrap();
        let rest: Vec<Fault> = faults.iter().rev().cloned().collect();
        let up = run_transfer(&mut client, &mut server, &mut od, first, &rest);
        prop_assert!(up.is_some(), "upload did not end");
        prop_assert!(!client.is_busy());
        if clean && target == 0x2100 {
            prop_assert_eq!(up.clone().unwrap(), Ok(SdoDone::Uploaded(data.clone())));
        }
        if target == 0x1234 {
            // an object that does not exist is an abort, never a success
            prop_assert!(up.unwrap().is_err());
        }
    }

    #[test]
    fn sdo_server_answers_request_shaped_frames_with_8_bytes(
        reqs in proptest::collection::vec(
            (
                proptest::sample::select(&[0x20u8, 0x21, 0x23, 0x27, 0x2B, 0x2F, 0x22, 0x40, 0x60, 0x70, 0x00, 0x01, 0x10, 0x11, 0x0F, 0x80, 0xA0, 0xC0, 0xE0][..]),
                proptest::sample::select(&[0x2100u16, 0x6040, 0x607A, 0x1008, 0x0000, 0xFFFF][..]),
                any::<u8>(),
                any::<[u8; 4]>(),
                0usize..=8,
            ),
            1..24,
        ),
    ) {
        let mut s = SdoServer::new(NodeId::new(1).unwrap());
        let mut od = od();
        for (cmd, index, sub, data, len) in reqs {
            let mut b = [0u8; 8];
            b[0] = cmd;
            b[1..3].copy_from_slice(&index.to_le_bytes());
            b[3] = sub % 3;
            b[4..].copy_from_slice(&data);
            if let Some(r) = s.on_frame(&Frame::data(0x601, &b[..len]), &mut od).and_then(|o| o.reply) {
                prop_assert_eq!(r.id(), 0x581);
                prop_assert_eq!(r.payload().len(), 8);
            }
            // the typed objects keep their size whatever was written
            prop_assert_eq!(od.get_raw(0x6040, 0).map(<[u8]>::len), Ok(2));
            prop_assert_eq!(od.get_raw(0x607A, 0).map(<[u8]>::len), Ok(4));
        }
    }
}

// ---- PDO mappings of every shape -----------------------------------------------------------------

fn entries() -> impl Strategy<Value = Vec<MappingEntry>> {
    proptest::collection::vec(
        (
            any::<u16>(),
            any::<u8>(),
            prop_oneof![1u8..=64, Just(0u8), 65u8..=255],
        ),
        0..10,
    )
    .prop_map(|v| {
        v.into_iter()
            .map(|(i, s, b)| MappingEntry::new(i, s, b))
            .collect()
    })
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn pdo_mappings_are_built_or_refused_with_the_reason(es in entries()) {
        let total: u32 = es.iter().map(|e| u32::from(e.bits)).sum();
        match PdoMapping::new(es.clone()) {
            Ok(m) => {
                prop_assert!(!es.is_empty() && es.len() <= 8 && total <= 64);
                prop_assert!(es.iter().all(|e| (1..=64).contains(&e.bits)));
                prop_assert_eq!(m.len_bytes(), total.div_ceil(8) as usize);
            }
            Err(PdoError::EntryCount(n)) => prop_assert!(n == 0 || n > 8),
            Err(PdoError::BadEntryWidth { bits, .. }) => prop_assert!(bits == 0 || bits > 64),
            Err(PdoError::TooManyBits(t)) => prop_assert!(t > 64 && t == total),
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
    }

    #[test]
    fn pdo_values_round_trip_and_random_frames_decode_or_mismatch(
        es in entries(),
        raw in proptest::collection::vec(any::<u64>(), 10),
        frame in proptest::collection::vec(any::<u8>(), 0..=8),
    ) {
        let Ok(m) = PdoMapping::new(es) else { return Ok(()) };
        let values: Vec<u64> = m
            .entries()
            .iter()
            .zip(&raw)
            .map(|(e, &v)| to_raw(v as i64, e.bits))
            .collect();
        let bytes = m.encode(&values).unwrap();
        prop_assert_eq!(bytes.len(), m.len_bytes());
        prop_assert_eq!(&m.decode(&Frame::data(0x181, &bytes)).unwrap(), &values);
        for (e, &v) in m.entries().iter().zip(&values) {
            prop_assert_eq!(to_raw(sign_extend(v, e.bits), e.bits), v);
        }
        // a value one bit too wide is refused with its object named
        if let Some((k, e)) = m.entries().iter().enumerate().find(|(_, e)| e.bits < 64) {
            let mut wide = values.clone();
            wide[k] = 1u64 << e.bits;
            let refused = matches!(m.encode(&wide), Err(PdoError::ValueTooWide { index, .. }) if index == e.index);
            prop_assert!(refused);
        }
        let short = matches!(m.encode(&values[1..]), Err(PdoError::ValueCount { .. }));
        prop_assert!(short);
        match m.decode(&Frame::data(0x181, &frame)) {
            Ok(v) => prop_assert_eq!(v.len(), m.entries().len()),
            Err(PdoError::LengthMismatch { expected, got, .. }) => {
                prop_assert_eq!(expected, m.len_bytes());
                prop_assert_eq!(got, frame.len());
                prop_assert_ne!(got, expected);
            }
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
    }

    #[test]
    fn sign_extension_never_panics_for_any_width(raw in any::<u64>(), bits in any::<u8>(), v in any::<i64>()) {
        let _ = sign_extend(raw, bits);
        let r = to_raw(v, bits);
        if (1..64).contains(&bits) {
            prop_assert!(r >> bits == 0);
            // a value that fits comes back unchanged
            let fits = v.clamp(-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1);
            prop_assert_eq!(sign_extend(to_raw(fits, bits), bits), fits);
        }
    }
}
