//! The simulated bus: delivery, faults, taps and timing.

use super::*;

fn f(id: u16, data: &[u8]) -> Frame {
    Frame::data(id, data)
}

#[tokio::test(start_paused = true)]
async fn frame_reaches_every_other_port_but_not_the_sender() {
    let bus = SimBus::new();
    let (a, b, c) = (bus.connect("a"), bus.connect("b"), bus.connect("c"));
    a.send(f(0x601, &[0x40, 0x41, 0x60, 0])).await.unwrap();
    assert_eq!(
        b.recv().await.unwrap().frame,
        f(0x601, &[0x40, 0x41, 0x60, 0])
    );
    assert_eq!(
        c.recv().await.unwrap().frame,
        f(0x601, &[0x40, 0x41, 0x60, 0])
    );
    assert_eq!(a.try_recv(), None);
    let n = bus.counters();
    assert_eq!((n.sent, n.delivered), (1, 2));
}

#[tokio::test(start_paused = true)]
async fn dropped_port_leaves_the_bus() {
    let bus = SimBus::new();
    let a = bus.connect("a");
    let b = bus.connect("b");
    drop(b);
    a.send_now(f(0x80, &[])).unwrap();
    assert_eq!(bus.counters().delivered, 0);
    assert_eq!(bus.find_port("b"), None);
    assert_eq!(bus.find_port("a"), Some(a.id()));
}

#[test]
fn drop_fraction_is_deterministic_for_a_seed_and_close_to_the_fraction() {
    let pattern = |seed| {
        let bus = SimBus::with_options(seed, 10_000);
        let (a, b) = (bus.connect("a"), bus.connect("b"));
        bus.set_drop_fraction(0.25);
        let mut got = Vec::new();
        for i in 0..2000u16 {
            a.send_now(f(0x100, &i.to_le_bytes())).unwrap();
            got.push(b.try_recv().is_some());
        }
        (got, bus.counters().dropped)
    };
    let (p1, dropped) = pattern(7);
    assert_eq!(pattern(7).0, p1);
    assert_ne!(pattern(8).0, p1);
    assert!((400..600).contains(&dropped), "{dropped}");
    assert_eq!(p1.iter().filter(|r| !**r).count() as u64, dropped);
}

#[test]
fn drop_next_loses_exactly_n_frames_within_the_fault_id_range() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_faults(Faults {
        ids: Some(0x580..=0x5FF),
        ..Faults::default()
    });
    bus.drop_next(2);
    for id in [0x581, 0x701, 0x581, 0x581] {
        a.send_now(f(id, &[1])).unwrap();
    }
    assert_eq!(b.try_recv(), Some(f(0x701, &[1])));
    assert_eq!(b.try_recv(), Some(f(0x581, &[1])));
    assert_eq!(b.try_recv(), None);
    assert_eq!(bus.counters().dropped, 2);
}

#[tokio::test(start_paused = true)]
async fn delay_holds_frames_for_the_delay_and_keeps_their_order() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_delay(Duration::from_millis(5));
    let t0 = Instant::now();
    a.send_now(f(0x181, &[1])).unwrap();
    a.send_now(f(0x181, &[2])).unwrap();
    tokio::time::sleep(Duration::from_millis(4)).await;
    assert_eq!(b.try_recv(), None);
    assert_eq!(b.recv().await.unwrap().frame, f(0x181, &[1]));
    assert_eq!(t0.elapsed(), Duration::from_millis(5));
    // Back to no delay: a new frame still queues behind the delayed one.
    bus.set_delay(Duration::ZERO);
    a.send_now(f(0x181, &[3])).unwrap();
    assert_eq!(b.recv().await.unwrap().frame, f(0x181, &[2]));
    assert_eq!(b.recv().await.unwrap().frame, f(0x181, &[3]));
}

#[test]
fn corruption_flips_exactly_one_payload_bit() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_corrupt_fraction(1.0);
    let sent = f(0x201, &[0x11, 0x22, 0x33, 0x44]);
    for _ in 0..50 {
        a.send_now(sent).unwrap();
        let got = b.try_recv().unwrap();
        assert_eq!((got.id(), got.len()), (sent.id(), sent.len()));
        let flipped: u32 = got
            .payload()
            .iter()
            .zip(sent.payload())
            .map(|(x, y)| (x ^ y).count_ones())
            .sum();
        assert_eq!(flipped, 1);
    }
    assert_eq!(bus.counters().corrupted, 50);
}

