//! The `:` line's own words: `help [CMD]` (the TUI's, not a console command) and Tab
//! completion of command words and their fixed arguments, from the console's usage table.

use crate::console::{COMMAND_USAGE, ParseError, command_words};

/// Other words the console takes for a command (`optimize`, `plan`).
fn canonical(word: &str) -> &str {
    match word {
        "optimize" | "plan" => "optimise",
        w => w,
    }
}

/// `help` or `help CMD`: Some(Ok(topic)) for the help overlay, Some(Err) for a bad one,
/// None when the line is no help request.
pub fn help_request(line: &str) -> Option<Result<Option<String>, ParseError>> {
    let ws = crate::console::command::words(line);
    let (_, head) = ws.first()?;
    if !head.eq_ignore_ascii_case("help") {
        return None;
    }
    Some(match (ws.get(1), ws.get(2)) {
        (None, _) => Ok(None),
        (Some(&(col, w)), None) => {
            let w = w.to_ascii_lowercase();
            let w = canonical(&w);
            if w == "help" || command_words().contains(&w) {
                Ok(Some(w.to_string()))
            } else {
                Err(ParseError {
                    column: col,
                    message: format!(
                        "no command `{w}`; expected one of: {}",
                        command_words().join(" ")
                    ),
                })
            }
        }
        (Some(_), Some(&(col, w))) => Err(ParseError {
            column: col,
            message: format!("unexpected `{w}`: help takes one command word"),
        }),
    })
}

/// The console's error for an unknown command lists every command, which no footer holds:
/// on the `:` line it points to `:help` and Tab instead.
pub fn short_error(mut e: ParseError) -> ParseError {
    if let Some(i) = e.message.find("; expected one of: ") {
        e.message.truncate(i);
        e.message
            .push_str("; :help lists the commands, Tab completes");
    } else if e.message.starts_with("expected a command: ") {
        e.message = "expected a command; :help lists them, Tab completes".into();
    }
    e
}

/// The fixed words that may follow `word` (the lower-case alternatives of its forms: `x`,
/// `y`, `alpha` and `stop` after `jog`), then the tasks after `task`, the commands after
/// `help`.
fn arguments(word: &str, tasks: &[&str]) -> Vec<String> {
    match word {
        "help" => return command_words().iter().map(|w| w.to_string()).collect(),
        "task" => return tasks.iter().map(|t| t.to_string()).collect(),
        "unlock" | "lock" => return vec!["all".into()],
        _ => {}
    }
    let mut out: Vec<String> = Vec::new();
    for (form, _) in COMMAND_USAGE {
        let mut parts = form.split_whitespace();
        if parts.next() != Some(word) {
            continue;
        }
        let Some(arg) = parts.next() else { continue };
        for alt in arg.split('|') {
            // Placeholders are upper case (N[,N], AXIS); `[:K]` is optional text.
            let alt = alt.split('[').next().unwrap_or(alt);
            if !alt.is_empty()
                && alt.chars().all(|c| !c.is_ascii_uppercase())
                && !out.iter().any(|o| o == alt)
            {
                out.push(alt.to_string());
            }
        }
    }
    out
}

/// Complete the word at the end of `buffer`: one candidate is written out (with a space
/// after it), several are completed to what they share, and the hint then lists them.
/// Returns the new buffer and the hint.
pub fn complete(buffer: &str, tasks: &[&str]) -> (String, Option<String>) {
    let words: Vec<&str> = buffer.split_whitespace().collect();
    let fresh = buffer.is_empty() || buffer.ends_with(char::is_whitespace);
    let (before, partial) = match (fresh, words.split_last()) {
        (false, Some((last, rest))) => (rest.to_vec(), *last),
        _ => (words.clone(), ""),
    };
    let candidates: Vec<String> = match before.as_slice() {
        [] => command_words()
            .iter()
            .map(|w| w.to_string())
            .chain(std::iter::once("help".to_string()))
            .collect(),
        [w] => arguments(canonical(&w.to_ascii_lowercase()), tasks),
        _ => Vec::new(),
    };
    let lower = partial.to_ascii_lowercase();
    let matching: Vec<&String> = candidates
        .iter()
        .filter(|c| c.to_ascii_lowercase().starts_with(&lower))
        .collect();
    let stem = &buffer[..buffer.len() - partial.len()];
    match matching.as_slice() {
        [] => (
            buffer.to_string(),
            Some(if candidates.is_empty() {
                "nothing to complete here".to_string()
            } else {
                format!("no match; expected one of: {}", candidates.join(" "))
            }),
        ),
        [one] => (format!("{stem}{one} "), None),
        many => {
            let mut common = many[0].clone();
            for m in &many[1..] {
                let n = common
                    .chars()
                    .zip(m.chars())
                    .take_while(|(a, b)| a == b)
                    .count();
                common = common.chars().take(n).collect();
            }
            let list = many
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(" ");
            if common.chars().count() > partial.chars().count() {
                (format!("{stem}{common}"), Some(list))
            } else {
                (buffer.to_string(), Some(list))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tab_completes_words_and_their_fixed_arguments() {
        assert_eq!(complete("opt", &[]), ("optimise ".into(), None));
        assert_eq!(complete("sch", &[]).0, "scheme ");
        assert_eq!(complete("scheme ongoing-", &[]).0, "scheme ongoing-spline ");
        let (b, hint) = complete("scheme o", &[]);
        assert_eq!(b, "scheme ongoing");
        assert_eq!(hint.as_deref(), Some("ongoing ongoing-spline"));
        let (b, hint) = complete("e", &[]);
        assert_eq!(b, "e");
        assert_eq!(hint.as_deref(), Some("execute estop"));
        assert_eq!(complete("jog s", &[]).0, "jog stop ");
        assert_eq!(
            complete("task pa", &["paper-line", "circle"]).0,
            "task paper-line "
        );
        assert_eq!(complete("help jo", &[]).0, "help jog ");
        assert!(complete("zz", &[]).1.unwrap().starts_with("no match"));
    }

    #[test]
    fn an_unknown_command_points_to_help_on_the_command_line() {
        let e = short_error(crate::console::parse_command("teleport").unwrap_err());
        assert_eq!(e.column, 1);
        assert_eq!(
            e.message,
            "unknown command `teleport`; :help lists the commands, Tab completes"
        );
    }

    #[test]
    fn help_takes_one_command_word() {
        assert_eq!(help_request("optimise"), None);
        assert_eq!(help_request("help"), Some(Ok(None)));
        assert_eq!(help_request("help JOG"), Some(Ok(Some("jog".into()))));
        assert_eq!(help_request("help plan"), Some(Ok(Some("optimise".into()))));
        assert_eq!(help_request("help fly").unwrap().unwrap_err().column, 6);
        assert_eq!(help_request("help jog x").unwrap().unwrap_err().column, 10);
    }
}
