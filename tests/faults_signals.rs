//! SIGTERM and SIGHUP (the SSH session dropped) to `pkmctl run` in the middle of an
//! execution on the simulated rig: pkmctl e-stops naming the signal, closes its log (complete,
//! with the e-stop in it) and exits with a failure.

use std::process::Stdio;
use std::time::Duration;

#[path = "interop/pkmctl_run.rs"]
mod pkmctl_run;

fn signal_during_execution(signal: i32, name: &str) {
    let dir = pkmctl_run::temp_dir(name);
    let child = pkmctl_run::run_until_start(&dir, Stdio::piped());
    std::thread::sleep(Duration::from_millis(400));
    unsafe { libc::kill(child.id() as i32, signal) };
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(name), "{stderr}");
    let file = pkmctl_run::session_log(&dir);
    let s = pkmctl::record::read_log(&file).unwrap();
    assert!(
        s.complete,
        "the log is closed on the way out: {:?}",
        s.truncated
    );
    assert!(
        s.faults
            .iter()
            .any(|f| f.source == "e-stop" && f.text.contains(name)),
        "{:?}",
        s.faults
    );
    // It was moving: the log has the execution e-stopped.
    let estopped_while_executing = s.messages.iter().any(|m| {
        m.topic == "/console/state"
            && m.message.as_ref().is_some_and(|x| {
                let t = format!("{x:?}");
                t.contains("\"executing\"") && t.contains("\"e-stopped\"")
            })
    });
    assert!(
        estopped_while_executing,
        "no executing -> e-stopped transition"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_during_execution_estops_and_closes_the_log() {
    signal_during_execution(libc::SIGTERM, "SIGTERM");
}

#[test]
fn sighup_during_execution_estops_and_closes_the_log() {
    signal_during_execution(libc::SIGHUP, "SIGHUP");
}
