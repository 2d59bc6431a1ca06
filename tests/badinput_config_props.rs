//! Bad input to the profile and task loaders: mutations of the real files and random text.
//! Whatever the text, loading returns `Ok` or a `ConfigError` located inside the text — never
//! a panic, never a line or column that is not there.

use pkmctl::model::Task;
use pkmctl::profile::{ConfigError, Profile, TaskFile};
use proptest::prelude::*;
use proptest::test_runner::Config;
use std::path::Path;

const PROFILE: &str = include_str!("../profiles/usp-3prrr.toml");
const TASKS: [&str; 3] = [
    include_str!("../profiles/tasks/paper-line.toml"),
    include_str!("../profiles/tasks/arc-demo.toml"),
    include_str!("../profiles/tasks/square-waypoints.toml"),
];

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x0BAD_1A7A),
        ..Config::default()
    }
}

/// The error points at a line of `src` (or 1:1 for an empty text) and a column within that
/// line's length + 1, and its Display starts with `file:line:col:`.
fn assert_located(src: &str, file: &Path, e: &ConfigError) -> Result<(), TestCaseError> {
    prop_assert_eq!(&e.file, file);
    let lines: Vec<&str> = src.split('\n').collect();
    prop_assert!(
        e.line >= 1 && e.line <= lines.len(),
        "line {} outside 1..={} for {e}",
        e.line,
        lines.len()
    );
    let len = lines[e.line - 1].trim_end_matches('\r').chars().count();
    prop_assert!(
        e.column >= 1 && e.column <= len + 1,
        "column {} outside 1..={} of line {}: {e}",
        e.column,
        len + 1,
        e.line
    );
    let shown = e.to_string();
    let prefix = format!("{}:{}:{}: ", file.display(), e.line, e.column);
    prop_assert!(shown.starts_with(&prefix), "{shown}");
    prop_assert!(!e.message.is_empty());
    Ok(())
}

/// Replacement texts for a number: not numbers, NaN, infinities, huge, negative, empty.
fn bad_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("+inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("1e999".to_string()),
        Just("-1".to_string()),
        Just("-0.0".to_string()),
        Just("0".to_string()),
        Just("18446744073709551616".to_string()),
        Just("\"0.1\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just(String::new()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        any::<i64>().prop_map(|v| v.to_string()),
        "[a-zA-Z0-9_.+\\-\"\\[\\]{}=, ]{0,12}",
    ]
}

/// Edits of a TOML text, applied by line.
#[derive(Debug, Clone)]
enum Edit {
    DeleteLine(usize),
    DuplicateLine(usize),
    /// Replace the n-th number-looking token.
    ReplaceNumber(usize, String),
    InsertKey(usize, String, String),
    InsertText(usize, String),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        any::<usize>().prop_map(Edit::DeleteLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (any::<usize>(), bad_number()).prop_map(|(n, s)| Edit::ReplaceNumber(n, s)),
        (any::<usize>(), "[a-z_][a-z0-9_]{0,12}", bad_number())
            .prop_map(|(n, k, v)| Edit::InsertKey(n, k, v)),
        (any::<usize>(), any::<String>()).prop_map(|(n, s)| Edit::InsertText(n, s)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn is_number_char(c: char) -> bool {
    c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E')
}

/// Byte ranges of number-looking tokens (a digit run with sign, point and exponent).
fn number_spans(src: &str) -> Vec<(usize, usize)> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i] as char;
        let prev_ident = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if (c.is_ascii_digit() || c == '-') && !prev_ident {
            let start = i;
            while i < b.len() && is_number_char(b[i] as char) {
                i += 1;
            }
            if src[start..i].bytes().any(|c| c.is_ascii_digit()) {
                out.push((start, i));
            }
        } else {
            i += 1;
        }
    }
    out
}

fn apply(src: &str, e: &Edit) -> String {
    let mut lines: Vec<String> = src.lines().map(str::to_string).collect();
    let n = lines.len();
    match e {
        Edit::DeleteLine(_) | Edit::DuplicateLine(_) if n == 0 => {}
        Edit::DeleteLine(k) => {
            lines.remove(k % n);
        }
        Edit::DuplicateLine(k) => {
            let l = lines[k % n].clone();
            lines.insert(k % n, l);
        }
        Edit::ReplaceNumber(k, s) => {
            let spans = number_spans(src);
            if spans.is_empty() {
                return src.to_string();
            }
            let (a, b) = spans[k % spans.len()];
            return format!("{}{}{}", &src[..a], s, &src[b..]);
        }
        Edit::InsertKey(k, key, v) => lines.insert(k % (n + 1), format!("{key} = {v}")),
        Edit::InsertText(k, s) => lines.insert(k % (n + 1), s.clone()),
        Edit::Truncate(k) => {
            let mut at = k % (src.len() + 1);
            while !src.is_char_boundary(at) {
                at -= 1;
            }
            return src[..at].to_string();
        }
    }
    lines.join("\n") + "\n"
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    proptest::collection::vec(edit(), 1..4)
}

