//! Durability: `kill -9` of pkmctl in the middle of an execution on the simulated rig (real
//! time) leaves a session log that our reader and the Python `mcap` package read back, with
//! every message up to the last flush: the execution's start, joint states during it, and
//! nothing more than about a second older than the kill.

use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

#[path = "interop/pkmctl_run.rs"]
mod pkmctl_run;
#[path = "interop/python.rs"]
mod python;

#[test]
fn kill_9_during_execution_leaves_a_log_read_back_to_the_last_flush() {
    let dir = pkmctl_run::temp_dir("kill9");
    let mut child = pkmctl_run::run_until_start(&dir, Stdio::null());
    // The execute command follows at once; the paper line takes 1 s. Kill in its middle.
    std::thread::sleep(Duration::from_millis(500));
    let killed_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    // SIGKILL: no handler, no unwinding, no flush.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    let status = child.wait().unwrap();
    assert!(!status.success());

    let file = pkmctl_run::session_log(&dir);
    let s = pkmctl::record::read_log(&file).unwrap();
    assert!(
        !s.complete,
        "a killed writer cannot have written the footer"
    );
    let topic = |t: &str| {
        s.topics
            .iter()
            .find(|x| x.topic == t)
            .map_or(0, |x| x.count)
    };
    assert!(topic("/plan") >= 1);
    assert!(topic("/execution") >= 1, "the execution's start is on disk");
    assert!(topic("/joint_state") >= 10, "{:?}", s.topics);
    let end = s.end_ns.unwrap();
    let age_s = (killed_ns.saturating_sub(end)) as f64 / 1e9;
    assert!(
        age_s <= 1.2,
        "the newest message on disk is {age_s:.3} s older than the kill"
    );
    // The independent reader gets as far as ours.
    let py = python::read_mcap(&file, &["--log-times"]);
    assert_eq!(py["complete"], false, "{py}");
    let read: usize = py["log_times"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_array().map_or(0, |a| a.len()))
        .sum();
    assert_eq!(read as u64, s.message_count, "{py}");
    let _ = std::fs::remove_dir_all(&dir);
}
