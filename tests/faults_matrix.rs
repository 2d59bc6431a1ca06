//! The fault matrix, one test per case of the table in src/bench/faults (named by the case
//! id, e.g. `heartbeat-lost@execution`; `cargo test --test faults_matrix -- reboot` runs a
//! subset): each runs a whole session on the simulated rig on a paused clock, injects its
//! fault, and holds the outcome to the campaign's criteria: every axis at rest and disabled
//! in time, the console faulted or e-stopped naming the cause, the fault in the log, and a
//! reset that recovers where that is safe. `pkmctl bench faults` prints the same cases. The
//! slcan case runs in real time, alone in tests/faults_slcan.rs.

use libtest_mimic::{Arguments, Failed, Trial};
use pkmctl::bench::faults::{Campaign, Case, matrix, run_case_blocking};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One campaign for the binary: the plan is optimised once and shared by every case.
fn campaign() -> &'static Campaign {
    static C: OnceLock<Campaign> = OnceLock::new();
    C.get_or_init(|| {
        let root: PathBuf =
            std::env::temp_dir().join(format!("pkmctl-faults-{}", std::process::id()));
        match Campaign::new(Path::new("profiles/usp-3prrr.toml"), &root) {
            Ok(c) => c,
            Err(e) => panic!("profiles/usp-3prrr.toml: {e:#}"),
        }
    })
}

fn check(case: Case) -> Result<(), Failed> {
    let out = run_case_blocking(campaign(), case).map_err(|e| format!("{e:#}"))?;
    println!("{}", out.row());
    if out.passed() {
        Ok(())
    } else {
        Err(format!("{}: {:?}\nreason: {}", case.id(), out.failures, out.reason).into())
    }
}

fn main() {
    let args = Arguments::from_args();
    let trials = matrix()
        .into_iter()
        .filter(|c| !c.real_time())
        .map(|case| Trial::test(case.id(), move || check(case)))
        .collect();
    libtest_mimic::run(&args, trials).exit();
}
