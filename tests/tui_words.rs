//! Units and words on screen (issue 17, point 5): no Rust debug text, the best cost so far
//! never rises, the optimiser's terms named as the cost's terms, units in the axes table, and
//! NO_COLOR legends without colour words.

use pkmctl::bench::tui as bench;
use pkmctl::console::State;
use pkmctl::profile::Profile;
use pkmctl::resolve::{Phase, Progress};
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn app(no_color: bool) -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), no_color)
}

#[test]
fn the_setup_view_names_every_tasks_time_law_in_words() {
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let mut app = app(true);
    assert!(!app.tasks.is_empty());
    for i in 0..app.tasks.len() {
        app.task_cursor = i;
        let s = capture(&app, &snap, 80, 24);
        let law = s
            .lines()
            .find(|l| l.contains("time law"))
            .unwrap_or_else(|| panic!("no time law for task {i}:\n{s}"));
        for debug in [
            "{",
            "}",
            "Quintic",
            "Cubic",
            "Trapezoidal",
            "accel_fraction",
        ] {
            assert!(!law.contains(debug), "debug text `{debug}`: {law}");
        }
    }
}

#[test]
fn the_optimiser_shows_the_best_cost_so_far_which_never_rises() {
    let mut snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let c = &mut snap.console;
    c.state = State::Planning;
    // The run the issue saw: 0.849, then 0.855 in the next phase (a finer sampling), 0.851.
    c.history = vec![(100, 0.9), (200, 0.849), (300, 0.855), (400, 0.851)];
    c.progress = Some(Progress {
        phase: Phase::Local,
        iteration: 3,
        evaluations: 400,
        best_cost: 0.851,
        torque_term: 0.45,
        kappa_term: 0.401,
        best_x: vec![0.0; 6],
        elapsed_s: 1.0,
    });
    let mut app = app(true);
    app.view = View::Optimisation;
    let s = capture(&app, &snap, 120, 30);
    assert!(s.contains("best so far 0.84900"), "{s}");
    assert!(s.contains("this phase 0.85100"), "{s}");
    assert!(s.contains("w1 tau/tau_max 0.45000"), "{s}");
    assert!(s.contains("w2 kappa/kappa_max 0.40100"), "{s}");
}

#[test]
fn the_axes_table_names_its_units() {
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let mut app = app(true);
    app.view = View::Execution;
    let s = capture(&app, &snap, 200, 50);
    let head = s.lines().find(|l| l.contains(" axis ")).unwrap();
    assert!(head.contains("tau N.m") && head.contains("units"), "{head}");
    // The axes table's own cell of the row (other panels share the line).
    let row = |name: &str| -> String {
        let l = s
            .lines()
            .find(|l| l.contains(&format!(" {name} ")))
            .unwrap();
        l.split('│')
            .find(|cell| cell.contains(name))
            .unwrap()
            .trim_end()
            .to_string()
    };
    assert!(row("theta1").ends_with("rad"), "{}", row("theta1"));
    assert!(row("delta1").ends_with(" m"), "{}", row("delta1"));
}

#[test]
fn no_color_legends_name_no_colour() {
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    for no_color in [true, false] {
        let mut app = app(no_color);
        app.view = View::Workspace;
        let s = capture(&app, &snap, 120, 40);
        let words = ["grey", "cyan", "yellow", "green", "magenta"];
        let named = words.iter().any(|w| s.contains(w));
        assert_eq!(named, !no_color, "NO_COLOR {no_color}:\n{s}");
    }
}

#[test]
fn below_the_smallest_layout_the_body_says_the_terminal_is_too_small() {
    let app = app(true);
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    // Words as read, whatever the wrapping.
    let words = |s: String| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let small = words(capture(&app, &snap, 39, 12));
    assert!(
        small.contains("terminal too small: need 40x12, have 39x12"),
        "{small}"
    );
    let short = words(capture(&app, &snap, 60, 11));
    assert!(short.contains("need 40x12, have 60x11"), "{short}");
    let fits = capture(&app, &snap, 40, 12);
    assert!(!fits.contains("terminal too small"), "{fits}");
}