fn check_profile(src: &str) -> Result<(), TestCaseError> {
    let file = Path::new("mutated.toml");
    match Profile::parse(src, file) {
        Ok(p) => {
            // What loads must be usable: the model built from it must not panic either.
            let _ = pkmctl::model::Manipulator::new(&p, pkmctl::model::UnlockSet::ALL);
        }
        Err(e) => assert_located(src, file, &e)?,
    }
    Ok(())
}

fn check_task(src: &str) -> Result<(), TestCaseError> {
    let file = Path::new("mutated-task.toml");
    match TaskFile::parse(src, file) {
        Ok(t) => {
            let task = Task::from_file(&t);
            for k in 0..=4 {
                let _ = task.at(t.duration_s * f64::from(k) / 4.0);
            }
        }
        Err(e) => assert_located(src, file, &e)?,
    }
    Ok(())
}

#[test]
fn the_real_profile_and_tasks_load() {
    Profile::parse(PROFILE, Path::new("usp-3prrr.toml")).unwrap();
    for t in TASKS {
        TaskFile::parse(t, Path::new("task.toml")).unwrap();
    }
}

proptest! {
    #![proptest_config(config(1024))]

    #[test]
    fn mutated_profiles_load_or_fail_located(es in edits()) {
        let mut src = PROFILE.to_string();
        for e in &es {
            src = apply(&src, e);
        }
        check_profile(&src)?;
    }

    #[test]
    fn every_number_of_the_profile_replaced_fails_located_or_loads(
        k in 0usize..1000, v in bad_number()
    ) {
        let src = apply(PROFILE, &Edit::ReplaceNumber(k, v));
        check_profile(&src)?;
    }

    #[test]
    fn random_text_as_a_profile_fails_located(s in any::<String>()) {
        check_profile(&s)?;
    }

    #[test]
    fn random_bytes_as_a_profile_fail_located(b in proptest::collection::vec(any::<u8>(), 0..256)) {
        check_profile(&String::from_utf8_lossy(&b))?;
    }

    #[test]
    fn mutated_tasks_load_or_fail_located(which in 0usize..3, es in edits()) {
        let mut src = TASKS[which].to_string();
        for e in &es {
            src = apply(&src, e);
        }
        check_task(&src)?;
    }

    #[test]
    fn random_text_as_a_task_fails_located(s in any::<String>()) {
        check_task(&s)?;
    }

    #[test]
    fn random_valid_shaped_tasks_load_or_fail_located(
        kind in 0usize..3,
        law in prop_oneof![Just("quintic"), Just("cubic"), Just("trapezoidal"), Just("linear")],
        accel in proptest::option::of(num()),
        duration in num(),
        a in proptest::collection::vec(num(), 8),
        poses in proptest::collection::vec((num(), num(), num()), 0..5),
    ) {
        let mut src = format!("name = \"random\"\nduration_s = {duration}\ntime_law = \"{law}\"\n");
        if let Some(f) = accel {
            src += &format!("accel_fraction = {f}\n");
        }
        src += "[path]\n";
        src += &match kind {
            0 => format!(
                "kind = \"line\"\nfrom = [{}, {}]\nto = [{}, {}]\nalpha_rad = [{}, {}]\n",
                a[0], a[1], a[2], a[3], a[4], a[5]
            ),
            1 => format!(
                "kind = \"arc\"\ncentre = [{}, {}]\nradius_m = {}\nstart_rad = {}\nsweep_rad = {}\nalpha_rad = {}\n",
                a[0], a[1], a[2], a[3], a[4], a[5]
            ),
            _ => format!(
                "kind = \"waypoints\"\nposes = [{}]\nrest_s = {}\n",
                poses
                    .iter()
                    .map(|(x, y, z)| format!("[{x}, {y}, {z}]"))
                    .collect::<Vec<_>>()
                    .join(", "),
                a[6]
            ),
        };
        check_task(&src)?;
    }
}

/// TOML numbers: ordinary, tiny, huge, signed, and the special values.
fn num() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (-1.0f64..1.0).prop_map(|v| format!("{v:?}")),
        1 => any::<f64>().prop_map(|v| if v.is_nan() {
            "nan".to_string()
        } else if v.is_infinite() {
            if v > 0.0 { "inf".to_string() } else { "-inf".to_string() }
        } else {
            format!("{v:?}")
        }),
        1 => prop_oneof![
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-inf".to_string()),
            Just("0.0".to_string()),
            Just("-0.0".to_string()),
            Just("1e300".to_string()),
            Just("5e-324".to_string()),
        ],
    ]
}
