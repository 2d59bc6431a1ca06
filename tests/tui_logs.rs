//! Logs on screen (issue 17, point 6, in part): faults keep their history across a reset,
//! marked cleared, and scroll (the faults by [ and ], the session log by PgUp/PgDn); a jog
//! key's release after the jog has ended is no refusal.

use pkmctl::bench::tui as bench;
use pkmctl::console::{Command, Event, State};
use pkmctl::profile::Profile;
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn profile() -> Profile {
    Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap()
}

#[test]
fn a_reset_keeps_the_faults_on_screen_marked_cleared() {
    let mut snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    let c = &mut snap.console;
    c.command(&Command::Connect).unwrap();
    c.event(Event::Connected(Ok(pkmctl::model::UnlockSet::ALL)));
    c.event(Event::Fault(
        "delta1 (node 4): EMCY 0x8611 following error".into(),
    ));
    assert_eq!(c.state, State::Faulted);
    c.command(&Command::Reset).unwrap();
    c.event(Event::ResetDone(Ok(())));
    assert!(
        c.faults.is_empty(),
        "the active list is empty after the reset"
    );
    assert_eq!(
        c.cleared_faults,
        vec!["delta1 (node 4): EMCY 0x8611 following error".to_string()]
    );
    let mut app = App::new(TaskEntry::list(Path::new("profiles/tasks")), true);
    app.view = View::Execution;
    let s = capture(&app, &snap, 120, 40);
    assert!(s.contains("none active"), "{s}");
    assert!(s.contains("cleared: delta1 (node 4)"), "{s}");
}

#[test]
fn a_jog_stop_after_the_jog_has_ended_is_no_refusal() {
    let mut c = bench::demo_snapshot(&profile(), Path::new("profiles/tasks"))
        .unwrap()
        .console;
    // Nothing jogs: the release stops nothing, and says nothing against the operator.
    assert_eq!(c.command(&Command::JogStop), Ok(vec![]));
    assert_eq!(c.state, State::Planned);
}

fn key(code: crossterm::event::KeyCode) -> crossterm::event::KeyEvent {
    crossterm::event::KeyEvent::new(code, crossterm::event::KeyModifiers::NONE)
}

#[test]
fn the_session_log_and_the_faults_scroll_in_the_execution_view() {
    use crossterm::event::KeyCode;
    let mut snap = bench::demo_snapshot(&profile(), Path::new("profiles/tasks")).unwrap();
    snap.log_lines = (0..200).map(|i| format!("log line {i:03}")).collect();
    snap.console.faults = vec!["delta2 (node 5): EMCY 0x8611 following error".into()];
    snap.console.cleared_faults = (0..30).map(|i| format!("old fault {i:02}")).collect();
    let mut app = App::new(TaskEntry::list(Path::new("profiles/tasks")), true);
    app.view = View::Execution;
    // The body only: the status line says the last log line too.
    let at = |app: &App| {
        let s = capture(app, &snap, 100, 30);
        s.lines().take(28).collect::<Vec<_>>().join("\n")
    };
    let s = at(&app);
    assert!(
        s.contains("log line 199") && !s.contains("log line 150"),
        "{s}"
    );
    assert!(s.contains("session log (PgUp: older)"), "{s}");
    // The active fault first, then the newest cleared ones.
    assert!(
        s.contains("delta2 (node 5)") && s.contains("cleared: old fault 29"),
        "{s}"
    );
    assert!(!s.contains("old fault 00"), "{s}");

    // PgUp goes a page back, PgUp at the oldest stays there, PgDn comes forward.
    for k in [KeyCode::PageUp; 30] {
        assert!(app.on_key(key(k), &snap).is_empty());
    }
    let top = at(&app);
    assert!(
        top.contains("log line 000") && !top.contains("log line 199"),
        "{top}"
    );
    assert!(top.contains("lines back"), "{top}");
    app.on_key(key(KeyCode::PageDown), &snap);
    assert!(!at(&app).contains("log line 000"));

    // ] and [ move through the faults: at the end the oldest cleared one shows.
    for _ in 0..40 {
        app.on_key(key(KeyCode::Char('[')), &snap);
    }
    let old = at(&app);
    assert!(old.contains("cleared: old fault 00"), "{old}");
    assert!(!old.contains("delta2 (node 5)"), "{old}");
    app.on_key(key(KeyCode::Char(']')), &snap);
    assert!(at(&app).contains("cleared: old fault 01"));
    // End: both back to the newest.
    app.on_key(key(KeyCode::End), &snap);
    assert_eq!(at(&app), s);
}
