//! slcan over TCP: pkmctl transports against the test hub and against scripted
//! fake adapters (loopback only).

use std::time::Duration;

use pkmctl::can::slcan::SlcanHub;
use pkmctl::can::{self, CanTransport, Frame, OpenError, TransportError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// Loopback I/O is quick but real: bound every wait so a bug fails, not hangs.
async fn within<T>(fut: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(5), fut)
        .await
        .expect("timed out on loopback")
}

/// Read until `n` carriage returns have arrived; returns everything read.
async fn read_lines(stream: &mut TcpStream, n: usize) -> Vec<u8> {
    let mut got = Vec::new();
    let mut buf = [0u8; 256];
    while got.iter().filter(|&&b| b == b'\r').count() < n {
        let k = stream.read(&mut buf).await.unwrap();
        assert!(
            k > 0,
            "peer closed after {:?}",
            got.escape_ascii().to_string()
        );
        got.extend_from_slice(&buf[..k]);
    }
    got
}

/// A one-client adapter: answers the three opening commands with `replies`,
/// then writes `after_open` and closes (or holds the connection if `hold`).
async fn fake_adapter(
    replies: [&'static [u8]; 3],
    after_open: &'static [u8],
    hold: bool,
) -> (String, tokio::task::JoinHandle<Vec<u8>>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let task = tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.unwrap();
        let mut received = Vec::new();
        for reply in replies {
            received.extend(read_lines(&mut s, 1).await);
            s.write_all(reply).await.unwrap();
        }
        s.write_all(after_open).await.unwrap();
        if hold {
            let mut sink = [0u8; 64];
            while s.read(&mut sink).await.unwrap_or(0) > 0 {}
        }
        received
    });
    (format!("127.0.0.1:{}", addr.port()), task)
}

