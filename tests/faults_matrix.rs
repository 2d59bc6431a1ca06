//! The fault matrix (issue #7), one test per case: each runs a whole session on the
//! simulated rig (paused clock; the slcan case in real time), injects its fault, and holds
//! the outcome to the campaign's criteria (src/faults): every axis at rest and disabled in
//! time, the console faulted or e-stopped naming the cause, the fault in the log, and a
//! reset that recovers where that is safe. `pkmctl bench faults` prints the same cases.

use pkmctl::faults::{Campaign, Case, Fault, Phase, matrix, run_case_blocking};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One campaign for the binary: the plan is optimised once and shared by every case.
fn campaign() -> &'static Campaign {
    static C: OnceLock<Campaign> = OnceLock::new();
    C.get_or_init(|| {
        let root: PathBuf =
            std::env::temp_dir().join(format!("pkmctl-faults-{}", std::process::id()));
        Campaign::new(Path::new("profiles/usp-3prrr.toml"), &root).unwrap()
    })
}

fn check(fault: Fault, phase: Phase) {
    let case = Case { fault, phase };
    assert!(matrix().contains(&case), "{case:?} is not in the matrix");
    let out = run_case_blocking(campaign(), case).unwrap();
    println!("{}", out.row());
    assert!(
        out.passed(),
        "{}: {:?}\nreason: {}",
        case.id(),
        out.failures,
        out.reason
    );
}

macro_rules! cases {
    ($($(#[$attr:meta])* $name:ident: $fault:expr, $phase:expr;)*) => {
        $(
            #[test]
            $(#[$attr])*
            fn $name() {
                check($fault, $phase);
            }
        )*

        /// Every case of the matrix has its test above.
        #[test]
        fn every_case_of_the_matrix_has_a_test() {
            // The slcan case runs in real time, alone in its binary (tests/faults_slcan.rs).
            let elsewhere = [Case { fault: SlcanClosed, phase: Execution }];
            let tested = [$(Case { fault: $fault, phase: $phase }),*];
            for c in matrix() {
                assert!(tested.contains(&c) || elsewhere.contains(&c), "no test for {}", c.id());
            }
            assert_eq!(tested.len() + elsewhere.len(), matrix().len());
        }
    };
}

use Fault::*;
use Phase::*;

cases! {
    heartbeat_lost_during_execution: HeartbeatLost, Execution;
    following_error_during_execution: FollowingError, Execution;
    buffer_underflow_during_execution: BufferUnderflow, Execution;
    over_current_during_execution: OverCurrent, Execution;
    limit_switch_during_execution: LimitSwitch, Execution;
    bus_off_during_execution: BusOff, Execution;
    error_passive_during_execution: ErrorPassive, Execution;
    loss_1_during_execution: FrameLoss(1), Execution;
    loss_10_during_execution: FrameLoss(10), Execution;
    loss_50_during_execution: FrameLoss(50), Execution;
    reboot_during_execution: DriveReboot, Execution;
    heartbeat_lost_during_jog: HeartbeatLost, Jog;
    following_error_during_jog: FollowingError, Jog;
    buffer_underflow_during_jog: BufferUnderflow, Jog;
    over_current_during_jog: OverCurrent, Jog;
    limit_switch_during_jog: LimitSwitch, Jog;
    bus_off_during_jog: BusOff, Jog;
    error_passive_during_jog: ErrorPassive, Jog;
    loss_1_during_jog: FrameLoss(1), Jog;
    loss_10_during_jog: FrameLoss(10), Jog;
    loss_50_during_jog: FrameLoss(50), Jog;
    reboot_during_jog: DriveReboot, Jog;
    heartbeat_lost_during_homing: HeartbeatLost, Homing;
    following_error_during_homing: FollowingError, Homing;
    buffer_underflow_during_homing: BufferUnderflow, Homing;
    over_current_during_homing: OverCurrent, Homing;
    limit_switch_during_homing: LimitSwitch, Homing;
    bus_off_during_homing: BusOff, Homing;
    error_passive_during_homing: ErrorPassive, Homing;
    loss_1_during_homing: FrameLoss(1), Homing;
    loss_10_during_homing: FrameLoss(10), Homing;
    loss_50_during_homing: FrameLoss(50), Homing;
    reboot_during_homing: DriveReboot, Homing;
    sdo_timeout_at_connect: SdoTimeout, Connect;
    sdo_abort_at_connect: SdoAbort, Connect;
    log_unwritable_at_connect: LogUnwritable, Connect;
    sighup_during_execution: Sighup, Execution;
    sigterm_during_execution: Sigterm, Execution;
    tui_panic_during_execution: TuiPanic, Execution;
    log_disk_full_during_execution: LogDiskFull, Execution;
    optimiser_cancelled: OptimiserCancel, Planning;
}
