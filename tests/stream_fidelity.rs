//! The digital twin to 2 %: with the simulated drives' current noise off, every Table 5 row of
//! the paper's experiment measures (Kt x current x gear, from the 0x6078 the drives send at
//! every SYNC) a peak torque within 2 % of the plan's, and the report puts the streamed
//! motion's predicted peak beside both. Paused tokio time; the simulated plant is the
//! planning profile's.

use pkmctl::bench::fixtures;
use pkmctl::console::Command;
use pkmctl::console::session::{SessionOptions, Snapshot};
use pkmctl::profile::Profile;
use pkmctl::script::{Reporter, ScriptLine, parse_script, run_script};
use std::path::{Path, PathBuf};

struct Collect(Vec<String>);

impl Reporter for Collect {
    fn step(&mut self, _: &ScriptLine, _: bool, _: &str, _: &Snapshot) {}
    fn text(&mut self, text: &str) {
        self.0.push(text.to_string());
    }
}

/// The figure after `key` in a report row (`predicted 0.2555 N.m`).
fn figure(row: &str, key: &str) -> f64 {
    let rest = &row[row.find(key).unwrap_or_else(|| panic!("{key} in {row}")) + key.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

/// The paper experiment's seven report rows on the simulated rig of `profile`, each with its
/// predicted, streamed and measured peak (printed as they come); `tag` names the log folder.
async fn report_rows(
    profile: Profile,
    profile_path: &Path,
    script: &Path,
    lines: &[ScriptLine],
    tag: &str,
) -> Vec<(String, (f64, f64, f64))> {
    let log_dir = std::env::temp_dir().join(format!("pkmctl-{tag}-{}", std::process::id()));
    let run = fixtures::run_script_on_sim(profile, profile_path, script, lines, &log_dir).await;
    let _ = std::fs::remove_dir_all(&log_dir);
    assert!(
        run.result.is_ok(),
        "{:?}\n{}",
        run.result,
        run.text.join("\n")
    );
    let rows: Vec<(String, (f64, f64, f64))> = run
        .text
        .iter()
        .filter(|l| l.contains("measured"))
        .map(|row| {
            eprintln!("{row}");
            let f = |key| figure(row, key);
            (
                row.clone(),
                (f("predicted "), f("streamed "), f("measured ")),
            )
        })
        .collect();
    assert_eq!(rows.len(), 7, "{}", run.text.join("\n"));
    rows
}

#[tokio::test(start_paused = true)]
async fn with_the_noise_off_every_table5_row_measures_the_plans_peak_torque_within_2_percent() {
    let path = Path::new("profiles/scripts/paper-experiment.pkm");
    let lines = parse_script(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let mut profile = Profile::load(&profile_path).unwrap();
    profile.sim.current_noise = 0.0;
    let rows = report_rows(profile, &profile_path, path, &lines, "fidelity").await;
    for (row, (predicted, streamed, measured)) in rows {
        assert!(
            (measured / predicted - 1.0).abs() < 0.02,
            "measured {measured} against the plan's {predicted}: {row}"
        );
        assert!(
            (streamed / predicted - 1.0).abs() < 0.02,
            "streamed {streamed} against the plan's {predicted}: {row}"
        );
    }
}

/// Issue 14 point 1 on the other shipped tasks: the streamed motion (the model along the PVT
/// splines the rig will stream) keeps the plan's peak and RMS torque within 2 %, on the 3RRR
/// and with a carriage moving (PRRR+2RRR ongoing, delta1 from -0.05 to +0.05 m).
#[test]
fn the_streamed_motion_of_every_shipped_task_has_the_plans_torques_within_2_percent() {
    use pkmctl::resolve::SchemeKind;
    let profile = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    for task in [
        "paper-line",
        "paper-line-back",
        "arc-demo",
        "square-waypoints",
        "excitation",
    ] {
        for (unlock, scheme, x) in [
            ("", SchemeKind::None, vec![]),
            ("1", SchemeKind::Ongoing, vec![-0.05, 0.05]),
        ] {
            let unlocked = if unlock.is_empty() {
                pkmctl::model::UnlockSet::NONE
            } else {
                unlock.parse().unwrap()
            };
            let plan = pkmctl::bench::fixtures::fixed_plan(
                &profile,
                Path::new("profiles/tasks"),
                task,
                unlocked,
                scheme,
                &x,
            )
            .unwrap();
            let prepared = pkmctl::rig::PreparedMotion::new(&profile, &plan).unwrap();
            let (p, refusal) = (prepared.prediction(), prepared.refusal());
            eprintln!(
                "{task:18} {:10} {scheme:10} {}",
                plan.machine_name(),
                p.figures_line()
            );
            assert!(refusal.is_none(), "{task}: {refusal:?}");
            assert!((p.peak_ratio - 1.0).abs() < 0.02, "{task} {scheme}: {p:?}");
            assert!((p.rms_ratio - 1.0).abs() < 0.02, "{task} {scheme}: {p:?}");
        }
    }
}

/// Issue 14 point 2: before anything moves, script mode says the plan's peak torque, the
/// streamed motion's and their ratio, right after `optimise`; the numbers are the plan's own
/// and the rig's prediction of its records.
#[tokio::test(start_paused = true)]
async fn the_preflight_line_says_the_plans_and_the_streamed_peak_torque_before_moving() {
    let path = Path::new("preflight.pkm");
    let lines = parse_script("scheme none\noptimise\n", path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let profile = Profile::load(&profile_path).unwrap();
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile: profile.clone(),
        profile_path,
        bus_uri: "sim".into(),
        log_dir: None,
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let r = run_script(&lines, path, &handle, &mut rep).await;
    let snap = handle.snapshot();
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    assert!(r.is_ok(), "{r:?}");
    let line = rep
        .0
        .iter()
        .find(|l| l.starts_with("preflight: peak torque"))
        .unwrap_or_else(|| panic!("no preflight line in {:?}", rep.0));
    let plan = snap.console.plan.as_ref().unwrap();
    let prepared = pkmctl::rig::PreparedMotion::new(&profile, plan).unwrap();
    let p = prepared.prediction();
    assert_eq!(
        line,
        &format!(
            "preflight: peak torque: plan {:.4} N.m, streamed {:.4} N.m, ratio {:.3} (limit {})",
            plan.evaluation.max_torque_nm,
            p.streamed.peak_nm,
            p.peak_ratio,
            profile.limits.streamed_torque_ratio_limit
        )
    );
    assert!(snap.console.state == pkmctl::console::State::Planned);
}

/// Issue 14 on the EPOS4 (cyclic synchronous position): the preflight predicts the motion the
/// drives make of the rig's integer SYNC targets (linear over 0x60C2, the segment's slope as
/// velocity feed-forward, the drives' position loop), not the PVT spline of an EPOS2, and the
/// preflight refuses it at the profile's own limit (`rig::streamed`'s unit test). With the
/// noise off and the refusal limit lifted so that the rows run: every Table 5 row measures
/// (the averaged current 0x30D1 sub1 the EPOS4 feedback carries) a peak well above the plan's,
/// so 2 % is not reached on EPOS4 at this cycle, and at or below the prediction (the
/// instantaneous torque; the averaging only lowers a peak): the prediction is not kinder than
/// the drives.
#[tokio::test(start_paused = true)]
async fn on_epos4_every_table5_row_measures_above_the_plan_and_within_the_streamed_prediction() {
    let path = Path::new("profiles/scripts/paper-experiment.pkm");
    let lines = parse_script(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    // The script's two torque expectations are the EPOS2's (as tests/epos4_sim.rs).
    let lines: Vec<_> = lines
        .into_iter()
        .filter(|l| {
            let t = l.text.trim();
            !(t.starts_with("expect torque_ratio") || t.starts_with("expect measured_torque_nm"))
        })
        .collect();
    let profile_path = PathBuf::from("profiles/usp-3prrr-epos4.toml");
    let mut profile = Profile::load(&profile_path).unwrap();
    let limit = profile.limits.streamed_torque_ratio_limit;
    profile.sim.current_noise = 0.0;
    profile.limits.streamed_torque_ratio_limit = 10.0;
    let rows = report_rows(profile, &profile_path, path, &lines, "fidelity4").await;
    for (row, (predicted, streamed, measured)) in rows {
        assert!(
            measured / predicted > limit,
            "measured {measured} against the plan's {predicted}: {row}"
        );
        assert!(
            measured <= streamed * 1.02,
            "measured {measured} above the streamed prediction {streamed}: {row}"
        );
    }
}
