#![allow(clippy::needless_range_loop)] // joint-indexed arrays side by side read clearer by index
//! The EPOS4 path end to end: `profiles/usp-3prrr-epos4.toml` (the prototype on six maxon
//! EPOS4 in cyclic synchronous position) runs the example scripts on the simulated rig, whose
//! drives are EPOS4 as the profile says (paused tokio time), and the rig streams one CSP
//! target per SYNC that the drives follow.
//!
//! The scripts' two torque expectations (`measured_torque_nm < 0.3`, `torque_ratio < 1.2`)
//! are the EPOS2's: its PVT records, 50 ms apart and carrying their velocity, give the
//! arms the plan's acceleration. A CSP target is an integer qc every 10 ms, which the drive
//! follows linearly: its rounding (+-100 qc/s of speed steps at the prototype's 4096 qc per
//! motor turn, independent from axis to axis) jerks the arms at every SYNC, and the
//! measured peak torque comes out 1.5 to 2.5 times the prediction (with a 100 times finer
//! encoder it matches as on the EPOS2). Those two lines are taken out here, named, and the
//! measured torque held to that band instead: the drives' currents are what they report,
//! the ranking of Table 5 is not reproduced on EPOS4 at this cycle.
//!
//! The preflight predicts that motion (the targets through the drives' loop, `rig::streamed`)
//! and refuses it at the profile's `limits.streamed_torque_ratio_limit` (1.05); these tests,
//! which are about the CSP path running, lift the limit to its maximum ([`profile`]).

use pkmctl::bench::fixtures;
use pkmctl::can::{SimBus, TappedFrame};
use pkmctl::console::Command;
use pkmctl::console::session::{self, SessionOptions};
use pkmctl::model::UnlockSet;
use pkmctl::plan::transfer::transfer_plan;
use pkmctl::plan::{CheckedPlan, Plan};
use pkmctl::profile::Profile;
use pkmctl::rig::{self, RigEvent, RigState};
use pkmctl::script::{Reporter, ScriptLine, parse_script, run_script};
use pkmctl::sim::SimRig;
use std::path::{Path, PathBuf};
use tokio::sync::broadcast;

const PROFILE: &str = "profiles/usp-3prrr-epos4.toml";

/// The lines of the scripts that hold the EPOS2's torque (see the module docs).
const EPOS2_TORQUE_LINES: [&str; 2] = [
    "expect measured_torque_nm < 0.3",
    "expect torque_ratio < 1.2",
];

/// Measured over predicted peak torque on EPOS4 at a 10 ms CSP cycle.
const EPOS4_RATIO: std::ops::Range<f64> = 1.0..3.0;

struct Collect(Vec<String>);

impl Reporter for Collect {
    fn step(&mut self, line: &ScriptLine, ok: bool, detail: &str, snap: &session::Snapshot) {
        self.0.push(format!(
            "{} {} {} [{}] {}",
            line.line, line.text, ok, snap.console.state, detail
        ));
    }
    fn text(&mut self, text: &str) {
        self.0.push(text.to_string());
    }
}

struct Run {
    result: Result<(), pkmctl::script::ScriptError>,
    out: Vec<String>,
    log: Option<PathBuf>,
    /// Measured and predicted peak torque of the last execution.
    last_peaks: Option<(f64, f64)>,
}

/// Runs `script` with the EPOS4 profile on the simulated rig, without the EPOS2's torque
/// lines (which must be there: `removed` of them).
async fn run(script: &str, log_dir: &Path, removed: usize) -> Run {
    let path = Path::new(script);
    let src = std::fs::read_to_string(path).unwrap();
    let all = parse_script(&src, path).unwrap();
    let lines: Vec<ScriptLine> = all
        .into_iter()
        .filter(|l| !EPOS2_TORQUE_LINES.contains(&l.text.trim()))
        .collect();
    let parsed = parse_script(&src, path).unwrap().len();
    assert_eq!(
        parsed - lines.len(),
        removed,
        "the torque lines of {script}"
    );
    let profile_path = PathBuf::from(PROFILE);
    let profile = profile();
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: Some(log_dir.to_path_buf()),
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let result = run_script(&lines, path, &handle, &mut rep).await;
    let snap = handle.snapshot();
    let last_peaks = snap.console.last_execution.as_ref().map(|e| {
        let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
        (max(&e.measured_peak_nm), max(&e.predicted_peak_nm))
    });
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    let log = handle.snapshot().log_path.clone();
    Run {
        result,
        out: rep.0,
        log,
        last_peaks,
    }
}

