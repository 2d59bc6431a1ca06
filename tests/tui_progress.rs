//! Progress and the next step (issue 17, point 3), and the live views while the plan runs
//! (point 2): gauges with elapsed and remaining time for the optimiser, the Pareto sweep, homing,
//! the move to the start and the execution; the status line names the next step; the Torque
//! view's cursor is at the plan time the rig is at.

use pkmctl::bench::tui as bench;
use pkmctl::console::session::Snapshot;
use pkmctl::console::{Console, Event, MotionProgress, State};
use pkmctl::model::UnlockSet;
use pkmctl::profile::Profile;
use pkmctl::resolve::{Phase, Progress};
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn planned() -> Snapshot {
    let mut s = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    s.console.checks.clear();
    s
}

fn ready(at_start: bool) -> Snapshot {
    let mut snap = planned();
    let c = &mut snap.console;
    c.connected = true;
    c.homed = true;
    c.rig_unlocked = Some(UnlockSet::ALL);
    c.state = State::Ready;
    if at_start {
        c.joints.position = c.plan.as_ref().unwrap().start_position();
    }
    snap
}

fn line_with<'a>(screen: &'a str, what: &str) -> &'a str {
    screen
        .lines()
        .find(|l| l.contains(what))
        .unwrap_or_else(|| panic!("no line with `{what}`:\n{screen}"))
}

#[test]
fn the_execution_and_the_move_to_the_start_show_elapsed_and_remaining_time() {
    let app = app();
    let mut snap = ready(true);
    snap.console.state = State::Executing;
    snap.console.motion = Some(MotionProgress {
        t_s: 0.3,
        total_s: 1.0,
    });
    let s = capture(&app, &snap, 80, 24);
    let g = line_with(&s, "execution [");
    assert!(
        g.contains("30%") && g.contains("0.3 s elapsed, 0.7 s left of 1.0 s"),
        "{g}"
    );
    // The move to the start: its planned duration first, then the gauge.
    let mut snap = ready(false);
    snap.console.state = State::Moving;
    snap.console.move_to_start_s = Some(4.2);
    let s = capture(&app, &snap, 80, 24);
    assert!(
        line_with(&s, "move to the start").contains("planned: 4.2 s"),
        "{s}"
    );
    snap.console.motion = Some(MotionProgress {
        t_s: 2.1,
        total_s: 4.2,
    });
    let s = capture(&app, &snap, 80, 24);
    let g = line_with(&s, "move to the start [");
    assert!(
        g.contains("50%") && g.contains("2.1 s left of 4.2 s"),
        "{g}"
    );
    // At 40x12 the words stay (the bar gives way).
    let s = capture(&app, &snap, 40, 12);
    assert!(s.contains("move to the start"), "{s}");
}

#[test]
fn the_optimiser_and_the_pareto_sweep_show_their_gauges() {
    let app = app();
    let mut snap = planned();
    let c = &mut snap.console;
    c.state = State::Planning;
    c.progress = Some(Progress {
        phase: Phase::Global,
        iteration: 30,
        evaluations: 3000,
        best_cost: 0.9,
        torque_term: 0.5,
        kappa_term: 0.4,
        best_x: vec![0.0; 6],
        elapsed_s: 3.0,
    });
    let s = capture(&app, &snap, 80, 24);
    let g = line_with(&s, "optimising [");
    // 30 of at most 300 generations in 3 s: at most 27 s more.
    assert!(
        g.contains("10%") && g.contains("3.0 s elapsed, at most 27 s left"),
        "{g}"
    );
    assert!(line_with(&s, "next:").contains("x cancels"), "{s}");
    snap.console.pareto.running = true;
    snap.console.pareto.total = 11;
    let s = capture(&app, &snap, 80, 24);
    assert!(
        line_with(&s, "Pareto sweep: 0 of 11 optima").contains("0%"),
        "{s}"
    );
    // Homing has no known end: its words, no bar.
    let mut snap = ready(false);
    snap.console.state = State::Homing;
    let s = capture(&app, &snap, 80, 24);
    assert!(
        s.contains("homing until every drive reports its home"),
        "{s}"
    );
    // Nothing runs: no gauge row.
    let s = capture(&app, &ready(false), 80, 24);
    assert!(!s.contains('█'), "{s}");
}