/// The demo snapshot on a connected 3PRRR with torques on theta1, delta1 and delta2 (N.m).
fn connected_with_torques(p: &Profile) -> pkmctl::console::session::Snapshot {
    let mut snap = bench::demo_snapshot(p, Path::new("profiles/tasks")).unwrap();
    let c = &mut snap.console;
    c.connected = true;
    c.rig_unlocked = Some(pkmctl::model::UnlockSet::ALL);
    c.joints.torque_nm = [0.05, 0.0, 0.0, 0.02, -0.01, 0.0];
    snap
}

#[test]
fn the_axes_table_gives_the_prismatic_axes_force_in_newton_beside_the_motor_torque() {
    let p = profile();
    let snap = connected_with_torques(&p);
    let mut app = app(true);
    app.view = View::Execution;
    let s = capture(&app, &snap, 160, 48);
    let head = s.lines().find(|l| l.contains("tau N.m")).unwrap();
    assert!(head.contains("F N"), "{head}");
    let force = |tau: f64| tau * 2.0 * std::f64::consts::PI / p.transmission.screw_lead_m;
    let row = |name: &str| s.lines().find(|l| l.contains(name)).unwrap().to_string();
    assert!(
        row("delta1").contains(&format!("{:.1}", force(0.02))),
        "{}",
        row("delta1")
    );
    assert!(
        row("delta2").contains(&format!("{:.1}", force(-0.01))),
        "{}",
        row("delta2")
    );
    // The revolute rows have a torque and no force.
    let theta1 = row("theta1");
    let after_tau = &theta1[theta1.find("0.050").unwrap() + 5..];
    assert!(after_tau.trim_start().starts_with("rad"), "{theta1}");
}

#[test]
fn the_torque_view_gives_prismatic_axes_in_newton_and_revolute_axes_in_newton_metre() {
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    let p = profile();
    let mut snap = connected_with_torques(&p);
    let c = &mut snap.console;
    let plan = c.plan.clone().unwrap();
    let force = |tau: f64| tau * 2.0 * std::f64::consts::PI / p.transmission.screw_lead_m;
    let mut app = app(true);
    app.on_key(KeyEvent::new(KeyCode::F(4), KeyModifiers::NONE), &snap);
    assert_eq!(app.view, View::Torque);
    app.scrub = 300;
    for (w, h) in [(80, 24), (160, 48)] {
        let s = capture(&app, &snap, w, h);
        let row = |name: &str| -> String {
            s.lines()
                .find(|l| l.contains(name) && l.contains("pred"))
                .unwrap_or_else(|| panic!("no {name} row at {w}x{h}:\n{s}"))
                .to_string()
        };
        for (j, name) in plan.joint_names.iter().enumerate() {
            let tau = plan.trace.tau_nm[300][j];
            let r = row(name);
            if name.starts_with("delta") {
                // The screw's force (eq. 22), never a torque unit.
                assert!(r.contains(&format!("pred {:+.1}", force(tau))), "{r}");
                assert!(r.trim_end_matches('│').trim_end().ends_with(" N"), "{r}");
                assert!(!r.contains("N.m"), "{r}");
            } else {
                assert!(r.contains(&format!("pred {tau:+.3}")), "{r}");
                assert!(r.contains(" N.m"), "{r}");
            }
        }
        // Measured beside predicted in the same unit.
        assert!(
            row("delta1").contains(&format!("meas {:+.1} N", force(0.02))),
            "{s}"
        );
        assert!(row("theta1").contains("meas +0.050 N.m"), "{s}");
        // The scale lines: N.m for theta, N for delta; the plan's lines of each in their own
        // chart.
        let scale = |who: &str| {
            s.lines()
                .find(|l| l.contains(&format!("│{who} ±")))
                .unwrap_or_else(|| panic!("no {who} scale at {w}x{h}:\n{s}"))
                .to_string()
        };
        let nominal = p.motor.nominal_torque_nm;
        assert!(scale("theta").contains(" N.m "), "{s}");
        let delta = scale("delta");
        assert!(!delta.contains("N.m"), "{delta}");
        assert!(
            delta.contains(&format!("nominal {:.0}", force(nominal))),
            "{delta}"
        );
        assert!(s.contains("tau(t) N.m, theta"), "{s}");
        assert!(s.contains("F(t) N, delta"), "{s}");
    }
}
