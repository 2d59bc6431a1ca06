//! A session log with damage: a flipped byte in a chunk, a damaged record length, a lost
//! summary. `pkmctl log` skips what it cannot read, says where and how much, goes on with the
//! rest and exits non-zero; the Python `mcap` package, on the undamaged file, is the
//! independent count of what there was. Also: a file that is not MCAP is refused from its
//! first bytes (`/dev/zero`), and one topic exports as CSV or JSON lines.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use pkmctl::record::*;
use serde_json::Value;

#[path = "interop/python.rs"]
mod python;

/// The README's quickstart: plan the 3PRRR, connect, home, jog, execute.
const QUICKSTART: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/profiles/scripts/quickstart.pkm"
);

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-damage-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A quickstart log (`pkmctl run` on the simulated rig), made once, with what Python's `mcap`
/// reads of it.
struct SessionLog {
    path: PathBuf,
    bytes: Vec<u8>,
    python: Value,
}

fn session_log() -> &'static SessionLog {
    static LOG: OnceLock<SessionLog> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = temp_dir("session");
        let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
            .args(["run", "--log-dir"])
            .arg(dir.join("logs"))
            .arg(QUICKSTART)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let path = std::fs::read_dir(dir.join("logs"))
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| p.extension().is_some_and(|x| x == "mcap"))
            .expect("a session log");
        let python = python::read_mcap(&path, &["--chunks"]);
        assert_eq!(python["complete"], true, "{python}");
        SessionLog {
            bytes: std::fs::read(&path).unwrap(),
            path,
            python,
        }
    })
}

impl SessionLog {
    fn total(&self) -> u64 {
        self.python["message_count"].as_u64().unwrap()
    }

    /// (offset, length) of every chunk, from Python's reading of the summary.
    fn chunks(&self) -> Vec<(u64, u64)> {
        self.python["summary"]["chunks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| (c["offset"].as_u64().unwrap(), c["length"].as_u64().unwrap()))
            .collect()
    }

    /// The log with `f` applied, written beside the original.
    fn damaged(&self, name: &str, f: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
        let mut bytes = self.bytes.clone();
        f(&mut bytes);
        let path = self.path.with_file_name(format!("{name}.mcap"));
        std::fs::write(&path, bytes).unwrap();
        path
    }
}

fn pkmctl_log(args: &[&str], file: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pkmctl"))
        .arg("log")
        .arg(file)
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_session_log_reads_whole_and_undamaged() {
    let log = session_log();
    let s = read_log(&log.path).unwrap();
    assert!(s.complete);
    assert!(!s.is_damaged());
    assert_eq!(s.message_count, log.total());
    assert_eq!(s.messages_expected, Some(log.total()));
    assert_eq!(s.messages_lost(), Some(0));
    assert_eq!(s.chunks, log.chunks().len() as u64);
    assert!(log.chunks().len() >= 5, "{} chunks", log.chunks().len());
    let (code, out, err) = pkmctl_log(&[], &log.path);
    assert_eq!(code, 0, "{out}{err}");
    assert!(!out.contains("damaged"), "{out}");
}

#[test]
fn a_flipped_byte_in_any_chunk_loses_that_chunk_only() {
    let log = session_log();
    let total = log.total();
    let chunks = log.chunks();
    for (i, &(offset, length)) in chunks.iter().enumerate() {
        // A byte in the middle of the compressed records (past the chunk's own header).
        let at = (offset + 9 + 40 + (length - 49) / 2) as usize;
        let mut bytes = log.bytes.clone();
        bytes[at] ^= 0x5A;
        let s = read_log_bytes(&log.path, &bytes).unwrap();
        assert!(s.complete, "chunk {i}");
        assert_eq!(s.damage.len(), 1, "chunk {i}: {:?}", s.damage);
        let d = &s.damage[0];
        assert_eq!(d.chunk, Some(i as u64 + 1), "{d:?}");
        assert_eq!(d.offset, offset);
        assert_eq!(d.skipped_bytes, length);
        assert_eq!(s.chunks, chunks.len() as u64, "every later chunk is read");
        // What was read plus what the message index says was lost is everything.
        let lost = d.messages_lost.unwrap();
        assert_eq!(s.message_count + lost, total, "chunk {i}");
        assert_eq!(s.messages_lost(), Some(lost));
    }
}

#[test]
fn pkmctl_log_of_a_damaged_chunk_reads_nine_tenths_and_exits_non_zero() {
    let log = session_log();
    let chunks = log.chunks();
    let (offset, length) = chunks[chunks.len() / 2];
    let path = log.damaged("middle-chunk", |b| {
        b[(offset + length - 20) as usize] ^= 0x01;
    });
    let (code, out, err) = pkmctl_log(&[], &path);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("damaged"), "{err}");
    let s = read_log(&path).unwrap();
    let total = log.total();
    assert!(
        s.message_count * 10 >= total * 9,
        "read {} of {total}",
        s.message_count
    );
    let chunk_no = chunks.len() / 2 + 1;
    assert!(
        out.contains(&format!("chunk {chunk_no} of {}", chunks.len())),
        "{out}"
    );
    assert!(
        out.contains(&format!("messages  {}", s.message_count)),
        "{out}"
    );
    // The JSON report says the same.
    let (code, out, _) = pkmctl_log(&["--json"], &path);
    assert_eq!(code, 1);
    let j: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["message_count"], s.message_count);
    assert_eq!(j["messages_lost"], total - s.message_count);
    assert_eq!(j["damage"][0]["chunk"], chunk_no);
}

