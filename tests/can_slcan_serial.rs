//! slcan over a serial device, with a pseudo-terminal playing the USB adapter.

use std::io::{Read, Write};
use std::time::Duration;

use pkmctl::can::{self, Frame, OpenError, TransportError};
use serialport::{SerialPort, TTYPort};

/// Read from the adapter side until `n` carriage returns; bounded so a bug fails.
fn read_lines(master: &mut TTYPort, n: usize) -> Vec<u8> {
    let mut got = Vec::new();
    let mut buf = [0u8; 256];
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    while got.iter().filter(|&&b| b == b'\r').count() < n {
        assert!(
            std::time::Instant::now() < deadline,
            "adapter saw only {:?}",
            got.escape_ascii().to_string()
        );
        match master.read(&mut buf) {
            Ok(k) => got.extend_from_slice(&buf[..k]),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("pty read: {e}"),
        }
    }
    got
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_adapter_opens_with_c_s_o_and_exchanges_frames() {
    let (mut master, mut slave) = TTYPort::pair().expect("pseudo-terminal pair");
    let path = slave.name().expect("pty slave path");
    // A pty hangs up when its last slave closes, so keep one open, but as a plain
    // file: serialport's own handle holds an flock that would lock pkmctl out.
    slave.set_exclusive(false).unwrap();
    let keep_slave_open = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&path)
        .unwrap();
    drop(slave);
    master.set_timeout(Duration::from_millis(50)).unwrap();

    let adapter = std::thread::spawn(move || {
        let mut opening = Vec::new();
        for _ in 0..3 {
            opening.extend(read_lines(&mut master, 1));
            master.write_all(b"\r").unwrap();
        }
        master.write_all(b"t701100\r").unwrap();
        let transmitted = read_lines(&mut master, 1);
        master.write_all(b"z\r").unwrap();
        (opening, transmitted, master)
    });

    let uri = format!("slcan:{path}@250k");
    let t = tokio::time::timeout(Duration::from_secs(5), can::open(&uri))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(t.uri(), uri);
    let heartbeat = tokio::time::timeout(Duration::from_secs(5), t.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(heartbeat.frame, Frame::data(0x701, &[0x00]));
    t.send(Frame::data(0x000, &[0x01, 0x00])).await.unwrap();
    let (opening, transmitted, master) =
        tokio::task::spawn_blocking(move || adapter.join().unwrap())
            .await
            .unwrap();
    assert_eq!(opening.escape_ascii().to_string(), "C\\rS5\\rO\\r");
    assert_eq!(transmitted.escape_ascii().to_string(), "t00020100\\r");

    // Unplugging the adapter (closing the master) ends the stream with a typed error.
    drop(master);
    drop(keep_slave_open);
    let err = tokio::time::timeout(Duration::from_secs(5), t.recv())
        .await
        .unwrap()
        .unwrap_err();
    assert!(matches!(err, TransportError::Disconnected { .. }), "{err}");
}

#[tokio::test]
async fn missing_serial_device_names_the_path() {
    let err = can::open("slcan:/dev/ttyPKMCTL-none").await.err().unwrap();
    assert!(matches!(err, OpenError::Serial { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.starts_with("cannot open serial device \"/dev/ttyPKMCTL-none\""),
        "{msg}"
    );
}
