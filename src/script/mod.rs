//! The headless mode: a line-oriented script of the console's commands, plus `expect`
//! assertions, `wait`, and `report`. Errors name file:line:column and what was expected.

use crate::console::session::{SessionHandle, Snapshot, state_names};
use crate::console::{Command, State, command::words, parse_command};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A script error, located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScriptError {
    pub file: PathBuf,
    pub line: usize,
    pub column: usize,
    pub message: String,
}

impl fmt::Display for ScriptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.file.display(),
            self.line,
            self.column,
            self.message
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cmp {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
}

impl Cmp {
    fn holds(self, a: f64, b: f64) -> bool {
        match self {
            Cmp::Lt => a < b,
            Cmp::Le => a <= b,
            Cmp::Gt => a > b,
            Cmp::Ge => a >= b,
            Cmp::Eq => (a - b).abs() <= 1e-12 * b.abs().max(1.0),
        }
    }
    fn symbol(self) -> &'static str {
        match self {
            Cmp::Lt => "<",
            Cmp::Le => "<=",
            Cmp::Gt => ">",
            Cmp::Ge => ">=",
            Cmp::Eq => "==",
        }
    }
}

/// Quantities an `expect` may test.
pub const QUANTITIES: &str = "cost, max_torque_nm, max_kappa, measured_torque_nm, torque_ratio, evaluations, energy_j, faults";

