//! One grammar for an unlock set in the three places an operator types one: `--unlock` on the
//! command line, `unlock`/`lock` in a script, and the TUI's `:` line. All go through
//! `UnlockSet::from_str`: `1,3`, `all`, and a repeated axis is an error everywhere.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::console::session::Snapshot;
use pkmctl::console::{Command, Console};
use pkmctl::model::UnlockSet;
use pkmctl::profile::Profile;
use pkmctl::script::{Step, parse_script};
use pkmctl::tui::{App, TaskEntry};
use std::path::Path;
use std::process::Command as Process;

fn pkmctl(args: &[&str]) -> (i32, String, String) {
    let out = Process::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_command_line_takes_all_and_lists_and_refuses_a_repeated_axis() {
    let (code, out, _) = pkmctl(&["evaluate", "--unlock", "all", "--json"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("\"unlock\":[1,2,3]"), "{out}");
    let (code, out, _) = pkmctl(&["evaluate", "--unlock", "3,1", "--json"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("\"unlock\":[1,3]"), "{out}");
    let (code, _, err) = pkmctl(&["evaluate", "--unlock", "2,2"]);
    assert_eq!(code, 2);
    assert_eq!(
        err.trim(),
        "pkmctl: --unlock: unlock set: chain 2 is listed twice"
    );
}

#[test]
fn a_script_takes_all_and_lists_and_refuses_a_repeated_axis() {
    let f = Path::new("u.pkm");
    let lines = parse_script("unlock all\nlock 3,1\n", f).unwrap();
    assert_eq!(
        lines[0].step,
        Step::Commands(vec![Command::Unlock(UnlockSet::ALL)])
    );
    assert_eq!(
        lines[1].step,
        Step::Commands(vec![Command::Lock("1,3".parse().unwrap())])
    );
    let e = parse_script("optimise\nunlock 1,2,1\n", f).unwrap_err();
    assert_eq!(e.to_string(), "u.pkm:2:8: axis 1 is listed twice");
    let e = parse_script("lock none\n", f).unwrap_err();
    assert_eq!((e.line, e.column), (1, 6));
}

#[test]
fn the_tui_command_line_takes_all_and_refuses_a_repeated_axis() {
    let profile = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    let snap = Snapshot {
        console: Console::new(profile),
        version: 0,
        last_refusal: None,
        bus_uri: "sim".into(),
        log_path: None,
        log_status: String::new(),
        log_lines: Vec::new(),
    };
    let mut app = App::new(TaskEntry::list(Path::new("profiles/tasks")), true);
    let mut type_line = |line: &str| {
        let mut cmds = app.on_key(KeyEvent::new(KeyCode::Char(':'), KeyModifiers::NONE), &snap);
        for c in line.chars() {
            cmds.extend(app.on_key(KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE), &snap));
        }
        cmds.extend(app.on_key(KeyEvent::new(KeyCode::Enter, KeyModifiers::NONE), &snap));
        let error = app.command_line.as_ref().and_then(|c| c.error.clone());
        app.command_line = None;
        (cmds, error)
    };
    let (cmds, error) = type_line("unlock all");
    assert_eq!((cmds, error), (vec![Command::Unlock(UnlockSet::ALL)], None));
    let (cmds, error) = type_line("unlock 3,3");
    assert!(cmds.is_empty());
    let e = error.unwrap();
    assert_eq!(
        (e.column, e.message.as_str()),
        (8, "axis 3 is listed twice")
    );
}
