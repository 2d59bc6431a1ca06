//! The layers of docs/ARCHITECTURE.md, held: every `crate::<folder>` path in a folder of src/
//! (in `use` lines, grouped `use crate::{a, b}` and inline paths alike, comments and strings
//! aside) must name a folder that folder may import. A new folder, or a folder that is gone,
//! must be entered in (or taken out of) the table below, so the table and the tree stay one.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Who may import whom (besides itself). `*` is the top layer: it may import anything.
/// Keep in step with docs/ARCHITECTURE.md.
const ALLOWED: &[(&str, &[&str])] = &[
    // The protocol layers and the configuration they are named in.
    ("can", &[]),
    ("canopen", &["can"]),
    // The profile names the bus URI form and the drive family it configures; neither of
    // those leaf types knows anything of ours above them.
    ("profile", &["can", "canopen"]),
    // The physics, pure.
    ("model", &["profile"]),
    ("resolve", &["model", "profile"]),
    ("plan", &["resolve", "model", "profile"]),
    // Logs stand alone.
    ("record", &[]),
    // The simulated rig: drives speaking CANopen on the simulated bus, moving the model.
    ("sim", &["can", "canopen", "model", "profile"]),
    // The rig: drives on a bus, executing checked plans. It never knows the simulator.
    ("rig", &["can", "canopen", "plan", "model", "profile"]),
    // The operator state machine: no bus, no simulator, no protocol.
    (
        "console",
        &["rig", "plan", "record", "resolve", "model", "profile"],
    ),
    // The faces of the console.
    ("script", &["console", "plan", "model", "profile"]),
    ("tui", &["console", "plan", "resolve", "model", "profile"]),
    // The top layer: the wiring of bus URIs into rigs, and the harness (benches, fault
    // campaign). Nothing below imports them.
    (
        "wiring",
        &["can", "sim", "rig", "console", "model", "profile"],
    ),
    ("bench", &["*"]),
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The top-level modules of the library: the folders of src/ and its single-file modules
/// (`wiring.rs`), without the crate roots and the binary's `cli`.
fn modules() -> BTreeMap<String, Vec<PathBuf>> {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(src()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        if path.is_dir() {
            if name == "cli" {
                continue; // the binary's front end: it sees the library as `pkmctl::`
            }
            let mut files = Vec::new();
            collect(&path, &mut files);
            out.insert(name, files);
        } else if path.extension().is_some_and(|e| e == "rs")
            && !matches!(name.as_str(), "lib" | "main")
        {
            out.insert(name, vec![path]);
        }
    }
    out
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            collect(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The source without comments and string or char literals (so `"crate::x"` in a message or
/// a doc line that names a path does not count).
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let mut depth = 0;
                while i < b.len() {
                    if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                        depth += 1;
                        i += 2;
                    } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        i += 1;
                    }
                }
            }
            b'r' if matches!(b.get(i + 1), Some(b'"' | b'#'))
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) =>
            {
                // A raw string: r"..." or r#"..."#.
                let mut j = i + 1;
                let mut hashes = 0;
                while b.get(j) == Some(&b'#') {
                    hashes += 1;
                    j += 1;
                }
                if b.get(j) != Some(&b'"') {
                    out.push('r');
                    i += 1;
                    continue;
                }
                j += 1;
                loop {
                    if j >= b.len() {
                        break;
                    }
                    if b[j] == b'"'
                        && b[j + 1..]
                            .iter()
                            .take(hashes)
                            .filter(|&&c| c == b'#')
                            .count()
                            == hashes
                    {
                        j += 1 + hashes;
                        break;
                    }
                    j += 1;
                }
                out.push_str("\"\"");
                i = j;
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
                i += 1;
                out.push_str("\"\"");
            }
            b'\'' => {
                // A char literal ('x', '\n', '\u{1F}'), or a lifetime ('a): keep lifetimes.
                let close = if b.get(i + 1) == Some(&b'\\') {
                    b[i + 2..]
                        .iter()
                        .position(|&c| c == b'\'')
                        .map(|p| i + 2 + p)
                } else if b.get(i + 2) == Some(&b'\'') {
                    Some(i + 2)
                } else {
                    None
                };
                match close {
                    Some(c) => {
                        out.push_str("' '");
                        i = c + 1;
                    }
                    None => {
                        out.push('\'');
                        i += 1;
                    }
                }
            }
            c => {
                out.push(c as char);
                i += 1;
            }
        }
    }
    out
}

