//! pkmctl's CANopen client side against an independent CANopen implementation:
//! python `canopen` 2.4.1 `LocalNode` with an EPOS2-like EDS
//! (`tests/interop/canopen_node.py`, `tests/interop/epos_like.eds`), both on the
//! slcan hub — pkmctl through its `slcan+tcp:` transport, python through
//! python-can's `slcan` interface on `socket://`. Real time, bounded timeouts.
//!
//! Needs python-can, canopen and pyserial: `PKMCTL_PYTHON`, else `python3` if it has
//! them, else a venv the tests set up under target/ (tests/interop/python.rs). Without
//! Python and pip the tests fail and say so; they are never skipped.

#[path = "interop/python.rs"]
mod python;

use std::time::{Duration, Instant};

use pkmctl::can::slcan::SlcanHub;
use pkmctl::can::{self, CanTransport, Frame};
use pkmctl::canopen::NodeId;
use pkmctl::canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent};
use pkmctl::canopen::nmt::NmtState;
use pkmctl::canopen::sdo::{AbortCode, AbortOrigin, SdoAbort, SdoClient, SdoDone, SdoEvent};

use python::Peer;

const NODE: u8 = 1;
/// Per-frame SDO timeout. python canopen answers in about a millisecond; the margin
/// is for a CI machine busy compiling.
const SDO_TIMEOUT: Duration = Duration::from_secs(1);
/// `DefaultValue` of 0x1008 in `tests/interop/epos_like.eds`.
const DEVICE_NAME: &str = "EPOS2 70/10 interop peer (python canopen LocalNode)";

fn node() -> NodeId {
    NodeId::new(NODE).unwrap()
}

/// The console side: pkmctl's transport, SDO client and heartbeat consumer, with
/// every heartbeat of the node and every consumer event kept for the assertions.
struct Console {
    bus: Box<dyn CanTransport>,
    t0: Instant,
    sdo: SdoClient,
    consumer: HeartbeatConsumer,
    /// (receive time, state byte) of every 0x700+id frame.
    heartbeats: Vec<(Duration, u8)>,
    events: Vec<(Duration, HeartbeatEvent)>,
    /// Command bytes (byte 0) of the SDO frames of the last transfer, requests and
    /// responses in bus order: shows expedited vs segmented on the wire.
    wire: Vec<u8>,
    peer: Peer,
    hub: SlcanHub,
}

impl Console {
    /// Starts the hub, opens pkmctl's transport on it, then starts the python node
    /// and waits for its boot-up message.
    async fn start_with_node() -> Console {
        let python = python::python();
        python::require_modules(&python, &["can", "canopen", "serial"]);
        let hub = SlcanHub::start().await.unwrap();
        let bus = can::open(&hub.uri()).await.unwrap();
        let t0 = Instant::now();
        let mut consumer = HeartbeatConsumer::new();
        // Watch from before the node starts so that its boot-up is seen as such.
        consumer.watch(node(), Duration::from_secs(60), Duration::ZERO);
        let peer = Peer::spawn(
            &python,
            &python::script("canopen_node.py"),
            &[
                hub.addr().port().to_string(),
                "--node-id".into(),
                NODE.to_string(),
                "--time-limit".into(),
                "30".into(),
            ],
        );
        let mut console = Console {
            bus,
            t0,
            sdo: SdoClient::new(node(), SDO_TIMEOUT),
            consumer,
            heartbeats: Vec::new(),
            events: Vec::new(),
            wire: Vec::new(),
            peer,
            hub,
        };
        // Python start-up with the canopen import takes ~0.5 s; 15 s for a loaded CI.
        let deadline = console.now() + Duration::from_secs(15);
        let bootup = loop {
            match console.recv_until(deadline).await {
                Some(f) if f.id() == 0x700 + u16::from(NODE) => break f,
                Some(_) => {}
                None => panic!(
                    "no boot-up from the python canopen node within 15 s (READY printed: {})\n{}",
                    console.peer.printed("READY"),
                    console.peer.log()
                ),
            }
        };
        assert_eq!(bootup, Frame::data(0x701, &[0x00]), "boot-up 701#00");
        assert_eq!(
            console.events.last().map(|e| e.1),
            Some(HeartbeatEvent::Rebooted { node: node() }),
            "the consumer reads 701#00 as a boot-up"
        );
        console.consumer.unwatch(node());
        console
    }