#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Commands(Vec<Command>),
    /// Jog for a duration, repeating the command (the dead-man), then `jog stop`.
    JogFor(Command, Duration),
    ExpectState(State),
    Expect {
        quantity: String,
        cmp: Cmp,
        value: f64,
    },
    /// The last command was refused with a reason containing this text.
    ExpectRefused(String),
    WaitState(State, Duration),
    Wait(Duration),
    /// Print the plan's predicted and the last execution's measured peak torques.
    Report(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct ScriptLine {
    pub line: usize,
    pub text: String,
    pub step: Step,
}

fn duration(text: &str) -> Option<Duration> {
    let (num, scale) = if let Some(n) = text.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = text.strip_suffix('s') {
        (n, 1.0)
    } else {
        (text, 1.0)
    };
    let v: f64 = num.parse().ok()?;
    (0.0..3600.0)
        .contains(&v)
        .then(|| Duration::from_secs_f64(v * scale))
}

/// Parse a script.
pub fn parse_script(src: &str, file: &Path) -> Result<Vec<ScriptLine>, ScriptError> {
    let mut out = Vec::new();
    for (i, raw) in src.lines().enumerate() {
        let line_no = i + 1;
        let text = raw.split('#').next().unwrap_or("");
        if text.trim().is_empty() {
            continue;
        }
        // A column past the end of the line (after its last word) is clamped to just past it.
        let last = raw.chars().count() + 1;
        let err = |column: usize, message: String| ScriptError {
            file: file.to_path_buf(),
            line: line_no,
            column: column.min(last),
            message,
        };
        let ws = words(text);
        let (_, head) = ws[0];
        let step = match head {
            "expect" => parse_expect(&ws).map_err(|(c, m)| err(c, m))?,
            "wait" => parse_wait(&ws).map_err(|(c, m)| err(c, m))?,
            "report" => Step::Report(text.trim_start()[head.len()..].trim().to_string()),
            "jog" if ws.len() >= 5 && ws[3].1 == "for" => {
                // The command is the text before `for`, so its error columns are the line's.
                let upto = ws[3].1.as_ptr() as usize - text.as_ptr() as usize;
                let cmd = parse_command(&text[..upto]).map_err(|e| err(e.column, e.message))?;
                let d = duration(ws[4].1).ok_or_else(|| {
                    err(
                        ws[4].0,
                        format!(
                            "expected a duration such as 0.5s or 200ms, got `{}`",
                            ws[4].1
                        ),
                    )
                })?;
                if ws.len() > 5 {
                    return Err(err(
                        ws[5].0,
                        format!("unexpected `{}` at the end of the command", ws[5].1),
                    ));
                }
                Step::JogFor(cmd[0].clone(), d)
            }
            _ => Step::Commands(parse_command(text).map_err(|e| err(e.column, e.message))?),
        };
        out.push(ScriptLine {
            line: line_no,
            text: text.trim().to_string(),
            step,
        });
    }
    Ok(out)
}

type StepErr = (usize, String);

fn parse_state(w: Option<&(usize, &str)>, after: usize) -> Result<State, StepErr> {
    let (c, t) = w.ok_or((after, format!("expected a state: {}", state_names())))?;
    State::parse(t).ok_or((
        *c,
        format!("expected a state ({}), got `{t}`", state_names()),
    ))
}

fn parse_expect(ws: &[(usize, &str)]) -> Result<Step, StepErr> {
    let after = ws[0].0 + 7;
    let (c1, what) = *ws.get(1).ok_or((
        after,
        format!("expected `state S`, `refused TEXT` or a quantity ({QUANTITIES}) and a comparison"),
    ))?;
    match what {
        "state" => {
            let s = parse_state(ws.get(2), c1 + 6)?;
            if let Some((c, t)) = ws.get(3) {
                return Err((*c, format!("unexpected `{t}`")));
            }
            Ok(Step::ExpectState(s))
        }
        "refused" => Ok(Step::ExpectRefused(
            ws[2..].iter().map(|w| w.1).collect::<Vec<_>>().join(" "),
        )),
        q => {
            if !QUANTITIES.split(", ").any(|k| k == q) {
                return Err((
                    c1,
                    format!("expected a quantity ({QUANTITIES}), `state` or `refused`, got `{q}`"),
                ));
            }
            let (c2, op) = *ws.get(2).ok_or((
                c1 + q.len() + 1,
                "expected a comparison: <, <=, >, >=, ==".to_string(),
            ))?;
            let cmp = match op {
                "<" => Cmp::Lt,
                "<=" => Cmp::Le,
                ">" => Cmp::Gt,
                ">=" => Cmp::Ge,
                "==" => Cmp::Eq,
                _ => {
                    return Err((
                        c2,
                        format!("expected a comparison: <, <=, >, >=, ==, got `{op}`"),
                    ));
                }
            };
            let (c3, v) = *ws
                .get(3)
                .ok_or((c2 + op.len() + 1, "expected a number".to_string()))?;
            let value = v
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or((c3, format!("expected a number, got `{v}`")))?;
            if let Some((c, t)) = ws.get(4) {
                return Err((*c, format!("unexpected `{t}`")));
            }
            Ok(Step::Expect {
                quantity: q.to_string(),
                cmp,
                value,
            })
        }
    }
}

fn parse_wait(ws: &[(usize, &str)]) -> Result<Step, StepErr> {
    let after = ws[0].0 + 5;
    let (c1, what) = *ws.get(1).ok_or((
        after,
        "expected `state S [timeout D]` or a duration such as 0.5s".to_string(),
    ))?;
    if what == "state" {
        let s = parse_state(ws.get(2), c1 + 6)?;
        let mut timeout = Duration::from_secs(30);
        match (ws.get(3), ws.get(4)) {
            (None, _) => {}
            (Some((_, "timeout")), Some((c, d))) => {
                timeout = duration(d)
                    .ok_or((*c, format!("expected a duration such as 10s, got `{d}`")))?;
            }
            (Some((c, t)), _) => return Err((*c, format!("expected `timeout D`, got `{t}`"))),
        }
        return Ok(Step::WaitState(s, timeout));
    }
    let d = duration(what).ok_or((
        c1,
        format!("expected `state S` or a duration such as 0.5s or 200ms, got `{what}`"),
    ))?;
    if let Some((c, t)) = ws.get(2) {
        return Err((*c, format!("unexpected `{t}`")));
    }
    Ok(Step::Wait(d))
}

/// The value of a quantity in the console's current state.
pub fn quantity(snap: &Snapshot, q: &str) -> Option<f64> {
    let c = &snap.console;
    let plan = c.plan.as_ref();
    match q {
        "cost" => plan.map(|p| p.cost.cost),
        "max_torque_nm" => plan.map(|p| p.evaluation.max_torque_nm),
        "max_kappa" => plan.map(|p| p.evaluation.max_kappa),
        "energy_j" => plan.map(|p| p.evaluation.energy_j),
        "evaluations" => plan.map(|p| p.evaluations as f64),
        "measured_torque_nm" => c.measured_peak_nm(),
        "torque_ratio" => {
            let e = c.last_execution.as_ref()?;
            let m = e.measured_peak_nm.iter().cloned().fold(0.0, f64::max);
            let p = e.predicted_peak_nm.iter().cloned().fold(0.0, f64::max);
            (p > 0.0).then(|| m / p)
        }
        "faults" => Some(c.faults.len() as f64),
        _ => None,
    }
}

/// Where the runner reports.
pub trait Reporter {
    fn step(&mut self, line: &ScriptLine, ok: bool, detail: &str, snap: &Snapshot);
    fn text(&mut self, text: &str);
    fn progress(&mut self, _snap: &Snapshot) {}
    /// Something the operator should know while `line` runs (how long the move to the start
    /// takes, said before it starts).
    fn event(&mut self, _line: &ScriptLine, text: &str) {
        self.text(text);
    }
}

/// Where a reporter writes its lines: stdout for `pkmctl run`. A write that fails (the reader
/// of a pipe went away) is not the script's failure: the front end watches its own stdout and
/// stops the run (see `pkmctl run`); the reporter only keeps quiet.
pub type Output = Box<dyn Write + Send>;

fn put(out: &mut Output, line: std::fmt::Arguments<'_>) {
    let text = std::fmt::format(line);
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

/// Progress lines at most ten a second, judged by the progress's own time stamp (the
/// optimiser's elapsed seconds), not by when the printer got round to it.
#[derive(Debug, Clone, Default)]
pub struct Throttle {
    last_s: Option<f64>,
}

impl Throttle {
    pub const MIN_INTERVAL_S: f64 = 0.1;

    /// Whether a line stamped `t_s` is due; a stamp that goes back (a new run) starts afresh.
    pub fn due(&mut self, t_s: f64) -> bool {
        match self.last_s {
            Some(last) if t_s >= last && t_s - last < Self::MIN_INTERVAL_S => false,
            _ => {
                self.last_s = Some(t_s);
                true
            }
        }
    }
}

/// Readable lines.
pub struct TextReporter {
    /// stderr is a terminal: progress lines go there.
    pub tty: bool,
    pub out: Output,
    throttle: Throttle,
}

impl TextReporter {
    pub fn new(tty: bool, out: Output) -> TextReporter {
        TextReporter {
            tty,
            out,
            throttle: Throttle::default(),
        }
    }
}

impl Reporter for TextReporter {
    fn step(&mut self, line: &ScriptLine, ok: bool, detail: &str, snap: &Snapshot) {
        if self.tty {
            let _ = write!(std::io::stderr(), "\r\x1b[K");
        }
        put(
            &mut self.out,
            format_args!(
                "{:>4}  {:<40} {} [{}]{}\n",
                line.line,
                line.text,
                if ok { "ok" } else { "FAILED" },
                snap.console.state,
                if detail.is_empty() {
                    String::new()
                } else {
                    format!("  {detail}")
                }
            ),
        );
    }
    fn text(&mut self, text: &str) {
        put(&mut self.out, format_args!("{text}\n"));
    }
    fn event(&mut self, line: &ScriptLine, text: &str) {
        if self.tty {
            let _ = write!(std::io::stderr(), "\r\x1b[K");
        }
        put(
            &mut self.out,
            format_args!("{:>4}  {:<40} {text}\n", line.line, line.text),
        );
    }
    fn progress(&mut self, snap: &Snapshot) {
        if let (true, Some(p)) = (self.tty, &snap.console.progress)
            && self.throttle.due(p.elapsed_s)
        {
            let filled = ((p.elapsed_s * 8.0) as usize) % 21;
            let _ = write!(
                std::io::stderr(),
                "\r  [{:<20}] {} iter {} evals {} best {:.5}",
                "#".repeat(filled),
                p.phase,
                p.iteration,
                p.evaluations,
                p.best_cost
            );
        }
    }
}

/// JSON lines.
pub struct JsonReporter {
    pub out: Output,
}

impl JsonReporter {
    pub fn new(out: Output) -> JsonReporter {
        JsonReporter { out }
    }
}

impl Reporter for JsonReporter {
    fn step(&mut self, line: &ScriptLine, ok: bool, detail: &str, snap: &Snapshot) {
        let c = &snap.console;
        let v = serde_json::json!({
            "line": line.line,
            "command": line.text,
            "ok": ok,
            "state": c.state.name(),
            "detail": detail,
            "cost": c.plan.as_ref().map(|p| p.cost.cost).filter(|v| v.is_finite()),
            "max_torque_nm": c.plan.as_ref().map(|p| p.evaluation.max_torque_nm).filter(|v| v.is_finite()),
            "measured_torque_nm": c.measured_peak_nm(),
        });
        put(&mut self.out, format_args!("{v}\n"));
    }
    fn text(&mut self, text: &str) {
        put(
            &mut self.out,
            format_args!("{}\n", serde_json::json!({ "report": text })),
        );
    }
    fn event(&mut self, line: &ScriptLine, text: &str) {
        put(
            &mut self.out,
            format_args!(
                "{}\n",
                serde_json::json!({ "line": line.line, "event": text })
            ),
        );
    }
}

/// How long a command may take to settle (tokio time); planning waits without a tokio timer
/// because the optimiser runs on a std thread whatever the tokio clock does.
const SETTLE: Duration = Duration::from_secs(120);

/// Run a parsed script; the first failure stops it.
pub async fn run_script(
    lines: &[ScriptLine],
    file: &Path,
    handle: &SessionHandle,
    rep: &mut dyn Reporter,
) -> Result<(), ScriptError> {
    let mut last_refusal: Option<String> = None;
    for l in lines {
        let fail = |message: String| ScriptError {
            file: file.to_path_buf(),
            line: l.line,
            column: 1,
            message,
        };
        let mut detail = String::new();
        match &l.step {
            Step::Commands(cmds) => {
                for c in cmds {
                    match handle.submit(c.clone()).await {
                        Ok(()) => last_refusal = None,
                        Err(r) => {
                            last_refusal = Some(r.to_string());
                            // A refusal fails the script unless the next line expects it.
                            let expected = lines
                                .iter()
                                .find(|n| n.line > l.line)
                                .is_some_and(|n| matches!(n.step, Step::ExpectRefused(_)));
                            if !expected {
                                rep.step(l, false, &r.to_string(), &handle.snapshot());
                                return Err(fail(format!("refused: {r}")));
                            }
                        }
                    }
                }
                // The move to the start says how long it takes before it starts.
                let announce = matches!(cmds.last(), Some(Command::GoToStart)).then_some(l);
                let snap = settle(handle, rep, announce).await.map_err(|s| {
                    fail(format!(
                        "did not settle within {} s (state {})",
                        SETTLE.as_secs(),
                        s.console.state
                    ))
                })?;
                // Planning runs after the command is accepted: its failure fails the line
                // (the console is back where it was, so the state alone would not show it).
                if let Some(Command::Optimise | Command::Choose(_)) = cmds.last()
                    && snap.console.planning_error.is_some()
                {
                    let reason = snap.console.reason.clone();
                    rep.step(l, false, &reason, &snap);
                    return Err(fail(reason));
                }
                if let (Some(Command::Optimise | Command::Choose(_)), Some(p)) =
                    (cmds.last(), &snap.console.plan)
                {
                    detail = format!(
                        "cost {:.4}, max |tau| {:.4} N.m, max kappa {:.4}",
                        p.cost.cost, p.evaluation.max_torque_nm, p.evaluation.max_kappa
                    );
                    // Before anything moves: the torques the streamed records will make.
                    match snap.console.preflight() {
                        Some(Ok(pf)) => rep.event(l, &format!("preflight: {}", pf.text())),
                        Some(Err(e)) => rep.event(l, &format!("preflight: {e}")),
                        None => {}
                    }
                }
                if let Some(Command::Pareto { .. }) = cmds.last() {
                    let sweep = &snap.console.pareto;
                    let front = sweep.front().iter().filter(|f| **f).count();
                    detail = format!("{} points, {front} on the front", sweep.points.len());
                }
                if let (Some(Command::GoToStart), Some(d)) =
                    (cmds.last(), snap.console.move_to_start_s)
                {
                    detail = format!("moved in {d:.2} s");
                }
                if let (Some(Command::Execute), Some(m)) =
                    (cmds.last(), snap.console.measured_peak_nm())
                {
                    detail = format!("measured peak {m:.4} N.m");
                }
            }
            Step::JogFor(cmd, d) => {
                let end = tokio::time::Instant::now() + *d;
                while tokio::time::Instant::now() < end {
                    if let Err(r) = handle.submit(cmd.clone()).await {
                        rep.step(l, false, &r.to_string(), &handle.snapshot());
                        return Err(fail(format!("refused: {r}")));
                    }
                    tokio::time::sleep(
                        Duration::from_millis(100).min(end - tokio::time::Instant::now()),
                    )
                    .await;
                }
                let _ = handle.submit(Command::JogStop).await;
                settle(handle, rep, None)
                    .await
                    .map_err(|s| fail(format!("jog did not end (state {})", s.console.state)))?;
            }
            Step::ExpectState(s) => {
                let st = handle.snapshot().console.state;
                if st != *s {
                    let reason = handle.snapshot().console.reason.clone();
                    rep.step(l, false, &format!("state is {st}"), &handle.snapshot());
                    return Err(fail(format!(
                        "expected state {s}, the console is {st} ({reason})"
                    )));
                }
            }
            Step::ExpectRefused(text) => match &last_refusal {
                Some(r) if r.contains(text.as_str()) => detail = r.clone(),
                Some(r) => {
                    rep.step(l, false, r, &handle.snapshot());
                    return Err(fail(format!(
                        "expected a refusal containing `{text}`, got `{r}`"
                    )));
                }
                None => {
                    rep.step(l, false, "not refused", &handle.snapshot());
                    return Err(fail(format!(
                        "expected the last command to be refused with `{text}`; it was accepted"
                    )));
                }
            },
            Step::Expect {
                quantity: q,
                cmp,
                value,
            } => {
                let snap = handle.snapshot();
                let v = quantity(&snap, q).ok_or_else(|| {
                    fail(format!("{q} is not known yet (no plan or no execution)"))
                })?;
                if !cmp.holds(v, *value) {
                    rep.step(l, false, &format!("{q} = {v:.6}"), &snap);
                    return Err(fail(format!(
                        "expected {q} {} {value}, got {v:.6}",
                        cmp.symbol()
                    )));
                }
                detail = format!("{q} = {v:.6}");
            }
            Step::WaitState(s, timeout) => {
                let target = *s;
                handle
                    .wait_until(*timeout, |snap| snap.console.state == target)
                    .await
                    .map_err(|snap| {
                        fail(format!(
                            "waited {:.1} s for state {target}; the console is {} ({})",
                            timeout.as_secs_f64(),
                            snap.console.state,
                            snap.console.reason
                        ))
                    })?;
            }
            Step::Wait(d) => tokio::time::sleep(*d).await,
            Step::Report(label) => {
                let snap = handle.snapshot();
                rep.text(&report_line(label, &snap));
            }
        }
        rep.step(l, true, &detail, &handle.snapshot());
    }
    Ok(())
}

/// Wait until the console leaves its transient state.
async fn settle(
    handle: &SessionHandle,
    rep: &mut dyn Reporter,
    mut announce_move: Option<&ScriptLine>,
) -> Result<std::sync::Arc<Snapshot>, std::sync::Arc<Snapshot>> {
    let mut rx = handle.watch();
    loop {
        let snap = rx.borrow_and_update().clone();
        if let (Some(l), Some(d)) = (announce_move, snap.console.move_to_start_s) {
            rep.event(l, &crate::console::move_to_start_text(d));
            announce_move = None;
        }
        if !snap.console.state.is_transient() {
            return Ok(snap);
        }
        rep.progress(&snap);
        if snap.console.state == State::Planning {
            // No tokio timer: paused test time would leap over a real-time optimiser.
            if rx.changed().await.is_err() {
                return Err(handle.snapshot());
            }
        } else {
            match tokio::time::timeout(SETTLE, rx.changed()).await {
                Ok(Ok(())) => {}
                _ => return Err(handle.snapshot()),
            }
        }
    }
}

/// One row of predicted against measured peak torque.
pub fn report_line(label: &str, snap: &Snapshot) -> String {
    let c = &snap.console;
    let Some(p) = &c.plan else {
        return format!("{label}: no plan");
    };
    let predicted = p.evaluation.max_torque_nm;
    let measured = c.measured_peak_nm();
    // The streamed motion's peak (what the drives are made to follow) beside the plan's.
    let streamed = c
        .last_execution
        .as_ref()
        .and_then(|e| e.streamed_peak_nm)
        .map_or(String::new(), |s| format!("  streamed {s:.4} N.m"));
    format!(
        "{label:<28} {:<22} {:<15} cost {:.4}  kappa {:.3}  predicted {:.4} N.m{streamed}  measured {}",
        p.machine_name(),
        p.scheme.to_string(),
        p.cost.cost,
        p.evaluation.max_kappa,
        predicted,
        measured.map_or("—".to_string(), |m| format!(
            "{m:.4} N.m (ratio {:.3})",
            m / predicted
        ))
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_are_at_most_ten_a_second_by_their_own_stamps() {
        let mut t = Throttle::default();
        // 1000 progress reports a second for 3 s: 30 lines, one per 0.1 s.
        let shown = (0..3000).filter(|i| t.due(*i as f64 * 1e-3)).count();
        assert_eq!(shown, 30);
        // A new run (its clock starts again at 0) shows at once.
        assert!(t.due(0.0));
        assert!(!t.due(0.05));
    }

    #[test]
    fn parse_errors_name_line_and_column() {
        let f = Path::new("s.pkm");
        let e = parse_script("# c\noptimise\nexpect cost <> 1\n", f).unwrap_err();
        assert_eq!((e.line, e.column), (3, 13));
        assert!(
            e.to_string()
                .starts_with("s.pkm:3:13: expected a comparison")
        );
        let e = parse_script("wait state flying\n", f).unwrap_err();
        assert_eq!((e.line, e.column), (1, 12));
        let e = parse_script("\n\njog 2 0.1 for ever\n", f).unwrap_err();
        assert_eq!((e.line, e.column), (3, 15));
        let e = parse_script("teleport\n", f).unwrap_err();
        assert_eq!((e.line, e.column), (1, 1));
        let ok = parse_script(
            "unlock 1,2 # both\nexpect max_torque_nm < 0.25\nwait 200ms\n",
            f,
        )
        .unwrap();
        assert_eq!(ok.len(), 3);
        assert_eq!(ok[2].step, Step::Wait(Duration::from_millis(200)));
    }
}
