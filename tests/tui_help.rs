//! Help that fits (issue 17, point 4): the help overlay wraps to the screen and scrolls at
//! 80x24 and 40x12; `:help` and `:help CMD`; the `:` line completes with Tab and keeps a
//! history (Up/Down).

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use pkmctl::bench::tui as bench;
use pkmctl::console::session::Snapshot;
use pkmctl::console::{COMMAND_USAGE, Command};
use pkmctl::profile::Profile;
use pkmctl::tui::keymap::{KEYMAP, keys_label};
use pkmctl::tui::{App, TaskEntry, capture};
use std::path::Path;

fn planned() -> Snapshot {
    let p = Profile::load(Path::new("profiles/usp-3prrr.toml")).unwrap();
    bench::demo_snapshot(&p, Path::new("profiles/tasks")).unwrap()
}

fn app() -> App {
    App::new(TaskEntry::list(Path::new("profiles/tasks")), true)
}

fn key(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

fn ch(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
}

fn press(app: &mut App, snap: &Snapshot, keys: &[KeyEvent]) -> Vec<Command> {
    keys.iter().flat_map(|k| app.on_key(*k, snap)).collect()
}

fn typed(line: &str) -> Vec<KeyEvent> {
    std::iter::once(ch(':'))
        .chain(line.chars().map(ch))
        .chain(std::iter::once(key(KeyCode::Enter)))
        .collect()
}

/// The rows inside the help overlay (which spans the screen but for a column each side and
/// its border).
fn inner(screen: &str, w: u16) -> Vec<String> {
    let lines: Vec<&str> = screen.lines().collect();
    let n = lines.len();
    lines
        .iter()
        .take(n.saturating_sub(1))
        .skip(1)
        .map(|l| {
            let cs: Vec<char> = l.chars().collect();
            let end = cs.len().min(w as usize - 2);
            cs[2.min(end)..end].iter().collect()
        })
        .collect()
}

/// Rows joined into one line of words: wrapped text reads as one.
fn words(rows: &[String]) -> String {
    rows.join(" ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// The whole help from the top: the first screen, then the row each Down brings in, until
/// it stops. Returns (screens, rows).
fn scroll_through(app: &mut App, snap: &Snapshot, w: u16, h: u16) -> (Vec<String>, Vec<String>) {
    let first = capture(app, snap, w, h);
    let mut rows = inner(&first, w);
    let mut screens = vec![first];
    for _ in 0..500 {
        press(app, snap, &[key(KeyCode::Down)]);
        let s = capture(app, snap, w, h);
        if Some(&s) == screens.last() {
            return (screens, rows);
        }
        rows.push(inner(&s, w).last().cloned().unwrap_or_default());
        screens.push(s);
    }
    panic!("the help does not stop scrolling at {w}x{h}");
}

#[test]
fn the_help_wraps_and_scrolls_through_every_key_and_command_at_80x24_and_40x12() {
    let snap = planned();
    for (w, h) in [(80, 24), (40, 12)] {
        let mut app = app();
        press(&mut app, &snap, &[ch('?')]);
        assert!(app.help);
        let (pages, rows) = scroll_through(&mut app, &snap, w, h);
        assert!(pages.len() > 1, "the help scrolls at {w}x{h}");
        // No line runs past the screen: every row fits the width (capture pads to it).
        for p in &pages {
            assert!(p.lines().all(|l| l.chars().count() <= w as usize), "{p}");
        }
        let all = words(&rows);
        for b in KEYMAP {
            assert!(
                all.contains(&keys_label(b)),
                "{w}x{h}: no `{}`",
                keys_label(b)
            );
            // The help text wraps: its words all show, in order.
            let text = b.help.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(all.contains(&text), "{w}x{h}: help misses `{text}`:\n{all}");
        }
        for (form, does) in COMMAND_USAGE {
            // A long form breaks after a `|`.
            let squeezed = all.replace(' ', "");
            assert!(
                squeezed.contains(&format!(":{}", form.replace(' ', ""))),
                "{form}"
            );
            let does = does.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(all.contains(&does), "{w}x{h}: misses `{does}`");
        }
        // The last page says where it is; PgUp, Up and Home go back; Esc closes.
        let last = pages.last().unwrap();
        assert!(last.contains(&format!(" of {} ", rows.len())), "{last}");
        press(&mut app, &snap, &[key(KeyCode::PageUp)]);
        let up = capture(&app, &snap, w, h);
        assert!(
            up.contains(&format!("{}-", rows.len() - 2 * (h as usize - 2) + 2)),
            "{up}"
        );
        press(&mut app, &snap, &[key(KeyCode::Up)]);
        assert_ne!(capture(&app, &snap, w, h), up, "Up scrolls back");
        press(&mut app, &snap, &[key(KeyCode::Home)]);
        assert_eq!(capture(&app, &snap, w, h), pages[0]);
        press(&mut app, &snap, &[key(KeyCode::Esc)]);
        assert!(!app.help);
    }
}

#[test]
fn help_keys_only_scroll_the_help_but_space_still_e_stops() {
    let snap = planned();
    let mut app = app();
    press(&mut app, &snap, &[ch('?')]);
    // `e` (execute) and Down do nothing to the rig while the help is open.
    assert!(press(&mut app, &snap, &[ch('e'), key(KeyCode::Down), ch('p')]).is_empty());
    assert!(app.help && app.confirm.is_none());
    assert_eq!(press(&mut app, &snap, &[ch(' ')]), vec![Command::EStop]);
}

#[test]
fn colon_help_opens_the_help_and_colon_help_cmd_shows_that_command() {
    let snap = planned();
    let mut app = app();
    assert!(press(&mut app, &snap, &typed("help")).is_empty());
    assert!(app.help && app.help_topic.is_none() && app.command_line.is_none());
    press(&mut app, &snap, &[key(KeyCode::Esc)]);

    assert!(press(&mut app, &snap, &typed("help jog")).is_empty());
    assert_eq!(app.help_topic.as_deref(), Some("jog"));
    let s = words(&inner(&capture(&app, &snap, 40, 12), 40));
    for form in [":jog AXIS VEL", ":jog x|y|alpha VEL", ":jog stop"] {
        assert!(s.contains(form), "{form}: {s}");
    }
    assert!(s.contains("jog one axis"), "{s}");
    assert!(!s.contains(":execute"), "only jog: {s}");
    press(&mut app, &snap, &[key(KeyCode::Esc)]);

    // An unknown command is the line's error at its column, the overlay stays shut.
    assert!(press(&mut app, &snap, &typed("help fly")).is_empty());
    assert!(!app.help);
    let e = app.command_line.as_ref().unwrap().error.clone().unwrap();
    assert_eq!(e.column, 6);
    assert!(e.message.contains("no command `fly`"), "{}", e.message);
}

#[test]
fn tab_completes_the_command_line_and_lists_the_choices() {
    let snap = planned();
    let mut app = app();
    press(
        &mut app,
        &snap,
        &[ch(':'), ch('o'), ch('p'), key(KeyCode::Tab)],
    );
    assert_eq!(app.command_line.as_ref().unwrap().buffer, "optimise ");
    press(&mut app, &snap, &[key(KeyCode::Esc), ch(':')]);
    press(
        &mut app,
        &snap,
        &"scheme o".chars().map(ch).collect::<Vec<_>>(),
    );
    press(&mut app, &snap, &[key(KeyCode::Tab)]);
    let cl = app.command_line.as_ref().unwrap();
    assert_eq!(cl.buffer, "scheme ongoing");
    assert_eq!(cl.hint.as_deref(), Some("ongoing ongoing-spline"));
    let s = capture(&app, &snap, 80, 24);
    assert!(
        s.contains(":scheme ongoing  Tab: ongoing ongoing-spline"),
        "{s}"
    );
    // The task names complete too, and a completed line runs.
    press(&mut app, &snap, &[key(KeyCode::Esc), ch(':')]);
    press(
        &mut app,
        &snap,
        &"task paper-l".chars().map(ch).collect::<Vec<_>>(),
    );
    let cmds = press(&mut app, &snap, &[key(KeyCode::Tab), key(KeyCode::Enter)]);
    assert_eq!(cmds, vec![Command::Task("paper-line".into())]);
}

#[test]
fn the_command_line_keeps_a_history_up_and_down() {
    let snap = planned();
    let mut app = app();
    press(&mut app, &snap, &typed("seed 7"));
    press(&mut app, &snap, &typed("help"));
    press(&mut app, &snap, &[key(KeyCode::Esc)]);
    press(&mut app, &snap, &typed("objective kappa"));
    assert_eq!(app.command_history, ["seed 7", "help", "objective kappa"]);
    press(&mut app, &snap, &[ch(':')]);
    let buf = |app: &App| app.command_line.as_ref().unwrap().buffer.clone();
    press(&mut app, &snap, &[key(KeyCode::Up)]);
    assert_eq!(buf(&app), "objective kappa");
    press(&mut app, &snap, &[key(KeyCode::Up), key(KeyCode::Up)]);
    assert_eq!(buf(&app), "seed 7");
    // Up at the oldest stays there; Down walks forward and past the newest to an empty line.
    press(&mut app, &snap, &[key(KeyCode::Up)]);
    assert_eq!(buf(&app), "seed 7");
    press(&mut app, &snap, &[key(KeyCode::Down)]);
    assert_eq!(buf(&app), "help");
    press(&mut app, &snap, &[key(KeyCode::Down), key(KeyCode::Down)]);
    assert_eq!(buf(&app), "");
    let cmds = press(&mut app, &snap, &[key(KeyCode::Up), key(KeyCode::Enter)]);
    assert_eq!(cmds, vec![Command::Objective("kappa".parse().unwrap())]);
}