    fn now(&self) -> Duration {
        self.t0.elapsed()
    }

    /// The next frame before `deadline` (time since start), or `None` at the
    /// deadline. Every frame goes to the heartbeat consumer too.
    async fn recv_until(&mut self, deadline: Duration) -> Option<Frame> {
        let wait = deadline.saturating_sub(self.now());
        let frame = match tokio::time::timeout(wait, self.bus.recv()).await {
            Err(_) => return None,
            Ok(Ok(r)) => r.frame,
            Ok(Err(e)) => panic!("pkmctl transport failed: {e}\n{}", self.peer.log()),
        };
        let now = self.now();
        if frame.id() == 0x580 + u16::from(NODE) && !frame.is_empty() {
            self.wire.push(frame.payload()[0]);
        }
        if frame.id() == 0x700 + u16::from(NODE) && !frame.is_remote() && frame.len() == 1 {
            self.heartbeats.push((now, frame.payload()[0]));
        }
        if let Some(ev) = self.consumer.on_frame(&frame, now) {
            self.events.push((now, ev));
        }
        Some(frame)
    }

    /// Receives (and records) frames until `deadline`, polling the consumer.
    async fn listen_until(&mut self, deadline: Duration) {
        loop {
            let step = self
                .consumer
                .next_deadline()
                .map_or(deadline, |d| d.min(deadline) + Duration::from_millis(1));
            self.recv_until(step).await;
            let now = self.now();
            for ev in self.consumer.poll(now) {
                self.events.push((now, ev));
            }
            if now >= deadline {
                return;
            }
        }
    }

    async fn send(&mut self, frame: Frame) {
        if frame.id() == 0x600 + u16::from(NODE) {
            self.wire.push(frame.payload()[0]);
        }
        if let Err(e) = self.bus.send(frame).await {
            panic!("cannot send {frame}: {e}\n{}", self.peer.log());
        }
    }

    /// Runs one SDO transfer that `first` started to its end.
    async fn transfer(&mut self, first: Frame) -> Result<SdoDone, SdoAbort> {
        self.wire.clear();
        self.send(first).await;
        loop {
            let deadline = self.sdo.deadline().expect("transfer running");
            let event = match self.recv_until(deadline).await {
                Some(frame) => {
                    let now = self.now();
                    self.sdo.on_frame(&frame, now)
                }
                None => {
                    let now = self.now();
                    self.sdo.poll(now)
                }
            };
            match event {
                None => {}
                Some(SdoEvent::Send(frame)) => self.send(frame).await,
                Some(SdoEvent::Done(done)) => return Ok(done),
                Some(SdoEvent::Aborted(abort)) => {
                    if let Some(frame) = abort.send {
                        self.send(frame).await;
                    }
                    return Err(abort);
                }
            }
        }
    }

    async fn upload(&mut self, index: u16, sub: u8) -> Result<Vec<u8>, SdoAbort> {
        let now = self.now();
        let first = self.sdo.start_upload(index, sub, now).unwrap();
        match self.transfer(first).await? {
            SdoDone::Uploaded(data) => Ok(data),
            SdoDone::Downloaded => panic!("upload of 0x{index:04X}:{sub} ended as a download"),
        }
    }

    async fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbort> {
        let now = self.now();
        let first = self.sdo.start_download(index, sub, data, now).unwrap();
        match self.transfer(first).await? {
            SdoDone::Downloaded => Ok(()),
            SdoDone::Uploaded(_) => panic!("download to 0x{index:04X}:{sub} ended as an upload"),
        }
    }

    /// An upload that must succeed; a failure shows the node's output.
    async fn read(&mut self, index: u16, sub: u8) -> Vec<u8> {
        match self.upload(index, sub).await {
            Ok(data) => data,
            Err(abort) => panic!("reading 0x{index:04X}:{sub}: {abort}\n{}", self.peer.log()),
        }
    }

