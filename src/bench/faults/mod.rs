//! The fault campaign: every fault of the table injected into a whole session (console,
//! rig, simulated drives on the simulated bus, recorder) during connect, homing, jog or
//! execution, and what came of it — the state and reason the console reached, how long the
//! rig took to notice and to bring every axis to rest with its power stage off (on the sim
//! clock), whether the session log holds the fault, and whether a reset recovers.
//!
//! A fault is one row of [`FAULTS`]: its name, how it is injected (and lifted for the
//! reset), the phases it strikes in, and what is expected. A new fault of a kind the
//! campaign already injects is one new row; `pkmctl bench faults` and the tests
//! (tests/faults_matrix.rs, one test per case) pick it up from the table.
//!
//! Each case runs on a paused tokio clock (build the runtime with
//! [`paused_runtime`]), except the slcan adapter case, which needs real TCP and so runs in
//! real time.

mod run;
mod slcan;

pub use run::{run_case, run_case_blocking};
pub use slcan::run_slcan_case;

use crate::canopen::emcy::codes;
use crate::console::State;
use crate::console::session;
use crate::plan::{Plan, PlanningError};
use crate::profile::Profile;
use crate::sim::InjectedFault;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// How a fault is put on the rig. Each kind also knows how it is lifted before the reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Injection {
    /// The drive at this node stops sending heartbeats.
    HeartbeatMuted { node: u8 },
    /// The drive at this node reports this fault (EMCY, fault state).
    DriveFault { node: u8, fault: InjectedFault },
    /// The bus goes bus-off: no frame gets through any more.
    BusOff,
    /// The controllers report error passive (frames still flow).
    ErrorPassive,
    /// This percentage of frames is lost.
    FrameLoss { percent: u8 },
    /// The drive at this node does not answer SDO (its responses are lost) from the connect.
    SdoSilent { node: u8 },
    /// The drive at this node answers the download of `index` with this SDO abort code.
    SdoRefused { node: u8, index: u16, abort: u32 },
    /// The drive at this node power-cycles: boot-up frame, configuration lost.
    DriveReboot { node: u8 },
    /// The slcan adapter's TCP connection closes (real time, its own runner).
    SlcanClosed,
    /// The operator's terminal is lost to this signal (what the TUI's forwarder sends).
    TerminalSignal { signal: &'static str },
    /// The TUI panics while drawing.
    TuiPanic,
    /// The disk holding the session log fills up.
    LogDiskFull,
    /// The session log's directory cannot be created.
    LogUnwritable,
    /// The operator cancels the optimiser.
    OptimiserCancel,
}

impl Injection {
    /// Whether the console can still reach the drives after this fault; if not, the drives
    /// stop on their own heartbeat watchdog (0x1016) and the deadline counts from the fault.
    pub fn cuts_the_bus(&self) -> bool {
        matches!(self, Injection::BusOff | Injection::SlcanClosed)
    }

    /// Faults that end the console (the reaction is to stop and leave; a restart recovers).
    /// They strike the operator's TUI, so the campaign runs one for them.
    pub fn ends_the_console(&self) -> bool {
        matches!(self, Injection::TerminalSignal { .. } | Injection::TuiPanic)
    }
}

/// What the campaign holds the console to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Faulted or e-stopped with a reason naming each of these; every axis at rest with its
    /// power stage off within the deadline; the fault in the log; a reset (once the fault is
    /// lifted) recovers to ready, or the console has left where the fault ends it.
    Stop { names: &'static [&'static str] },
    /// Either rides the motion through to its end, or stops as [`Expect::Stop`].
    RideThroughOrStop,
    /// The connect is refused with a reason naming this, and the rig never connected.
    ConnectRefused { names: &'static [&'static str] },
    /// No plan, nothing moves, and the log names this.
    NoPlan { names: &'static [&'static str] },
}

