//! The fault matrix's slcan case, alone in its binary: it runs in real time (real TCP to an
//! slcan hub), so it must not share the two cores with the paused-clock cases.

use pkmctl::faults::{Campaign, Case, Fault, Phase, run_case_blocking};
use std::path::Path;

#[test]
fn slcan_closed_during_execution() {
    let root = std::env::temp_dir().join(format!("pkmctl-faults-slcan-{}", std::process::id()));
    let c = Campaign::new(Path::new("profiles/usp-3prrr.toml"), &root).unwrap();
    let case = Case {
        fault: Fault::SlcanClosed,
        phase: Phase::Execution,
    };
    let out = run_case_blocking(&c, case).unwrap();
    println!("{}", out.row());
    assert!(out.passed(), "{:?}\nreason: {}", out.failures, out.reason);
}
