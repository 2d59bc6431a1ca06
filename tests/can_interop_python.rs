//! pkmctl and python-can talking through the slcan hub. Needs a Python with
//! python-can and pyserial, so it is ignored by default; run it with
//! `PKMCTL_PYTHON=/path/to/python cargo test --test can_interop_python -- --ignored`.

use std::process::{Command, Stdio};
use std::time::Duration;

use pkmctl::can::slcan::SlcanHub;
use pkmctl::can::{self, Frame};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs python-can; set PKMCTL_PYTHON and run with --ignored"]
async fn pkmctl_and_python_can_exchange_frames_through_the_hub() {
    let python = std::env::var("PKMCTL_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/interop/python_can_peer.py"
    );
    let hub = SlcanHub::start().await.unwrap();
    let console = can::open(&hub.uri()).await.unwrap();

    let peer = Command::new(&python)
        .arg(script)
        .arg(hub.addr().port().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    let peer = tokio::task::spawn_blocking(move || peer.wait_with_output());

    let within = |d| Duration::from_secs(d);
    let bootup = tokio::time::timeout(within(20), console.recv())
        .await
        .expect("no boot-up from python-can")
        .unwrap();
    assert_eq!(bootup, Frame::data(0x701, &[0x00]));
    let request = Frame::data(0x601, &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
    console.send(request).await.unwrap();
    let reply = tokio::time::timeout(within(10), console.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        reply,
        Frame::data(0x581, &[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02])
    );
    let rtr = tokio::time::timeout(within(10), console.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(rtr, Frame::remote(0x701, 1).unwrap());

    let out = tokio::time::timeout(within(20), peer)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(
        out.status.success(),
        "python-can peer failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
