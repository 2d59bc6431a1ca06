//! Map a field path or a byte span back to a line and column of the source text.

use super::ConfigError;
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

/// 1-based line and column of byte offset `offset` in `src`.
pub fn line_col(src: &str, offset: usize) -> Location {
    let offset = offset.min(src.len());
    let before = &src.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = src[line_start..offset].chars().count() + 1;
    Location { line, column }
}

pub(crate) fn from_toml_error(src: &str, file: &Path, e: &toml::de::Error) -> ConfigError {
    let (loc, field) = match e.span() {
        Some(span) => (
            line_col(src, span.start),
            // The span covers the offending key, value or table: name it by its whole path.
            path_at(src, span.start).unwrap_or_default(),
        ),
        None => (Location { line: 1, column: 1 }, String::new()),
    };
    ConfigError {
        file: file.to_path_buf(),
        line: loc.line,
        column: loc.column,
        field,
        message: e.message().trim().replace('\n', " "),
    }
}

/// The dotted path (`bus.ipm_record_ms`, `axis[3].direction`, `geometry.stroke_m[1]`) of the
/// key or value at byte `offset` of `src`.
fn path_at(src: &str, offset: usize) -> Option<String> {
    let doc = toml_edit::Document::parse(src).ok()?;
    path_in_table(doc.as_table(), offset, "")
}

fn path_in_table(t: &toml_edit::Table, offset: usize, prefix: &str) -> Option<String> {
    let hit = |span: Option<std::ops::Range<usize>>| span.is_some_and(|s| s.contains(&offset));
    for (key, item) in t.iter() {
        let path = if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        };
        if hit(t.key(key).and_then(|k| k.span())) {
            return Some(path);
        }
        let found = match item {
            toml_edit::Item::Table(t) => path_in_table(t, offset, &path),
            toml_edit::Item::ArrayOfTables(a) => a.iter().enumerate().find_map(|(i, t)| {
                let path = format!("{path}[{i}]");
                if hit(t.span()) {
                    Some(path)
                } else {
                    path_in_table(t, offset, &path)
                }
            }),
            toml_edit::Item::Value(v) if hit(v.span()) => Some(match v {
                toml_edit::Value::Array(a) => a
                    .iter()
                    .position(|e| hit(e.span()))
                    .map_or(path.clone(), |i| format!("{path}[{i}]")),
                _ => path,
            }),
            _ => None,
        };
        if found.is_some() {
            return found;
        }
    }
    None
}

/// Locate a dotted field path such as `geometry.stroke_m[1]` or `axis[2].node_id`.
/// Falls back to the deepest part of the path that exists.
pub(crate) fn at_field(src: &str, file: &Path, field: &str, message: String) -> ConfigError {
    let offset = span_of(src, field).unwrap_or(0);
    let loc = line_col(src, offset);
    ConfigError {
        file: file.to_path_buf(),
        line: loc.line,
        column: loc.column,
        field: field.to_string(),
        message,
    }
}

fn span_of(src: &str, field: &str) -> Option<usize> {
    let doc = toml_edit::Document::parse(src).ok()?;
    let mut item: &toml_edit::Item = doc.as_item();
    let mut best: Option<usize> = None;
    for part in field.split('.') {
        let (key, indices) = split_indices(part);
        let next = item.get(key)?;
        // Point at the key itself where we can (a value's span starts after `=`).
        best = key_span(item, key)
            .or_else(|| next.span().map(|s| s.start))
            .or(best);
        item = next;
        if let Some(&idx) = indices.first() {
            match item {
                toml_edit::Item::ArrayOfTables(a) => {
                    let t = a.get(idx)?;
                    best = t.span().map(|s| s.start).or(best);
                    // Sub-keys are looked up in this table.
                    return descend_table(t, field, part, best);
                }
                toml_edit::Item::Value(toml_edit::Value::Array(a)) => {
                    let v = a.get(idx)?;
                    best = v.span().map(|s| s.start).or(best);
                    return best;
                }
                _ => return best,
            }
        }
    }
    best
}

fn descend_table(
    t: &toml_edit::Table,
    field: &str,
    part: &str,
    best: Option<usize>,
) -> Option<usize> {
    let rest = field
        .split_once(part)
        .map(|(_, r)| r.trim_start_matches('.'));
    match rest {
        Some(r) if !r.is_empty() => {
            let key = r.split(['.', '[']).next().unwrap_or(r);
            t.key(key)
                .and_then(|k| k.span())
                .map(|s| s.start)
                .or_else(|| t.get(key).and_then(|i| i.span()).map(|s| s.start))
                .or(best)
        }
        _ => best,
    }
}

fn key_span(item: &toml_edit::Item, key: &str) -> Option<usize> {
    match item {
        toml_edit::Item::Table(t) => t.key(key).and_then(|k| k.span()).map(|s| s.start),
        toml_edit::Item::Value(toml_edit::Value::InlineTable(t)) => {
            t.key(key).and_then(|k| k.span()).map(|s| s.start)
        }
        _ => None,
    }
}

fn split_indices(part: &str) -> (&str, Vec<usize>) {
    match part.find('[') {
        None => (part, Vec::new()),
        Some(p) => {
            let key = &part[..p];
            let idx = part[p..]
                .split(['[', ']'])
                .filter(|s| !s.is_empty())
                .filter_map(|s| s.parse().ok())
                .collect();
            (key, idx)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        let src = "a = 1\nbb = 2\n";
        assert_eq!(line_col(src, 0), Location { line: 1, column: 1 });
        assert_eq!(line_col(src, 6), Location { line: 2, column: 1 });
        assert_eq!(line_col(src, 11), Location { line: 2, column: 6 });
    }

    #[test]
    fn locates_nested_and_indexed_fields() {
        let src = "[geometry]\nlink1_m = 0.1\nstroke_m = [-0.3, 0.3]\n\n[[axis]]\nname = \"a\"\n[[axis]]\nnode_id = 9\n";
        let e = at_field(src, Path::new("p.toml"), "geometry.link1_m", "x".into());
        assert_eq!((e.line, e.column), (2, 1));
        let e = at_field(src, Path::new("p.toml"), "geometry.stroke_m[1]", "x".into());
        assert_eq!((e.line, e.column), (3, 19));
        let e = at_field(src, Path::new("p.toml"), "axis[1].node_id", "x".into());
        assert_eq!((e.line, e.column), (8, 1));
    }
}
