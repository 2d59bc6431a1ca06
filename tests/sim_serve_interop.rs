//! The simulated rig as a peer for a master pkmctl did not write: `pkmctl sim --serve`
//! (the binary, as a user starts it) on an slcan TCP hub, driven by python `canopen`'s
//! `RemoteNode` over python-can's `slcan` interface on `socket://`
//! (`tests/interop/epos2_master.py`) as an EPOS2 master would: boot-up and NMT,
//! expedited and segmented SDO and the drive's aborts, PDO mapping by the CiA 301
//! sequence (and its refusals: while operational, beyond 64 bits, a valid PDO's CAN-ID), CiA 402, homing with the home position,
//! IPM records to a clean end and to an underflow, quick stop, the heartbeat consumer
//! fault. Real time on a possibly busy machine: every wait is seconds long and nothing
//! is timed.
//!
//! Needs python-can, canopen and pyserial: `PKMCTL_PYTHON`, else `python3` if it has them,
//! else a venv the tests set up under target/ (tests/interop/python.rs). Without Python and
//! pip the test fails and says so; it is never skipped.

#[path = "interop/python.rs"]
mod python;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use python::Peer;

/// The steps the master reports, in order (`ok: STEP ...`).
const STEPS: &[&str] = &[
    "ok: bootup",
    "ok: sdo expedited",
    "ok: sdo segmented upload 0x1008",
    "ok: sdo aborts 0x06020000 0x06010001 0x06010002 0x06090011",
    "ok: heartbeat",
    "ok: pdo mapping",
    "ok: pdo rules: 80 bits abort 0x06040042, CAN-ID of a valid PDO aborts 0x06090030",
    "ok: nmt start",
    "ok: pdo mapping while operational aborts 0x0F00FFC0",
    "ok: sync",
    "ok: cia402",
    "ok: homing method 35",
    "ok: ipm pvt records",
    "ok: ipm underflow, EMCY 0xFF0C",
    "ok: quick stop",
    "ok: heartbeat consumer",
    "ok: nmt stop",
    "ok: nmt reset node",
];

/// `pkmctl sim --serve` on a free port; killed when dropped (a failed assertion).
struct Server {
    child: Child,
    port: u16,
    lines: mpsc::Receiver<String>,
}

impl Server {
    fn start(extra: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
            .args(["sim", "--serve", "slcan+tcp:127.0.0.1:0", "--profile"])
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/profiles/usp-3prrr.toml"
            ))
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run pkmctl sim");
        let (tx, lines) = mpsc::channel();
        for pipe in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    let _ = tx.send(line);
                }
            });
        }
        // The debug binary starts in well under a second; a loaded CI gets a minute.
        let first = lines
            .recv_timeout(Duration::from_secs(60))
            .expect("pkmctl sim prints the address it listens on");
        let port = first
            .strip_prefix("listening on slcan+tcp:127.0.0.1:")
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("first line names the address: {first:?}"));
        Server { child, port, lines }
    }

    fn output(&self) -> String {
        self.lines.try_iter().collect::<Vec<_>>().join("\n")
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_canopen_drives_the_served_simulated_rig_as_an_epos2_master() {
    let python = python::python();
    python::require_modules(&python, &["can", "canopen", "serial"]);
    let mut server = Server::start(&[]);
    let peer = Peer::spawn(
        &python,
        &python::script("epos2_master.py"),
        &[
            server.port.to_string(),
            "--node".into(),
            "4".into(),
            "--time-limit".into(),
            "240".into(),
        ],
    );
    let (status, log) = peer.finish(Duration::from_secs(300)).await;
    let banner = server.output();
    assert!(
        status.success(),
        "the EPOS2 master failed ({status})\n{log}\n--- pkmctl sim ---\n{banner}"
    );
    let printed: Vec<&str> = log.lines().filter_map(|l| l.strip_prefix("out|")).collect();
    let mut at = 0;
    for step in STEPS {
        let found = printed[at..].iter().position(|l| l.starts_with(step));
        let Some(k) = found else {
            panic!("step {step:?} missing or out of order\n{log}");
        };
        at += k + 1;
    }
    assert!(printed.contains(&"DONE"), "{log}");

    // SIGTERM ends the server cleanly (exit 0), naming the signal.
    unsafe { libc::kill(server.child.id() as i32, libc::SIGTERM) };
    let code = wait_exit(&mut server.child, Duration::from_secs(30));
    assert_eq!(code, Some(0), "pkmctl sim exits 0 on SIGTERM");
    std::thread::sleep(Duration::from_millis(100));
    let out = format!("{banner}\n{}", server.output());
    assert!(
        out.contains("simulated rig \"usp-3prrr\": nodes 1, 2, 3, 4, 5, 6 (EPOS2)"),
        "{out}"
    );
    assert!(out.contains("SIGTERM: stopped serving"), "{out}");
}

/// Ctrl-C (SIGINT) ends the server cleanly too; `--detached` serves the drives alone.
#[test]
fn sim_serve_stops_on_sigint_and_serves_detached_drives() {
    let mut server = Server::start(&["--detached"]);
    let banner = server
        .lines
        .recv_timeout(Duration::from_secs(60))
        .expect("the banner");
    assert!(banner.contains("detached mechanism"), "{banner}");
    unsafe { libc::kill(server.child.id() as i32, libc::SIGINT) };
    assert_eq!(
        wait_exit(&mut server.child, Duration::from_secs(30)),
        Some(0)
    );
    let said = server
        .lines
        .recv_timeout(Duration::from_secs(10))
        .unwrap_or_default();
    assert!(said.contains("SIGINT: stopped serving"), "{said}");
}

/// A bad `--serve` URI is bad input: exit 2, the URI named, nothing served.
#[test]
fn sim_serve_refuses_a_uri_it_cannot_serve() {
    for (uri, says) in [
        ("sim", "served over slcan TCP only"),
        ("socketcan:can0", "served over slcan TCP only"),
        ("slcan+tcp:nohost", "expected HOST:PORT"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
            .args(["sim", "--serve", uri])
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{uri}: {err}");
        assert!(err.contains(uri) && err.contains(says), "{uri}: {err}");
        assert!(out.stdout.is_empty(), "{uri}: nothing listens");
    }
}

fn wait_exit(child: &mut Child, timeout: Duration) -> Option<i32> {
    let end = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < end {
        if let Ok(Some(status)) = child.try_wait() {
            return status.code();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}