#[test]
fn the_status_line_names_the_next_step() {
    let app = app();
    let idle = pkmctl::console::session::Snapshot {
        console: Console::new(profile()),
        ..planned()
    };
    let cases = [
        (idle, "next: p to optimise"),
        (planned(), "next: F5, then c to connect"),
        (
            ready(false),
            "next: g to go to the start, then e to execute",
        ),
        (ready(true), "next: e to execute"),
    ];
    for (snap, want) in cases {
        let s = capture(&app, &snap, 80, 24);
        assert!(s.contains(want), "{want}:\n{s}");
    }
    let mut connected = ready(false);
    connected.console.homed = false;
    connected.console.state = State::Connected;
    assert!(capture(&app, &connected, 80, 24).contains("next: h to home"));
    let mut stopped = ready(false);
    stopped.console.state = State::EStopped;
    stopped.console.reason = "operator e-stop".into();
    assert!(capture(&app, &stopped, 80, 24).contains("next: R to reset"));
}

#[test]
fn the_console_keeps_the_rigs_plan_time_only_while_the_plan_or_the_move_runs() {
    let mut c = ready(true).console;
    let m = MotionProgress {
        t_s: 0.5,
        total_s: 1.0,
    };
    c.event(Event::MotionProgress(m));
    assert_eq!(c.motion, None, "nothing runs in ready");
    c.command(&pkmctl::console::Command::Execute).unwrap();
    c.event(Event::MotionProgress(m));
    assert_eq!(c.motion, Some(m));
    c.estop("operator e-stop");
    assert_eq!(c.motion, None);
}

#[test]
fn during_the_execution_the_torque_view_is_at_the_plan_time_the_rig_is_at() {
    let mut app = app();
    app.view = View::Torque;
    app.scrub = 900; // where the operator left the cursor before the run
    let mut snap = ready(true);
    snap.console.state = State::Executing;
    // The rig's clock since connect is far past the plan's end: not the plan time.
    snap.console.joints.t_s = 42.0;
    snap.console.motion = Some(MotionProgress {
        t_s: 0.3,
        total_s: 1.0,
    });
    let s = capture(&app, &snap, 80, 24);
    assert!(s.contains("t 0.300 s (300/1000)"), "{s}");
    // After the run the cursor is the operator's again.
    snap.console.state = State::Done;
    snap.console.motion = None;
    let s = capture(&app, &snap, 80, 24);
    assert!(s.contains("t 0.900 s (900/1000)"), "{s}");
}

#[test]
fn after_the_run_scrubbing_shows_what_was_measured_beside_the_prediction_over_the_whole_run() {
    use pkmctl::console::JointView;
    let mut snap = ready(true);
    let c = &mut snap.console;
    c.command(&pkmctl::console::Command::Execute).unwrap();
    // The rig's feedback along the run: theta1 measured at 0.1 N.m per 0.1 s of plan time.
    for i in 0..=10 {
        let t = i as f64 * 0.1;
        let mut torque_nm = [0.0; 6];
        torque_nm[0] = 0.01 * i as f64;
        torque_nm[3] = -0.005 * i as f64;
        c.event(Event::Joints(JointView {
            t_s: 40.0 + t,
            t_plan_s: Some(t),
            torque_nm,
            ..c.joints
        }));
    }
    let run = c.measured_run.as_ref().unwrap();
    assert_eq!(run.samples.len(), 11);
    // Done: the rig stands, its live torque is 0 again.
    c.state = State::Done;
    c.joints.torque_nm = [0.0; 6];
    c.joints.t_plan_s = None;
    let mut app = app();
    app.view = View::Torque;
    let line_of = |s: &str, name: &str| {
        s.lines()
            .find(|l| l.contains(name) && l.contains("pred"))
            .unwrap_or_else(|| panic!("no {name} row:\n{s}"))
            .to_string()
    };
    // delta1 in the force its screw pushes with: -0.015 N.m x 2 pi / 0.01 m = -9.4 N.
    for (k, theta1, delta1) in [
        (0, "+0.000 N.m", "+0.0 N"),
        (300, "+0.030 N.m", "-9.4 N"),
        (1000, "+0.100 N.m", "-31.4 N"),
    ] {
        app.scrub = k;
        let s = capture(&app, &snap, 100, 30);
        assert!(s.contains("measured in the last run"), "{s}");
        assert!(
            line_of(&s, "theta1").contains(&format!("meas {theta1}")),
            "{k}: {s}"
        );
        assert!(
            line_of(&s, "delta1").contains(&format!("meas {delta1}")),
            "{k}: {s}"
        );
        assert!(s.contains("tau(t) N.m, dots: run"), "{s}");
        assert!(s.contains("F(t) N, dots: run"), "{s}");
    }
    // A new plan is not the run's: the live joints again.
    let mut other = (**snap.console.plan.as_ref().unwrap()).clone();
    other.x[0] += 1e-6;
    snap.console.plan = Some(std::sync::Arc::new(other));
    app.scrub = 1000;
    let s = capture(&app, &snap, 100, 30);
    assert!(!s.contains("last run"), "{s}");
    assert!(line_of(&s, "theta1").contains("meas +0.000 N.m"), "{s}");
}

