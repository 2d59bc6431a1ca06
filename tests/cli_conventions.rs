//! Command-line conventions (issue 17, point 9): shell completions, one exit code table in the
//! README and `--help` applied by every command, JSON errors with `--json`, `run --json`'s
//! result line, and `pkmctl tui` without a terminal.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn pkmctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn help_and_the_readme_hold_the_one_exit_code_table() {
    let out = pkmctl(&["--help"]);
    assert_eq!(out.status.code(), Some(0));
    let help = text(&out.stdout);
    let at = help.find("Exit codes").expect("--help has the exit codes");
    let table = help[at..].trim_end();
    for code in [
        "0  ok",
        "1  failed",
        "2  bad input or usage",
        "3  refused",
        "4  faulted",
    ] {
        assert!(table.contains(code), "{code}:\n{table}");
    }
    let readme = std::fs::read_to_string("README.md").unwrap();
    assert!(
        readme.contains(table),
        "README.md must hold --help's exit code table:\n{table}"
    );
}

#[test]
fn completions_for_bash_zsh_and_fish_name_the_subcommands() {
    for shell in ["bash", "zsh", "fish"] {
        let out = pkmctl(&["completions", shell]);
        assert_eq!(out.status.code(), Some(0), "{shell}");
        let s = text(&out.stdout);
        for sub in ["evaluate", "plan", "run", "tui", "completions"] {
            assert!(s.contains(sub), "{shell} completions lack {sub}");
        }
    }
    let out = pkmctl(&["completions", "powershell-ish"]);
    assert_eq!(out.status.code(), Some(2));
}

/// (args, what) that are all bad input: exit 2, as text and with --json as one JSON object.
const BAD_INPUT: &[&[&str]] = &[
    &["evaluate", "--samples", "1"],
    &["evaluate", "--unlock", "2,2"],
    &["evaluate", "--scheme", "sideways"],
    &["evaluate", "--no-such-flag"],
    &["evaluate", "--profile", "tests/badinput/profile-nan.toml"],
    &["log", "target/no-such-log.mcap"],
    &["run", "target/no-such-script.pkm"],
    &["run", "tests/badinput/script-unicode-column.pkm"],
    &["run", "--bus", "can0", "profiles/scripts/quickstart.pkm"],
];

#[test]
fn bad_input_is_exit_2_everywhere_and_json_with_json() {
    for args in BAD_INPUT {
        let out = pkmctl(args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("pkmctl") || err.contains("error"),
            "{args:?}: {err}"
        );
        let mut with_json = args.to_vec();
        with_json.push("--json");
        let out = pkmctl(&with_json);
        assert_eq!(out.status.code(), Some(2), "{with_json:?}");
        let stdout = text(&out.stdout);
        let line = stdout.lines().last().unwrap_or_default();
        let v: serde_json::Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("{with_json:?}: not JSON ({e}): {stdout}"));
        let msg = v["error"].as_str().unwrap_or_default();
        assert!(!msg.is_empty(), "{with_json:?}: {v}");
        assert_eq!(v["exit_code"], 2, "{with_json:?}: {v}");
        assert!(!msg.contains("\u{1b}["), "no colour codes in JSON: {msg}");
    }
}

fn run_json(name: &str, script: &str) -> (i32, serde_json::Value, PathBuf) {
    let dir = temp(name);
    let file = dir.join("s.pkm");
    std::fs::write(&file, script).unwrap();
    let logs = dir.join("logs");
    let out = pkmctl(&[
        "run",
        "--json",
        "--log-dir",
        logs.to_str().unwrap(),
        file.to_str().unwrap(),
    ]);
    let stdout = text(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last)
        .unwrap_or_else(|e| panic!("the last line is no JSON ({e}): {stdout}"));
    let n = stdout.lines().filter(|l| l.contains("\"result\"")).count();
    assert_eq!(n, 1, "one result line: {stdout}");
    (out.status.code().unwrap_or(-1), v["result"].clone(), dir)
}

#[test]
fn run_json_ends_with_one_result_line_and_the_exit_code_says_how_it_ended() {
    // Passed: 0.
    let (code, r, dir) = run_json(
        "pass",
        "unlock 1\nexpect state idle\nconnect\nexpect state connected\n",
    );
    assert_eq!(code, 0, "{r}");
    assert_eq!(r["ok"], true);
    assert_eq!(r["state"], "connected");
    assert_eq!(r["lines_passed"], 4);
    assert_eq!(r["lines_failed"], 0);
    assert_eq!(r["exit_code"], 0);
    let log = r["log"].as_str().expect("the log's path");
    assert!(Path::new(log).exists(), "{log}");
    let _ = std::fs::remove_dir_all(dir);
    // A refused command: 3.
    let (code, r, dir) = run_json("refused", "unlock 1\nhome\n");
    assert_eq!(code, 3, "{r}");
    assert_eq!(r["ok"], false);
    assert_eq!(
        (r["lines_passed"].as_u64(), r["lines_failed"].as_u64()),
        (Some(1), Some(1))
    );
    assert!(
        r["error"].as_str().unwrap().contains("not connected"),
        "{r}"
    );
    assert_eq!(r["exit_code"], 3);
    let _ = std::fs::remove_dir_all(dir);
    // An expectation not met: 3.
    let (code, r, dir) = run_json("expect", "expect state planned\n");
    assert_eq!(code, 3, "{r}");
    assert_eq!(r["state"], "idle");
    let _ = std::fs::remove_dir_all(dir);
    // Left e-stopped: 4.
    let (code, r, dir) = run_json("estop", "connect\nestop\nexpect state ready\n");
    assert_eq!(code, 4, "{r}");
    assert_eq!(r["state"], "e-stopped");
    assert_eq!(r["exit_code"], 4);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn tui_without_a_terminal_says_it_needs_one_and_points_to_run() {
    for args in [&["tui"][..], &[][..]] {
        let out = pkmctl(args);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("needs a terminal"), "{err}");
        assert!(err.contains("pkmctl run"), "{err}");
        assert!(!err.contains("os error"), "{err}");
    }
}
