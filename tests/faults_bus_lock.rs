//! Two consoles on one bus: the second one's connect is refused, naming the holder, and the
//! bus is free again once the first lets go.

use pkmctl::can::BusLock;
use pkmctl::console::session::{self, SessionOptions};
use pkmctl::console::{Command, State};
use pkmctl::profile::Profile;
use std::path::PathBuf;
use std::time::Duration;

/// Connect, and the console once it is no longer connecting.
async fn connect(handle: &session::SessionHandle) -> std::sync::Arc<session::Snapshot> {
    handle.submit(Command::Connect).await.unwrap();
    handle
        .wait_until(Duration::from_secs(10), |s| {
            s.console.state != State::Connecting
        })
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_console_on_a_locked_bus_is_refused_naming_the_holder() {
    // A bus nobody listens on: the lock is taken before the bus is opened.
    let uri = format!("slcan+tcp:127.0.0.1:1@lock-test-{}", std::process::id());
    let first = BusLock::acquire(&uri).unwrap();
    let path = PathBuf::from("profiles/usp-3prrr.toml");
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile: Profile::load(&path).unwrap(),
        profile_path: path,
        bus_uri: uri.clone(),
        log_dir: None,
        script_path: None,
        live: None,
    });
    let snap = connect(&handle).await;
    assert_eq!(
        snap.console.state,
        State::Faulted,
        "{}",
        snap.console.reason
    );
    let reason = &snap.console.reason;
    assert!(reason.contains("in use by another pkmctl"), "{reason}");
    assert!(
        reason.contains(&format!("pid {}", std::process::id())),
        "{reason}"
    );
    // The first console lets go: the lock is free, the second gets past it (and then fails
    // on the bus itself, which is not there).
    drop(first);
    handle.submit(Command::Reset).await.unwrap();
    let snap = connect(&handle).await;
    assert!(
        !snap.console.reason.contains("in use"),
        "{}",
        snap.console.reason
    );
    handle.submit(Command::Quit).await.unwrap();
    join.await.unwrap();
}
