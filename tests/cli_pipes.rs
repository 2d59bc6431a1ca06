//! A closed stdout (`pkmctl … | head` once head has its lines) never panics: the commands that
//! only compute stop quietly with exit 0, as `ls | head` does; `pkmctl run` stops its script and
//! exits 1 saying why. Each command runs with stdout a pipe whose reader is already gone, so
//! its first write meets EPIPE.

use std::process::{Command, Output, Stdio};

fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn stops_quietly(args: &[&str]) {
    let out = with_closed_stdout(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "pkmctl {args:?}: {stderr}");
    assert!(stderr.is_empty(), "pkmctl {args:?} says nothing: {stderr}");
}

#[test]
fn evaluate_stops_quietly_on_a_closed_stdout() {
    stops_quietly(&["evaluate"]);
}

#[test]
fn evaluate_trace_json_stops_quietly_on_a_closed_stdout() {
    stops_quietly(&["evaluate", "--trace", "--json"]);
}

#[test]
fn bench_model_stops_quietly_on_a_closed_stdout() {
    stops_quietly(&["bench", "model"]);
}

#[test]
fn plan_stops_quietly_on_a_closed_stdout() {
    // The 3RRR: nothing to optimise, the plan is printed at once.
    stops_quietly(&["plan"]);
}

#[test]
fn log_stops_quietly_on_a_closed_stdout() {
    // A log made by a short script, then summarised into a closed pipe.
    let dir = std::env::temp_dir().join(format!("pkmctl-cli-pipes-log-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("s.pkm");
    std::fs::write(&script, "connect\ndisconnect\n").unwrap();
    let made = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(["run", "--log-dir"])
        .arg(dir.join("logs"))
        .arg(&script)
        .output()
        .unwrap();
    assert!(made.status.success(), "{made:?}");
    let log = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a session log");
    stops_quietly(&["log", log.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_stops_its_script_on_a_closed_stdout_and_says_why() {
    let dir = std::env::temp_dir().join(format!("pkmctl-cli-pipes-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let logs = dir.join("logs");
    let out = with_closed_stdout(&[
        "run",
        "--log-dir",
        logs.to_str().unwrap(),
        "profiles/scripts/quickstart.pkm",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("stdout closed"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
