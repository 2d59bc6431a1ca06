//! The TUI rendered into ratatui's TestBackend after key sequences, compared with insta
//! snapshots (text only; colours are checked separately). Commands the keys produce are applied
//! to a `Console` directly, as the session would, so every screen is deterministic.

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use pkmctl::bench::tui as bench;
use pkmctl::canopen::cia402::State as Drive;
use pkmctl::console::session::Snapshot;
use pkmctl::console::{Command, Console, JointView, ParetoSweep, State};
use pkmctl::model::UnlockSet;
use pkmctl::profile::Profile;
use pkmctl::resolve::{ParetoPoint, Phase, Progress, SchemeKind};
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;
use std::sync::Arc;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn snapshot(console: Console) -> Snapshot {
    Snapshot {
        console,
        version: 1,
        last_refusal: None,
        bus_uri: "sim".into(),
        log_path: None,
        log_status: "not recording".into(),
        log_lines: Vec::new(),
    }
}

/// A snapshot with the paper's 3PRRR ongoing plan (Table 5's decision variables).
fn planned() -> Snapshot {
    bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap()
}

fn key(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

fn ch(c: char) -> KeyEvent {
    let m = if c.is_ascii_uppercase() {
        KeyModifiers::SHIFT
    } else {
        KeyModifiers::NONE
    };
    KeyEvent::new(KeyCode::Char(c), m)
}

/// A sweep optimum at torque weight `w1` with its (max kappa, max torque N.m).
fn optimum(w1: f64, kappa: f64, tau: f64) -> ParetoPoint {
    ParetoPoint {
        w_torque: w1,
        w_kappa: 1.0 - w1,
        max_torque_nm: tau,
        max_kappa: kappa,
        x: vec![0.0],
    }
}

/// A finished sweep: four optima on the front, one dominated, one infeasible.
fn sweep() -> ParetoSweep {
    ParetoSweep {
        id: 1,
        total: 6,
        points: vec![
            optimum(0.0, 2.0, 0.6),
            optimum(0.2, 2.5, 0.45),
            optimum(0.4, 3.5, 0.5),
            optimum(0.6, 3.0, 0.4),
            optimum(0.8, 4.0, 0.35),
            optimum(1.0, f64::INFINITY, f64::INFINITY),
        ],
        running: false,
        selection: None,
    }
}

/// Press keys, applying the resulting commands to the console as the session would.
fn press(app: &mut App, snap: &mut Snapshot, keys: &[KeyEvent]) -> Vec<Command> {
    let mut all = Vec::new();
    for k in keys {
        for cmd in app.on_key(*k, snap) {
            match snap.console.command(&cmd) {
                Ok(_) => snap.last_refusal = None,
                Err(r) => snap.last_refusal = Some(r),
            }
            all.push(cmd);
        }
    }
    all
}

/// Times vary from run to run (the optimiser's elapsed time); everything else on these
/// screens is computed. insta's regex filters need a feature we do without: done by hand.
fn stable(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("elapsed") {
            Some(i) => {
                let rest = &l[i + "elapsed".len()..];
                let t = rest.trim_start();
                let skip = rest.len() - t.len() + t.find(' ').unwrap_or(t.len());
                format!(
                    "{}elapsed [s]{}",
                    &l[..i],
                    &rest[skip..].trim_start_matches(" s")
                )
            }
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

macro_rules! screen {
    ($name:expr, $text:expr) => {
        insta::assert_snapshot!($name, stable(&$text));
    };
}

fn axes(s: &str) -> UnlockSet {
    s.parse().unwrap()
}

#[test]
fn setup_view_after_toggling_axes_shows_the_machine() {
    let mut app = app();
    let mut snap = snapshot(Console::new(profile()));
    let cmds = press(&mut app, &mut snap, &[ch('1'), ch('3'), ch('2'), ch('2')]);
    assert_eq!(
        cmds,
        vec![
            Command::Unlock(axes("1")),
            Command::Unlock(axes("3")),
            Command::Unlock(axes("2")),
            Command::Lock(axes("2"))
        ]
    );
    assert_eq!(
        snap.console.selection.unlocked,
        "1,3".parse::<UnlockSet>().unwrap()
    );
    press(
        &mut app,
        &mut snap,
        &[key(KeyCode::Down), key(KeyCode::Enter)],
    );
    let text = capture(&app, &snap, 80, 24);
    assert!(text.contains("2PRRR+RRR (axes 1,3)"));
    screen!("setup_80x24", text);
    screen!("setup_160x48", capture(&app, &snap, 160, 48));
}

#[test]
fn setup_keys_cycle_scheme_objective_and_weights_through_commands() {
    let mut app = app();
    let mut snap = snapshot(Console::new(profile()));
    let cmds = press(
        &mut app,
        &mut snap,
        &[ch('1'), ch('s'), ch('o'), ch('w'), ch('W'), ch('W')],
    );
    assert_eq!(snap.console.selection.scheme, SchemeKind::Ongoing);
    assert_eq!(cmds[1], Command::Scheme(SchemeKind::Ongoing));
    let w = snap.console.selection.weights;
    assert!((w.w_torque - 0.9).abs() < 1e-12 && (w.w_kappa - 1.1).abs() < 1e-12);
}

#[test]
fn help_overlay_lists_every_binding_of_the_key_map() {
    let mut app = app();
    let mut snap = snapshot(Console::new(profile()));
    press(&mut app, &mut snap, &[ch('?')]);
    assert!(app.help);
    // The overlay's first screen at both sizes; tests/tui_help.rs scrolls through the rest.
    let big = capture(&app, &snap, 160, 48);
    let small = capture(&app, &snap, 80, 24);
    for s in [&big, &small] {
        let first = pkmctl::tui::keymap::KEYMAP[0].help;
        assert!(s.contains(first), "help misses `{first}`:\n{s}");
        assert!(s.contains("PgUp/PgDn"), "the help says it scrolls:\n{s}");
    }
    screen!("help_80x24", small);
    screen!("help_160x48", big);
    press(&mut app, &mut snap, &[key(KeyCode::Esc)]);
    assert!(!app.help);
}

#[test]
fn space_sends_estop_and_the_banner_stays_until_reset() {
    let mut app = app();
    let mut snap = planned();
    app.view = View::Torque;
    let cmds = press(&mut app, &mut snap, &[ch(' ')]);
    assert_eq!(cmds, vec![Command::EStop]);
    assert_eq!(snap.console.state, State::EStopped);
    let text = capture(&app, &snap, 80, 24);
    assert!(text.contains("E-STOPPED: operator e-stop"));
    screen!("estop_80x24", text);
    screen!("estop_160x48", capture(&app, &snap, 160, 48));
    // Other views keep the banner; R resets it.
    press(&mut app, &mut snap, &[key(KeyCode::Tab)]);
    assert!(capture(&app, &snap, 80, 24).contains("E-STOPPED"));
    press(&mut app, &mut snap, &[ch('R')]);
    assert_eq!(snap.console.state, State::Planned);
    assert!(!capture(&app, &snap, 80, 24).contains("E-STOPPED"));
}

#[test]
fn optimisation_view_shows_progress_and_convergence() {
    let mut app = app();
    let mut c = Console::new(profile());
    c.selection.unlocked = UnlockSet::ALL;
    c.selection.scheme = SchemeKind::Ongoing;
    c.state = State::Planning;
    c.progress = Some(Progress {
        phase: Phase::Global,
        iteration: 42,
        evaluations: 4200,
        best_cost: 1.2345,
        torque_term: 0.8,
        kappa_term: 0.4345,
        best_x: vec![0.036, 0.142, 0.29, 0.088, 0.091, 0.29],
        elapsed_s: 3.21,
    });
    c.history = (0..=42)
        .map(|i| (i * 100, 1.2345 + 2.0 / (1.0 + i as f64)))
        .collect();
    c.pareto = sweep();
    let mut snap = snapshot(c);
    press(&mut app, &mut snap, &[key(KeyCode::F(2))]);
    screen!("optimisation_80x24", capture(&app, &snap, 80, 24));
    screen!("optimisation_160x48", capture(&app, &snap, 160, 48));
    // x stops what runs: here the optimiser.
    let cmds = press(&mut app, &mut snap, &[ch('x')]);
    assert_eq!(cmds, vec![Command::Cancel]);
}

#[test]
fn shift_p_starts_a_pareto_sweep_from_any_view_and_shows_the_optimisation_view() {
    // The help says how many weight pairs the key asks for.
    let b = pkmctl::tui::keymap::lookup(View::Setup, &ch('P')).unwrap();
    let n = pkmctl::console::PARETO_POINTS;
    assert!(b.help.contains(&format!("{n} weight pairs")), "{}", b.help);
    for view in View::ALL {
        let mut app = app();
        app.view = view;
        let mut snap = planned();
        let cmds = press(&mut app, &mut snap, &[ch('P')]);
        assert_eq!(
            cmds,
            vec![Command::Pareto {
                points: pkmctl::console::PARETO_POINTS
            }]
        );
        assert_eq!(app.view, View::Optimisation);
        assert_eq!(snap.console.state, State::Planning);
        assert!(snap.console.pareto.running);
        // The plan stays: a sweep does not change the selection.
        assert!(snap.console.plan.is_some());
        let text = capture(&app, &snap, 80, 24);
        assert!(text.contains("Pareto 0/11"), "{text}");
        assert!(
            text.contains("sweep       0 of 11 weight pairs done"),
            "{text}"
        );
    }
}

#[test]
fn the_pareto_sweep_is_a_scatter_of_max_tau_against_max_kappa() {
    let mut app = app();
    app.view = View::Optimisation;
    let mut snap = planned();
    let before = capture(&app, &snap, 160, 48);
    assert!(before.contains("P sweeps the Pareto front"), "{before}");
    assert!(!before.contains("max tau vs max kappa"), "{before}");
    snap.console.pareto = sweep();
    let text = capture(&app, &snap, 160, 48);
    // The scatter is the right half below the optimiser panel.
    let chart: String = text
        .lines()
        .skip(10)
        .map(|l| l.chars().skip(80).collect::<String>() + "\n")
        .collect();
    assert!(chart.contains("Pareto 6/6: max tau vs max kappa"), "{text}");
    assert!(chart.contains("max kappa"), "{chart}");
    assert!(chart.contains("max tau N.m"), "{chart}");
    // Bounds: kappa 2..4 padded by 10 %, tau 0.35..0.6 by 25 %; the infeasible one left out.
    assert!(chart.contains("1.80") && chart.contains("4.20"), "{chart}");
    assert!(chart.contains("0.475"), "{chart}");
    // Four dots on the front; the dominated optimum in braille.
    assert_eq!(chart.matches('•').count(), 4, "{chart}");
    assert!(
        chart
            .chars()
            .any(|c| ('\u{2801}'..='\u{28FF}').contains(&c)),
        "{chart}"
    );
}

#[test]
fn workspace_view_draws_the_plan_at_the_scrub_index() {
    let mut app = app();
    let mut snap = planned();
    press(
        &mut app,
        &mut snap,
        &[
            key(KeyCode::F(3)),
            key(KeyCode::PageDown),
            key(KeyCode::PageDown),
        ],
    );
    assert_eq!(app.scrub, 200);
    let text = capture(&app, &snap, 80, 24);
    assert!(text.contains("plan 0.200 s (200)"), "{text}");
    screen!("workspace_80x24", text);
    screen!("workspace_160x48", capture(&app, &snap, 160, 48));
    // The kappa region is cached: a second frame at the same pose does not recompute it.
    let _ = capture(&app, &snap, 80, 24);
    let before = app.kappa_cache_key();
    let _ = capture(&app, &snap, 80, 24);
    assert_eq!(before, app.kappa_cache_key());
    press(&mut app, &mut snap, &[key(KeyCode::End)]);
    assert_eq!(app.scrub, 1000);
    let _ = capture(&app, &snap, 80, 24);
    assert_ne!(before, app.kappa_cache_key());
}

#[test]
fn torque_view_shows_signed_gauges_and_the_limits() {
    let mut app = app();
    let mut snap = planned();
    press(
        &mut app,
        &mut snap,
        &[
            key(KeyCode::F(4)),
            key(KeyCode::PageDown),
            key(KeyCode::PageDown),
            key(KeyCode::PageDown),
        ],
    );
    let text = capture(&app, &snap, 80, 24);
    for j in ["theta1", "theta2", "theta3", "delta1", "delta2", "delta3"] {
        assert!(text.contains(j), "{j} missing:\n{text}");
    }
    screen!("torque_80x24", text);
    screen!("torque_160x48", capture(&app, &snap, 160, 48));
}

#[test]
fn execution_view_shows_following_errors_and_faults() {
    let mut app = app();
    let mut snap = planned();
    let c = &mut snap.console;
    c.connected = true;
    c.homed = true;
    c.state = State::Ready;
    c.joints = JointView {
        t_s: 0.0,
        position: [1.0, 2.0, -1.0, 0.01, 0.02, 0.03],
        velocity: [0.0; 6],
        current_a: [0.1; 6],
        torque_nm: [0.05, -0.05, 0.1, 0.0, 0.0, 0.0],
        setpoint: [1.001, 2.0, -1.0, 0.0101, 0.02, 0.03],
        setpoint_velocity: [0.0; 6],
        setpoint_acceleration: [0.0; 6],
        t_plan_s: None,
        drive_state: [
            Some(Drive::OperationEnabled),
            Some(Drive::OperationEnabled),
            Some(Drive::QuickStopActive),
            Some(Drive::OperationEnabled),
            Some(Drive::SwitchOnDisabled),
            Some(Drive::Fault),
        ],
    };
    c.faults.push("node 4: heartbeat lost".into());
    c.last_execution = Some(pkmctl::console::Execution {
        duration_s: 1.01,
        measured_peak_nm: [0.2, 0.21, 0.1, 0.05, 0.0, 0.0],
        predicted_peak_nm: [0.18, 0.19, 0.1, 0.05, 0.0, 0.0],
        streamed_peak_nm: None,
        peak_following_error: [0.001; 6],
    });
    snap.log_path = Some("logs/20261214-211932-3PRRR.mcap".into());
    snap.log_status = "recording (120 messages, 0 dropped)".into();
    snap.log_lines = vec![
        "> connect".into(),
        "connected".into(),
        "homing: done".into(),
    ];
    press(
        &mut app,
        &mut snap,
        &[key(KeyCode::F(5)), key(KeyCode::Down)],
    );
    // Each axis row: its drive state beside its position and following error.
    let narrow = capture(&app, &snap, 80, 24);
    let row = |text: &str, axis: &str| {
        text.lines()
            .find(|l| l.contains(&format!(" {axis} ")))
            .unwrap_or_else(|| panic!("no row for {axis}:\n{text}"))
            .to_string()
    };
    assert!(
        row(&narrow, "theta1").contains("op-enabled 1.000   0.001"),
        "{narrow}"
    );
    assert!(row(&narrow, "theta3").contains("quick-stop"), "{narrow}");
    assert!(row(&narrow, "delta2").contains("sw-on-dis"), "{narrow}");
    assert!(row(&narrow, "delta3").contains("fault"), "{narrow}");
    // The rig panel keeps what matters first: the last run before the bus and the log.
    assert!(narrow.contains("last run  1.01 s, peak"), "{narrow}");
    assert!(narrow.contains("0.210 N.m (pred 0.190)"), "{narrow}");
    let wide = capture(&app, &snap, 160, 48);
    assert!(wide.contains("20261214-211932-3PRRR.mcap"), "{wide}");
    assert!(row(&wide, "theta1").contains("operation enabled"), "{wide}");
    assert!(
        row(&wide, "delta2").contains("switch on disabled"),
        "{wide}"
    );
    screen!("execution_80x24", narrow);
    screen!("execution_160x48", wide);
}

#[test]
fn command_line_runs_script_commands_and_marks_the_bad_column() {
    let mut app = app();
    let mut snap = snapshot(Console::new(profile()));
    let mut typed: Vec<KeyEvent> = vec![ch(':')];
    typed.extend("unlock 1,4".chars().map(ch));
    typed.push(key(KeyCode::Enter));
    let cmds = press(&mut app, &mut snap, &typed);
    assert!(cmds.is_empty());
    let e = app.command_line.as_ref().unwrap().error.clone().unwrap();
    assert_eq!(e.column, 8);
    let text = capture(&app, &snap, 80, 24);
    assert!(text.contains("column 8"), "{text}");
    screen!("command_line_error_80x24", text);
    // Fix it: backspace, 3, Enter.
    let cmds = press(
        &mut app,
        &mut snap,
        &[key(KeyCode::Backspace), ch('3'), key(KeyCode::Enter)],
    );
    assert_eq!(cmds, vec![Command::Unlock(axes("1,3"))]);
    assert!(app.command_line.is_none());
    // Space types a space in the `:` line when nothing moves.
    press(&mut app, &mut snap, &[ch(':'), ch('a'), ch(' ')]);
    assert_eq!(app.command_line.as_ref().unwrap().buffer, "a ");
    press(&mut app, &mut snap, &[key(KeyCode::Esc)]);
    // Up recalls the last line.
    press(&mut app, &mut snap, &[ch(':'), key(KeyCode::Up)]);
    assert_eq!(app.command_line.as_ref().unwrap().buffer, "unlock 1,3");
}

#[test]
fn the_command_line_accepts_every_script_command() {
    let lines = [
        "unlock 1,2",
        "lock 2",
        "task paper-line",
        "scheme ongoing-spline:3",
        "objective energy",
        "weights 1 0.5",
        "seed 7",
        "optimise",
        "pareto 5",
        "choose 2",
        "cancel",
        "connect",
        "home",
        "jog 4 0.01",
        "jog x -0.01",
        "jog stop",
        "start",
        "execute",
        "stop",
        "estop",
        "reset",
        "disconnect",
        "quit",
    ];
    // Every command word of COMMAND_HELP is in the list above.
    // COMMAND_HELP is private to the console; its parse error for an empty line quotes it.
    let help = pkmctl::console::parse_command("").unwrap_err().message;
    let help = help.trim_start_matches("expected a command: ");
    for part in help.split(" | ") {
        let word = part.split_whitespace().next().unwrap();
        assert!(
            lines.iter().any(|l| l.starts_with(word)),
            "no test line for `{word}`"
        );
    }
    for line in lines {
        let mut app = app();
        let snap = snapshot(Console::new(profile()));
        let mut out = Vec::new();
        for k in std::iter::once(ch(':'))
            .chain(line.chars().map(ch))
            .chain(std::iter::once(key(KeyCode::Enter)))
        {
            out.extend(app.on_key(k, &snap));
        }
        assert_eq!(
            out,
            pkmctl::console::parse_command(line).unwrap(),
            "line `{line}`"
        );
    }
}

#[test]
fn jog_keys_are_a_dead_man() {
    let mut app = app();
    let snap = planned();
    app.view = View::Execution;
    let jog = |v: f64| Command::Jog {
        axis: 0,
        velocity: v,
    };
    assert_eq!(app.on_key(ch('+'), &snap), vec![jog(0.2)]);
    // Auto-repeat re-sends, time passes without a repeat: released.
    assert_eq!(app.on_key(ch('+'), &snap), vec![jog(0.2)]);
    assert!(app.tick(0.5, &snap).is_empty());
    assert_eq!(app.tick(0.5, &snap), vec![Command::JogStop]);
    // A reported key release stops at once.
    app.on_key(ch('-'), &snap);
    let mut rel = ch('-');
    rel.kind = KeyEventKind::Release;
    assert_eq!(app.on_key(rel, &snap), vec![Command::JogStop]);
    // Another key stops the jog before doing its own thing.
    app.on_key(ch('+'), &snap);
    assert_eq!(
        app.on_key(key(KeyCode::Down), &snap),
        vec![Command::JogStop]
    );
    assert_eq!(
        app.on_key(ch('-'), &snap),
        vec![Command::Jog {
            axis: 1,
            velocity: -0.2
        }]
    );
    // Space e-stops instead.
    assert_eq!(app.on_key(ch(' '), &snap), vec![Command::EStop]);
    assert!(app.jog.is_none());
}

#[test]
fn quit_asks_first_while_connected() {
    let mut app = app();
    let mut snap = snapshot(Console::new(profile()));
    assert_eq!(app.on_key(ch('q'), &snap), vec![Command::Quit]);
    snap.console.connected = true;
    assert!(app.on_key(ch('q'), &snap).is_empty());
    assert!(app.confirm_quit);
    screen!("confirm_quit_80x24", capture(&app, &snap, 80, 24));
    assert!(app.on_key(ch('n'), &snap).is_empty());
    assert!(!app.confirm_quit);
    app.on_key(ch('q'), &snap);
    assert_eq!(app.on_key(ch('y'), &snap), vec![Command::Quit]);
}

#[test]
fn no_binding_is_shadowed_by_an_earlier_one() {
    use pkmctl::tui::keymap::{KEYMAP, Key, lookup};
    for b in KEYMAP {
        for v in View::ALL.iter().filter(|v| b.scope.applies(**v)) {
            for k in b.keys {
                let ev = match *k {
                    Key::Char(c) => ch(c),
                    Key::Ctrl(c) => KeyEvent::new(KeyCode::Char(c), KeyModifiers::CONTROL),
                    Key::Code(code) => key(code),
                };
                let found = lookup(*v, &ev).unwrap();
                assert_eq!(found.action, b.action, "{k:?} in {v:?}");
            }
        }
    }
}

#[test]
fn drawing_never_panics_on_odd_states_and_tiny_terminals() {
    let mut app = app();
    let mut odd = planned();
    {
        let c = &mut odd.console;
        let p = Arc::make_mut(c.plan.as_mut().unwrap());
        p.trace.tau_nm[3][0] = f64::NAN;
        p.trace.tau_nm[4][1] = f64::INFINITY;
        p.trace.kappa[5] = f64::INFINITY;
        p.trace.kappa[6] = f64::NAN;
        p.evaluation.max_kappa = f64::NAN;
        c.joints.position = [f64::NAN, f64::INFINITY, 0.0, f64::NAN, 0.0, 0.0];
        c.joints.torque_nm = [f64::NAN; 6];
        c.connected = true;
        c.state = State::Faulted;
        c.reason = "x".repeat(500);
        c.history = vec![(0, f64::INFINITY), (1, f64::NAN), (2, 1.0)];
        c.progress = Some(Progress {
            phase: Phase::Local,
            iteration: 0,
            evaluations: 0,
            best_cost: f64::NAN,
            torque_term: f64::INFINITY,
            kappa_term: f64::NEG_INFINITY,
            best_x: vec![],
            elapsed_s: f64::NAN,
        });
    }
    let mut empty = planned();
    {
        let p = Arc::make_mut(empty.console.plan.as_mut().unwrap());
        p.trace = Default::default();
        p.joint_names.clear();
    }
    let mut fresh = snapshot(Console::new(profile()));
    fresh.console.pareto = ParetoSweep {
        id: 1,
        total: 3,
        points: vec![
            optimum(0.0, f64::NAN, 1.0),
            optimum(0.5, 1.0, f64::INFINITY),
        ],
        running: true,
        selection: None,
    };
    odd.console.pareto = ParetoSweep {
        points: vec![optimum(0.0, 1.0, 1.0); 3],
        ..sweep()
    };
    for snap in [&odd, &empty, &fresh] {
        for v in View::ALL {
            app.view = v;
            for help in [false, true] {
                app.help = help;
                app.confirm_quit = help;
                for (w, h) in [(20, 5), (1, 1), (3, 2), (80, 24), (160, 48), (40, 10)] {
                    let _ = capture(&app, snap, w, h);
                }
            }
        }
    }
    app.scrub = usize::MAX;
    app.help = false;
    app.confirm_quit = false;
    for v in View::ALL {
        app.view = v;
        let _ = capture(&app, &empty, 80, 24);
        let _ = capture(&app, &odd, 80, 24);
    }
}

#[test]
fn no_color_means_no_colour_at_all() {
    use ratatui::style::Color;
    use ratatui::{Terminal, backend::TestBackend};
    let mut snap = planned();
    snap.console.state = State::EStopped;
    snap.console.reason = "operator e-stop".into();
    for no_color in [true, false] {
        let mut app = app();
        app.no_color = no_color;
        let mut coloured = false;
        for v in View::ALL {
            app.view = v;
            let mut t = Terminal::new(TestBackend::new(100, 30)).unwrap();
            t.draw(|f| pkmctl::tui::draw(f, &app, &snap)).unwrap();
            coloured |= t
                .backend()
                .buffer()
                .content()
                .iter()
                .any(|c| c.fg != Color::Reset || c.bg != Color::Reset);
        }
        assert_eq!(coloured, !no_color);
    }
}