#[test]
fn after_the_run_the_workspace_view_scrubs_the_measured_poses_beside_the_planned_ones() {
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    use pkmctl::console::JointView;
    let key = |code| KeyEvent::new(code, KeyModifiers::NONE);
    let mut snap = ready(true);
    let plan = snap.console.plan.clone().unwrap();
    let c = &mut snap.console;
    c.command(&pkmctl::console::Command::Execute).unwrap();
    // The rig's feedback every 10 ms of plan time: on the plan to 0.5 s, then theta1 10 mrad
    // behind it.
    let n = plan.trace.t_s.len();
    for k in (0..n).step_by(10) {
        let t = plan.t_s(k);
        let mut position = plan.position(k);
        if t > 0.5 {
            position[0] -= 0.01;
        }
        c.event(Event::Joints(JointView {
            t_s: 40.0 + t,
            t_plan_s: Some(t),
            position,
            ..c.joints
        }));
    }
    // Done: the rig stands where the run ended, its live pose the end's.
    c.state = State::Done;
    c.joints.t_plan_s = None;
    let mut app = app();
    app.on_key(key(KeyCode::F(3)), &snap);
    assert_eq!(app.view, View::Workspace);
    let task = app.task(&plan.task).unwrap().clone();
    // "x 0.1234 y -0.0567 m" and "plan x 0.1234 y -0.0567": the numbers of a side line.
    let numbers = |s: &str, start: &str| -> Vec<f64> {
        let l = line_with(s, start);
        l[l.find(start).unwrap() + start.len()..]
            .split(|ch: char| ch == '│' || ch.is_whitespace())
            .filter_map(|w| w.parse().ok())
            .collect()
    };
    let off_mm = |s: &str| numbers(s, "off the plan")[0];
    // At the start (Home): the measured start, not where the rig stands now.
    app.on_key(key(KeyCode::Home), &snap);
    let s = capture(&app, &snap, 100, 30);
    assert!(s.contains("at run 0.000 s (0)"), "{s}");
    let start = task.at(0.0).x;
    let xy = numbers(&s, "│x ");
    assert!(
        (xy[0] - start[0]).abs() < 2e-4 && (xy[1] - start[1]).abs() < 2e-4,
        "{xy:?} vs {start:?}:\n{s}"
    );
    assert!(off_mm(&s) < 0.01, "{s}");
    assert!(s.contains("measured path of the run"), "{s}");
    // Scrubbed by keys to 0.3 s: still on the plan.
    for _ in 0..3 {
        app.on_key(key(KeyCode::PageDown), &snap);
    }
    let s = capture(&app, &snap, 100, 30);
    assert!(s.contains("at run 0.300 s (300)"), "{s}");
    assert!(off_mm(&s) < 0.01, "{s}");
    let planned = numbers(&s, "plan x");
    let want = task.at(0.3).x;
    assert!(
        (planned[0] - want[0]).abs() < 2e-4 && (planned[1] - want[1]).abs() < 2e-4,
        "{planned:?} vs {want:?}:\n{s}"
    );
    // Past 0.5 s the measured pose leaves the planned one (theta1 10 mrad behind).
    app.on_key(key(KeyCode::End), &snap);
    let s = capture(&app, &snap, 100, 30);
    assert!(s.contains("at run 1.000 s (1000)"), "{s}");
    assert!(off_mm(&s) > 0.5, "{s}");
    let end_measured = numbers(&s, "│x ");
    let end_planned = numbers(&s, "plan x");
    assert!((end_measured[0] - end_planned[0]).abs() > 1e-4, "{s}");
    // At 80x24 the side panel still holds both poses, its first line whole.
    let s = capture(&app, &snap, 80, 24);
    assert!(s.contains("off the plan") && s.contains("plan x"), "{s}");
    assert!(s.contains("at run 1.000 s (1000)"), "{s}");
    // A new plan is not the run's: the live joints again.
    let mut other = (*plan).clone();
    other.x[0] += 1e-6;
    snap.console.plan = Some(std::sync::Arc::new(other));
    let s = capture(&app, &snap, 100, 30);
    assert!(s.contains("at measured joints"), "{s}");
    assert!(!s.contains("off the plan"), "{s}");
}