/// The top-level modules a piece of code names through `crate::`.
fn imports(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(p) = rest.find("crate::") {
        let before = rest[..p].chars().next_back();
        rest = &rest[p + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // `pkmctl_crate::` or the like
        }
        let rest_trim = rest.trim_start();
        if let Some(group) = rest_trim.strip_prefix('{') {
            // `crate::{a::X, b, c::{..}}`: the first segment of every item at depth 1.
            let mut depth = 1;
            let mut item_start = true;
            for (k, ch) in group.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            rest = &group[k..];
                            break;
                        }
                    }
                    ',' if depth == 1 => item_start = true,
                    c if item_start && depth == 1 && (c.is_alphabetic() || c == '_') => {
                        let name: String = group[k..]
                            .chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect();
                        out.insert(name);
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn every_module_imports_only_the_layers_its_row_allows() {
    let table: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let modules = modules();
    let mut problems = Vec::new();
    for name in modules.keys() {
        if !table.contains_key(name.as_str()) {
            problems.push(format!(
                "src/{name} is not in the layer table of tests/architecture.rs (and docs/ARCHITECTURE.md)"
            ));
        }
    }
    for name in table.keys() {
        if !modules.contains_key(*name) {
            problems.push(format!(
                "the layer table names `{name}`, which src/ no longer has"
            ));
        }
    }
    for (name, files) in &modules {
        let Some(allowed) = table.get(name.as_str()) else {
            continue;
        };
        if allowed.contains(&"*") {
            continue;
        }
        for file in files {
            let text = std::fs::read_to_string(file).unwrap();
            for used in imports(&code_only(&text)) {
                if used == *name || !modules.contains_key(&used) {
                    continue; // itself, or not a module of ours (`crate::Something` re-export)
                }
                if !allowed.contains(&used.as_str()) {
                    problems.push(format!(
                        "{} imports crate::{used}, which `{name}` may not (allowed: {})",
                        file.strip_prefix(src().parent().unwrap())
                            .unwrap()
                            .display(),
                        if allowed.is_empty() {
                            "nothing of ours".to_string()
                        } else {
                            allowed.join(", ")
                        }
                    ));
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_harness_is_imported_by_nothing_below_it() {
    // Redundant with the table (no row but the top layer's allows them), said on its own
    // because it is the rule most easily broken: a test seam that imports the campaign.
    let modules = modules();
    let harness = ["bench"];
    for (name, files) in &modules {
        if harness.contains(&name.as_str()) || name == "wiring" {
            continue;
        }
        for file in files {
            let used = imports(&code_only(&std::fs::read_to_string(file).unwrap()));
            for h in harness {
                assert!(
                    !used.contains(h),
                    "{} imports the harness crate::{h}",
                    file.display()
                );
            }
        }
    }
}

#[test]
fn the_import_reader_sees_grouped_inline_and_ignores_comments_and_strings() {
    let code = code_only(
        "use crate::{can::Frame, model::{A, B}, sim};\n\
         // use crate::tui::X;\n\
         /* crate::record */\n\
         let s = \"crate::bench\"; let r = r#\"crate::faults\"#; let c = '\\'';\n\
         fn f<'a>(x: &'a u8) { crate::rig::connect(); }\n",
    );
    let got: Vec<String> = imports(&code).into_iter().collect();
    assert_eq!(got, ["can", "model", "rig", "sim"]);
}