    async fn write(&mut self, index: u16, sub: u8, data: &[u8]) {
        if let Err(abort) = self.download(index, sub, data).await {
            panic!("writing 0x{index:04X}:{sub}: {abort}\n{}", self.peer.log());
        }
    }

    /// Closes the node's stdin and checks it exits cleanly.
    async fn finish(self) {
        let (status, log) = self.peer.finish(Duration::from_secs(5)).await;
        assert!(
            status.success(),
            "python canopen node exited with {status}\n{log}"
        );
        drop(self.hub);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sdo_client_reads_and_writes_python_canopen_local_node_expedited_and_segmented() {
    let mut c = Console::start_with_node().await;

    // 0x1018:1 vendor id, expedited upload (4 bytes): maxon is 0x000000FB.
    let vendor = c.read(0x1018, 1).await;
    assert_eq!(vendor, 0xFBu32.to_le_bytes(), "0x1018:1 vendor id");
    assert_eq!(
        c.wire,
        [0x40, 0x43],
        "expedited upload, 4 bytes, size indicated"
    );
    assert_eq!(c.read(0x1000, 0).await, 0x0002_0192u32.to_le_bytes());
    assert_eq!(c.read(0x6041, 0).await, 0x0240u16.to_le_bytes());
    assert_eq!(c.read(0x20C4, 3).await, 60u16.to_le_bytes());

    // 0x1008 device name, 51 bytes: segmented upload over 8 segments.
    let name = c.read(0x1008, 0).await;
    assert_eq!(String::from_utf8_lossy(&name), DEVICE_NAME);
    // initiate 40 / 41 + size, then 8 segment requests 60/70 each answered; the
    // last segment carries 51 - 7 * 7 = 2 bytes: toggle 1, n = 5, c = 1 -> 0x1B.
    assert_eq!(c.wire.len(), 2 + 2 * 8, "{:02X?}", c.wire);
    assert_eq!(&c.wire[..4], [0x40, 0x41, 0x60, 0x00]);
    assert_eq!(&c.wire[16..], [0x70, 0x1B]);

    // 0x607F max profile velocity, expedited download and read back.
    assert_eq!(c.read(0x607F, 0).await, 25_000u32.to_le_bytes());
    c.write(0x607F, 0, &12_345u32.to_le_bytes()).await;
    assert_eq!(c.wire, [0x23, 0x60], "expedited download, 4 bytes");
    assert_eq!(c.read(0x607F, 0).await, 12_345u32.to_le_bytes());
    // 1- and 2-byte expedited downloads (n = 3, n = 2 in the command byte).
    c.write(0x6060, 0, &[7]).await;
    assert_eq!(c.wire, [0x2F, 0x60]);
    assert_eq!(c.read(0x6060, 0).await, [7]);
    c.write(0x6040, 0, &0x000Fu16.to_le_bytes()).await;
    assert_eq!(c.wire, [0x2B, 0x60]);
    assert_eq!(c.read(0x6040, 0).await, 0x000Fu16.to_le_bytes());

    // 0x1F50:1 DOMAIN, segmented download of 40 bytes (6 segments, the last one
    // partly filled) and segmented read back.
    let program: Vec<u8> = (0..40u8).map(|i| i.wrapping_mul(37) ^ 0xA5).collect();
    c.write(0x1F50, 1, &program).await;
    // initiate 21 + size / 60, then 6 segments acked 20/30 alternately; the last
    // carries 40 - 5 * 7 = 5 bytes: toggle 1, n = 2, c = 1 -> 0x15.
    assert_eq!(
        c.wire,
        [
            0x21, 0x60, 0x00, 0x20, 0x10, 0x30, 0x00, 0x20, 0x10, 0x30, 0x00, 0x20, 0x15, 0x30
        ],
        "segmented download"
    );
    assert_eq!(c.read(0x1F50, 1).await, program);
    // Exactly one full segment (7 bytes) and a 5-byte one: > 4 bytes is segmented.
    c.write(0x1F50, 1, b"pkmctl!").await;
    assert_eq!(c.read(0x1F50, 1).await, b"pkmctl!");
    c.write(0x1F50, 1, b"hello").await;
    assert_eq!(c.read(0x1F50, 1).await, b"hello");

    // Aborts from the server, decoded by pkmctl's AbortCode.
    let missing = c.upload(0x2FFF, 0).await.unwrap_err();
    assert_eq!(
        (missing.index, missing.sub, missing.code, missing.origin),
        (0x2FFF, 0, AbortCode::NO_OBJECT, AbortOrigin::Server)
    );
    assert_eq!(
        missing.code.to_string(),
        "0x06020000: object does not exist in the object dictionary"
    );
    assert!(missing.to_string().contains("object does not exist"));
    let no_sub = c.upload(0x1018, 9).await.unwrap_err();
    assert_eq!(no_sub.code, AbortCode::NO_SUBINDEX);
    assert_eq!(no_sub.code.description(), "sub-index does not exist");
    let read_only = c.download(0x6041, 0, &[0, 0]).await.unwrap_err();
    assert_eq!(read_only.code, AbortCode::READ_ONLY);
    assert_eq!(
        read_only.code.description(),
        "attempt to write a read only object"
    );
    // The server still works after the aborts.
    assert_eq!(c.read(0x1018, 1).await, 0xFBu32.to_le_bytes());

    c.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeat_consumer_sees_100_ms_heartbeats_after_writing_0x1017() {
    let mut c = Console::start_with_node().await;
    // 0x1017 defaults to 0 in the EDS: no heartbeat before pkmctl writes it.
    assert_eq!(c.read(0x1017, 0).await, [0, 0]);
    let before = c.heartbeats.len();

    // python canopen starts the producer (first heartbeat at once) before it sends
    // the download response, so time from the request.
    let start = c.now();
    c.write(0x1017, 0, &100u16.to_le_bytes()).await;
    // Consumer time 2.5 x the producer time: tolerant of a loaded CI, still catches a
    // heartbeat that never started or stopped.
    c.consumer.watch(node(), Duration::from_millis(250), start);
    c.listen_until(start + Duration::from_millis(1050)).await;

    let beats: Vec<(Duration, u8)> = c.heartbeats[before..].to_vec();
    let times: Vec<u128> = beats.iter().map(|b| (b.0 - start).as_millis()).collect();
    let report = format!(
        "heartbeats at {times:?} ms after writing 0x1017, events {:?}\n{}",
        c.events,
        c.peer.log()
    );
    assert!(
        beats.iter().all(|b| b.1 == 0x7F),
        "python canopen reports pre-operational (0x7F): {report}"
    );
    assert_eq!(c.consumer.state(node()), Some(NmtState::PreOperational));
    assert!(beats.len() >= 8, "about 10 heartbeats in 1.05 s: {report}");
    let span = beats.last().unwrap().0 - beats.first().unwrap().0;
    let mean_ms = span.as_secs_f64() * 1e3 / (beats.len() - 1) as f64;
    assert!(
        (85.0..=120.0).contains(&mean_ms),
        "mean heartbeat period {mean_ms:.1} ms, expected ~100 ms: {report}"
    );
    println!(
        "python canopen heartbeat: {} beats in 1.05 s, mean period {mean_ms:.1} ms (0x1017 = 100 ms)",
        beats.len()
    );
    let lost = c
        .events
        .iter()
        .any(|(t, e)| *t >= start && matches!(e, HeartbeatEvent::Lost { .. }));
    assert!(!lost, "no heartbeat loss at 100 ms: {report}");

    // 0x1017 = 0 stops the producer: the consumer reports the loss, once.
    c.write(0x1017, 0, &[0, 0]).await;
    let stopped = c.now();
    let n_events = c.events.len();
    c.listen_until(stopped + Duration::from_millis(600)).await;
    let after: Vec<HeartbeatEvent> = c.events[n_events..].iter().map(|e| e.1).collect();
    assert!(
        matches!(after.as_slice(), [HeartbeatEvent::Lost { node: n, after }]
            if *n == node() && *after > Duration::from_millis(250)),
        "one loss after the heartbeat stopped, got {after:?}\n{}",
        c.peer.log()
    );
    let late = c.heartbeats.iter().filter(|b| b.0 > stopped).count();
    assert!(late <= 1, "{late} heartbeats after 0x1017 = 0");

    c.finish().await;
}
