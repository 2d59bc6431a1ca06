//! The TUI against a real session: keys through `App::on_key` into `wiring::spawn_session`, and the
//! run loop (`tui::drive` over a TestBackend) leaving on quit and on a lost terminal.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::canopen::cia402::State as Drive;
use pkmctl::console::State;
use pkmctl::console::session::{SessionHandle, SessionOptions, Snapshot};
use pkmctl::profile::Profile;
use pkmctl::resolve::SchemeKind;
use pkmctl::tui::keymap::{self, Scope};
use pkmctl::tui::{App, Exit, Input, TaskEntry, View, capture, drive};
use pkmctl::wiring::spawn_session as spawn;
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
        script_path: None,
        live: None,
    }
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

/// An operator at the keyboard: every key goes through `App::on_key`, judged against the
/// snapshot the console has reached (as on screen), and each command it makes must be accepted.
struct Operator {
    app: App,
    handle: SessionHandle,
    /// Every key pressed outside the quit dialog, with the view it was pressed in.
    pressed: Vec<(View, KeyEvent)>,
}

impl Operator {
    async fn press(&mut self, k: KeyEvent) {
        let view = self.app.view;
        if !self.app.confirm_quit {
            self.pressed.push((view, k));
        }
        for cmd in self.app.on_key(k, &self.handle.snapshot()) {
            if let Err(r) = self.handle.submit(cmd.clone()).await {
                panic!("{k:?} in {view:?} gave {cmd:?}, refused: {r}");
            }
        }
    }

    /// Wait (tokio time, paused in these tests: simulated seconds) for a resting state.
    async fn until(&self, state: State) -> std::sync::Arc<Snapshot> {
        match self
            .handle
            .wait_until(Duration::from_secs(120), |s| {
                !s.console.state.is_transient()
            })
            .await
        {
            Ok(s) if s.console.state == state => s,
            Ok(s) | Err(s) => panic!(
                "expected {state}, the console is {} ({})\n{}",
                s.console.state,
                s.console.reason,
                s.log_lines.join("\n")
            ),
        }
    }

    /// Wait for the optimiser without a tokio timer: paused time would leap over a real-time
    /// optimiser (the script mode's `settle` does the same).
    async fn until_planned(&self) -> std::sync::Arc<Snapshot> {
        let mut rx = self.handle.watch();
        loop {
            let s = rx.borrow_and_update().clone();
            if s.console.state != State::Planning {
                assert_eq!(s.console.state, State::Planned, "{}", s.console.reason);
                return s;
            }
            rx.changed().await.unwrap();
        }
    }

    /// Say yes to the motion the last key asked about (`y` answers the question; it is no
    /// binding of its own).
    async fn confirm(&mut self) {
        let asked = self.app.confirm.clone().expect("the last key asked first");
        assert!(
            self.screen(80, 24)
                .contains(&format!("{}?", asked.preview.title)),
            "{}",
            self.screen(80, 24)
        );
        let cmds = self.app.on_key(ch('y'), &self.handle.snapshot());
        assert_eq!(cmds, vec![asked.command.clone()]);
        for cmd in cmds {
            if let Err(r) = self.handle.submit(cmd.clone()).await {
                panic!("y gave {cmd:?}, refused: {r}");
            }
        }
    }

    fn screen(&self, w: u16, h: u16) -> String {
        capture(&self.app, &self.handle.snapshot(), w, h)
    }
}

/// The row the help overlay draws for a binding: `KEYS [views] what it does`.
fn help_row(b: &keymap::Binding) -> String {
    let scope = match b.scope {
        Scope::Global => String::new(),
        Scope::Views(vs) => format!(
            "[{}] ",
            vs.iter().map(|v| &v.title()[..1]).collect::<String>()
        ),
    };
    format!("{} {scope}{}", keymap::keys_label(b), b.help)
}

