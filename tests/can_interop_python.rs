//! pkmctl and python-can talking through the slcan hub. Needs python-can and pyserial:
//! `PKMCTL_PYTHON`, else `python3` if it has them, else a venv the tests set up under
//! target/ (tests/interop/python.rs). Without Python and pip the test fails and says so.

#[path = "interop/python.rs"]
mod python;

use std::time::Duration;

use pkmctl::can::slcan::SlcanHub;
use pkmctl::can::{self, Frame};

use python::Peer;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pkmctl_and_python_can_exchange_frames_through_the_hub() {
    let python = python::python();
    python::require_modules(&python, &["can", "serial"]);
    let hub = SlcanHub::start().await.unwrap();
    let console = can::open(&hub.uri()).await.unwrap();

    let peer = Peer::spawn(
        &python,
        &python::script("python_can_peer.py"),
        &[hub.addr().port().to_string()],
    );

    let within = |d| Duration::from_secs(d);
    let recv = |what: &'static str, secs| {
        let console = &console;
        let peer = &peer;
        async move {
            match tokio::time::timeout(within(secs), console.recv()).await {
                Ok(Ok(r)) => r.frame,
                Ok(Err(e)) => panic!("{what}: transport failed: {e}\n{}", peer.log()),
                Err(_) => panic!("{what}: nothing within {secs} s\n{}", peer.log()),
            }
        }
    };
    let bootup = recv("boot-up from python-can", 20).await;
    assert_eq!(bootup, Frame::data(0x701, &[0x00]));
    let request = Frame::data(0x601, &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]);
    console.send(request).await.unwrap();
    let reply = recv("SDO reply from python-can", 10).await;
    assert_eq!(
        reply,
        Frame::data(0x581, &[0x4B, 0x41, 0x60, 0x00, 0x37, 0x02])
    );
    let rtr = recv("remote frame from python-can", 10).await;
    assert_eq!(rtr, Frame::remote(0x701, 1).unwrap());

    let (status, log) = peer.finish(within(20)).await;
    assert!(status.success(), "python-can peer failed\n{log}");
    assert!(log.contains("out|python-can peer: done"), "{log}");
}