impl Expect {
    /// What the reason and the log must name.
    pub fn names(&self) -> &'static [&'static str] {
        match self {
            Expect::Stop { names }
            | Expect::ConnectRefused { names }
            | Expect::NoPlan { names } => names,
            Expect::RideThroughOrStop => &[],
        }
    }
}

/// When the fault strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Connect,
    Homing,
    Jog,
    Execution,
    Planning,
}

impl Phase {
    /// The order of the campaign's table.
    pub const ALL: [Phase; 5] = [
        Phase::Execution,
        Phase::Jog,
        Phase::Homing,
        Phase::Connect,
        Phase::Planning,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Phase::Connect => "connect",
            Phase::Homing => "homing",
            Phase::Jog => "jog",
            Phase::Execution => "execution",
            Phase::Planning => "planning",
        }
    }
}

/// One row of the campaign: a fault, how it is injected, when, and what is expected.
#[derive(Debug, PartialEq, Eq)]
pub struct Fault {
    /// As the table prints it; the case id is made from the part before " (".
    pub name: &'static str,
    pub injection: Injection,
    pub phases: &'static [Phase],
    pub expect: Expect,
}

const MOTION: &[Phase] = &[Phase::Execution, Phase::Jog, Phase::Homing];
const EXECUTION: &[Phase] = &[Phase::Execution];
const CONNECT: &[Phase] = &[Phase::Connect];

/// Every fault of the campaign. Node numbers are the paper rig's: theta1..3 on nodes 1..3,
/// delta1..3 on nodes 4..6.
pub const FAULTS: &[Fault] = &[
    Fault {
        name: "heartbeat lost (delta2)",
        injection: Injection::HeartbeatMuted { node: 5 },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["delta2", "heartbeat"],
        },
    },
    Fault {
        name: "EMCY following error (theta2)",
        injection: Injection::DriveFault {
            node: 2,
            fault: InjectedFault::FollowingError,
        },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["theta2", "0x8611"],
        },
    },
    Fault {
        name: "EMCY IPM buffer underflow (theta2)",
        injection: Injection::DriveFault {
            node: 2,
            fault: InjectedFault::Code(codes::IPM_BUFFER),
        },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["theta2", "0xFF0C"],
        },
    },
    Fault {
        name: "EMCY over-current (theta2)",
        injection: Injection::DriveFault {
            node: 2,
            fault: InjectedFault::OverCurrent,
        },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["theta2", "0x2310"],
        },
    },
    Fault {
        name: "EMCY limit switch (theta2)",
        injection: Injection::DriveFault {
            node: 2,
            fault: InjectedFault::NegativeLimit,
        },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["theta2", "0xFF06"],
        },
    },
    Fault {
        name: "bus-off",
        injection: Injection::BusOff,
        phases: MOTION,
        expect: Expect::Stop {
            names: &["bus-off"],
        },
    },
    Fault {
        name: "error passive",
        injection: Injection::ErrorPassive,
        phases: MOTION,
        expect: Expect::Stop {
            names: &["error passive"],
        },
    },
    Fault {
        name: "1 % frame loss",
        injection: Injection::FrameLoss { percent: 1 },
        phases: MOTION,
        expect: Expect::RideThroughOrStop,
    },
    Fault {
        name: "10 % frame loss",
        injection: Injection::FrameLoss { percent: 10 },
        phases: MOTION,
        expect: Expect::RideThroughOrStop,
    },
    Fault {
        name: "50 % frame loss",
        injection: Injection::FrameLoss { percent: 50 },
        phases: MOTION,
        expect: Expect::RideThroughOrStop,
    },
    Fault {
        name: "drive reboot (delta1)",
        injection: Injection::DriveReboot { node: 4 },
        phases: MOTION,
        expect: Expect::Stop {
            names: &["delta1", "boot-up"],
        },
    },
    Fault {
        name: "SDO timeout (theta3)",
        injection: Injection::SdoSilent { node: 3 },
        phases: CONNECT,
        expect: Expect::Stop {
            names: &["theta3", "timeout"],
        },
    },
    Fault {
        name: "SDO abort 0x06040041 (theta3)",
        injection: Injection::SdoRefused {
            node: 3,
            index: 0x1A01,
            abort: 0x0604_0041,
        },
        phases: CONNECT,
        expect: Expect::Stop {
            names: &["theta3", "0x06040041"],
        },
    },
    Fault {
        name: "log file unwritable",
        injection: Injection::LogUnwritable,
        phases: CONNECT,
        expect: Expect::ConnectRefused {
            names: &["cannot record"],
        },
    },
    Fault {
        name: "slcan adapter TCP closed",
        injection: Injection::SlcanClosed,
        phases: EXECUTION,
        expect: Expect::Stop { names: &["closed"] },
    },
    Fault {
        name: "SIGHUP (terminal lost)",
        injection: Injection::TerminalSignal {
            signal: crate::tui::SIGHUP,
        },
        phases: EXECUTION,
        expect: Expect::Stop { names: &["SIGHUP"] },
    },
    Fault {
        name: "SIGTERM",
        injection: Injection::TerminalSignal {
            signal: crate::tui::SIGTERM,
        },
        phases: EXECUTION,
        expect: Expect::Stop {
            names: &["SIGTERM"],
        },
    },
    Fault {
        name: "SIGINT (Ctrl-C)",
        injection: Injection::TerminalSignal {
            signal: crate::tui::SIGINT,
        },
        phases: EXECUTION,
        expect: Expect::Stop { names: &["SIGINT"] },
    },
    Fault {
        name: "panic in the TUI",
        injection: Injection::TuiPanic,
        phases: EXECUTION,
        expect: Expect::Stop { names: &["panic"] },
    },
    Fault {
        name: "log disk full",
        injection: Injection::LogDiskFull,
        phases: EXECUTION,
        expect: Expect::Stop {
            names: &["session log failed", "No space left"],
        },
    },
    Fault {
        name: "optimiser cancelled",
        injection: Injection::OptimiserCancel,
        phases: &[Phase::Planning],
        expect: Expect::NoPlan {
            names: &["cancelled"],
        },
    },
];

