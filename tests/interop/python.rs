//! Shared by the tests that run a Python peer on the slcan hub
//! (`tests/can_interop_python.rs`, `tests/canopen_interop.rs`): which Python, the
//! check that it has the packages (a missing package fails the test with the fix,
//! never skips it), and a child-process guard that keeps the peer's output for
//! failure messages and kills it if the test fails.
#![allow(dead_code)] // each test crate uses its own part of this module

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Every module the interop peers import (import names).
pub const MODULES: &[&str] = &[
    "can",
    "canopen",
    "serial",
    "mcap",
    "websockets",
    "google.protobuf",
    "jsonschema",
];

/// The interpreter: `$PKMCTL_PYTHON`; else `python3` from `PATH` if it has the peers'
/// packages; else a venv under target/ with the pinned packages of
/// `tests/interop/requirements.txt`, made the first time (one test binary makes it while the
/// others wait on a lock file), so `cargo test` needs nothing but Python with pip.
pub fn python() -> String {
    if let Ok(p) = std::env::var("PKMCTL_PYTHON") {
        return p;
    }
    static PYTHON: OnceLock<String> = OnceLock::new();
    PYTHON
        .get_or_init(|| {
            if missing_modules("python3", MODULES).is_some_and(|m| m.is_empty()) {
                "python3".into()
            } else {
                provisioned_venv()
            }
        })
        .clone()
}

/// The venv of the interop tests under target/, created and filled if it lacks a module.
fn provisioned_venv() -> String {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let dir = root.join("interop-venv");
    let bin = dir.join("bin").join("python");
    let bin_s = bin.to_string_lossy().into_owned();
    let _ = std::fs::create_dir_all(root);
    let lock_path = root.join("interop-venv.lock");
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .unwrap_or_else(|e| panic!("cannot open {}: {e}", lock_path.display()));
    // Held until the venv is complete; another test binary waits here.
    // SAFETY: flock on a descriptor this function owns for its whole call.
    let locked = unsafe { libc::flock(std::os::fd::AsRawFd::as_raw_fd(&lock), libc::LOCK_EX) };
    assert_eq!(locked, 0, "cannot lock {}", lock_path.display());
    if bin.exists() && missing_modules(&bin_s, MODULES).is_some_and(|m| m.is_empty()) {
        return bin_s;
    }
    let run = |what: &str, cmd: &mut Command| {
        let out = cmd
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|e| panic!("{what}: cannot run it ({e}); {FIX}"));
        assert!(
            out.status.success(),
            "{what} failed ({}):\n{}{}\n{FIX}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    };
    eprintln!(
        "interop tests: setting up {} with tests/interop/requirements.txt (once)",
        dir.display()
    );
    if !bin.exists() {
        run(
            "python3 -m venv",
            Command::new("python3").arg("-m").arg("venv").arg(&dir),
        );
    }
    run(
        "pip install -r tests/interop/requirements.txt",
        Command::new(&bin)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "-r",
            ])
            .arg(script("requirements.txt"))
            .env("PIP_ROOT_USER_ACTION", "ignore"),
    );
    bin_s
}

/// What the interop tests need, and how to get it.
const FIX: &str = "the interop tests need Python 3 with pip (and its venv module): they install \
    python-can, canopen, pyserial and mcap (tests/interop/requirements.txt) into a venv under \
    target/ themselves; or run `.ci/interop-deps.sh`, or point PKMCTL_PYTHON at a Python that \
    has them";

/// The modules of `modules` that `python` cannot import; None if it does not run.
fn missing_modules(python: &str, modules: &[&str]) -> Option<Vec<String>> {
    let probe = "import importlib.util, sys\n\
        print(' '.join(m for m in sys.argv[1:] if importlib.util.find_spec(m) is None))";
    let out = Command::new(python)
        .arg("-c")
        .arg(probe)
        .args(modules)
        .stdin(Stdio::null())
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    Some(
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .map(str::to_owned)
            .collect(),
    )
}

/// A script in `tests/interop/`.
pub fn script(name: &str) -> String {
    format!("{}/tests/interop/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Panics, naming the fix, unless `python` runs and can import every module in
/// `modules` (import names: `can`, `canopen`, `serial`).
pub fn require_modules(python: &str, modules: &[&str]) {
    match missing_modules(python, modules) {
        None => panic!("cannot run Python `{python}` or it failed to check its modules; {FIX}"),
        Some(missing) => assert!(
            missing.is_empty(),
            "Python `{python}` cannot import {}; {FIX}",
            missing.join(", ")
        ),
    }
}

/// A running Python peer. Its stdout and stderr are collected for failure messages;
/// dropping it (a failed assertion) kills the process.
pub struct Peer {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    log: Arc<Mutex<String>>,
}

impl Peer {
    /// Runs `python script args..` with piped stdin, stdout and stderr.
    pub fn spawn(python: &str, script: &str, args: &[String]) -> Peer {
        let name = Path::new(script)
            .file_name()
            .map_or_else(|| script.to_owned(), |n| n.to_string_lossy().into_owned());
        let mut child = Command::new(python)
            .arg("-u")
            .arg(script)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot run `{python} {script}`: {e}"));
        let log = Arc::new(Mutex::new(String::new()));
        collect(child.stdout.take().expect("piped stdout"), "out", &log);
        collect(child.stderr.take().expect("piped stderr"), "err", &log);
        Peer {
            name,
            stdin: child.stdin.take(),
            child,
            log,
        }
    }

    /// What the peer printed so far, each line tagged `out|` or `err|`.
    pub fn log(&self) -> String {
        let log = self.log.lock().unwrap_or_else(|e| e.into_inner()).clone();
        format!("--- {} output ---\n{log}--- end ---", self.name)
    }

    /// Whether the peer printed `line` on stdout.
    pub fn printed(&self, line: &str) -> bool {
        let log = self.log.lock().unwrap_or_else(|e| e.into_inner());
        log.lines().any(|l| l.strip_prefix("out|") == Some(line))
    }

    /// Closes the peer's stdin (the python scripts exit on EOF) and waits up to
    /// `timeout` for it to exit; panics with its output if it does not. Returns the
    /// exit status and the [`log`](Self::log).
    pub async fn finish(mut self, timeout: Duration) -> (ExitStatus, String) {
        drop(self.stdin.take());
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    // Let the reader threads drain the pipes for the log.
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    return (status, self.log());
                }
                Ok(None) if start.elapsed() < timeout => {
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                Ok(None) => panic!(
                    "{} did not exit within {timeout:?} of its stdin closing\n{}",
                    self.name,
                    self.log()
                ),
                Err(e) => panic!("cannot wait for {}: {e}", self.name),
            }
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn collect(pipe: impl Read + Send + 'static, tag: &'static str, log: &Arc<Mutex<String>>) {
    let log = log.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines() {
            let Ok(line) = line else { break };
            let mut log = log.lock().unwrap_or_else(|e| e.into_inner());
            log.push_str(tag);
            log.push('|');
            log.push_str(&line);
            log.push('\n');
        }
    });
}

/// Reads a pkmctl log with `tests/interop/read_mcap.py` (the Python `mcap` package) and
/// returns its JSON; fails with the fix, never skips, if the package is missing.
pub fn read_mcap(path: &Path, extra: &[&str]) -> serde_json::Value {
    let py = python();
    require_modules(&py, &["mcap"]);
    let out = Command::new(&py)
        .arg(script("read_mcap.py"))
        .arg(path)
        .args(extra)
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "read_mcap.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("read_mcap.py prints JSON")
}
