//! The report of a log: topics, duration and faults, and for each execution a
//! Table 5-style comparison of the predicted and measured peak torques.

use std::fmt::Write;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use super::messages::{ExecutionEvent, FaultMsg, LogMessage, PlanMsg, Topic};
use super::naming::utc_stamp;
use super::reader::{LogSummary, TopicSummary, read_log};

/// Peak |torque| of one joint over an execution.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointPeak {
    pub name: String,
    /// From the plan's `tau_nm`.
    pub predicted_nm: Option<f64>,
    /// From `/joint_state` `effort` during the execution.
    pub measured_nm: Option<f64>,
    /// measured / predicted.
    pub ratio: Option<f64>,
}

/// One execution of a plan, grouped by its `/execution` markers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExecutionReport {
    pub plan_id: String,
    /// Machine, unlocked chains, scheme, cost: from the plan, if it is in the log.
    pub machine: Option<String>,
    pub unlocked: Vec<u8>,
    pub scheme: Option<String>,
    pub cost: Option<f64>,
    pub kappa_max: Option<f64>,
    /// `completed`, `stopped`, ...; `incomplete` when the end marker is missing.
    pub outcome: String,
    pub start_ns: u64,
    pub end_ns: u64,
    pub joint_state_samples: usize,
    pub joints: Vec<JointPeak>,
    /// Largest predicted and measured peak over the revolute joints (N.m), as in Table 5.
    pub predicted_max_nm: Option<f64>,
    pub measured_max_nm: Option<f64>,
}

fn peak(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .map(f64::abs)
        .fold(None, |m, v| Some(m.map_or(v, |m: f64| m.max(v))))
}

fn max_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, None) => a,
        (None, b) => b,
    }
}

/// Prismatic joints (`delta*`) have forces in N, left out of the N.m maxima.
fn is_prismatic(name: &str) -> bool {
    name.starts_with("delta")
}

/// The executions in a log, in order of their start.
pub fn executions(summary: &LogSummary) -> Vec<ExecutionReport> {
    let mut order: Vec<_> = summary.messages.iter().collect();
    order.sort_by_key(|m| m.log_time_ns);
    let end_of_log = summary.end_ns.unwrap_or(0);

    // (plan_id, start, end, outcome)
    let mut spans: Vec<(String, u64, Option<u64>, String)> = Vec::new();
    for m in &order {
        if let Some(LogMessage::Execution(e)) = &m.message {
            match e.event {
                ExecutionEvent::Start => {
                    spans.push((e.plan_id.clone(), m.log_time_ns, None, String::new()))
                }
                ExecutionEvent::End => {
                    match spans
                        .iter_mut()
                        .rev()
                        .find(|s| s.0 == e.plan_id && s.2.is_none())
                    {
                        Some(open) => {
                            open.2 = Some(m.log_time_ns);
                            open.3 = e.outcome.clone();
                        }
                        // An end without its start (the start was lost): use the marker's times.
                        None => spans.push((
                            e.plan_id.clone(),
                            e.start.as_ns(),
                            Some(m.log_time_ns),
                            e.outcome.clone(),
                        )),
                    }
                }
            }
        }
    }
    spans.sort_by_key(|s| s.1);

    spans
        .into_iter()
        .map(|(plan_id, start, end, outcome)| {
            let end_ns = end.unwrap_or(end_of_log);
            let outcome = if end.is_none() {
                "incomplete".to_string()
            } else if outcome.is_empty() {
                "ended".to_string()
            } else {
                outcome
            };
            let plan = plan_for(&order, &plan_id, start);
            let states: Vec<_> = order
                .iter()
                .filter(|m| m.log_time_ns >= start && m.log_time_ns <= end_ns)
                .filter_map(|m| match &m.message {
                    Some(LogMessage::JointState(j)) => Some(j),
                    _ => None,
                })
                .collect();
            let mut names: Vec<String> = plan.map(|p| p.joint_names.clone()).unwrap_or_default();
            for s in &states {
                for n in &s.name {
                    if !names.contains(n) {
                        names.push(n.clone());
                    }
                }
            }
            let joints: Vec<JointPeak> = names
                .iter()
                .map(|name| {
                    let predicted = plan.and_then(|p| {
                        let j = p.joint_names.iter().position(|n| n == name)?;
                        peak(p.tau_nm.get(j)?.iter().copied())
                    });
                    let measured = peak(states.iter().filter_map(|s| {
                        let j = s.name.iter().position(|n| n == name)?;
                        s.effort.get(j).copied()
                    }));
                    let ratio = match (predicted, measured) {
                        (Some(p), Some(m)) if p > 0.0 => Some(m / p),
                        _ => None,
                    };
                    JointPeak {
                        name: name.clone(),
                        predicted_nm: predicted,
                        measured_nm: measured,
                        ratio,
                    }
                })
                .collect();
            let revolute = || joints.iter().filter(|j| !is_prismatic(&j.name));
            ExecutionReport {
                machine: plan.map(|p| p.machine.clone()),
                unlocked: plan.map(|p| p.unlocked.clone()).unwrap_or_default(),
                scheme: plan.map(|p| p.scheme.clone()),
                cost: plan.map(|p| p.cost),
                kappa_max: plan.and_then(|p| peak(p.kappa.iter().copied())),
                plan_id,
                outcome,
                start_ns: start,
                end_ns,
                joint_state_samples: states.len(),
                predicted_max_nm: revolute().fold(None, |m, j| max_opt(m, j.predicted_nm)),
                measured_max_nm: revolute().fold(None, |m, j| max_opt(m, j.measured_nm)),
                joints,
            }
        })
        .collect()
}