#[test]
fn a_damaged_record_length_is_passed_by_the_index_or_by_scanning() {
    let log = session_log();
    let chunks = log.chunks();
    let total = log.total();
    let (offset, length) = chunks[2];
    let bad_length = |b: &mut Vec<u8>| b[offset as usize + 6] ^= 0x10;
    // With the summary: the chunk index names the next chunk.
    let indexed = log.damaged("bad-length", bad_length);
    let s = read_log(&indexed).unwrap();
    assert_eq!(s.damage.len(), 1, "{:?}", s.damage);
    assert_eq!(s.damage[0].offset, offset);
    assert!(s.damage[0].skipped_bytes >= length, "{:?}", s.damage);
    assert!(s.complete);
    assert_eq!(s.chunks, chunks.len() as u64 - 1);
    let lost = s.messages_lost().unwrap();
    assert!(lost > 0 && s.message_count + lost == total);

    // Without it (the file cut before its summary, as a killed writer leaves it): found by
    // scanning for the next record that parses whole.
    let data_end = log.python["summary"]["chunks"]
        .as_array()
        .unwrap()
        .last()
        .map(|c| c["offset"].as_u64().unwrap() + c["length"].as_u64().unwrap())
        .unwrap();
    let scanned = log.damaged("bad-length-no-summary", |b| {
        bad_length(b);
        b.truncate(data_end as usize);
    });
    let t = read_log(&scanned).unwrap();
    assert!(!t.complete);
    assert_eq!(t.damage.len(), 1, "{:?}", t.damage);
    assert_eq!(t.damage[0].offset, offset);
    assert_eq!(t.chunks, chunks.len() as u64 - 1, "every later chunk found");
    // The bytes skipped run to the next chunk (the message indexes between are skipped too).
    let next = chunks[3].0;
    assert_eq!(t.damage[0].offset + t.damage[0].skipped_bytes, next);
    assert_eq!(t.message_count, s.message_count);
}

#[test]
fn a_file_that_is_not_mcap_is_refused_from_its_first_bytes() {
    // /dev/zero never ends: reading it whole would never return.
    let e = read_log(Path::new("/dev/zero")).unwrap_err();
    assert!(matches!(e, ReadError::NotMcap { .. }), "{e}");
    let (code, _, err) = pkmctl_log(&[], Path::new("/dev/zero"));
    assert_eq!(code, 1);
    assert!(err.contains("not an MCAP file"), "{err}");
}

#[test]
fn one_topic_exports_as_csv_and_json_lines_with_every_message() {
    let log = session_log();
    let want = log.python["topics"]["/joint_state"]["count"]
        .as_u64()
        .unwrap();
    assert!(want > 10);
    let (code, csv, err) = pkmctl_log(&["--topic", "/joint_state", "--csv"], &log.path);
    assert_eq!(code, 0, "{err}");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "log_time_ns");
    for col in [
        "timestamp",
        "name[0]",
        "position[0]",
        "effort[5]",
        "current[2]",
    ] {
        assert!(header.contains(&col), "{col} missing from {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, want);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let pos = header.iter().position(|c| *c == "position[1]").unwrap();
    assert!(rows.iter().all(|r| r[pos].parse::<f64>().is_ok()));

    let (code, jl, _) = pkmctl_log(&["--topic", "joint_state", "--json"], &log.path);
    assert_eq!(code, 0);
    let objs: Vec<Value> = jl
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len() as u64, want);
    assert_eq!(objs[0]["topic"], "/joint_state");
    assert_eq!(objs[0]["message"]["name"][0], "theta1");

    let (code, _, err) = pkmctl_log(&["--topic", "/nope", "--csv"], &log.path);
    assert_eq!(code, 1);
    assert!(
        err.contains("no topic /nope") && err.contains("/joint_state"),
        "{err}"
    );
}
