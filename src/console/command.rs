//! Operator commands and their text form, shared by the script mode and the TUI's `:` line.

use crate::model::{UnlockSet, UnlockSetError};
use crate::resolve::{Objective, SchemeKind};

pub use crate::plan::jog::PlatformDof;

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Unlock these prismatic axes (the others stay as they are).
    Unlock(UnlockSet),
    /// Lock these prismatic axes (the others stay as they are).
    Lock(UnlockSet),
    Task(String),
    Scheme(SchemeKind),
    Objective(Objective),
    Weights {
        w_torque: f64,
        w_kappa: f64,
    },
    Seed(u64),
    Optimise,
    /// Optimise the weighted cost for `points` weight pairs from w1 = 0 to w1 = 1 (w2 = 1 - w1):
    /// the Pareto sweep of max torque against max kappa.
    Pareto {
        points: usize,
    },
    /// Make optimum `k` (0-based, in weight order) of the last Pareto sweep the plan.
    Choose(usize),
    Cancel,
    Connect,
    Home,
    /// Axis 0..6 (theta1..3, delta1..3), joint units per second.
    Jog {
        axis: usize,
        velocity: f64,
    },
    /// The platform in x, y (m/s) or alpha (rad/s) through the inverse kinematics.
    JogPlatform {
        dof: PlatformDof,
        velocity: f64,
    },
    JogStop,
    GoToStart,
    Execute,
    Stop,
    EStop,
    Reset,
    Disconnect,
    Quit,
}

impl Command {
    /// The command's word, as refusals name it.
    pub fn name(&self) -> String {
        match self {
            Command::Unlock(_) => "unlock",
            Command::Lock(_) => "lock",
            Command::Task(_) => "task",
            Command::Scheme(_) => "scheme",
            Command::Objective(_) => "objective",
            Command::Weights { .. } => "weights",
            Command::Seed(_) => "seed",
            Command::Optimise => "optimise",
            Command::Pareto { .. } => "pareto",
            Command::Choose(_) => "choose",
            Command::Cancel => "cancel",
            Command::Connect => "connect",
            Command::Home => "home",
            Command::Jog { .. } | Command::JogPlatform { .. } => "jog",
            Command::JogStop => "jog stop",
            Command::GoToStart => "start",
            Command::Execute => "execute",
            Command::Stop => "stop",
            Command::EStop => "estop",
            Command::Reset => "reset",
            Command::Disconnect => "disconnect",
            Command::Quit => "quit",
        }
        .to_string()
    }
}

/// A command line that does not parse: the 1-based column and what was expected there.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("column {column}: {message}")]
pub struct ParseError {
    pub column: usize,
    pub message: String,
}

/// The words of a line with their 1-based columns (counted in characters, as an editor shows).
pub fn words(line: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    // (byte offset, character column) of the word being read
    let mut start: Option<(usize, usize)> = None;
    for (col, (i, c)) in line.char_indices().enumerate() {
        if c.is_whitespace() {
            if let Some((s, sc)) = start.take() {
                out.push((sc + 1, &line[s..i]));
            }
        } else if start.is_none() {
            start = Some((i, col));
        }
    }
    if let Some((s, sc)) = start {
        out.push((sc + 1, &line[s..]));
    }
    out
}

pub const COMMAND_HELP: &str = "unlock N[,N] | lock N[,N] | task NAME | scheme none|prepositioning|ongoing|ongoing-spline[:K] | objective weighted|torque|kappa|energy | weights W1 W2 | seed S | optimise | pareto [N] | choose K | cancel | connect | home | jog AXIS VEL | jog x|y|alpha VEL | jog stop | start | execute | stop | estop | reset | disconnect | quit";

