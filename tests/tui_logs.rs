//! Logs on screen (issue 17, point 6, in part): faults keep their history across a reset,
//! marked cleared; a jog key's release after the jog has ended is no refusal.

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
