//! SIGINT (Ctrl-C), SIGTERM and SIGHUP (the SSH session dropped) to `pkmctl run` in the
//! middle of an execution on the simulated rig, and its stdout closed under it (`pkmctl run …
//! | head`): pkmctl e-stops naming why, closes its log (complete, with the e-stop in it) and
//! exits with a failure, without a panic.

use std::process::Stdio;
use std::time::Duration;

#[path = "interop/pkmctl_run.rs"]
mod pkmctl_run;

fn signal_during_execution(signal: i32, name: &str) {
    stopped_during_execution(name, name, |child| unsafe {
        libc::kill(child.id() as i32, signal);
    });
}

/// Runs the script to its execution, stops it with `stop` 400 ms in, and checks the way out:
/// exit 4 (e-stopped), `why` on stderr and in the log's e-stop, no panic, the log complete.
fn stopped_during_execution(name: &str, why: &str, stop: impl FnOnce(&mut std::process::Child)) {
    let dir = pkmctl_run::temp_dir(name);
    let mut child = pkmctl_run::run_until_start(&dir, Stdio::piped());
    std::thread::sleep(Duration::from_millis(400));
    stop(&mut child);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(4), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(why), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let name = why;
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

#[test]
fn sigint_during_execution_estops_and_closes_the_log() {
    signal_during_execution(libc::SIGINT, "SIGINT");
}

#[test]
fn a_closed_stdout_during_execution_estops_and_closes_the_log_naming_it() {
    stopped_during_execution("stdout-closed", "stdout closed", |child| {
        // The reader goes away (`| head` has its lines) while the rig moves.
        drop(child.stdout.take());
    });
}
