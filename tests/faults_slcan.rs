//! The fault matrix's slcan case, alone in its binary: it runs in real time (real TCP to an
//! slcan hub), so it must not share the two cores with the paused-clock cases.

use pkmctl::bench::faults::{Campaign, matrix, run_case_blocking};
use std::path::Path;

#[test]
fn slcan_closed_during_execution() {
    let root = std::env::temp_dir().join(format!("pkmctl-faults-slcan-{}", std::process::id()));
    let c = Campaign::new(Path::new("profiles/usp-3prrr.toml"), &root).unwrap();
    let real_time: Vec<_> = matrix().into_iter().filter(|c| c.real_time()).collect();
    assert!(
        !real_time.is_empty(),
        "the table has its real-time (slcan) case"
    );
    for case in real_time {
        let out = run_case_blocking(&c, case).unwrap();
        println!("{}", out.row());
        assert!(out.passed(), "{:?}\nreason: {}", out.failures, out.reason);
    }
}
