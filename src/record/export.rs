//! `pkmctl log FILE --topic T --csv | --json`: one topic's messages as rows, for pandas,
//! MATLAB or a spreadsheet, streamed (the file is read twice for CSV: once for the columns,
//! once for the rows; never all in memory).
//!
//! CSV: a `log_time_ns` column, then the message's fields flattened: nested objects as
//! `a.b`, arrays as `a[0]`, a Foxglove time (`{sec, nsec}`) as one column in seconds.
//! JSON: one object per line, `{"log_time_ns", "publish_time_ns", "topic", "message"}`.

use std::collections::HashSet;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, bail};
use serde_json::Value;

use super::reader::{LogSummary, read_log_with};

/// The row format of an export.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Csv,
    JsonLines,
}

/// What an export wrote.
#[derive(Debug)]
pub struct Exported {
    pub rows: u64,
    /// The log as read (damage, counts); without messages.
    pub summary: LogSummary,
}

/// A Foxglove time object: exactly `sec` and `nsec`, both integers.
fn as_time(v: &serde_json::Map<String, Value>) -> Option<(u64, u64)> {
    if v.len() != 2 {
        return None;
    }
    Some((v.get("sec")?.as_u64()?, v.get("nsec")?.as_u64()?))
}

/// Flattened (column, cell) pairs of a message body.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            if let Some((sec, nsec)) = as_time(m) {
                out.push((prefix.to_string(), format!("{sec}.{nsec:09}")));
                return;
            }
            for (k, v) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), v, out);
            }
        }
        Value::Null => out.push((prefix.to_string(), String::new())),
        Value::Bool(b) => out.push((prefix.to_string(), b.to_string())),
        Value::Number(n) => out.push((prefix.to_string(), n.to_string())),
        Value::String(s) => out.push((prefix.to_string(), s.clone())),
    }
}

/// A CSV cell, quoted when it must be (RFC 4180).
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The topic as named in the log (`joint_state` finds `/joint_state`).
fn resolve_topic(summary: &LogSummary, topic: &str) -> anyhow::Result<String> {
    let found = summary
        .topics
        .iter()
        .find(|t| t.topic == topic || t.topic.trim_start_matches('/') == topic);
    match found {
        Some(t) => Ok(t.topic.clone()),
        None => {
            let names: Vec<&str> = summary.topics.iter().map(|t| t.topic.as_str()).collect();
            bail!(
                "{}: no topic {topic} in the log; its topics: {}",
                summary.path.display(),
                names.join(", ")
            )
        }
    }
}

/// A message body as JSON: pkmctl's topics are JSON already; the SDK's protobuf types
/// (`/console/log`, `/scene`) are decoded and written in our JSON form.
fn body_json(topic: &str, body: &[u8]) -> Option<Value> {
    match super::messages::Topic::from_name(topic) {
        Some(t) if t.is_foxglove() => {
            let m = super::messages::LogMessage::decode(t, body).ok()?;
            serde_json::from_slice(&m.to_json().ok()?).ok()
        }
        _ => serde_json::from_slice(body).ok(),
    }
}

/// Writes the messages of `topic` in `path` to `out`, one row each.
pub fn export_topic(
    path: &Path,
    topic: &str,
    format: ExportFormat,
    out: &mut dyn Write,
) -> anyhow::Result<Exported> {
    let context = || format!("reading log {}", path.display());
    // First pass: the topics, and for CSV the columns in order of first appearance.
    let mut columns: Vec<String> = Vec::new();
    let mut seen: HashSet<String> = HashSet::new();
    let mut not_json = 0u64;
    let matches = |t: &str| t == topic || t.trim_start_matches('/') == topic;
    let probe = read_log_with(path, |m, body| {
        if format != ExportFormat::Csv || !matches(&m.topic) {
            return;
        }
        let Some(v) = body_json(&m.topic, body) else {
            not_json += 1;
            return;
        };
        let mut cells = Vec::new();
        flatten("", &v, &mut cells);
        for (c, _) in cells {
            if seen.insert(c.clone()) {
                columns.push(c);
            }
        }
    })
    .with_context(context)?;
    let name = resolve_topic(&probe, topic)?;
    if not_json > 0 {
        bail!(
            "{}: {not_json} message(s) of {name} are not JSON",
            path.display()
        );
    }
    if format == ExportFormat::Csv {
        let header: Vec<String> = std::iter::once("log_time_ns".to_string())
            .chain(columns.iter().map(|c| cell(c)))
            .collect();
        writeln!(out, "{}", header.join(","))?;
    }
    let index: std::collections::HashMap<&str, usize> = columns
        .iter()
        .enumerate()
        .map(|(i, c)| (c.as_str(), i))
        .collect();
    let mut rows = 0u64;
    let mut write_error: Option<std::io::Error> = None;
    let summary = read_log_with(path, |m, body| {
        if m.topic != name || write_error.is_some() {
            return;
        }
        let r = match format {
            ExportFormat::Csv => {
                let Some(v) = body_json(&m.topic, body) else {
                    return;
                };
                let mut cells = Vec::new();
                flatten("", &v, &mut cells);
                let mut row = vec![String::new(); columns.len()];
                for (c, text) in cells {
                    if let Some(&i) = index.get(c.as_str()) {
                        row[i] = cell(&text);
                    }
                }
                writeln!(out, "{},{}", m.log_time_ns, row.join(","))
            }
            ExportFormat::JsonLines => {
                let message = body_json(&m.topic, body)
                    .unwrap_or_else(|| Value::String(String::from_utf8_lossy(body).into_owned()));
                let line = serde_json::json!({
                    "log_time_ns": m.log_time_ns,
                    "publish_time_ns": m.publish_time_ns,
                    "topic": m.topic,
                    "message": message,
                });
                writeln!(out, "{line}")
            }
        };
        match r {
            Ok(()) => rows += 1,
            Err(e) => write_error = Some(e),
        }
    })
    .with_context(context)?;
    if let Some(e) = write_error {
        return Err(e.into());
    }
    out.flush()?;
    Ok(Exported { rows, summary })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bodies_flatten_to_named_columns_with_times_in_seconds() {
        let v: Value = serde_json::from_str(
            r#"{"timestamp":{"sec":17,"nsec":5},"name":["a","b"],"position":[1.5,-2],"text":"x,\"y\"","n":null}"#,
        )
        .unwrap();
        let mut cells = Vec::new();
        flatten("", &v, &mut cells);
        let get = |c: &str| cells.iter().find(|(k, _)| k == c).map(|(_, v)| v.as_str());
        assert_eq!(cells.len(), 7, "{cells:?}");
        assert_eq!(get("timestamp"), Some("17.000000005"));
        assert_eq!(get("name[1]"), Some("b"));
        assert_eq!(get("position[0]"), Some("1.5"));
        assert_eq!(get("position[1]"), Some("-2"));
        assert_eq!(cell(get("text").unwrap()), "\"x,\"\"y\"\"\"");
        assert_eq!(get("n"), Some(""));
    }
}