/// Every command's form (as in `COMMAND_HELP`, in its order) and what it does: the TUI's
/// `:help` and `:help CMD` and its Tab completion read it.
pub const COMMAND_USAGE: &[(&str, &str)] = &[
    ("unlock N[,N]", "drive these prismatic axes (1..3, or all)"),
    (
        "lock N[,N]",
        "hold these prismatic axes at their locked delta",
    ),
    (
        "task NAME",
        "the task to plan (a name in profiles/tasks, or a path)",
    ),
    (
        "scheme none|prepositioning|ongoing|ongoing-spline[:K]",
        "how the unlocked deltas move (K via points of the spline)",
    ),
    (
        "objective weighted|torque|kappa|energy",
        "what the optimiser minimises",
    ),
    (
        "weights W1 W2",
        "w1 on tau/tau_max, w2 on kappa/kappa_max (both >= 0)",
    ),
    ("seed S", "the optimiser's random seed"),
    (
        "optimise",
        "optimise the selection into a plan (also: optimize, plan)",
    ),
    (
        "pareto [N]",
        "sweep N weight pairs (default 11): max tau against max kappa",
    ),
    (
        "choose K",
        "make optimum K (1 = w1 0, in weight order) of the last Pareto sweep the plan",
    ),
    ("cancel", "cancel the optimisation or the sweep"),
    (
        "connect",
        "connect to the rig with the selection's lock pattern",
    ),
    ("home", "home every axis"),
    (
        "jog AXIS VEL",
        "jog one axis (1..6 or theta1..delta3) at VEL rad/s or m/s",
    ),
    (
        "jog x|y|alpha VEL",
        "jog the platform in x, y (m/s) or alpha (rad/s)",
    ),
    ("jog stop", "stop the jog"),
    ("start", "move to the plan's start pose"),
    ("execute", "execute the plan"),
    ("stop", "controlled stop of the motion"),
    ("estop", "e-stop: quick stop on every axis"),
    ("reset", "reset after an e-stop or a fault"),
    ("disconnect", "disconnect from the rig"),
    ("quit", "quit (e-stops what moves, closes the log)"),
];

/// The command words, each once, in `COMMAND_USAGE`'s order.
pub fn command_words() -> Vec<&'static str> {
    let mut out: Vec<&str> = Vec::new();
    for (form, _) in COMMAND_USAGE {
        let w = form.split_whitespace().next().unwrap_or(form);
        if !out.contains(&w) {
            out.push(w);
        }
    }
    out
}

/// Weight pairs of a `pareto` without a number (w1 = 0, 0.1, ..., 1).
pub const PARETO_POINTS: usize = 11;
/// How many weight pairs a `pareto` may ask for.
pub const PARETO_RANGE: std::ops::RangeInclusive<usize> = 2..=101;

fn err(column: usize, message: impl Into<String>) -> ParseError {
    ParseError {
        column,
        message: message.into(),
    }
}

fn number(w: Option<&(usize, &str)>, after: usize, what: &str) -> Result<f64, ParseError> {
    let (col, text) = w.ok_or_else(|| err(after, format!("expected {what}")))?;
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| err(*col, format!("expected {what}, got `{text}`")))
}

fn end(ws: &[(usize, &str)], n: usize) -> Result<(), ParseError> {
    match ws.get(n) {
        None => Ok(()),
        Some((c, t)) => Err(err(
            *c,
            format!("unexpected `{t}` at the end of the command"),
        )),
    }
}

/// The axes of `unlock` and `lock`: an unlock set as everywhere (`UnlockSet::from_str`: `1,3`,
/// `all`), naming at least one axis.
fn parse_unlock_set(column: usize, text: &str) -> Result<UnlockSet, ParseError> {
    match text.parse::<UnlockSet>() {
        Ok(set) if set.is_empty() => Err(err(
            column,
            format!(
                "`{text}` names no axis; expected prismatic axis numbers such as `1,3`, or `all`"
            ),
        )),
        Ok(set) => Ok(set),
        Err(UnlockSetError::NotAChain(p)) => Err(err(
            column,
            format!("expected prismatic axis numbers 1, 2 or 3, got `{p}`"),
        )),
        Err(UnlockSetError::Repeated(c)) => Err(err(column, format!("axis {c} is listed twice"))),
    }
}

/// Parse one command line (a `Vec`: a face may send several commands for one line).
pub fn parse_command(line: &str) -> Result<Vec<Command>, ParseError> {
    // "expected X" after the last word points just past the end of the line, not beyond it.
    let last = line.chars().count() + 1;
    parse_words(line).map_err(|mut e| {
        e.column = e.column.min(last);
        e
    })
}

