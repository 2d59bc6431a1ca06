//! Pareto choice (issue 17, point 8): Left/Right over the front of the last sweep, Enter makes
//! the marked optimum the plan (the selection takes its weights, its decision variables are
//! sampled as an optimisation's are).

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::bench::fixtures::PAPER_3PRRR_ONGOING;
use pkmctl::bench::tui as bench;
use pkmctl::console::session::Snapshot;
use pkmctl::console::{Command, Effect, Event, ParetoSweep, State, optimiser};
use pkmctl::profile::Profile;
use pkmctl::resolve::ParetoPoint;
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn key(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

fn optimum(w1: f64, kappa: f64, tau: f64, x: f64) -> ParetoPoint {
    let mut xs = PAPER_3PRRR_ONGOING.to_vec();
    xs[0] = x;
    ParetoPoint {
        w_torque: w1,
        w_kappa: 1.0 - w1,
        max_torque_nm: tau,
        max_kappa: kappa,
        x: xs,
    }
}

/// The paper's plan, and a finished sweep of its selection: #1, #2, #4 and #5 on the front,
/// #3 dominated by #2, #6 infeasible.
fn swept() -> Snapshot {
    let mut snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let c = &mut snap.console;
    c.checks.clear();
    c.pareto = ParetoSweep {
        id: 1,
        total: 6,
        points: vec![
            optimum(0.0, 2.0, 0.6, 0.030),
            optimum(0.2, 2.5, 0.45, 0.032),
            optimum(0.4, 3.5, 0.5, 0.034),
            optimum(0.6, 3.0, 0.4, 0.036),
            optimum(0.8, 4.0, 0.35, 0.038),
            optimum(1.0, f64::INFINITY, f64::INFINITY, 0.040),
        ],
        running: false,
        selection: Some(c.selection.clone()),
    };
    snap
}

#[test]
fn left_and_right_mark_the_optima_of_the_front_and_enter_plans_the_marked_one() {
    let mut snap = swept();
    let mut app = App::new(TaskEntry::list(Path::new("profiles/tasks")), true);
    app.view = View::Optimisation;
    let s = capture(&app, &snap, 80, 24);
    assert!(s.contains("Left/Right mark an optimum"), "{s}");
    // Nothing marked: Enter plans nothing and says why.
    assert!(app.on_key(key(KeyCode::Enter), &snap).is_empty());
    assert!(capture(&app, &snap, 80, 24).contains("no optimum marked"));
    // Right from nothing marks the first on the front; the dominated #3 and infeasible #6 are
    // stepped over, and the ends hold.
    let mut marks = Vec::new();
    for _ in 0..5 {
        app.on_key(key(KeyCode::Right), &snap);
        marks.push(app.pareto_cursor.unwrap());
    }
    assert_eq!(marks, [0, 1, 3, 4, 4]);
    app.on_key(key(KeyCode::Left), &snap);
    app.on_key(key(KeyCode::Left), &snap);
    assert_eq!(app.pareto_cursor, Some(1));
    let s = capture(&app, &snap, 80, 24);
    assert!(s.contains("#2 w1 0.20 tau 0.450 N.m kappa 2.50"), "{s}");
    let cmds = app.on_key(key(KeyCode::Enter), &snap);
    assert_eq!(cmds, vec![Command::Choose(1)]);

    // The console takes the optimum's weights and asks for its x to be sampled.
    let c = &mut snap.console;
    let fx = c.command(&Command::Choose(1)).unwrap();
    assert_eq!(c.state, State::Planning);
    assert!(c.plan.is_none());
    assert_eq!(
        (c.selection.weights.w_torque, c.selection.weights.w_kappa),
        (0.2, 0.8)
    );
    let Some(Effect::BuildPlan { selection, x }) =
        fx.iter().find(|e| matches!(e, Effect::BuildPlan { .. }))
    else {
        panic!("no BuildPlan in {fx:?}");
    };
    assert_eq!(x, &c.pareto.points[1].x);
    // What the session does with it: that x sampled into the plan.
    let plan =
        optimiser::build_plan(&profile(), Path::new("profiles/tasks"), selection, x).unwrap();
    assert_eq!(plan.x, *x);
    assert_eq!(plan.weights.w_torque, 0.2);
    c.event(Event::Planned(Ok(Box::new(plan))));
    assert_eq!(c.state, State::Planned);
    assert_eq!(c.plan.as_ref().unwrap().x, c.pareto.points[1].x);
}

#[test]
fn choose_is_refused_for_what_is_no_plan_of_the_selection() {
    let mut snap = swept();
    let c = &mut snap.console;
    let why = |c: &mut pkmctl::console::Console, k| c.command(&Command::Choose(k)).unwrap_err();
    assert!(why(c, 5).reason.contains("infeasible"));
    assert!(why(c, 9).reason.contains("6 optima"));
    c.command(&Command::Scheme(
        pkmctl::resolve::SchemeKind::Prepositioning,
    ))
    .unwrap();
    assert!(
        why(c, 0).reason.contains("changed since the sweep"),
        "{}",
        why(c, 0)
    );
    let mut fresh = pkmctl::console::Console::new(profile());
    assert!(why(&mut fresh, 0).reason.contains("no Pareto sweep"));
}