/// Issue 6's "done when": from choosing the machine to a finished execution and a log, with
/// only keys that the help overlay lists.
#[tokio::test(start_paused = true)]
async fn an_operator_goes_from_the_machine_to_a_finished_execution_and_a_log_by_keys() {
    let log_dir = std::env::temp_dir().join(format!("pkmctl-tui-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&log_dir);
    let (handle, join) = spawn(SessionOptions {
        log_dir: Some(log_dir.clone()),
        script_path: None,
        live: None,
        ..options()
    });
    let mut app = app();
    app.follow_selection(&handle.snapshot());
    let mut op = Operator {
        app,
        handle: handle.clone(),
        pressed: Vec::new(),
    };

    // The help, as the operator first sees it.
    op.press(ch('?')).await;
    assert!(op.app.help);
    let help = op.screen(160, 48);
    op.press(ch('?')).await;
    assert!(!op.app.help);

    // Setup: the machine by its lock toggles (1 and 2 unlocked, 2 locked again).
    for k in ['1', '2', '2'] {
        op.press(ch(k)).await;
    }
    let s = handle.snapshot();
    assert_eq!(s.console.selection.unlocked.to_string(), "{1}");
    assert!(
        op.screen(80, 24).contains("machine PRRR+2RRR "),
        "{}",
        op.screen(80, 24)
    );
    // The task: through the list and back, then chosen.
    op.press(key(KeyCode::Down)).await;
    op.press(key(KeyCode::Up)).await;
    op.press(key(KeyCode::Enter)).await;
    assert_eq!(handle.snapshot().console.selection.task, "paper-line");
    // The scheme: unlocking chose prepositioning; s moves on to ongoing.
    op.press(ch('s')).await;
    assert_eq!(
        handle.snapshot().console.selection.scheme,
        SchemeKind::Ongoing
    );

    // Optimise to a plan that passes its checks.
    op.press(ch('p')).await;
    assert_eq!(op.app.view, View::Optimisation);
    let s = op.until_planned().await;
    assert!(s.console.checks.is_empty(), "{:?}", s.console.checks);
    assert_eq!(s.console.plan.as_ref().unwrap().machine_name(), "PRRR+2RRR");

    // Execution: connect, home, go to the start, execute.
    op.press(key(KeyCode::F(5))).await;
    assert_eq!(op.app.view, View::Execution);
    op.press(ch('c')).await;
    op.until(State::Connected).await;
    op.press(ch('h')).await;
    op.until(State::Ready).await;
    // Each axis row shows its drive's CiA 402 state: after homing the rig holds every axis
    // enabled at its position (the statusword TPDO's event timer keeps the rows current).
    tokio::time::sleep(std::time::Duration::from_millis(150)).await;
    let exec = op.screen(80, 24);
    let row = |text: &str, axis: &str| -> String {
        let l = text.lines().find(|l| l.contains(&format!(" {axis} ")));
        l.unwrap_or_else(|| panic!("no {axis} row:\n{text}"))
            .to_string()
    };
    for axis in ["theta1", "theta2", "theta3", "delta1", "delta2", "delta3"] {
        assert!(row(&exec, axis).contains("op-enabled"), "{axis}:\n{exec}");
    }
    op.press(ch('g')).await;
    op.confirm().await;
    // How long the move to the start takes is on the status line before it starts.
    let moving = handle
        .wait_until(Duration::from_secs(10), |s| {
            s.console.move_to_start_s.is_some() || s.console.state != State::Moving
        })
        .await
        .unwrap();
    assert_eq!(
        moving.console.state,
        State::Moving,
        "{}",
        moving.console.reason
    );
    let d = moving.console.move_to_start_s.unwrap();
    let status = capture(&op.app, &moving, 80, 24);
    let said = format!("move to start planned: {d:.2} s");
    assert!(
        status
            .lines()
            .any(|l| l.contains("moving") && l.contains(&said)),
        "{said}:\n{status}"
    );
    op.until(State::Ready).await;
    op.press(ch('e')).await;
    op.confirm().await;
    // While the plan runs, the drives of the moving axes are enabled, and the rows say so.
    let moving = [0, 1, 2, 3];
    let running = handle
        .wait_until(Duration::from_secs(10), |s| {
            s.console.state != State::Executing
                || moving
                    .iter()
                    .all(|&i| s.console.joints.drive_state[i] == Some(Drive::OperationEnabled))
        })
        .await
        .unwrap();
    assert_eq!(running.console.state, State::Executing);
    let exec = capture(&op.app, &running, 80, 24);
    for axis in ["theta1", "theta2", "theta3", "delta1"] {
        assert!(row(&exec, axis).contains("op-enabled"), "{axis}:\n{exec}");
    }
    let s = op.until(State::Done).await;
    let ex = s.console.last_execution.clone().unwrap();
    assert!(ex.duration_s >= 1.0, "{ex:?}");
    assert!(ex.measured_peak_nm.iter().any(|t| *t > 0.0), "{ex:?}");
    let done = op.screen(80, 24);
    assert!(done.contains("last run"), "{done}");

    // Quit: asked first while connected.
    op.press(ch('q')).await;
    assert!(op.app.confirm_quit);
    assert!(op.screen(80, 24).contains("y quit"));
    op.press(ch('y')).await;
    tokio::time::timeout(Duration::from_secs(30), join)
        .await
        .unwrap()
        .unwrap();

    // The log is finished and readable.
    let s = handle.snapshot();
    let path = s.log_path.clone().expect("a log path");
    assert!(path.starts_with(&log_dir), "{}", path.display());
    let log = pkmctl::record::read_log(&path).unwrap();
    assert!(log.complete, "{log:?}");
    for topic in [
        "/plan",
        "/setpoints",
        "/joint_state",
        "/execution",
        "/console/state",
    ] {
        assert!(
            log.topics.iter().any(|t| t.topic == topic && t.count > 0),
            "{topic} in {:?}",
            log.topics
        );
    }

    // Every key pressed is one the help lists, in the view it was pressed in.
    for (view, k) in &op.pressed {
        let b = keymap::lookup(*view, k).unwrap_or_else(|| panic!("{k:?} in {view:?}"));
        let row = help_row(b);
        assert!(
            help.lines().any(|l| l
                .match_indices(&row)
                .any(|(i, _)| l[..i].ends_with([' ', '│']))),
            "the help does not list `{row}`:\n{help}"
        );
    }
    let _ = std::fs::remove_dir_all(&log_dir);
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shift_p_sweeps_the_pareto_front_and_the_optimisation_view_draws_it() {
    let (handle, join) = spawn(options());
    let mut app = app();
    for k in [ch('1'), ch('P')] {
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
    assert_eq!(snap.console.state, State::Idle, "{}", snap.console.reason);
    let sweep = &snap.console.pareto;
    assert_eq!(sweep.points.len(), pkmctl::console::PARETO_POINTS);
    let on_front = sweep.front().iter().filter(|f| **f).count();
    assert!(on_front >= 1, "{sweep:?}");
    let text = capture(&app, &snap, 160, 48);
    assert!(
        text.contains("Pareto 11/11: max tau vs max kappa"),
        "{text}"
    );
    assert!(
        text.contains("max tau N.m") && text.contains("max kappa"),
        "{text}"
    );
    assert!(text.contains('•'), "{text}");
    // The session log has one line per optimum.
    let lines = snap
        .log_lines
        .iter()
        .filter(|l| l.starts_with("pareto w1"))
        .count();
    assert_eq!(lines, pkmctl::console::PARETO_POINTS);
    for cmd in app.on_key(ch('q'), &snap) {
        handle.send(cmd);
    }
    tokio::time::timeout(Duration::from_secs(10), join)
        .await
        .unwrap()
        .unwrap();
}
