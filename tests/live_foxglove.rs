//! The live view: `pkmctl run --foxglove ADDR` serves the log's topics over the Foxglove
//! WebSocket protocol (the Foxglove SDK's server: subprotocol `foxglove.sdk.v1`, the protocol
//! once named `foxglove.websocket.v1`) while the console
//! runs. An independent client (Python `websockets`, tests/interop/foxglove_client.py)
//! connects, subscribes, and receives the topics; a non-loopback address is refused unless
//! asked for.

use std::process::{Command, Stdio};

#[path = "interop/python.rs"]
mod python;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_websocket_client_subscribes_and_receives_the_topics_live() {
    let dir = std::env::temp_dir().join(format!("pkmctl-live-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The wait first: the client subscribes before the console connects and moves.
    let script = dir.join("live.pkm");
    std::fs::write(
        &script,
        "wait 3s\nconnect\nexpect state connected\nhome\nexpect state ready\nwait 1s\n",
    )
    .unwrap();
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let mut console = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(["run", "--foxglove", &addr, "--log-dir"])
        .arg(dir.join("logs"))
        .arg(&script)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The client reads until the server closes (the console quits at the script's end).
    let client = Command::new(python::python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/interop/foxglove_client.py"
        ))
        .arg(format!("ws://{addr}"))
        .arg("60")
        .args(["/joint_state", "/scene", "/console/log", "/can/frames"])
        .output()
        .unwrap();
    let status = console.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(console.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "pkmctl run: {err}");
    assert!(
        client.status.success(),
        "client: {}",
        String::from_utf8_lossy(&client.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&client.stdout).unwrap();
    assert_eq!(v["subprotocol"], "foxglove.sdk.v1", "{v}");
    assert!(v["server"].as_str().unwrap().starts_with("pkmctl"), "{v}");
    // Every log topic is advertised with the log's schema and encoding.
    for t in pkmctl::record::Topic::ALL {
        let a = &v["advertised"][t.name()];
        assert_eq!(a["schemaName"], t.schema_name(), "{v}");
        assert_eq!(a["encoding"], t.message_encoding(), "{v}");
    }
    for topic in ["/joint_state", "/scene", "/console/log", "/can/frames"] {
        assert!(
            v["counts"][topic].as_u64().unwrap_or(0) > 0,
            "nothing on {topic}: {v}"
        );
    }
    // A JSON topic arrives as the log holds it.
    let j = &v["first"]["/joint_state"];
    assert_eq!(j["name"].as_array().unwrap().len(), 6, "{j}");
    assert!(err.contains(&format!("ws://{addr}")), "{err}");
}

#[test]
fn a_non_loopback_address_is_refused_without_foxglove_public() {
    let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(["run", "--foxglove", "0.0.0.0:8765"])
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/profiles/scripts/quickstart.pkm"
        ))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("not a loopback address") && err.contains("--foxglove-public"),
        "{err}"
    );
}