#[tokio::test]
async fn two_slcan_tcp_transports_exchange_frames_through_the_hub() {
    let hub = SlcanHub::start().await.unwrap();
    let console = within(can::open(&hub.uri())).await.unwrap();
    let drive = within(can::open(&format!("{}@500k", hub.uri())))
        .await
        .unwrap();
    let third = within(can::open(&hub.uri())).await.unwrap();

    let sdo = Frame::data(0x601, &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
    console.send(sdo).await.unwrap();
    assert_eq!(within(drive.recv()).await.unwrap().frame, sdo);
    assert_eq!(within(third.recv()).await.unwrap().frame, sdo);

    let reply = Frame::data(0x581, &[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02]);
    drive.send(reply).await.unwrap();
    drive.send(Frame::remote(0x701, 1).unwrap()).await.unwrap();
    assert_eq!(within(console.recv()).await.unwrap().frame, reply);
    assert_eq!(
        within(console.recv()).await.unwrap().frame,
        Frame::remote(0x701, 1).unwrap()
    );
    assert_eq!(within(third.recv()).await.unwrap().frame, reply);
}

/// Read exactly as many bytes as `expected` and compare.
async fn expect(stream: &mut TcpStream, expected: &[u8]) {
    let mut got = vec![0u8; expected.len()];
    within(stream.read_exact(&mut got)).await.unwrap();
    assert_eq!(
        got.escape_ascii().to_string(),
        expected.escape_ascii().to_string()
    );
}

#[tokio::test]
async fn hub_answers_commands_byte_for_byte_and_relays_only_to_open_clients() {
    let hub = SlcanHub::start().await.unwrap();
    let mut a = TcpStream::connect(hub.addr()).await.unwrap();
    let mut b = TcpStream::connect(hub.addr()).await.unwrap();

    // A closed adapter refuses to transmit; unknown commands get BEL.
    a.write_all(b"t0800\rS8\rO\rV\rN\rX\r").await.unwrap();
    expect(&mut a, b"\x07\r\rV1013\rNHUB0\r\x07").await;

    b.write_all(b"O\r").await.unwrap();
    expect(&mut b, b"\r").await;
    a.write_all(b"t1812ABCD\rT123456781AA\rt12\r")
        .await
        .unwrap();
    // Sender: z for standard, Z for extended, BEL for the malformed line.
    expect(&mut a, b"z\rZ\r\x07").await;
    // Receiver: both valid frame lines verbatim, the bad one not at all.
    expect(&mut b, b"t1812ABCD\rT123456781AA\r").await;

    // After C, b hears nothing; a's next frame is acked but goes nowhere.
    b.write_all(b"C\r").await.unwrap();
    expect(&mut b, b"\r").await;
    a.write_all(b"t0800\r").await.unwrap();
    expect(&mut a, b"z\r").await;
    b.write_all(b"V\r").await.unwrap();
    expect(&mut b, b"V1013\r").await;
}

#[tokio::test]
async fn open_sends_close_bitrate_open_then_recv_reports_disconnect_when_the_peer_closes() {
    let (addr, adapter) = fake_adapter([b"\x07", b"\r", b"\r"], b"t0800\r", false).await;
    let t = within(can::open(&format!("slcan+tcp:{addr}@125k")))
        .await
        .unwrap();
    assert_eq!(within(adapter).await.unwrap(), b"C\rS4\rO\r".to_vec());
    assert_eq!(
        within(t.recv()).await.unwrap().frame,
        Frame::data(0x080, &[])
    );
    for _ in 0..2 {
        let err = within(t.recv()).await.unwrap_err();
        assert!(matches!(err, TransportError::Disconnected { .. }), "{err}");
        assert!(err.to_string().contains(&addr), "{err}");
    }
}

#[tokio::test]
async fn garbage_and_extended_frames_from_the_adapter_are_skipped() {
    let stream: &[u8] = b"\xff\xfe garbage\rT123456781AA\rt18\rz\r\x07t1811AA\r";
    let (addr, _adapter) = fake_adapter([b"\r", b"\r", b"\r"], stream, true).await;
    let t = within(can::open(&format!("slcan+tcp:{addr}")))
        .await
        .unwrap();
    assert_eq!(
        within(t.recv()).await.unwrap().frame,
        Frame::data(0x181, &[0xAA])
    );
}

#[tokio::test]
async fn adapter_refusing_open_is_a_typed_error_naming_the_command() {
    let (addr, _adapter) = fake_adapter([b"\r", b"\r", b"\x07"], b"", true).await;
    let uri = format!("slcan+tcp:{addr}");
    let err = within(can::open(&uri)).await.err().unwrap();
    assert!(
        matches!(&err, OpenError::AdapterRejected { command, .. } if command == "O"),
        "{err}"
    );
    assert_eq!(
        err.to_string(),
        format!("slcan adapter ({uri}) refused command \"O\" (BEL)")
    );
}

#[tokio::test(start_paused = true)]
async fn silent_adapter_times_out_on_the_bitrate_command() {
    // Accepts and reads, never answers. Paused time skips the 1 s timeouts.
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let _server = tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.unwrap();
        let mut sink = [0u8; 64];
        while s.read(&mut sink).await.unwrap_or(0) > 0 {}
    });
    let err = can::open(&format!("slcan+tcp:{addr}")).await.err().unwrap();
    assert!(
        matches!(&err, OpenError::AdapterSilent { command, timeout_ms: 1000, .. } if command == "S8"),
        "{err}"
    );
}

#[tokio::test]
async fn connection_refused_names_the_address_and_os_error() {
    // Bind then drop a listener to get a port that is very likely closed.
    let port = TcpListener::bind("127.0.0.1:0")
        .await
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let uri = format!("slcan+tcp:127.0.0.1:{port}");
    let err = within(can::open(&uri)).await.err().unwrap();
    let OpenError::Connect { addr, source, .. } = &err else {
        panic!("unexpected {err}");
    };
    assert_eq!(addr, &format!("127.0.0.1:{port}"));
    assert!(err.to_string().contains(&source.to_string()), "{err}");
}

