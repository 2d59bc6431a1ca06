//! Homing that drags an arm into its other working mode is said at once: the console warns
//! after homing, and the move to a plan's start is refused naming the chain.

use pkmctl::console::Command;
use pkmctl::console::session::{self, SessionOptions};
use pkmctl::profile::{AxisKind, Profile};
use std::path::PathBuf;

/// Connects and homes on the simulated rig; the console's messages once ready.
async fn home_with(profile: Profile) -> Vec<String> {
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: None,
        script_path: None,
        live: None,
    });
    for c in ["unlock 1,2,3", "connect"] {
        for k in pkmctl::console::parse_command(c).unwrap() {
            handle.submit(k).await.unwrap();
        }
    }
    let ready = |s: &session::Snapshot| s.console.state == pkmctl::console::State::Connected;
    handle
        .wait_until(std::time::Duration::from_secs(10), ready)
        .await
        .unwrap();
    handle.submit(Command::Home).await.unwrap();
    let homed = |s: &session::Snapshot| s.console.state == pkmctl::console::State::Ready;
    let snap = handle
        .wait_until(std::time::Duration::from_secs(60), homed)
        .await
        .unwrap();
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    snap.console.messages.clone()
}

#[tokio::test(start_paused = true)]
async fn homing_the_carriages_to_the_guide_ends_with_the_arms_held_is_warned_about() {
    let mut profile = Profile::load(std::path::Path::new("profiles/usp-3prrr.toml")).unwrap();
    for a in &mut profile.axis {
        if a.kind == AxisKind::Prismatic {
            // Current-threshold homing to the negative guide end.
            a.homing_method = -4;
            a.home_position = -0.3;
            a.homing_speed_rpm = 3000;
        }
    }
    let messages = home_with(profile).await;
    let warned = messages.iter().any(|m| {
        m.starts_with(
            "warning: after homing, where the rig stands: chain 2 stands in the other working mode",
        )
    });
    assert!(warned, "{messages:?}");
}

#[tokio::test(start_paused = true)]
async fn homing_by_the_fixture_leaves_the_arms_in_their_working_modes() {
    let profile = Profile::load(std::path::Path::new("profiles/usp-3prrr.toml")).unwrap();
    let messages = home_with(profile).await;
    assert!(
        !messages.iter().any(|m| m.starts_with("warning:")),
        "{messages:?}"
    );
}
