//! `pkmctl run` as a child process on the simulated rig, stopped from outside mid-execution
//! (the kill and signal tests).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The 3RRR, nothing to optimise (the debug binary would spend its time in the optimiser):
/// connect, home, go to the start, execute the paper's line (1 s).
pub const SCRIPT: &str = "optimise
connect
home
start
execute
";

/// A fresh directory under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Starts `pkmctl run --json` on [`SCRIPT`] with its logs in `dir/logs` and returns once the
/// script has reached the start pose (the execute command follows at once). The child's stdout
/// stays open (a closed stdout stops the run): drop `child.stdout` to close it.
pub fn run_until_start(dir: &Path, stderr: Stdio) -> Child {
    let script = dir.join("run.pkm");
    std::fs::write(&script, SCRIPT).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(["run", "--json", "--log-dir"])
        .arg(dir.join("logs"))
        .arg(&script)
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let started = BufReader::new(child.stdout.as_mut().unwrap())
        .lines()
        .map(|line| line.unwrap())
        .find(|line| line.contains("\"command\":\"start\""));
    if let Some(line) = started {
        assert!(line.contains("\"ok\":true"), "{line}");
        return child;
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("the script never reached its start step");
}

/// The session log the child left in `dir/logs`.
pub fn session_log(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a session log")
}