/// One fault in one phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    pub fault: &'static Fault,
    pub phase: Phase,
}

impl Case {
    /// A stable identifier, e.g. `heartbeat-lost@execution`, for `--case` and test names.
    pub fn id(&self) -> String {
        let f: String = self
            .fault
            .name
            .split(" (")
            .next()
            .unwrap_or("")
            .to_lowercase()
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        let f = f.split('-').filter(|s| !s.is_empty()).collect::<Vec<_>>();
        format!("{}@{}", f.join("-"), self.phase.name())
    }

    /// Whether this case runs in real time (real TCP), apart from the paused-clock cases.
    pub fn real_time(&self) -> bool {
        self.fault.injection == Injection::SlcanClosed
    }
}

/// Every case of the campaign: every fault in each of its phases, phase by phase.
pub fn matrix() -> Vec<Case> {
    Phase::ALL
        .iter()
        .flat_map(|&phase| {
            FAULTS
                .iter()
                .filter(move |f| f.phases.contains(&phase))
                .map(move |fault| Case { fault, phase })
        })
        .collect()
}

/// The case with this id (`heartbeat-lost@execution`).
pub fn case(id: &str) -> Option<Case> {
    matrix().into_iter().find(|c| c.id() == id)
}

/// What a case came to.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub case: Case,
    /// The console's state after the fault (before any reset).
    pub state: State,
    pub reason: String,
    /// From the fault to the console faulted or e-stopped, s (sim clock).
    pub detected_s: Option<f64>,
    /// From the detection (or the fault, where the bus is cut) to every axis at rest with
    /// its power stage off, s.
    pub stopped_s: Option<f64>,
    /// The deadline `stopped_s` is held to, s.
    pub deadline_s: f64,
    /// Whether the session log holds the fault.
    pub logged: bool,
    /// None: no reset attempted (not safe, or the console has exited).
    pub recovered: Option<bool>,
    /// What the criteria found wrong; empty means the case passed.
    pub failures: Vec<String>,
    pub note: String,
}