/// The EPOS4 profile with the streamed-torque refusal lifted to its maximum (10): the
/// preflight refuses the CSP stream at the shipped 1.05 (see the module docs).
fn profile() -> Profile {
    let mut profile = Profile::load(Path::new(PROFILE)).unwrap();
    profile.limits.streamed_torque_ratio_limit = 10.0;
    profile
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-epos4-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[tokio::test(start_paused = true)]
async fn quickstart_runs_on_six_simulated_epos4_in_csp() {
    let dir = tmp("quickstart");
    let r = run("profiles/scripts/quickstart.pkm", &dir, 1).await;
    assert!(r.result.is_ok(), "{:?}\n{}", r.result, r.out.join("\n"));
    let (measured, predicted) = r.last_peaks.expect("an execution");
    assert!(
        EPOS4_RATIO.contains(&(measured / predicted)),
        "measured {measured} N.m, predicted {predicted} N.m"
    );
    let summary = pkmctl::record::read_log(&r.log.unwrap()).unwrap();
    for topic in [
        "/plan",
        "/setpoints",
        "/joint_state",
        "/can/frames",
        "/execution",
    ] {
        assert!(
            summary
                .topics
                .iter()
                .any(|t| t.topic == topic && t.count > 0),
            "{topic} in {:?}",
            summary.topics
        );
    }
}

#[tokio::test(start_paused = true)]
async fn the_paper_experiment_runs_on_six_simulated_epos4_in_csp() {
    let dir = tmp("paper");
    let r = run("profiles/scripts/paper-experiment.pkm", &dir, 1).await;
    assert!(r.result.is_ok(), "{:?}\n{}", r.result, r.out.join("\n"));
    let rows: Vec<&String> = r
        .out
        .iter()
        .filter(|l| l.contains("predicted") && l.contains("measured"))
        .collect();
    assert_eq!(rows.len(), 7, "{}", r.out.join("\n"));
    for row in rows {
        let ratio: f64 = row
            .rsplit("(ratio ")
            .next()
            .and_then(|s| s.trim_end_matches(')').trim().parse().ok())
            .unwrap_or_else(|| panic!("no ratio in {row}"));
        assert!(EPOS4_RATIO.contains(&ratio), "{row}");
    }
}

fn checked(plan: &Plan, profile: &Profile, rig: &pkmctl::rig::Rig) -> CheckedPlan {
    fixtures::checked(plan, profile, rig).unwrap_or_else(|f| panic!("{f:?}"))
}

fn plan_3prrr(profile: &Profile) -> Plan {
    // The paper's deltas with the third carriage nearer its stroke centre.
    fixtures::paper_line_plan(
        profile,
        Path::new("profiles/tasks"),
        &[0.036, 0.142, 0.25, 0.0876, 0.0905, 0.25],
    )
    .unwrap()
}

/// The frames of a run: CSP targets (4 bytes on RPDO2, 0x300 + id) per drive, and anything
/// an EPOS4 would not take.
fn count_targets(tap: &mut broadcast::Receiver<TappedFrame>) -> ([usize; 6], usize) {
    let (mut targets, mut syncs) = ([0usize; 6], 0);
    while let Ok(t) = tap.try_recv() {
        let id = t.frame.id();
        if id == 0x080 {
            syncs += 1;
        }
        if (0x301..=0x306).contains(&id) {
            assert_eq!(
                t.frame.len(),
                4,
                "a CSP target, not a PVT record: {}",
                t.frame
            );
            targets[usize::from(id - 0x301)] += 1;
        }
    }
    (targets, syncs)
}

#[tokio::test(start_paused = true)]
async fn the_rig_streams_one_csp_target_per_sync_and_six_epos4_follow_the_paper_line() {
    let profile = profile();
    let bus = SimBus::new();
    let sim = SimRig::spawn(&profile, &bus);
    let rig = rig::connect(&profile, UnlockSet::ALL, Box::new(bus.connect("console")))
        .await
        .unwrap();
    rig.home().await.unwrap();
    let plan = plan_3prrr(&profile);
    let from: [f64; 6] = std::array::from_fn(|i| rig.status().axes[i].position);
    let transfer = transfer_plan(&profile, &plan, &from).unwrap();
    rig.execute(&checked(&transfer, &profile, &rig))
        .await
        .unwrap();
    let mut tap = bus.tap();
    let mut events = rig.subscribe();
    let report = rig.execute(&checked(&plan, &profile, &rig)).await.unwrap();
    assert!(
        (report.duration_s - plan.duration_s()).abs() < 0.05,
        "{report:?}"
    );
    let (targets, syncs) = count_targets(&mut tap);
    for (j, &n) in targets.iter().enumerate() {
        // One target per SYNC of the run (the first before the start).
        assert!(
            n.abs_diff(syncs) <= 3,
            "axis {j}: {n} targets over {syncs} SYNCs"
        );
    }
    let lim = [
        profile.limits.following_error_rad,
        profile.limits.following_error_rad,
        profile.limits.following_error_rad,
        profile.limits.following_error_m,
        profile.limits.following_error_m,
        profile.limits.following_error_m,
    ];
    let mut worst = [0.0f64; 6];
    while let Ok(e) = events.try_recv() {
        if let RigEvent::Sample(s) = e {
            for j in 0..6 {
                worst[j] = worst[j].max((s.setpoint[j] - s.position[j]).abs());
            }
        }
    }
    eprintln!("worst following error {worst:?}, report {report:?}");
    for j in 0..6 {
        assert!(worst[j] < lim[j], "axis {j}: {} off its setpoint", worst[j]);
    }
    let end = plan.position(plan.trace.t_s.len() - 1);
    let st = rig.status();
    for j in 0..6 {
        let mut d = st.axes[j].position - end[j];
        if j < 3 {
            d -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
        assert!(
            d.abs() < lim[j] / 10.0,
            "axis {j} ends {d} from the plan's end"
        );
    }
    assert_eq!(st.state, RigState::Ready);
    assert_eq!(sim.jam_count(), 0, "the mechanism jammed on the way");
    let pose = sim.platform_pose().expect("the platform assembles");
    eprintln!("platform at {pose:?}");
}
