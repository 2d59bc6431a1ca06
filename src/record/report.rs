//! The report of a log: topics, duration and faults, and for each execution a
//! Table 5-style comparison of the predicted and measured peak torques.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use super::messages::{ExecutionEvent, FaultMsg, LogMessage, PlanMsg, Topic};
use super::naming::utc_stamp;
use super::reader::{LogSummary, TopicSummary};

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

/// What an execution's report needs of its plan (the plan's arrays are not kept).
#[derive(Clone, Debug)]
struct PlanDigest {
    machine: String,
    unlocked: Vec<u8>,
    scheme: String,
    cost: f64,
    kappa_max: Option<f64>,
    joint_names: Vec<String>,
    /// Peak |tau| per joint of `joint_names`.
    tau_peak: Vec<Option<f64>>,
}

impl PlanDigest {
    fn of(p: &PlanMsg) -> PlanDigest {
        PlanDigest {
            machine: p.machine.clone(),
            unlocked: p.unlocked.clone(),
            scheme: p.scheme.clone(),
            cost: p.cost,
            kappa_max: peak(p.kappa.iter().copied()),
            joint_names: p.joint_names.clone(),
            tau_peak: (0..p.joint_names.len())
                .map(|j| p.tau_nm.get(j).and_then(|row| peak(row.iter().copied())))
                .collect(),
        }
    }
}

/// One execution as the messages go by.
struct Span {
    plan_id: String,
    start: u64,
    end: Option<u64>,
    outcome: String,
    plan: Option<PlanDigest>,
    samples: usize,
    /// Measured peak per joint name, in order of appearance.
    measured: Vec<(String, Option<f64>)>,
}

/// The executions of a log, built one message at a time (memory grows with the number of
/// plans and executions, not with the file).
#[derive(Default)]
pub struct ExecutionTally {
    /// The last plan logged under each id, and the first (for an execution whose plan came
    /// after its start marker).
    plans: std::collections::BTreeMap<String, (PlanDigest, PlanDigest)>,
    spans: Vec<Span>,
    end_of_log: u64,
}

impl ExecutionTally {
    /// Takes one message (in file or time order).
    pub fn push(&mut self, m: &super::reader::LoggedMessage) {
        self.end_of_log = self.end_of_log.max(m.log_time_ns);
        let t = m.log_time_ns;
        match &m.message {
            Some(LogMessage::Plan(p)) => {
                let d = PlanDigest::of(p);
                self.plans
                    .entry(p.plan_id.clone())
                    .and_modify(|(last, _)| *last = d.clone())
                    .or_insert_with(|| (d.clone(), d));
            }
            Some(LogMessage::Execution(e)) => match e.event {
                ExecutionEvent::Start => {
                    let plan = self.plans.get(&e.plan_id).map(|(last, _)| last.clone());
                    self.spans
                        .push(Span::new(&e.plan_id, t, None, String::new(), plan));
                }
                ExecutionEvent::End => {
                    match self
                        .spans
                        .iter_mut()
                        .rev()
                        .find(|s| s.plan_id == e.plan_id && s.end.is_none())
                    {
                        Some(open) => {
                            open.end = Some(t);
                            open.outcome = e.outcome.clone();
                        }
                        // An end without its start (the start was lost): use the marker's times.
                        None => {
                            let plan = self.plans.get(&e.plan_id).map(|(last, _)| last.clone());
                            self.spans.push(Span::new(
                                &e.plan_id,
                                e.start.as_ns(),
                                Some(t),
                                e.outcome.clone(),
                                plan,
                            ));
                        }
                    }
                }
            },
            Some(LogMessage::JointState(j)) => {
                for s in self
                    .spans
                    .iter_mut()
                    .filter(|s| s.start <= t && s.end.is_none_or(|e| t <= e))
                {
                    s.samples += 1;
                    for (name, effort) in j.name.iter().zip(&j.effort) {
                        let slot = match s.measured.iter().position(|(n, _)| n == name) {
                            Some(i) => i,
                            None => {
                                s.measured.push((name.clone(), None));
                                s.measured.len() - 1
                            }
                        };
                        s.measured[slot].1 = max_opt(s.measured[slot].1, peak([*effort]));
                    }
                }
            }
            _ => {}
        }
    }