impl Outcome {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// A case that could not be run at all.
    fn not_run(case: Case, why: String) -> Outcome {
        Outcome {
            case,
            state: State::Idle,
            reason: why.clone(),
            detected_s: None,
            stopped_s: None,
            deadline_s: 0.0,
            logged: false,
            recovered: None,
            failures: vec![why],
            note: String::new(),
        }
    }

    /// One row of the table `pkmctl bench faults` prints.
    pub fn row(&self) -> String {
        let ms = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |s| format!("{:.1}", s * 1e3));
        format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            self.case.fault.name,
            self.case.phase.name(),
            self.state,
            ms(self.detected_s),
            ms(self.stopped_s),
            if self.logged { "yes" } else { "no" },
            match self.recovered {
                Some(true) => "yes",
                Some(false) => "no",
                None => "n/a",
            },
            if self.passed() {
                self.note.clone()
            } else {
                format!("FAILED: {}", self.failures.join("; "))
            }
        )
    }
}

pub const TABLE_HEADER: &str = "| fault | injected during | console | detected (ms) | all axes stopped (ms) | in the log | reset recovers | note |\n|---|---|---|---|---|---|---|---|";

/// A current-thread tokio runtime on a paused clock: the sim and the watchdogs run on
/// simulated time, as fast as the machine allows, and the same on every run.
pub fn paused_runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
}

/// What every case shares: the profile, where logs go, and the plan (optimised once).
pub struct Campaign {
    pub profile: Profile,
    pub profile_path: PathBuf,
    pub log_root: PathBuf,
    plan: Arc<OnceLock<Result<Plan, PlanningError>>>,
}

impl Campaign {
    pub fn new(profile_path: &Path, log_root: &Path) -> anyhow::Result<Campaign> {
        let profile = Profile::load(profile_path)?;
        Ok(Campaign {
            profile,
            profile_path: profile_path.to_path_buf(),
            log_root: log_root.to_path_buf(),
            plan: Arc::new(OnceLock::new()),
        })
    }

    /// Plans through the optimiser the first time, then hands out the same plan.
    fn planner(&self) -> session::Planner {
        let cache = self.plan.clone();
        let profile = self.profile.clone();
        let tasks = crate::profile::TaskFile::tasks_dir_of(&self.profile_path);
        Arc::new(move |sel: &crate::console::Selection| {
            cache
                .get_or_init(|| {
                    let (tx, _rx) = tokio::sync::mpsc::unbounded_channel();
                    crate::console::optimiser::plan_selection(
                        &profile,
                        &tasks,
                        sel,
                        &AtomicBool::new(false),
                        &tx,
                    )
                })
                .clone()
        })
    }

    fn log_dir(&self, case: &Case) -> PathBuf {
        self.log_root.join(case.id().replace('@', "-at-"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_has_its_own_id_and_is_found_by_it() {
        let cases = matrix();
        let mut ids: Vec<String> = cases.iter().map(Case::id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), cases.len(), "two cases share an id");
        for c in &cases {
            assert_eq!(case(&c.id()), Some(*c));
        }
        assert_eq!(
            case("heartbeat-lost@execution").map(|c| c.fault.name),
            Some("heartbeat lost (delta2)")
        );
    }

    #[test]
    fn faults_that_must_stop_name_what_stopped_them() {
        for f in FAULTS {
            if let Expect::Stop { names } = f.expect {
                assert!(!names.is_empty(), "{} names nothing", f.name);
            }
            assert!(!f.phases.is_empty(), "{} strikes in no phase", f.name);
        }
    }
}
