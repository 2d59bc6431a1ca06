//! The mouse (issue 17, point 7, second half): a click on a tab shows its view, the wheel
//! scrolls the help, the task list, the scrub, the session log and the Pareto mark. Nothing
//! moves by mouse. (tests/tui_pty.rs checks the capture is asked for and given back.)

use crossterm::event::{KeyModifiers, MouseButton, MouseEvent, MouseEventKind};
use pkmctl::bench::tui as bench;
use pkmctl::console::Command;
use pkmctl::console::session::Snapshot;
use pkmctl::profile::Profile;
use pkmctl::tui::{App, TaskEntry, View, capture};
use std::path::Path;

fn planned() -> Snapshot {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    bench::demo_snapshot(&p, Path::new("profiles/tasks")).unwrap()
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn mouse(kind: MouseEventKind, column: u16, row: u16) -> MouseEvent {
    MouseEvent {
        kind,
        column,
        row,
        modifiers: KeyModifiers::NONE,
    }
}

#[test]
fn a_click_on_a_tab_shows_its_view() {
    let snap = planned();
    let mut app = app();
    let header = capture(&app, &snap, 80, 24)
        .lines()
        .next()
        .unwrap()
        .to_string();
    for v in View::ALL {
        // The column the tab's title is drawn at, from the screen itself.
        let at = header.find(v.title()).unwrap();
        let x = header[..at].chars().count() as u16 + 1;
        let cmds = app.on_mouse(mouse(MouseEventKind::Down(MouseButton::Left), x, 0), &snap);
        assert!(cmds.is_empty());
        assert_eq!(app.view, v, "click at column {x} of `{header}`");
    }
    // Off the tabs, or below the header: nothing changes.
    let right = mouse(MouseEventKind::Down(MouseButton::Left), 79, 0);
    app.on_mouse(right, &snap);
    app.on_mouse(mouse(MouseEventKind::Down(MouseButton::Left), 2, 5), &snap);
    assert_eq!(app.view, View::Execution);
}

#[test]
fn the_wheel_scrolls_what_the_view_lists() {
    let mut snap = planned();
    snap.log_lines = (0..100).map(|i| format!("log line {i:03}")).collect();
    let mut app = app();
    let down = mouse(MouseEventKind::ScrollDown, 10, 10);
    let up = mouse(MouseEventKind::ScrollUp, 10, 10);
    // Setup: the task cursor.
    app.task_cursor = 0;
    app.on_mouse(down, &snap);
    assert_eq!(app.task_cursor, 1.min(app.tasks.len() - 1));
    // Torque: the scrub.
    app.view = View::Torque;
    app.on_mouse(down, &snap);
    assert!(app.scrub > 0);
    // Execution: the session log, back and forward.
    app.view = View::Execution;
    let _ = capture(&app, &snap, 100, 30);
    app.on_mouse(up, &snap);
    assert!(app.log_scroll > 0);
    app.on_mouse(down, &snap);
    assert_eq!(app.log_scroll, 0);
    // The help, when open, scrolls first.
    app.help = true;
    let top = capture(&app, &snap, 80, 24);
    app.on_mouse(down, &snap);
    assert_ne!(capture(&app, &snap, 80, 24), top);
    assert_eq!(app.help_scroll, 1);
}

#[test]
fn the_mouse_ends_a_jog_and_starts_nothing() {
    let snap = planned();
    let mut app = app();
    app.view = View::Execution;
    let plus =
        crossterm::event::KeyEvent::new(crossterm::event::KeyCode::Char('+'), KeyModifiers::NONE);
    assert_eq!(app.on_key(plus, &snap).len(), 1);
    let cmds = app.on_mouse(mouse(MouseEventKind::Moved, 3, 3), &snap);
    assert_eq!(cmds, vec![Command::JogStop]);
    for kind in [
        MouseEventKind::Down(MouseButton::Left),
        MouseEventKind::Down(MouseButton::Right),
        MouseEventKind::Up(MouseButton::Left),
    ] {
        for (x, y) in [(0, 0), (40, 12), (79, 23)] {
            assert!(app.on_mouse(mouse(kind, x, y), &snap).is_empty());
        }
    }
}