    /// The executions, in order of their start.
    pub fn finish(self) -> Vec<ExecutionReport> {
        let mut spans = self.spans;
        spans.sort_by_key(|s| s.start);
        let plans = self.plans;
        spans
            .into_iter()
            .map(|mut s| {
                let plan = s
                    .plan
                    .take()
                    .or_else(|| plans.get(&s.plan_id).map(|(_, first)| first.clone()));
                s.report(plan.as_ref(), self.end_of_log)
            })
            .collect()
    }
}

impl Span {
    fn new(
        plan_id: &str,
        start: u64,
        end: Option<u64>,
        outcome: String,
        plan: Option<PlanDigest>,
    ) -> Span {
        Span {
            plan_id: plan_id.to_string(),
            start,
            end,
            outcome,
            plan,
            samples: 0,
            measured: Vec::new(),
        }
    }

    fn report(self, plan: Option<&PlanDigest>, end_of_log: u64) -> ExecutionReport {
        let end_ns = self.end.unwrap_or(end_of_log);
        let outcome = if self.end.is_none() {
            "incomplete".to_string()
        } else if self.outcome.is_empty() {
            "ended".to_string()
        } else {
            self.outcome
        };
        let mut names: Vec<String> = plan.map(|p| p.joint_names.clone()).unwrap_or_default();
        for (n, _) in &self.measured {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
        let joints: Vec<JointPeak> = names
            .iter()
            .map(|name| {
                let predicted = plan.and_then(|p| {
                    let j = p.joint_names.iter().position(|n| n == name)?;
                    p.tau_peak.get(j).copied().flatten()
                });
                let measured = self
                    .measured
                    .iter()
                    .find(|(n, _)| n == name)
                    .and_then(|(_, v)| *v);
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
            kappa_max: plan.and_then(|p| p.kappa_max),
            plan_id: self.plan_id,
            outcome,
            start_ns: self.start,
            end_ns,
            joint_state_samples: self.samples,
            predicted_max_nm: revolute().fold(None, |m, j| max_opt(m, j.predicted_nm)),
            measured_max_nm: revolute().fold(None, |m, j| max_opt(m, j.measured_nm)),
            joints,
        }
    }
}

/// The executions in a log, in order of their start (the messages taken in time order).
pub fn executions(summary: &LogSummary) -> Vec<ExecutionReport> {
    let mut order: Vec<_> = summary.messages.iter().collect();
    order.sort_by_key(|m| m.log_time_ns);
    let mut tally = ExecutionTally::default();
    for m in order {
        tally.push(m);
    }
    tally.finish()
}

fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        _ => "-".to_string(),
    }
}

/// The report as text: summary of the log, faults, and one Table 5-style block per execution.
pub fn report(summary: &LogSummary) -> String {
    report_with(summary, &executions(summary))
}

