//! SIGTERM and SIGHUP (the SSH session dropped) to `pkmctl run` in the middle of an
//! execution on the simulated rig: pkmctl e-stops naming the signal, closes its log (complete,
//! with the e-stop in it) and exits with a failure.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

const SCRIPT: &str = "optimise
connect
home
start
execute
";

fn signal_during_execution(signal: i32, name: &str) {
    let dir: PathBuf = std::env::temp_dir().join(format!("pkmctl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("run.pkm");
    std::fs::write(&script, SCRIPT).unwrap();
    let logs = dir.join("logs");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(["run", "--json", "--log-dir"])
        .arg(&logs)
        .arg(&script)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let mut reached = false;
    for line in out.lines() {
        if line.unwrap().contains("\"command\":\"start\"") {
            reached = true;
            break;
        }
    }
    assert!(reached, "the script never reached its start step");
    std::thread::sleep(Duration::from_millis(400));
    unsafe { libc::kill(child.id() as i32, signal) };
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(name), "{stderr}");
    let file = std::fs::read_dir(&logs)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a session log");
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
