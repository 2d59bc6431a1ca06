//! Bad input to the script parser and the command line: random lines built from the command
//! vocabulary plus garbage. A script parses or fails with an error on one of its lines, at a
//! column within that line's length + 1 (columns count characters, from 1).

use pkmctl::console::parse_command;
use pkmctl::script::parse_script;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use std::path::Path;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0x5C41_7E57),
        ..Config::default()
    }
}

const VOCABULARY: &[&str] = &[
    "unlock",
    "lock",
    "task",
    "scheme",
    "objective",
    "weights",
    "seed",
    "optimise",
    "optimize",
    "plan",
    "cancel",
    "connect",
    "home",
    "jog",
    "stop",
    "start",
    "goto-start",
    "execute",
    "run",
    "estop",
    "e-stop",
    "reset",
    "disconnect",
    "quit",
    "exit",
    "expect",
    "wait",
    "report",
    "state",
    "refused",
    "timeout",
    "for",
    "cost",
    "max_torque_nm",
    "max_kappa",
    "measured_torque_nm",
    "torque_ratio",
    "evaluations",
    "energy_j",
    "faults",
    "idle",
    "planned",
    "ready",
    "executing",
    "e-stopped",
    "prepositioning",
    "ongoing",
    "ongoing-spline:3",
    "ongoing-spline:",
    "none",
    "weighted",
    "torque",
    "kappa",
    "energy",
    "theta1",
    "delta3",
    "x",
    "y",
    "alpha",
    "1,3",
    "1,,2",
    "4",
    "<",
    "<=",
    ">",
    ">=",
    "==",
    "<>",
    "0.5s",
    "200ms",
    "-0s",
    "-1s",
    "3600s",
    "1e9ms",
    "nan",
    "inf",
    "-0.01",
    "1e308",
    "18446744073709551616",
    "paper-line",
    "#",
    "# comment",
];

/// One word: from the vocabulary, a number, or garbage (including non-ASCII).
fn word() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => proptest::sample::select(VOCABULARY).prop_map(str::to_string),
        1 => any::<f64>().prop_map(|v| v.to_string()),
        1 => any::<i64>().prop_map(|v| v.to_string()),
        1 => "[a-z0-9_.:,<>=#-]{1,8}",
        1 => "[^\\s]{1,4}",
        1 => proptest::sample::select(&["é", "θ₁", "日本", "🦀", "\u{a0}", "\u{2003}"][..]).prop_map(str::to_string),
    ]
}

/// Separators: spaces, tabs, and the Unicode spaces `words` also splits on.
fn sep() -> impl Strategy<Value = &'static str> {
    proptest::sample::select(&[" ", " ", " ", "  ", "\t", " \t ", "\u{2003}"][..])
}

fn line() -> impl Strategy<Value = String> {
    (
        sep(),
        proptest::collection::vec((word(), sep()), 0..7),
        any::<bool>(),
    )
        .prop_map(|(lead, ws, lead_on)| {
            let mut s = if lead_on {
                lead.to_string()
            } else {
                String::new()
            };
            for (w, sp) in ws {
                s += &w;
                s += sp;
            }
            s
        })
}

fn script() -> impl Strategy<Value = String> {
    (
        proptest::collection::vec(line(), 0..12),
        proptest::sample::select(&["\n", "\r\n"][..]),
    )
        .prop_map(|(ls, nl)| ls.join(nl))
}

fn chars(s: &str) -> usize {
    s.chars().count()
}

proptest! {
    #![proptest_config(config(2048))]

    #[test]
    fn scripts_parse_or_fail_on_one_of_their_lines_at_a_real_column(src in script()) {
        let file = Path::new("random.pkm");
        match parse_script(&src, file) {
            Ok(lines) => {
                let all: Vec<&str> = src.lines().collect();
                for l in &lines {
                    prop_assert!(l.line >= 1 && l.line <= all.len());
                }
            }
            Err(e) => {
                let all: Vec<&str> = src.lines().collect();
                prop_assert!(e.line >= 1 && e.line <= all.len(), "line {} of {}: {e}", e.line, all.len());
                let text = all[e.line - 1];
                prop_assert!(
                    !text.split('#').next().unwrap_or("").trim().is_empty(),
                    "error on a blank or comment line {}: {e}", e.line
                );
                prop_assert!(
                    e.column >= 1 && e.column <= chars(text) + 1,
                    "column {} outside 1..={} of {:?}: {e}", e.column, chars(text) + 1, text
                );
                let prefix = format!("random.pkm:{}:{}: ", e.line, e.column);
                prop_assert!(e.to_string().starts_with(&prefix), "{e}");
                prop_assert!(!e.message.is_empty());
            }
        }
    }

    #[test]
    fn command_lines_parse_or_fail_at_a_real_column(l in line()) {
        if let Err(e) = parse_command(&l) {
            prop_assert!(
                e.column >= 1 && e.column <= chars(&l) + 1,
                "column {} outside 1..={} of {:?}: {e}", e.column, chars(&l) + 1, l
            );
        }
    }

    #[test]
    fn arbitrary_text_as_a_script_never_panics(src in any::<String>()) {
        let _ = parse_script(&src, Path::new("any.pkm"));
        let _ = parse_command(&src);
    }
}