fn parse_words(line: &str) -> Result<Vec<Command>, ParseError> {
    let ws = words(line);
    let Some(&(c0, head)) = ws.first() else {
        return Err(err(1, format!("expected a command: {COMMAND_HELP}")));
    };
    let after = c0 + head.chars().count() + 1;
    let arg = ws.get(1);
    let one = |c: Command, n: usize| -> Result<Vec<Command>, ParseError> {
        end(&ws, n)?;
        Ok(vec![c])
    };
    match head.to_ascii_lowercase().as_str() {
        "unlock" | "lock" => {
            let (col, list) =
                arg.ok_or_else(|| err(after, "expected prismatic axis numbers such as `1,3`"))?;
            end(&ws, 2)?;
            let set = parse_unlock_set(*col, list)?;
            Ok(vec![if head.eq_ignore_ascii_case("unlock") {
                Command::Unlock(set)
            } else {
                Command::Lock(set)
            }])
        }
        "task" => {
            let (_, t) = arg.ok_or_else(|| err(after, "expected a task name or path"))?;
            one(Command::Task(t.to_string()), 2)
        }
        "scheme" => {
            let (col, t) = arg.ok_or_else(|| err(after, "expected a scheme"))?;
            let k = t
                .parse::<SchemeKind>()
                .map_err(|e| err(*col, e.to_string()))?;
            one(Command::Scheme(k), 2)
        }
        "objective" => {
            let (col, t) = arg.ok_or_else(|| err(after, "expected an objective"))?;
            let o = t
                .parse::<Objective>()
                .map_err(|e| err(*col, e.to_string()))?;
            one(Command::Objective(o), 2)
        }
        "weights" => {
            let w1 = number(ws.get(1), after, "the torque weight w1")?;
            let w2 = number(ws.get(2), after, "the kappa weight w2")?;
            if w1 < 0.0 || w2 < 0.0 {
                return Err(err(ws[1].0, "expected non-negative weights"));
            }
            one(
                Command::Weights {
                    w_torque: w1,
                    w_kappa: w2,
                },
                3,
            )
        }
        "seed" => {
            let (col, t) = arg.ok_or_else(|| err(after, "expected a seed (an integer)"))?;
            let s = t
                .parse()
                .map_err(|_| err(*col, format!("expected a seed (an integer), got `{t}`")))?;
            one(Command::Seed(s), 2)
        }
        "optimise" | "optimize" | "plan" => one(Command::Optimise, 1),
        "pareto" => {
            let points = match arg {
                None => PARETO_POINTS,
                Some((col, t)) => t
                    .parse::<usize>()
                    .ok()
                    .filter(|n| PARETO_RANGE.contains(n))
                    .ok_or_else(|| {
                        err(
                            *col,
                            format!(
                                "expected a number of weight pairs {}..={}, got `{t}`",
                                PARETO_RANGE.start(),
                                PARETO_RANGE.end()
                            ),
                        )
                    })?,
            };
            one(Command::Pareto { points }, 2)
        }
        "choose" => {
            let (col, t) = arg.ok_or_else(|| {
                err(
                    after,
                    "expected the optimum's number K (1 = w1 0) of the Pareto sweep",
                )
            })?;
            let k = t.parse::<usize>().ok().filter(|k| *k >= 1).ok_or_else(|| {
                err(
                    *col,
                    format!("expected an optimum number 1, 2, ..., got `{t}`"),
                )
            })?;
            one(Command::Choose(k - 1), 2)
        }
        "cancel" => one(Command::Cancel, 1),
        "connect" => one(Command::Connect, 1),
        "home" => one(Command::Home, 1),
        "jog" => {
            let (col, a) = arg.ok_or_else(|| {
                err(
                    after,
                    "expected an axis (1..6, theta1..delta3) or x, y, alpha, or `stop`",
                )
            })?;
            let lower = a.to_ascii_lowercase();
            if lower == "stop" {
                return one(Command::JogStop, 2);
            }
            let dof = match lower.as_str() {
                "x" => Some(PlatformDof::X),
                "y" => Some(PlatformDof::Y),
                "alpha" => Some(PlatformDof::Alpha),
                _ => None,
            };
            let v = number(
                ws.get(2),
                col + a.chars().count() + 1,
                "a velocity (rad/s or m/s)",
            )?;
            if let Some(dof) = dof {
                return one(Command::JogPlatform { dof, velocity: v }, 3);
            }
            let axis = match lower.as_str() {
                "theta1" => Some(0),
                "theta2" => Some(1),
                "theta3" => Some(2),
                "delta1" => Some(3),
                "delta2" => Some(4),
                "delta3" => Some(5),
                n => n
                    .parse::<usize>()
                    .ok()
                    .filter(|n| (1..=6).contains(n))
                    .map(|n| n - 1),
            }
            .ok_or_else(|| {
                err(
                    *col,
                    format!("expected an axis 1..6, theta1..delta3, x, y or alpha, got `{a}`"),
                )
            })?;
            one(Command::Jog { axis, velocity: v }, 3)
        }
        "start" | "goto-start" => one(Command::GoToStart, 1),
        "execute" | "run" => one(Command::Execute, 1),
        "stop" => one(Command::Stop, 1),
        "estop" | "e-stop" => one(Command::EStop, 1),
        "reset" => one(Command::Reset, 1),
        "disconnect" => one(Command::Disconnect, 1),
        "quit" | "exit" => one(Command::Quit, 1),
        other => Err(err(
            c0,
            format!("unknown command `{other}`; expected one of: {COMMAND_HELP}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_usage_table_is_the_help_line() {
        let forms: Vec<&str> = COMMAND_USAGE.iter().map(|u| u.0).collect();
        assert_eq!(forms.join(" | "), COMMAND_HELP);
        assert_eq!(parse_command("choose 3").unwrap(), vec![Command::Choose(2)]);
        assert_eq!(parse_command("choose 0").unwrap_err().column, 8);
        for w in command_words() {
            assert!(
                !matches!(parse_command(w), Err(e) if e.message.starts_with("unknown command")),
                "`{w}` is no command"
            );
        }
    }

    #[test]
    fn parses_commands_and_names_the_bad_column() {
        let set = |s: &str| s.parse::<UnlockSet>().unwrap();
        assert_eq!(
            parse_command("unlock 1,3").unwrap(),
            vec![Command::Unlock(set("1,3"))]
        );
        assert_eq!(
            parse_command("lock all").unwrap(),
            vec![Command::Lock(UnlockSet::ALL)]
        );
        let e = parse_command("unlock 2,2").unwrap_err();
        assert_eq!(
            (e.column, e.message.as_str()),
            (8, "axis 2 is listed twice")
        );
        let e = parse_command("lock none").unwrap_err();
        assert_eq!(e.column, 6);
        assert!(e.message.contains("names no axis"), "{}", e.message);
        assert_eq!(
            parse_command("jog delta2 -0.01").unwrap(),
            vec![Command::Jog {
                axis: 4,
                velocity: -0.01
            }]
        );
        assert_eq!(
            parse_command("jog alpha 0.1").unwrap(),
            vec![Command::JogPlatform {
                dof: PlatformDof::Alpha,
                velocity: 0.1
            }]
        );
        assert_eq!(
            parse_command("scheme ongoing-spline:3").unwrap(),
            vec![Command::Scheme(SchemeKind::OngoingSpline { via: 3 })]
        );
        assert_eq!(
            parse_command("pareto").unwrap(),
            vec![Command::Pareto {
                points: PARETO_POINTS
            }]
        );
        assert_eq!(
            parse_command("pareto 5").unwrap(),
            vec![Command::Pareto { points: 5 }]
        );
        assert_eq!(parse_command("pareto 1").unwrap_err().column, 8);
        let e = parse_command("unlock 4").unwrap_err();
        assert_eq!(e.column, 8);
        let e = parse_command("jog 2 fast").unwrap_err();
        assert_eq!(e.column, 7);
        assert!(e.message.contains("velocity"));
        let e = parse_command("  fly away").unwrap_err();
        assert_eq!(e.column, 3);
        let e = parse_command("home now").unwrap_err();
        assert_eq!(e.column, 6);
    }
}