/// The report of a log read without keeping its messages, with its executions tallied.
fn report_with(summary: &LogSummary, execs: &[ExecutionReport]) -> String {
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
    damage_lines(&mut s, summary);
    provenance_lines(&mut s, summary);
    let _ = writeln!(s, "\nfaults    {}", summary.faults.len());
    for f in &summary.faults {
        let at = f.timestamp.as_ns().saturating_sub(t0) as f64 * 1e-9;
        let _ = writeln!(
            s,
            "  +{at:.3} s  {}  0x{:04X}  {}",
            f.source, f.code, f.text
        );
    }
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

/// Where the file was damaged and what that cost.
fn damage_lines(s: &mut String, summary: &LogSummary) {
    if !summary.is_damaged() {
        return;
    }
    let of = summary
        .chunks_expected
        .map_or_else(String::new, |n| format!(" of {n}"));
    let chunks = summary.damage.iter().filter(|d| d.chunk.is_some()).count();
    let lost = summary
        .messages_lost()
        .map_or_else(|| "an unknown number of".to_string(), |n| n.to_string());
    let _ = writeln!(
        s,
        "damaged   {} stretch(es), {chunks} chunk(s){of} lost, {lost} message(s) lost; the rest was read",
        summary.damage.len()
    );
    for d in &summary.damage {
        let what = d
            .chunk
            .map_or_else(|| "record".to_string(), |c| format!("chunk {c}{of}"));
        let n = d
            .messages_lost
            .map_or_else(|| "? messages".to_string(), |n| format!("{n} messages"));
        let _ = writeln!(
            s,
            "  {what} at byte {} ({} bytes skipped, {n}): {}",
            d.offset, d.skipped_bytes, d.reason
        );
    }
}

/// The metadata records and the attachments.
fn provenance_lines(s: &mut String, summary: &LogSummary) {
    for (name, m) in &summary.metadata {
        let _ = writeln!(s, "\nmetadata  {name}");
        let w = m.keys().map(String::len).max().unwrap_or(0);
        for (k, v) in m {
            let _ = writeln!(s, "  {k:<w$}  {v}");
        }
    }
    if !summary.attachments.is_empty() {
        let _ = writeln!(s, "\nattachments {}", summary.attachments.len());
        for a in &summary.attachments {
            let _ = writeln!(s, "  {}  {}  {} bytes", a.name, a.media_type, a.size_bytes);
        }
    }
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
    messages_expected: Option<u64>,
    messages_lost: Option<u64>,
    chunks: u64,
    chunks_expected: Option<u64>,
    damage: &'a [super::reader::Damage],
    decode_errors: u64,
    topics: &'a [TopicSummary],
    metadata: BTreeMap<&'a str, &'a BTreeMap<String, String>>,
    attachments: &'a [super::reader::AttachmentInfo],
    faults: &'a [FaultMsg],
    executions: &'a [ExecutionReport],
}

/// What `pkmctl log` prints, and whether the file was damaged (the command then fails
/// after printing what it could read).
#[derive(Clone, Debug)]
pub struct LogOutput {
    pub text: String,
    pub damaged: bool,
    /// One line naming the damage, for stderr.
    pub damage_note: Option<String>,
}

pub fn damage_note(summary: &LogSummary) -> Option<String> {
    summary.is_damaged().then(|| {
        let chunks = summary.damage.iter().filter(|d| d.chunk.is_some()).count();
        let lost = summary
            .messages_lost()
            .map_or_else(|| "an unknown number of".to_string(), |n| n.to_string());
        format!(
            "{}: damaged: {} stretch(es) skipped ({chunks} chunk(s)), {lost} message(s) lost, {} read",
            summary.path.display(),
            summary.damage.len(),
            summary.message_count
        )
    })
}

/// `pkmctl log FILE [--json]`: the report of a log file, as text or JSON. The file is read
/// chunk by chunk; its messages are tallied as they go by, never all in memory.
pub fn log_command(path: &Path, json: bool) -> anyhow::Result<LogOutput> {
    let mut tally = ExecutionTally::default();
    let summary = super::reader::read_log_with(path, |m, _| tally.push(&m))
        .with_context(|| format!("reading log {}", path.display()))?;
    let execs = tally.finish();
    let text = if json {
        let r = JsonReport {
            path: &summary.path,
            library: &summary.library,
            complete: summary.complete,
            truncated: summary.truncated.as_deref(),
            start_ns: summary.start_ns,
            end_ns: summary.end_ns,
            duration_s: summary.duration_s(),
            message_count: summary.message_count,
            messages_expected: summary.messages_expected,
            messages_lost: summary.messages_lost(),
            chunks: summary.chunks,
            chunks_expected: summary.chunks_expected,
            damage: &summary.damage,
            decode_errors: summary.decode_errors,
            topics: &summary.topics,
            metadata: summary
                .metadata
                .iter()
                .map(|(k, v)| (k.as_str(), v))
                .collect(),
            attachments: &summary.attachments,
            faults: &summary.faults,
            executions: &execs,
        };
        serde_json::to_string_pretty(&r)?
    } else {
        report_with(&summary, &execs)
    };
    Ok(LogOutput {
        text,
        damaged: summary.is_damaged(),
        damage_note: damage_note(&summary),
    })
}

/// Topic names, for callers that filter (re-exported for convenience).
pub fn topic_names() -> Vec<&'static str> {
    Topic::ALL.iter().map(|t| t.name()).collect()
}
