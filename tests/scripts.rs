//! Every example script in profiles/scripts/ runs on the simulated rig (paused tokio time) and
//! holds every expectation; the logs it leaves are read back.

use pkmctl::console::Command;
use pkmctl::console::session::SessionOptions;
use pkmctl::profile::Profile;
use pkmctl::script::{Reporter, ScriptLine, parse_script, run_script};
use std::path::{Path, PathBuf};

#[path = "interop/python.rs"]
mod python;

struct Collect(Vec<String>);

impl Reporter for Collect {
    fn step(
        &mut self,
        line: &ScriptLine,
        ok: bool,
        detail: &str,
        snap: &pkmctl::console::session::Snapshot,
    ) {
        self.0.push(format!(
            "{} {} {} [{}] {}",
            line.line, line.text, ok, snap.console.state, detail
        ));
    }
    fn text(&mut self, text: &str) {
        self.0.push(text.to_string());
    }
}

async fn run(
    script: &str,
    log_dir: &Path,
) -> (
    Result<(), pkmctl::script::ScriptError>,
    Vec<String>,
    Option<PathBuf>,
) {
    let path = Path::new(script);
    let src = std::fs::read_to_string(path).unwrap();
    let lines = parse_script(&src, path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let profile = Profile::load(&profile_path).unwrap();
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: Some(log_dir.to_path_buf()),
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let r = run_script(&lines, path, &handle, &mut rep).await;
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    let log = handle.snapshot().log_path.clone();
    (r, rep.0, log)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-scripts-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[tokio::test(start_paused = true)]
async fn quickstart_script_passes_on_the_simulated_rig() {
    let dir = tmp("quickstart");
    let (r, out, log) = run("profiles/scripts/quickstart.pkm", &dir).await;
    assert!(r.is_ok(), "{r:?}\n{}", out.join("\n"));
    let log = log.unwrap();
    let summary = pkmctl::record::read_log(&log).unwrap();
    let topics = [
        "/plan",
        "/setpoints",
        "/joint_state",
        "/can/frames",
        "/console/state",
        "/console/log",
        "/optimiser/progress",
        "/execution",
    ];
    for topic in topics {
        assert!(
            summary
                .topics
                .iter()
                .any(|t| t.topic == topic && t.count > 0),
            "{topic} in {:?}",
            summary.topics
        );
    }
    // The independent reader (Python `mcap`, installed by .ci/run) opens the same log.
    let v = python::read_mcap(&log, &[]);
    assert_eq!(v["complete"], true, "{v}");
    for topic in topics {
        assert!(
            v["topics"][topic]["count"].as_u64().unwrap_or(0) > 0,
            "{topic} in {v}"
        );
        let known = pkmctl::record::Topic::from_name(topic).unwrap();
        assert_eq!(
            v["topics"][topic]["message_encoding"],
            known.message_encoding()
        );
    }
}

/// Each report with the rig's (paused tokio) time it came at.
struct Timed(Vec<(tokio::time::Instant, String)>);

impl Reporter for Timed {
    fn step(
        &mut self,
        line: &ScriptLine,
        ok: bool,
        _detail: &str,
        _snap: &pkmctl::console::session::Snapshot,
    ) {
        self.0
            .push((tokio::time::Instant::now(), format!("{} {ok}", line.text)));
    }
    fn text(&mut self, text: &str) {
        self.0.push((tokio::time::Instant::now(), text.to_string()));
    }
    fn event(&mut self, line: &ScriptLine, text: &str) {
        self.0.push((
            tokio::time::Instant::now(),
            format!("{}: {text}", line.text),
        ));
    }
}

#[tokio::test(start_paused = true)]
async fn quickstart_takes_well_under_15_s_of_rig_time_and_says_how_long_the_move_to_start_takes() {
    let dir = tmp("quickstart-time");
    let path = Path::new("profiles/scripts/quickstart.pkm");
    let lines = parse_script(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let profile = Profile::load(&profile_path).unwrap();
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile,
        profile_path,
        bus_uri: "sim".into(),
        log_dir: Some(dir.clone()),
        script_path: None,
        live: None,
    });
    let mut rep = Timed(Vec::new());
    let r = run_script(&lines, path, &handle, &mut rep).await;
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    let said: Vec<&str> = rep.0.iter().map(|(_, s)| s.as_str()).collect();
    assert!(r.is_ok(), "{r:?}\n{said:?}");
    // The rig's part: from the optimiser's plan to the report (the optimiser runs on real time).
    let at = |prefix: &str| {
        rep.0
            .iter()
            .position(|(_, s)| s.starts_with(prefix))
            .unwrap_or_else(|| panic!("{prefix} in {said:?}"))
    };
    let rig_time = rep.0.last().unwrap().0 - rep.0[at("optimise true")].0;
    eprintln!("quickstart: {rig_time:?} of rig time after planning");
    assert!(rig_time.as_secs_f64() < 12.0, "{rig_time:?} of rig time");
    // The move's duration is said before the move starts ...
    let announced = at("start: moving to the start pose: ");
    let done = at("start true");
    assert!(announced < done, "{said:?}");
    let d: f64 = said[announced]
        .trim_start_matches("start: moving to the start pose: ")
        .trim_end_matches(" s")
        .parse()
        .unwrap();
    // ... and it is what the move took (the rig's clock, within a report's latency).
    let took = (rep.0[done].0 - rep.0[announced].0).as_secs_f64();
    assert!(
        d < 5.0 && (took - d).abs() < 0.5,
        "said {d} s, took {took} s"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(start_paused = true)]
async fn refusals_script_passes() {
    let dir = tmp("refusals");
    let (r, out, _) = run("profiles/scripts/refusals.pkm", &dir).await;
    assert!(r.is_ok(), "{r:?}\n{}", out.join("\n"));
}

#[tokio::test(start_paused = true)]
async fn paper_experiment_prints_seven_rows_with_predicted_and_measured_torque() {
    let dir = tmp("paper");
    let (r, out, _) = run("profiles/scripts/paper-experiment.pkm", &dir).await;
    assert!(r.is_ok(), "{r:?}\n{}", out.join("\n"));
    let rows: Vec<&String> = out
        .iter()
        .filter(|l| l.contains("predicted") && l.contains("measured"))
        .collect();
    assert_eq!(rows.len(), 7, "{}", out.join("\n"));
    for row in rows {
        assert!(row.contains("ratio"), "{row}");
    }
}

#[tokio::test(start_paused = true)]
async fn a_failed_expectation_names_file_and_line() {
    let dir = tmp("fail");
    let script = dir.join("bad.pkm");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(&script, "optimise\nexpect cost < 0.1\n").unwrap();
    let (r, _, _) = run(script.to_str().unwrap(), &dir).await;
    let e = r.unwrap_err();
    assert_eq!(e.line, 2);
    assert!(e.message.contains("expected cost < 0.1"), "{e}");
}

#[tokio::test(start_paused = true)]
async fn a_failed_planning_fails_its_optimise_line_and_says_why() {
    let dir = tmp("plan-fail");
    let script = dir.join("bad-task.pkm");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(&script, "task no-such-task\noptimise\nexpect state idle\n").unwrap();
    let (r, lines, _) = run(script.to_str().unwrap(), &dir).await;
    let e = r.unwrap_err();
    assert_eq!(e.line, 2, "{e}");
    assert!(
        e.message.contains("planning failed") && e.message.contains("no-such-task.toml"),
        "{e}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("2 optimise false [idle] planning failed")),
        "{lines:?}"
    );
}

#[tokio::test(start_paused = true)]
async fn a_script_runs_a_pareto_sweep_and_keeps_the_plan() {
    let path = std::env::temp_dir().join(format!("pkmctl-pareto-{}.pkm", std::process::id()));
    std::fs::write(
        &path,
        "unlock 1\noptimise\npareto 3\nexpect state planned\nexpect cost < 1.3\n",
    )
    .unwrap();
    let src = std::fs::read_to_string(&path).unwrap();
    let lines = parse_script(&src, &path).unwrap();
    let profile_path = PathBuf::from("profiles/usp-3prrr.toml");
    let (handle, join) = pkmctl::wiring::spawn_session(SessionOptions {
        profile: Profile::load(&profile_path).unwrap(),
        profile_path,
        bus_uri: "sim".into(),
        log_dir: None,
        script_path: None,
        live: None,
    });
    let mut rep = Collect(Vec::new());
    let r = run_script(&lines, &path, &handle, &mut rep).await;
    assert!(r.is_ok(), "{r:?}\n{}", rep.0.join("\n"));
    let sweep = handle.snapshot().console.pareto.clone();
    assert_eq!(sweep.total, 3);
    let w: Vec<f64> = sweep.points.iter().map(|p| p.w_torque).collect();
    assert_eq!(w, vec![0.0, 0.5, 1.0]);
    assert!(sweep.points.iter().all(|p| p.feasible()), "{sweep:?}");
    // All kappa (w1 = 0) gives the least kappa, all torque (w1 = 1) the least torque.
    let (k, t) = (&sweep.points[0], &sweep.points[2]);
    assert!(k.max_kappa <= t.max_kappa + 1e-9, "{sweep:?}");
    assert!(t.max_torque_nm <= k.max_torque_nm + 1e-9, "{sweep:?}");
    let line = rep.0.iter().find(|l| l.contains("pareto 3")).unwrap();
    assert!(line.contains("3 points"), "{line}");
    let _ = handle.submit(Command::Quit).await;
    join.await.unwrap();
    let _ = std::fs::remove_file(&path);
}
