//! Bad input to the log reader: random bytes, and real logs (every chunk compression, many
//! small chunks, several topics) truncated, bit-flipped, with bytes cut out or spliced in.
//! `read_log_bytes` returns a summary or `NotMcap`, never panics, never invents messages;
//! `tests/record_errors.rs` already walks every prefix and single flips of one zstd log.

use pkmctl::record::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, RngSeed};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const WALL: u64 = 1_700_000_000_000_000_000;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(0x3CA9_1A7A),
        ..Config::default()
    }
}

struct Log {
    path: PathBuf,
    bytes: Vec<u8>,
    messages: u64,
}

fn write_log(compression: ChunkCompression, tag: &str) -> Log {
    let dir = std::env::temp_dir().join(format!("pkmctl-badinput-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let options = RecorderOptions {
        compression,
        chunk_size: 600,
        ..RecorderOptions::default()
    };
    let h = Recorder::new(&dir, "3PRRR")
        .options(options)
        .start(WALL)
        .unwrap();
    for i in 0..40u64 {
        let t = WALL + i * 1_000_000;
        h.log(
            t,
            LogMsg::new(t, LogLevel::Info, "badinput", format!("line {i}")),
        )
        .unwrap();
        h.log(
            t,
            CanFrameMsg::new(
                t,
                0x181 + (i as u32 % 6),
                8,
                &i.to_le_bytes(),
                CanFrameKind::Data,
                Direction::Rx,
            ),
        )
        .unwrap();
        if i % 10 == 9 {
            h.log(t, FaultMsg::plain(t, "delta2", 0x8611, "following error"))
                .unwrap();
            h.flush_sync().unwrap();
        }
    }
    let path = h.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let full = read_log_bytes(&path, &bytes).unwrap();
    assert!(full.complete, "{:?}", full.truncated);
    assert_eq!(full.decode_errors, 0);
    Log {
        path,
        messages: full.message_count,
        bytes,
    }
}

fn logs() -> &'static [Log; 3] {
    static LOGS: OnceLock<[Log; 3]> = OnceLock::new();
    LOGS.get_or_init(|| {
        [
            write_log(ChunkCompression::None, "none"),
            write_log(ChunkCompression::Zstd, "zstd"),
            write_log(ChunkCompression::Lz4, "lz4"),
        ]
    })
}

/// Read damaged bytes: a summary with no more messages than the original, or `NotMcap`.
fn read_damaged(path: &Path, bytes: &[u8], at_most: u64) -> Result<(), TestCaseError> {
    match read_log_bytes(path, bytes) {
        Ok(s) => {
            prop_assert!(
                s.message_count <= at_most,
                "{} > {at_most}",
                s.message_count
            );
            prop_assert_eq!(s.messages.len() as u64, s.message_count);
            prop_assert!(s.decode_errors <= s.message_count);
            if let (Some(a), Some(b)) = (s.start_ns, s.end_ns) {
                prop_assert!(a <= b);
            }
            let _ = report(&s);
        }
        Err(ReadError::NotMcap { path: p }) => {
            prop_assert_eq!(p.as_path(), path);
            prop_assert!(bytes.len() < 8 || bytes[..8] != bytes_of_magic()[..]);
        }
        Err(e) => prop_assert!(false, "unexpected error {e}"),
    }
    Ok(())
}

fn bytes_of_magic() -> [u8; 8] {
    *b"\x89MCAP0\r\n"
}

#[test]
fn the_logs_under_test_have_several_chunks_and_every_message() {
    for l in logs() {
        assert_eq!(l.messages, 40 * 2 + 4);
        assert!(l.bytes.len() > 3000, "{} bytes", l.bytes.len());
    }
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn random_bytes_are_not_mcap_or_read_as_an_empty_log(
        b in proptest::collection::vec(any::<u8>(), 0..2048),
        magic in any::<bool>(),
    ) {
        let mut bytes = if magic { bytes_of_magic().to_vec() } else { Vec::new() };
        bytes.extend(b);
        read_damaged(Path::new("random.mcap"), &bytes, 0)?;
    }

    #[test]
    fn truncated_and_bit_flipped_logs_read_without_panicking(
        which in 0usize..3,
        cut in any::<prop::sample::Index>(),
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..8), 0..6),
    ) {
        let l = &logs()[which];
        let mut bytes = l.bytes[..cut.index(l.bytes.len() + 1)].to_vec();
        for (at, bit) in flips {
            if !bytes.is_empty() {
                let i = at.index(bytes.len());
                bytes[i] ^= 1 << bit;
            }
        }
        read_damaged(&l.path, &bytes, l.messages)?;
    }

    #[test]
    fn logs_with_bytes_cut_out_or_spliced_in_read_without_panicking(
        which in 0usize..3,
        at in any::<prop::sample::Index>(),
        cut in 0usize..64,
        splice in proptest::collection::vec(any::<u8>(), 0..64),
        copy_from in any::<prop::sample::Index>(),
    ) {
        let l = &logs()[which];
        let n = l.bytes.len();
        let a = at.index(n);
        let b = (a + cut).min(n);
        let mut bytes = l.bytes[..a].to_vec();
        bytes.extend(&splice);
        // sometimes a piece of the log itself (a record header from elsewhere)
        let c = copy_from.index(n);
        bytes.extend(&l.bytes[c..(c + cut).min(n)]);
        bytes.extend(&l.bytes[b..]);
        // spliced-in copies of records may duplicate messages, but never more than the pieces hold
        read_damaged(&l.path, &bytes, 2 * l.messages)?;
    }

    #[test]
    fn a_huge_length_field_is_refused_without_a_huge_allocation(
        which in 0usize..3,
        at in any::<prop::sample::Index>(),
        len in prop_oneof![Just(u64::MAX), Just(1u64 << 40), Just(64u64 << 20), any::<u64>()],
    ) {
        // overwrite the 8-byte length after some opcode byte with a huge value
        let l = &logs()[which];
        let mut bytes = l.bytes.clone();
        let i = 8 + at.index(bytes.len() - 17);
        bytes[i + 1..i + 9].copy_from_slice(&len.to_le_bytes());
        read_damaged(&l.path, &bytes, l.messages)?;
    }
}