#[tokio::test(start_paused = true)]
async fn bus_off_refuses_sends_and_reports_an_error_frame_until_recovered() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_bus_off(true);
    assert_eq!(
        b.recv().await.unwrap().frame,
        Frame::error(CanError::BusOff)
    );
    assert_eq!(
        a.recv().await.unwrap().frame,
        Frame::error(CanError::BusOff)
    );
    let err = a.send(f(0x80, &[])).await.unwrap_err();
    assert!(matches!(err, TransportError::BusOff { .. }), "{err}");
    assert_eq!(err.to_string(), "sim:a: bus-off, frame not sent");
    // Staying off does not repeat the error frame.
    bus.set_bus_off(true);
    assert_eq!(b.try_recv(), None);
    bus.set_bus_off(false);
    a.send(f(0x80, &[])).await.unwrap();
    assert_eq!(b.recv().await.unwrap().frame, f(0x80, &[]));
    assert_eq!(bus.counters().refused, 1);
}

#[test]
fn error_passive_is_delivered_to_every_port_and_frames_still_flow() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_error_passive();
    assert_eq!(a.try_recv(), Some(Frame::error(CanError::ErrorPassive)));
    assert_eq!(b.try_recv(), Some(Frame::error(CanError::ErrorPassive)));
    a.send_now(f(0x80, &[])).unwrap();
    assert_eq!(b.try_recv(), Some(f(0x80, &[])));
}

#[test]
fn unplugged_node_neither_sends_nor_receives_until_replugged() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("console"), bus.connect("drive3"));
    let drive = bus.find_port("drive3").unwrap();
    assert!(bus.unplug(drive));
    b.send_now(f(0x703, &[5])).unwrap();
    a.send_now(f(0x603, &[0x40])).unwrap();
    assert_eq!(a.try_recv(), None);
    assert_eq!(b.try_recv(), None);
    assert_eq!(bus.counters().unplugged_sends, 1);
    assert!(bus.replug(drive));
    b.send_now(f(0x703, &[5])).unwrap();
    assert_eq!(a.try_recv(), Some(f(0x703, &[5])));
    assert!(!bus.unplug(PortId(999)));
}

#[test]
fn full_queue_counts_an_overrun_instead_of_blocking_the_sender() {
    let bus = SimBus::with_options(1, 2);
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    for i in 0..3u8 {
        a.send_now(f(0x100, &[i])).unwrap();
    }
    assert_eq!(bus.counters().overruns, 1);
    assert_eq!(b.try_recv(), Some(f(0x100, &[0])));
    assert_eq!(b.try_recv(), Some(f(0x100, &[1])));
    assert_eq!(b.try_recv(), None);
}

#[tokio::test(start_paused = true)]
async fn tap_sees_wire_frames_with_sender_and_time_but_not_dropped_ones() {
    let bus = SimBus::new();
    let mut tap = bus.tap();
    let (a, _b) = (bus.connect("a"), bus.connect("b"));
    let t0 = Instant::now();
    a.send_now(f(0x181, &[1])).unwrap();
    bus.drop_next(1);
    a.send_now(f(0x181, &[2])).unwrap();
    tokio::time::sleep(Duration::from_millis(3)).await;
    bus.inject_error(CanError::NoAck);
    let first = tap.recv().await.unwrap();
    assert_eq!(
        (first.at, first.from, first.frame),
        (t0, Some(a.id()), f(0x181, &[1]))
    );
    let second = tap.recv().await.unwrap();
    assert_eq!(
        (second.at - t0, second.from, second.frame),
        (
            Duration::from_millis(3),
            None,
            Frame::error(CanError::NoAck)
        )
    );
    assert!(tap.try_recv().is_err());
}

#[test]
fn error_frames_cannot_be_sent() {
    let bus = SimBus::new();
    let a = bus.connect("a");
    let err = a.send_now(Frame::error(CanError::BusOff)).unwrap_err();
    assert!(matches!(err, TransportError::Unsendable { .. }), "{err}");
}

#[test]
fn delay_without_a_runtime_delivers_at_once_rather_than_panicking() {
    let bus = SimBus::new();
    let (a, b) = (bus.connect("a"), bus.connect("b"));
    bus.set_delay(Duration::from_millis(1));
    a.send_now(f(0x80, &[])).unwrap();
    assert_eq!(b.try_recv(), Some(f(0x80, &[])));
}
