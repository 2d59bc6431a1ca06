//! The TUI against a real session: keys through `App::on_key` into `session::spawn`, and the
//! run loop (`tui::drive` over a TestBackend) leaving on quit and on a lost terminal.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::console::State;
use pkmctl::console::session::{SessionOptions, spawn};
use pkmctl::profile::Profile;
use pkmctl::resolve::SchemeKind;
use pkmctl::tui::{App, Exit, Input, TaskEntry, View, capture, drive};
use ratatui::{Terminal, backend::TestBackend};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn options() -> SessionOptions {
    let path = PathBuf::from("profiles/usp-3prrr.toml");
    SessionOptions {
        profile: Profile::load(&path).unwrap(),
        profile_path: path,
        bus_uri: "sim".into(),
        log_dir: None,
    }
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn ch(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keys_unlock_choose_ongoing_and_optimise_until_planned() {
    let (handle, join) = spawn(options());
    let mut app = app();
    // Each key is judged against the snapshot the console has reached, as on screen.
    for k in [ch('1'), ch('2'), ch('3'), ch('s'), ch('p')] {
        for cmd in app.on_key(k, &handle.snapshot()) {
            handle.submit(cmd).await.unwrap();
        }
    }
    assert_eq!(app.view, View::Optimisation);
    let snap = handle
        .wait_until(Duration::from_secs(600), |s| {
            s.console.state != State::Planning
        })
        .await
        .unwrap();
    assert_eq!(
        snap.console.state,
        State::Planned,
        "{:?}",
        snap.console.reason
    );
    assert_eq!(snap.console.selection.scheme, SchemeKind::Ongoing);
    assert_eq!(snap.console.plan.as_ref().unwrap().machine_name(), "3PRRR");
    let text = capture(&app, &snap, 80, 24);
    assert!(text.contains("convergence"), "{text}");
    app.view = View::Workspace;
    assert!(capture(&app, &snap, 80, 24).contains("kappa"));
    for cmd in app.on_key(ch('q'), &handle.snapshot()) {
        handle.send(cmd);
    }
    tokio::time::timeout(Duration::from_secs(10), join)
        .await
        .unwrap()
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_run_loop_quits_on_q_and_the_session_finishes() {
    let (handle, join) = spawn(options());
    let mut app = app();
    let mut term = Terminal::new(TestBackend::new(80, 24)).unwrap();
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    tx.send(Input::Key(ch('1'))).unwrap();
    tx.send(Input::Resize).unwrap();
    tx.send(Input::Key(ch('q'))).unwrap();
    let exit = tokio::time::timeout(
        Duration::from_secs(10),
        drive(&mut term, &mut app, &handle, rx),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(exit, Exit::Quit);
    tokio::time::timeout(Duration::from_secs(10), join)
        .await
        .unwrap()
        .unwrap();
    let screen = pkmctl::tui::buffer_text(term.backend().buffer());
    assert!(screen.contains("Setup"), "{screen}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_terminal_stops_the_session_before_leaving() {
    let (handle, join) = spawn(options());
    let mut app = app();
    let mut term = Terminal::new(TestBackend::new(80, 24)).unwrap();
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    tx.send(Input::Lost("SIGHUP".into())).unwrap();
    let exit = tokio::time::timeout(
        Duration::from_secs(10),
        drive(&mut term, &mut app, &handle, rx),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(exit, Exit::Lost("SIGHUP".into()));
    // drive waited for the session to finish.
    assert!(
        join.is_finished()
            || tokio::time::timeout(Duration::from_secs(1), join)
                .await
                .is_ok()
    );
}
