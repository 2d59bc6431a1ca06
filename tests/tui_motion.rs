//! Deliberate motion (issue 17, point 1): `g`, `e` and `h` ask first and show what will move;
//! one global map for the keys that move or stop the machine; what changes the plan, the lock
//! pattern or the connection is refused while the rig moves or is faulted; `q` in every footer.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::bench::tui as bench;
use pkmctl::console::session::Snapshot;
use pkmctl::console::{Command, Console, State, parse_command};
use pkmctl::model::UnlockSet;
use pkmctl::profile::Profile;
use pkmctl::tui::keymap::{self, Action, KEYMAP, MOTION_KEYS, Scope};
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn ch(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

fn key(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

/// The paper's 3PRRR plan, the rig connected as that machine and homed, standing at `at`.
fn ready(at: [f64; 6]) -> Snapshot {
    let mut snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let c = &mut snap.console;
    c.checks.clear();
    c.connected = true;
    c.homed = true;
    c.rig_unlocked = Some(UnlockSet::ALL);
    c.state = State::Ready;
    c.joints.position = at;
    snap
}

fn at_start() -> Snapshot {
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    ready(snap.console.plan.as_ref().unwrap().start_position())
}

/// Where the axes stand after homing by actual position: each at its profile home.
fn home_position(p: &Profile) -> [f64; 6] {
    let mut q = [0.0; 6];
    for a in &p.axis {
        let i = ["theta1", "theta2", "theta3", "delta1", "delta2", "delta3"]
            .iter()
            .position(|n| *n == a.name)
            .unwrap();
        q[i] = a.home_position;
    }
    q
}

#[test]
fn execute_asks_first_with_the_plan_its_duration_axes_and_speeds() {
    let snap = at_start();
    let mut app = app();
    app.view = View::Torque; // the same key in every view
    assert!(
        app.on_key(ch('e'), &snap).is_empty(),
        "e must not start at once"
    );
    let asked = app.confirm.clone().expect("e asks first");
    assert_eq!(asked.command, Command::Execute);
    let screen = capture(&app, &snap, 80, 24);
    for want in [
        "execute the plan?",
        "y/Enter go",
        "3PRRR, task paper-line, scheme ongoing",
        "takes 1.00 s",
        "theta1",
        "delta3",
        "rad/s",
        "m/s",
    ] {
        assert!(screen.contains(want), "{want}:\n{screen}");
    }
    // y goes.
    assert_eq!(app.on_key(ch('y'), &snap), vec![Command::Execute]);
    assert!(app.confirm.is_none());
    // Enter goes too.
    app.on_key(ch('e'), &snap);
    assert_eq!(
        app.on_key(key(KeyCode::Enter), &snap),
        vec![Command::Execute]
    );
    // Any other key cancels, and the status line says nothing started.
    for other in [
        ch('n'),
        ch('e'),
        key(KeyCode::Esc),
        ch('g'),
        key(KeyCode::Tab),
    ] {
        app.on_key(ch('e'), &snap);
        assert!(app.on_key(other, &snap).is_empty(), "{other:?}");
        assert!(app.confirm.is_none());
        let s = capture(&app, &snap, 80, 24);
        assert!(s.contains("execute the plan: not started"), "{s}");
    }
    // Space e-stops at once and drops the question: a later y starts nothing.
    app.on_key(ch('e'), &snap);
    assert_eq!(app.on_key(ch(' '), &snap), vec![Command::EStop]);
    assert!(app.confirm.is_none());
    assert!(app.on_key(ch('y'), &snap).is_empty());
}

#[test]
fn go_to_start_asks_with_the_move_it_will_make() {
    let p = profile();
    let snap = ready(home_position(&p));
    let mut app = app();
    assert!(app.on_key(ch('g'), &snap).is_empty());
    let asked = app.confirm.clone().expect("g asks first");
    assert_eq!(asked.command, Command::GoToStart);
    let pv = &asked.preview;
    assert_eq!(pv.title, "move to the start pose");
    assert!(pv.summary[0].contains("start of 3PRRR"), "{pv:?}");
    assert!(pv.summary[1].contains("s at the approach speeds"), "{pv:?}");
    // Six axes move, none faster than the approach speeds.
    assert_eq!(pv.axes.len(), 6, "{pv:?}");
    let screen = capture(&app, &snap, 80, 24);
    assert!(screen.contains("move to the start pose?"), "{screen}");
    assert_eq!(app.on_key(ch('y'), &snap), vec![Command::GoToStart]);
}

#[test]
fn home_asks_only_where_homing_moves() {
    // The fixture profiles home by actual position (method 35): nothing moves, h goes at once.
    let mut snap = ready([0.0; 6]);
    snap.console.homed = false;
    snap.console.state = State::Connected;
    let mut app = app();
    assert_eq!(app.on_key(ch('h'), &snap), vec![Command::Home]);
    // A rig whose arms search a hard stop (-3: current threshold, positive) is asked about.
    for a in snap.console.profile.axis.iter_mut().take(3) {
        a.homing_method = -3;
    }
    assert!(app.on_key(ch('h'), &snap).is_empty());
    let pv = app.confirm.clone().unwrap().preview;
    assert_eq!(pv.title, "home every axis");
    assert_eq!(pv.axes.len(), 3, "{pv:?}");
    assert!(pv.axes[0].starts_with("theta1") && pv.axes[0].contains("method -3"));
    assert!(pv.summary[0].starts_with("3 of 6 axes"), "{pv:?}");
    assert_eq!(app.on_key(key(KeyCode::Enter), &snap), vec![Command::Home]);
}

#[test]
fn a_motion_key_the_console_refuses_goes_at_once_and_the_reason_shows() {
    // Not connected: nothing to ask about; the console's refusal is what the operator sees.
    let snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let mut app = app();
    for (k, cmd) in [
        ('e', Command::Execute),
        ('g', Command::GoToStart),
        ('h', Command::Home),
    ] {
        assert_eq!(app.on_key(ch(k), &snap), vec![cmd.clone()]);
        assert!(app.confirm.is_none());
        let r = snap.console.clone().command(&cmd).unwrap_err();
        assert_eq!(r.reason, "not connected", "{k}");
    }
}

#[test]
fn the_keys_that_move_or_stop_are_global_and_no_view_key_reuses_them() {
    let motion = |a: Action| {
        matches!(
            a,
            Action::EStop
                | Action::Stop
                | Action::Home
                | Action::GoToStart
                | Action::Execute
                | Action::JogPlus
                | Action::JogMinus
        )
    };
    for b in KEYMAP {
        let moving_key = b.keys.iter().any(|k| MOTION_KEYS.contains(k));
        if motion(b.action) {
            assert!(
                b.keys.iter().all(|k| MOTION_KEYS.contains(k)),
                "{:?} is bound to a key outside MOTION_KEYS",
                b.action
            );
            // Jogging shows the jogged axis: only in the Execution view.
            let jog = matches!(b.action, Action::JogPlus | Action::JogMinus);
            assert!(
                jog || b.scope == Scope::Global,
                "{:?} must be global",
                b.action
            );
        } else {
            assert!(
                !moving_key,
                "{:?} reuses a motion key ({})",
                b.action,
                keymap::keys_label(b)
            );
        }
    }
    // The letters of the issue: x stops in every view, s is the scheme only, c connects only.
    for v in View::ALL {
        assert_eq!(
            keymap::lookup(v, &ch('x')).map(|b| b.action),
            Some(Action::Stop)
        );
        assert_eq!(
            keymap::lookup(v, &ch('c')).map(|b| b.action),
            Some(Action::Connect)
        );
        for k in ['e', 'g', 'h'] {
            assert!(keymap::lookup(v, &ch(k)).is_some(), "{k} in {v:?}");
        }
    }
    assert_ne!(
        keymap::lookup(View::Execution, &ch('s')).map(|b| b.action),
        Some(Action::Stop)
    );
}

#[test]
fn x_stops_the_motion_or_cancels_the_optimisation() {
    let mut snap = at_start();
    let mut app = app();
    snap.console.state = State::Executing;
    assert_eq!(app.on_key(ch('x'), &snap), vec![Command::Stop]);
    snap.console.state = State::Planning;
    assert_eq!(app.on_key(ch('x'), &snap), vec![Command::Cancel]);
}

fn refusal(c: &mut Console, line: &str) -> String {
    let cmd = parse_command(line).unwrap().remove(0);
    c.command(&cmd)
        .err()
        .unwrap_or_else(|| panic!("`{line}` was accepted in {}", c.state))
        .reason
}

#[test]
fn replanning_lock_changes_and_connect_are_refused_while_moving_or_faulted() {
    let lines = [
        "optimise",
        "pareto",
        "unlock 1",
        "lock 1",
        "task paper-circle",
        "scheme prepositioning",
        "weights 0.5 0.5",
    ];
    // Moving: the rig is connected and something runs.
    for state in [
        State::Moving,
        State::Executing,
        State::Homing,
        State::Jogging,
    ] {
        let mut c = at_start().console;
        c.state = state;
        for l in lines {
            let r = refusal(&mut c, l);
            // The lock pattern names the connection first: the rig holds it until disconnected.
            let want = if l.contains("lock") {
                "connected: disconnect before changing the lock pattern".to_string()
            } else {
                format!("{state}: the rig is moving; stop first")
            };
            assert_eq!(r, want, "{l} in {state}");
        }
    }
    // Faulted, connected or not (a failed connect faults the console too).
    for connected in [true, false] {
        let mut c = at_start().console;
        c.connected = connected;
        c.state = State::Faulted;
        c.reason = "drive 3 EMCY 0x8611 following error".into();
        let mut all = lines.to_vec();
        if connected {
            all.retain(|l| !l.contains("lock"));
        } else {
            all.push("connect");
        }
        for l in all {
            assert_eq!(
                refusal(&mut c, l),
                "faulted (drive 3 EMCY 0x8611 following error); reset first",
                "{l}"
            );
        }
    }
    // Standing still and healthy, replanning is allowed while connected.
    let mut c = at_start().console;
    assert!(c.command(&Command::Optimise).is_ok());
}

#[test]
fn q_quits_and_is_in_the_footer_of_every_view_at_every_size() {
    let snap = at_start();
    let mut app = app();
    for (w, h) in [(40, 12), (80, 24), (200, 60)] {
        for v in View::ALL {
            app.view = v;
            let s = capture(&app, &snap, w, h);
            let footer = s.lines().last().unwrap_or("");
            assert!(
                footer.contains("Space e-stop") && footer.contains("q quit"),
                "{v:?} at {w}x{h}: {footer}"
            );
        }
    }
    // While connected q asks first (the quit dialog), else it quits.
    assert!(app.on_key(ch('q'), &snap).is_empty());
    assert!(app.confirm_quit);
    assert_eq!(app.on_key(ch('y'), &snap), vec![Command::Quit]);
    let idle = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    assert_eq!(app.on_key(ch('q'), &idle), vec![Command::Quit]);
}

#[test]
fn every_footer_fits_its_width_in_whole_entries_and_names_the_rig_keys_that_apply_now() {
    let footer = |app: &App, snap: &Snapshot, w: u16, h: u16| -> String {
        let s = capture(app, snap, w, h);
        s.lines().last().unwrap_or("").trim_end().to_string()
    };
    // An entry cut at the edge would end in a fragment: the last word is a whole hint's.
    let mut last_words: Vec<&str> = KEYMAP
        .iter()
        .filter_map(|b| b.hint.split_whitespace().last())
        .collect();
    last_words.extend(["e-stop", "quit", "help", "command"]);
    let planned = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let mut executing = at_start();
    executing.console.state = State::Executing;
    let mut faulted = at_start();
    faulted.console.state = State::Faulted;
    let states = [
        ("ready", at_start()),
        ("planned", planned),
        ("executing", executing),
        ("faulted", faulted),
    ];
    let mut app = app();
    for (w, h) in [(40, 12), (80, 24), (120, 30), (200, 60)] {
        for v in View::ALL {
            app.view = v;
            for (name, snap) in &states {
                let f = footer(&app, snap, w, h);
                let last = f.split_whitespace().last().unwrap_or("");
                assert!(
                    last_words.contains(&last),
                    "{v:?} {name} at {w}x{h}: cut footer `{f}`"
                );
                assert!(f.chars().count() <= w as usize, "{f}");
            }
        }
    }
    // The rig's keys in the Execution view: those that apply in the state, at 80 columns.
    app.view = View::Execution;
    let f = |snap: &Snapshot| footer(&app, snap, 80, 24);
    let ready = f(&states[0].1);
    for want in ["q quit", "h home", "g start", "e execute"] {
        assert!(ready.contains(want), "{want}: {ready}");
    }
    assert!(
        !ready.contains("c connect") && !ready.contains("x stop"),
        "{ready}"
    );
    let planned = f(&states[1].1);
    assert!(planned.contains("c connect"), "{planned}");
    assert!(
        !planned.contains("e execute") && !planned.contains("d disconnect"),
        "{planned}"
    );
    let executing = f(&states[2].1);
    assert!(executing.contains("x stop"), "{executing}");
    assert!(
        !executing.contains("e execute") && !executing.contains("h home"),
        "{executing}"
    );
    let faulted = f(&states[3].1);
    assert!(
        faulted.contains("R reset") && !faulted.contains("g start"),
        "{faulted}"
    );
}
