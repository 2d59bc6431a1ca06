//! `pkmctl bench load` and `bench bus --load`: the console on the simulated rig, in real
//! time, while every core runs other work — busy processes, twice as many as cores (each
//! a `sh` busy loop, so the scheduler sees separate processes competing as on a shared
//! machine). A fault that did not happen on the drives is a spurious one: the goal is none.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::console::session::SessionOptions;
use crate::profile::Profile;
use crate::script::{Reporter, ScriptLine, parse_script, run_script};
use crate::wiring::spawn_session;

/// Busy-loop processes that keep every core loaded while alive; killed (each by its own
/// handle) when dropped.
pub struct BusyLoad {
    children: Vec<Child>,
}

impl BusyLoad {
    /// Twice as many busy processes as the machine has cores.
    pub fn every_core_twice() -> std::io::Result<BusyLoad> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        BusyLoad::start(2 * cores)
    }

    pub fn start(n: usize) -> std::io::Result<BusyLoad> {
        let mut load = BusyLoad {
            children: Vec::with_capacity(n),
        };
        for _ in 0..n {
            let child = Command::new("sh")
                .args(["-c", "while :; do :; done"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()?;
            load.children.push(child);
        }
        Ok(load)
    }

    pub fn processes(&self) -> usize {
        self.children.len()
    }
}

impl Drop for BusyLoad {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One script run under load.
#[derive(Clone, Debug, Default)]
pub struct LoadRun {
    pub passed: bool,
    /// Why the script failed (its error), if it did.
    pub error: Option<String>,
    /// Faults the console recorded (every one is spurious: the simulated drives are
    /// healthy and nothing is injected).
    pub faults: Vec<String>,
    /// The console-stall warnings of the run (the console's own lateness, not faults).
    pub stall_warnings: Vec<String>,
    pub wall: Duration,
}

/// A reporter that says nothing: the bench prints one line per run.
struct Quiet;

impl Reporter for Quiet {
    fn step(
        &mut self,
        _line: &ScriptLine,
        _ok: bool,
        _detail: &str,
        _snap: &crate::console::session::Snapshot,
    ) {
    }
    fn text(&mut self, _text: &str) {}
}

/// Runs `script` once on a fresh simulated rig (bus `sim`), logs in `log_dir`.
pub async fn run_script_once(
    profile: &Profile,
    profile_path: &Path,
    script: &Path,
    log_dir: &Path,
) -> anyhow::Result<LoadRun> {
    let src = std::fs::read_to_string(script)
        .map_err(|e| anyhow::anyhow!("{}: cannot read script: {e}", script.display()))?;
    let lines = parse_script(&src, script)?;
    let (handle, join) = spawn_session(SessionOptions {
        profile: profile.clone(),
        profile_path: profile_path.to_path_buf(),
        bus_uri: "sim".into(),
        log_dir: Some(log_dir.to_path_buf()),
        script_path: None,
        live: None,
    });
    let t0 = Instant::now();
    let mut stalls = BTreeSet::new();
    let collect = |stalls: &mut BTreeSet<String>| {
        for l in &handle.snapshot().log_lines {
            if l.contains("console stall") {
                stalls.insert(l.clone());
            }
        }
    };
    let result = {
        let mut quiet = Quiet;
        let run = run_script(&lines, script, &handle, &mut quiet);
        tokio::pin!(run);
        loop {
            tokio::select! {
                r = &mut run => break r,
                _ = tokio::time::sleep(Duration::from_millis(100)) => collect(&mut stalls),
            }
        }
    };
    collect(&mut stalls);
    let faults = handle.snapshot().console.faults.clone();
    let _ = handle.submit(crate::console::Command::Quit).await;
    let _ = join.await;
    Ok(LoadRun {
        passed: result.is_ok(),
        error: result.err().map(|e| e.to_string()),
        faults,
        stall_warnings: stalls.into_iter().collect(),
        wall: t0.elapsed(),
    })
}

/// The scripts `bench load` runs: the quickstart and the paper's experiment.
pub fn load_scripts(profile_path: &Path) -> Vec<PathBuf> {
    let dir = profile_path
        .parent()
        .unwrap_or(Path::new("."))
        .join("scripts");
    vec![dir.join("quickstart.pkm"), dir.join("paper-experiment.pkm")]
}

/// p50, p99 and max of `samples` (sorted in place).
pub fn percentiles(samples: &mut [Duration]) -> (Duration, Duration, Duration) {
    if samples.is_empty() {
        return (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    }
    samples.sort();
    let at =
        |q: f64| samples[((samples.len() as f64 * q).ceil() as usize).clamp(1, samples.len()) - 1];
    (at(0.50), at(0.99), samples[samples.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_hundred_samples() {
        let mut v: Vec<Duration> = (1..=100).rev().map(Duration::from_micros).collect();
        let (p50, p99, max) = percentiles(&mut v);
        assert_eq!(
            (p50, p99, max),
            (
                Duration::from_micros(50),
                Duration::from_micros(99),
                Duration::from_micros(100)
            )
        );
        assert_eq!(percentiles(&mut []).2, Duration::ZERO);
    }
}
