//! Errors are values: an unwritable directory, a failing disk, damaged files.

use std::path::Path;

use pkmctl::record::*;

const WALL: u64 = 1_700_000_000_000_000_000;

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pkmctl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn an_unwritable_log_directory_is_an_error_naming_the_path() {
    // A directory below a regular file cannot be created, even by root.
    let dir = temp_dir("unwritable");
    let blocker = dir.join("not-a-dir");
    std::fs::write(&blocker, b"").unwrap();
    let logs = blocker.join("logs");
    let err = Recorder::new(&logs, "3PRRR").start(WALL).unwrap_err();
    assert!(
        matches!(err, RecordError::CreateDir { ref path, .. } if *path == logs),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(text.contains("cannot create log directory"), "{text}");
    assert!(text.contains(&logs.display().to_string()), "{text}");

    let err = Recorder::start_at(&blocker.join("x.mcap"), RecorderOptions::default()).unwrap_err();
    assert!(err.to_string().contains("x.mcap"), "{err}");
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_sets_a_failed_status_and_never_panics_or_blocks() {
    // Every write to /dev/full fails with ENOSPC.
    let h = Recorder::start_at(Path::new("/dev/full"), RecorderOptions::default()).unwrap();
    for i in 0..100 {
        let _ = h.log(WALL + i, LogMsg::new(WALL + i, LogLevel::Info, "t", "lost"));
    }
    let err = h.flush_sync().unwrap_err();
    assert!(matches!(err, RecordError::Write(_)), "{err:?}");
    assert!(err.to_string().contains("/dev/full"), "{err}");
    let st = h.status();
    let RecorderState::Failed(e) = &st.state else {
        panic!("{st:?}")
    };
    assert_eq!(e.path, Path::new("/dev/full"));
    assert!(e.message.to_lowercase().contains("space"), "{}", e.message);
    assert_eq!(st.written, 0);
    assert!(h.finish().is_err());
    // Still accepts (and drops) messages without blocking.
    h.flush();
    let _ = h.log(WALL, LogMsg::new(WALL, LogLevel::Info, "t", "after"));
}

#[test]
fn reading_a_missing_or_foreign_file_is_a_clear_error() {
    let dir = temp_dir("foreign");
    let missing = dir.join("missing.mcap");
    let err = read_log(&missing).unwrap_err();
    assert!(err.to_string().contains("missing.mcap"), "{err}");
    let foreign = dir.join("notes.txt");
    std::fs::write(&foreign, b"not a log at all").unwrap();
    let err = read_log(&foreign).unwrap_err();
    assert!(err.to_string().contains("not an MCAP file"), "{err}");
    assert!(log_command(&foreign, false).is_err());
}

#[test]
fn every_prefix_and_every_damaged_byte_of_a_log_reads_without_panicking() {
    let dir = temp_dir("prefixes");
    let h = Recorder::new(&dir, "3PRRR").start(WALL).unwrap();
    for i in 0..20 {
        h.log(
            WALL + i,
            LogMsg::new(WALL + i, LogLevel::Info, "t", format!("m{i}")),
        )
        .unwrap();
        if i % 5 == 4 {
            h.flush_sync().unwrap();
        }
    }
    let path = h.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let full = read_log_bytes(&path, &bytes).unwrap();
    assert!(full.complete);
    assert_eq!(full.message_count, 20);

    let mut last = 0;
    for n in 8..bytes.len() {
        let s = read_log_bytes(&path, &bytes[..n]).unwrap();
        assert!(!s.complete, "prefix {n} is not complete");
        assert!(s.message_count >= last, "prefix {n} lost messages");
        last = s.message_count;
        let _ = report(&s);
    }
    assert_eq!(
        last, 20,
        "all chunks are complete before the summary starts"
    );

    for at in (8..bytes.len()).step_by(7) {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x5a;
        let s = read_log_bytes(&path, &damaged).unwrap();
        assert!(s.message_count <= 20);
        let _ = report(&s);
    }
}