#[tokio::test]
async fn sending_after_the_hub_is_gone_fails_with_a_typed_error() {
    let hub = SlcanHub::start().await.unwrap();
    let t = within(can::open(&hub.uri())).await.unwrap();
    drop(hub);
    let err = within(t.recv()).await.unwrap_err();
    assert!(matches!(err, TransportError::Disconnected { .. }), "{err}");
    // The first write after a close may still be accepted by the kernel; a later one fails.
    let mut last = Ok(());
    for _ in 0..50 {
        last = t.send(Frame::data(0x80, &[])).await;
        if last.is_err() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let err = last.unwrap_err();
    assert!(
        matches!(
            err,
            TransportError::Disconnected { .. } | TransportError::Io { .. }
        ),
        "{err}"
    );
}

/// A listener whose accept queue is full: the kernel drops every further SYN, so a connect to
/// it gets no answer at all (as from a host that is down or filtered).
async fn silent_listener() -> (tokio::net::TcpListener, std::net::TcpStream) {
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let listener = sock.listen(0).unwrap();
    // The one connection a backlog of 0 admits, never accepted: the queue stays full.
    let filler = std::net::TcpStream::connect(listener.local_addr().unwrap()).unwrap();
    (listener, filler)
}

#[tokio::test]
async fn a_tcp_connect_without_an_answer_gives_up_naming_its_timeout_and_the_profile_key() {
    let (listener, _filler) = silent_listener().await;
    let uri = format!("slcan+tcp:{}", listener.local_addr().unwrap());
    let err = within(can::open_within(&uri, Duration::from_millis(300)))
        .await
        .err()
        .expect("no connection can be made");
    assert!(matches!(err, OpenError::ConnectTimeout { .. }), "{err}");
    let msg = err.to_string();
    for part in [uri.as_str(), "within 300 ms", "bus.connect_timeout_ms"] {
        assert!(msg.contains(part), "{part} in {msg}");
    }
}

#[tokio::test]
async fn connect_through_the_wiring_takes_its_timeout_from_the_profile() {
    use pkmctl::console::opener::RigOpener;
    let (listener, _filler) = silent_listener().await;
    let uri = format!("slcan+tcp:{}", listener.local_addr().unwrap());
    let mut profile =
        pkmctl::profile::Profile::load(std::path::Path::new("profiles/usp-3prrr.toml")).unwrap();
    profile.bus.connect_timeout_ms = 250;
    let opener = pkmctl::wiring::BusOpener::new(&uri, &profile);
    let err = within(opener.open(pkmctl::model::UnlockSet::NONE))
        .await
        .err()
        .expect("no connection can be made");
    let msg = err.to_string();
    assert!(
        msg.contains("within 250 ms (bus.connect_timeout_ms)"),
        "{msg}"
    );
}

#[tokio::test]
async fn a_tcp_adapter_has_a_direct_write_path_for_the_stop_thread() {
    // The stop thread (and the heartbeat keeper) write from outside the runtime: the line
    // goes out through the transport's writer thread, in order with the async sends.
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    // Answers the three opening commands, then keeps everything until the end of stream.
    let adapter = tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.unwrap();
        for _ in 0..3 {
            read_lines(&mut s, 1).await;
            s.write_all(b"\r").await.unwrap();
        }
        let mut received = Vec::new();
        s.read_to_end(&mut received).await.unwrap();
        received
    });
    let t = within(can::open(&format!("slcan+tcp:{addr}")))
        .await
        .unwrap();
    let direct = t.direct_sender().expect("slcan over TCP has a direct path");
    within(t.send(Frame::data(0x201, &[0x07, 0x0F, 0x00])))
        .await
        .unwrap();
    std::thread::spawn(move || direct.send_direct(Frame::data(0x201, &[0x07, 0x02, 0x00])))
        .join()
        .unwrap()
        .unwrap();
    within(t.send(Frame::data(0x080, &[]))).await.unwrap();
    drop(t);
    let received = within(adapter).await.unwrap();
    let text = String::from_utf8_lossy(&received).into_owned();
    assert_eq!(text, "t2013070F00\rt2013070200\rt0800\r");
}
