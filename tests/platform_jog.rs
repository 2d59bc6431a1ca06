//! Platform jog on the simulated rig: the platform turns and moves through the inverse
//! kinematics, step after step, further than forward kinematics from a fixed guess reaches.

use pkmctl::console::Command;
use pkmctl::console::session::{self, SessionOptions};
use pkmctl::model::{Manipulator, UnlockSet, forward_kinematics};
use pkmctl::profile::Profile;
use pkmctl::script::{Reporter, ScriptLine, parse_script, run_script};
use std::path::{Path, PathBuf};

struct Quiet;

impl Reporter for Quiet {
    fn step(&mut self, _: &ScriptLine, _: bool, _: &str, _: &session::Snapshot) {}
    fn text(&mut self, _: &str) {}
}

/// Runs `script` on a fresh session; returns its result and the platform pose at the end
/// (forward kinematics of the measured joints, from `guess`).
async fn run(script: &str, guess: [f64; 3]) -> (Result<(), String>, [f64; 3]) {
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let profile = Profile::load(&profile_path).unwrap();
    let m = Manipulator::new(&profile, UnlockSet::ALL);
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: None,
        script_path: None,
        live: None,
    });
    let file = Path::new("platform-jog.pkm");
    let lines = parse_script(script, file).unwrap();
    let r = run_script(&lines, file, &handle, &mut Quiet)
        .await
        .map_err(|e| e.to_string());
    let q = handle.snapshot().console.joints.position;
    let pose = forward_kinematics(&m, [q[0], q[1], q[2]], [q[3], q[4], q[5]], guess).unwrap();
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    (r, pose)
}

#[tokio::test(start_paused = true)]
async fn the_platform_turns_half_a_radian_by_jogging_alpha() {
    let script = "unlock 1,2,3\nconnect\nhome\njog alpha 0.4 for 1.5s\nexpect state ready\n";
    let (r, pose) = run(script, [-0.0208, 0.1182, 0.5]).await;
    r.unwrap();
    // Homed at the paper line's start, alpha 0; 1.5 s at 0.4 rad/s is at most 0.6 rad.
    assert!(pose[2] > 0.45 && pose[2] <= 0.6 + 1e-3, "alpha {}", pose[2]);
    assert!(
        (pose[0] + 0.0208).abs() < 1e-3 && (pose[1] - 0.1182).abs() < 1e-3,
        "{pose:?}"
    );
}

#[tokio::test(start_paused = true)]
async fn the_platform_moves_along_x_by_jogging_x_and_back() {
    let script = "unlock 1,2,3\nconnect\nhome\njog x 0.02 for 1s\njog x -0.02 for 0.5s\nexpect state ready\n";
    let (r, pose) = run(script, [0.0, 0.1182, 0.0]).await;
    r.unwrap();
    let dx = pose[0] + 0.0208;
    assert!(dx > 0.007 && dx <= 0.0101, "x moved {dx} m");
    assert!(
        (pose[1] - 0.1182).abs() < 1e-3 && pose[2].abs() < 1e-3,
        "{pose:?}"
    );
}