/// The plan an execution ran: the last one with its id logged before it started, else
/// any with its id.
fn plan_for<'a>(
    order: &[&'a super::reader::LoggedMessage],
    plan_id: &str,
    start: u64,
) -> Option<&'a PlanMsg> {
    let plans = || {
        order.iter().filter_map(|m| match &m.message {
            Some(LogMessage::Plan(p)) if p.plan_id == plan_id => Some((m.log_time_ns, p)),
            _ => None,
        })
    };
    plans()
        .rfind(|(t, _)| *t <= start)
        .or_else(|| plans().next())
        .map(|(_, p)| p)
}

fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        _ => "-".to_string(),
    }
}

/// The report as text: summary of the log, faults, and one Table 5-style block per execution.
pub fn report(summary: &LogSummary) -> String {
    let mut s = String::new();
    let t0 = summary.start_ns.unwrap_or(0);
    let _ = writeln!(s, "log       {}", summary.path.display());
    match (&summary.truncated, summary.complete) {
        (_, true) => {
            let _ = writeln!(s, "file      complete");
        }
        (Some(why), false) => {
            let _ = writeln!(
                s,
                "file      truncated: {why} (read up to the last complete chunk)"
            );
        }
        (None, false) => {
            let _ = writeln!(s, "file      incomplete");
        }
    }
    if let Some(start) = summary.start_ns {
        let _ = writeln!(s, "start     {} UTC", utc_stamp(start));
    }
    let _ = writeln!(s, "duration  {:.3} s", summary.duration_s());
    let _ = writeln!(s, "messages  {}", summary.message_count);
    if summary.decode_errors > 0 {
        let _ = writeln!(
            s,
            "undecoded {} ({})",
            summary.decode_errors,
            summary.first_decode_error.as_deref().unwrap_or("")
        );
    }
    let _ = writeln!(s, "\ntopics");
    let width = summary
        .topics
        .iter()
        .map(|t| t.topic.len())
        .max()
        .unwrap_or(5);
    for t in &summary.topics {
        let _ = writeln!(
            s,
            "  {:<width$}  {:>7}  {}",
            t.topic, t.count, t.schema_name
        );
    }
    let _ = writeln!(s, "\nfaults    {}", summary.faults.len());
    for f in &summary.faults {
        let at = f.timestamp.as_ns().saturating_sub(t0) as f64 * 1e-9;
        let _ = writeln!(
            s,
            "  +{at:.3} s  {}  0x{:04X}  {}",
            f.source, f.code, f.text
        );
    }
    let execs = executions(summary);
    let _ = writeln!(s, "\nexecutions {}", execs.len());
    for (i, e) in execs.iter().enumerate() {
        let _ = writeln!(
            s,
            "\n[{}] plan {}  {}  unlocked {:?}  {}  {}  +{:.3} s .. +{:.3} s  ({} joint_state samples)",
            i + 1,
            e.plan_id,
            e.machine.as_deref().unwrap_or("(plan not in log)"),
            e.unlocked,
            e.scheme.as_deref().unwrap_or("-"),
            e.outcome,
            e.start_ns.saturating_sub(t0) as f64 * 1e-9,
            e.end_ns.saturating_sub(t0) as f64 * 1e-9,
            e.joint_state_samples,
        );
        let ratio = match (e.predicted_max_nm, e.measured_max_nm) {
            (Some(p), Some(m)) if p > 0.0 => Some(m / p),
            _ => None,
        };
        let _ = writeln!(
            s,
            "    cost {}  kappa {}  torque (N.m) predicted {}  measured {}  ratio {}",
            num(e.cost, 3),
            num(e.kappa_max, 3),
            num(e.predicted_max_nm, 3),
            num(e.measured_max_nm, 3),
            num(ratio, 2)
        );
        let w = e
            .joints
            .iter()
            .map(|j| j.name.len())
            .max()
            .unwrap_or(5)
            .max(5);
        let _ = writeln!(
            s,
            "    {:<w$}  {:>10}  {:>10}  {:>6}",
            "joint", "predicted", "measured", "ratio"
        );
        for j in &e.joints {
            let _ = writeln!(
                s,
                "    {:<w$}  {:>10}  {:>10}  {:>6}",
                j.name,
                num(j.predicted_nm, 3),
                num(j.measured_nm, 3),
                num(j.ratio, 2)
            );
        }
    }
    s
}

#[derive(Serialize)]
struct JsonReport<'a> {
    path: &'a Path,
    library: &'a str,
    complete: bool,
    truncated: Option<&'a str>,
    start_ns: Option<u64>,
    end_ns: Option<u64>,
    duration_s: f64,
    message_count: u64,
    decode_errors: u64,
    topics: &'a [TopicSummary],
    faults: &'a [FaultMsg],
    executions: Vec<ExecutionReport>,
}

/// `pkmctl log FILE [--json]`: the report of a log file, as text or JSON.
pub fn log_command(path: &Path, json: bool) -> anyhow::Result<String> {
    let summary = read_log(path).with_context(|| format!("reading log {}", path.display()))?;
    if !json {
        return Ok(report(&summary));
    }
    let r = JsonReport {
        path: &summary.path,
        library: &summary.library,
        complete: summary.complete,
        truncated: summary.truncated.as_deref(),
        start_ns: summary.start_ns,
        end_ns: summary.end_ns,
        duration_s: summary.duration_s(),
        message_count: summary.message_count,
        decode_errors: summary.decode_errors,
        topics: &summary.topics,
        faults: &summary.faults,
        executions: executions(&summary),
    };
    Ok(serde_json::to_string_pretty(&r)?)
}

/// Topic names, for callers that filter (re-exported for convenience).
pub fn topic_names() -> Vec<&'static str> {
    Topic::ALL.iter().map(|t| t.name()).collect()
}
