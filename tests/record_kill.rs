//! A writer killed with SIGKILL leaves a file without footer and with a partial chunk;
//! both our reader and the Python `mcap` package read everything up to the last flush.
//! A panicking writer with the panic hook installed leaves a complete file.
//!
//! The writers are this test binary re-executed with `PKMCTL_RECORD_CHILD` set, running
//! `writer_child` only.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use pkmctl::record::*;
use serde_json::Value;

const CHILD: &str = "PKMCTL_RECORD_CHILD";
const CHILD_PATH: &str = "PKMCTL_RECORD_CHILD_PATH";
const WALL: u64 = 1_700_000_000_000_000_000;
const FLUSHED: u64 = 150;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[path = "interop/python.rs"]
mod python;

/// The independent reader: the Python `mcap` package.
fn python_read(path: &Path, extra: &[&str]) -> Value {
    python::read_mcap(path, extra)
}

fn line(i: u64, what: &str) -> LogMsg {
    LogMsg::new(WALL + i, LogLevel::Info, "child", format!("{what} {i:06}"))
}

/// The child: not a test of its own, it does nothing unless re-executed by a test below.
#[test]
fn writer_child() {
    let Ok(mode) = std::env::var(CHILD) else {
        return;
    };
    let path = PathBuf::from(std::env::var(CHILD_PATH).unwrap());
    // No periodic flush (the clock never moves), big chunks: only explicit flushes close one.
    let options = RecorderOptions {
        clock: Arc::new(ManualClock::default()),
        chunk_size: 64 << 20,
        ..RecorderOptions::default()
    };
    let h = Recorder::start_at(&path, options).unwrap();
    match mode.as_str() {
        "kill" => {
            for batch in 0..3 {
                for i in batch * 50..(batch + 1) * 50 {
                    h.log(WALL + i, line(i, "flushed")).unwrap();
                }
                h.flush_sync().unwrap();
            }
            println!("FLUSHED {FLUSHED}");
            // Keep writing, never flushing, until killed; yield now and then so the
            // queue drains into the open chunk (and from there onto the disk).
            let mut i = FLUSHED;
            loop {
                let _ = h.log(WALL + i, line(i, "unflushed"));
                i += 1;
                if i.is_multiple_of(64) {
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
        "panic" => {
            install_panic_flush(&h);
            for i in 0..5 {
                h.log(WALL + i, line(i, "before panic")).unwrap();
            }
            panic!("operator console bug");
        }
        other => panic!("unknown child mode {other}"),
    }
}

/// Kills the child if the test fails before it does.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn child(mode: &str, path: &Path) -> Command {
    let mut c = Command::new(std::env::current_exe().unwrap());
    c.args(["--exact", "writer_child", "--nocapture", "--test-threads=1"])
        .env(CHILD, mode)
        .env(CHILD_PATH, path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

#[test]
fn a_killed_writer_leaves_every_flushed_message_readable_by_both_readers() {
    let dir = temp_dir("kill");
    let path = dir.join("killed.mcap");
    let mut proc = KillOnDrop(child("kill", &path).spawn().unwrap());
    let stdout = proc.0.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let flushed = loop {
        let l = lines.next().expect("child exited before flushing").unwrap();
        // The harness prints `test writer_child ... ` before the child's own output.
        if let Some(at) = l.find("FLUSHED ") {
            break l[at + 8..].trim().parse::<u64>().unwrap();
        }
    };
    assert_eq!(flushed, FLUSHED);
    let flushed_size = std::fs::metadata(&path).unwrap().len();
    // Wait until unflushed data of the open chunk has reached the file.
    let t0 = Instant::now();
    while std::fs::metadata(&path).unwrap().len() < flushed_size + 64 * 1024 {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "child wrote nothing after its flush"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    unsafe {
        libc::kill(proc.0.id() as libc::pid_t, libc::SIGKILL);
    }
    let status = proc.0.wait().unwrap();
    assert!(!status.success());
    drop(proc);

    let s = read_log(&path).unwrap();
    assert!(!s.complete);
    assert!(s.truncated.is_some());
    let texts: Vec<&str> = s
        .on(Topic::ConsoleLog)
        .map(|(_, m)| match m {
            LogMessage::ConsoleLog(l) => l.message.as_str(),
            _ => unreachable!(),
        })
        .collect();
    for i in 0..FLUSHED {
        assert_eq!(texts[i as usize], format!("flushed {i:06}"), "message {i}");
    }
    let topic = s.topics.iter().find(|t| t.topic == "/console/log").unwrap();
    assert_eq!(topic.schema_name, "foxglove.Log");
    let text = report(&s);
    assert!(text.contains("truncated"), "{text}");

    let py = python_read(&path, &["--log-times"]);
    assert_eq!(py["complete"], false, "{py}");
    assert!(py["error"].is_string(), "{py}");
    assert_eq!(py["topics"]["/console/log"]["schema_name"], "foxglove.Log");
    let times: Vec<u64> = py["log_times"]["/console/log"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert!(
        times.len() as u64 >= FLUSHED,
        "python read {} messages",
        times.len()
    );
    for i in 0..FLUSHED {
        assert_eq!(times[i as usize], WALL + i);
    }
    assert_eq!(
        times.len() as u64,
        s.message_count,
        "both readers stop at the same chunk"
    );
}

#[test]
fn a_panic_with_the_hook_installed_leaves_a_complete_file() {
    let dir = temp_dir("panic");
    let path = dir.join("panicked.mcap");
    let out = child("panic", &path).output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("operator console bug")
            || String::from_utf8_lossy(&out.stdout).contains("operator console bug")
    );
    let s = read_log(&path).unwrap();
    assert!(s.complete, "{:?}", s.truncated);
    assert_eq!(s.message_count, 5);
    let py = python_read(&path, &[]);
    assert_eq!(py["complete"], true);
    assert_eq!(py["summary"]["message_count"], 5);
}
