//! MCAP import errors: truncated files, flipped bytes (CRCs), CDR messages whose string runs
//! past the end, unknown encapsulations. Each is an error naming the channel and message index
//! (or the file byte reached), and nothing is stored, through the library and the CLI binary.

use crate::mcap_util;

use std::io::Cursor;
use std::path::Path;
use std::process::{Command, Output};

use magcal::telemetry::mcap::{McapError, McapOptions, read_mcap};
use mcap::{Compression, McapError as CrateError};
use mcap_util::*;

fn read(bytes: &[u8]) -> Result<magcal::telemetry::mcap::McapContents, McapError> {
    read_mcap(Cursor::new(bytes), &McapOptions::default())
}

fn small_files() -> Vec<(&'static str, Vec<u8>)> {
    let t0 = 1_700_000_000_000_000_000;
    let msgs = ros2_series(3, t0, false);
    vec![
        (
            "zstd",
            write_mcap(
                ros2_options(Some(Compression::Zstd)),
                &[ros2_channel("/mag")],
                &msgs,
            ),
        ),
        (
            "lz4",
            write_mcap(
                ros2_options(Some(Compression::Lz4)),
                &[ros2_channel("/mag")],
                &msgs,
            ),
        ),
        (
            "uncompressed chunks",
            write_mcap(ros2_options(None), &[ros2_channel("/mag")], &msgs),
        ),
        (
            "unchunked",
            write_mcap(
                ros2_options(None).use_chunks(false),
                &[ros2_channel("/mag")],
                &msgs,
            ),
        ),
        (
            "python lz4",
            std::fs::read(fixture("ros2_magneticfield_lz4.mcap")).unwrap(),
        ),
    ]
}

#[test]
fn every_truncation_is_an_error() {
    for (name, bytes) in small_files() {
        assert!(read(&bytes).is_ok(), "{name}");
        for cut in 0..bytes.len() {
            let e = match read(&bytes[..cut]) {
                Ok(_) => panic!("{name}: a file cut at byte {cut} was accepted"),
                Err(e) => e,
            };
            if cut >= 8 {
                assert!(
                    matches!(e, McapError::Format { source: CrateError::UnexpectedEof, offset, .. } if offset == cut as u64),
                    "{name} cut at {cut}: {e}"
                );
            }
        }
    }
    // The error says how far the file was read and which message was read last.
    let bytes = &small_files()[3].1;
    let e = read(&bytes[..bytes.len() - 40]).unwrap_err().to_string();
    assert!(
        e.contains("MCAP file ended in the middle of a record"),
        "{e}"
    );
    assert!(
        e.contains(&format!("input read up to byte {}", bytes.len() - 40)),
        "{e}"
    );
    assert!(
        e.contains("last message read: channel \"/mag\" (id 1), message 2"),
        "{e}"
    );
}

/// The byte range of the (compressed) records of the first chunk record of a file.
fn chunk_records(bytes: &[u8]) -> std::ops::Range<usize> {
    let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    let mut at = 8;
    while bytes[at] != 0x06 {
        at += 9 + u64_at(at + 1);
    }
    // opcode, length, start and end time, uncompressed size, CRC, compression, compressed size.
    let compression_len = u32::from_le_bytes(bytes[at + 37..at + 41].try_into().unwrap()) as usize;
    let size_at = at + 41 + compression_len;
    size_at + 8..size_at + 8 + u64_at(size_at)
}

#[test]
fn every_flipped_byte_is_an_error() {
    for (name, bytes) in small_files() {
        // The Python writer leaves the data section CRC at 0 (not computed), so only its
        // chunk (covered by the chunk CRC) and its summary are protected; a flip elsewhere
        // (header, message index) may be accepted, but must not panic.
        let protected: Box<dyn Fn(usize) -> bool> = if name.starts_with("python") {
            let chunk = chunk_records(&bytes);
            assert!(chunk.len() > 500, "{chunk:?}");
            let summary_start = u64::from_le_bytes(
                bytes[bytes.len() - 28..bytes.len() - 20]
                    .try_into()
                    .unwrap(),
            ) as usize;
            Box::new(move |at| chunk.contains(&at) || at >= summary_start)
        } else {
            Box::new(|_| true)
        };
        // A flip in compressed data may decode to the very same records (an LZ4 match offset
        // of 0 copies the zeroed output buffer, like offset 1 over zeros): accepted only then.
        let compressed = name.contains("lz4") || name.contains("zstd");
        let good = read(&bytes).unwrap();
        for at in 0..bytes.len() {
            for mask in [0x01u8, 0x80] {
                let mut bad = bytes.clone();
                bad[at] ^= mask;
                if let Ok(contents) = read(&bad) {
                    assert!(
                        !protected(at) || (compressed && contents == good),
                        "{name}: byte {at} ^ {mask:#04x} was accepted"
                    );
                }
            }
        }
    }
}

/// Where `needle` starts in `haystack` (once).
fn find(haystack: &[u8], needle: &[u8]) -> usize {
    let hits: Vec<usize> = haystack
        .windows(needle.len())
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(i, _)| i)
        .collect();
    assert_eq!(hits.len(), 1, "needle found {} times", hits.len());
    hits[0]
}

#[test]
fn bad_crcs_are_named() {
    let t0 = 1_700_000_000_000_000_000;
    let msgs = ros2_series(5, t0, false);
    let x3 = (2e-5f64 + 3.0 * 1e-9).to_le_bytes();
    let chunked = write_mcap(ros2_options(None), &[ros2_channel("/mag")], &msgs);
    let mut bad = chunked.clone();
    bad[find(&chunked, &x3) + 7] ^= 0x04;
    let e = read(&bad).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Format {
                source: CrateError::BadChunkCrc { .. },
                ..
            }
        ),
        "{e}"
    );
    // The chunk is checked before any of its messages is used.
    assert!(e.to_string().contains("no message read before"), "{e}");

    let unchunked = write_mcap(
        ros2_options(None).use_chunks(false),
        &[ros2_channel("/mag")],
        &msgs,
    );
    let mut bad = unchunked.clone();
    bad[find(&unchunked, &x3) + 7] ^= 0x04;
    let e = read(&bad).unwrap_err();
    assert!(
        matches!(
            e,
            McapError::Format {
                source: CrateError::BadDataCrc { .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("Data section CRC failed"), "{e}");
}

fn with_bad_message(index: usize, corrupt: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
    let t0 = 1_700_000_000_000_000_000;
    let mut msgs = ros2_series(6, t0, false);
    corrupt(&mut msgs[index].data);
    write_mcap(
        ros2_options(Some(Compression::Zstd)),
        &[ros2_channel("/mag")],
        &msgs,
    )
}

/// frame_id "mag": its length field is bytes 12..16 of the message.
fn long_string(data: &mut [u8]) {
    data[12..16].copy_from_slice(&1000u32.to_le_bytes());
}

fn unknown_encapsulation(data: &mut [u8]) {
    data[1] = 0x03;
}

#[test]
fn bad_cdr_messages_name_channel_and_index() {
    let e = read(&with_bad_message(2, |d| long_string(d))).unwrap_err();
    assert!(
        matches!(&e, McapError::Message { at, .. } if at.index == 2 && at.topic == "/mag"),
        "{e}"
    );
    let text = e.to_string();
    assert!(text.starts_with("channel \"/mag\" (id 1), message 2 (log time 1700000000020000000 ns): CDR string header.frame_id at byte 16: length 1000 runs past the end of the 116-byte message"), "{text}");

    let e = read(&with_bad_message(4, |d| unknown_encapsulation(d)))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("channel \"/mag\" (id 1), message 4 "), "{e}");
    assert!(e.contains("unknown CDR encapsulation 0x0003"), "{e}");

    let e = read(&with_bad_message(0, |d| d.truncate(60)))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("message 0 ") && e.contains("runs past the end of the 60-byte message"),
        "{e}"
    );
    let e = read(&with_bad_message(1, |d| {
        d[28..36].copy_from_slice(&f64::NAN.to_le_bytes())
    }))
    .unwrap_err()
    .to_string();
    assert!(e.contains("message 1 ") && e.contains("not finite"), "{e}");
}

fn magcal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal")
}

fn import(file: &Path, db: &Path, extra: &[&str]) -> Output {
    import_to("mag-1", file, db, extra)
}

fn import_to(sensor: &str, file: &Path, db: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "import",
        "mcap",
        file.to_str().unwrap(),
        "--satellite",
        "sat-1",
        "--sensor",
        sensor,
        "--database",
        db.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    magcal(&args)
}

fn row_counts(db: &Path, sensors: &[&str]) -> Vec<usize> {
    runtime().block_on(async {
        let store = magcal::store::Store::open(db).await.unwrap();
        let mut counts = Vec::new();
        for s in sensors {
            counts.push(stored(&store, s).await.len());
        }
        store.close().await;
        counts
    })
}

#[test]
fn cli_imports_or_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("magcal.db");
    runtime().block_on(async { store_with(&db, &["mag-1", "mag-2"]).await.close().await });

    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "long-string.mcap",
            with_bad_message(3, |d| long_string(d)),
            "channel \"/mag\" (id 1), message 3 ",
        ),
        (
            "encapsulation.mcap",
            with_bad_message(5, |d| unknown_encapsulation(d)),
            "unknown CDR encapsulation",
        ),
        (
            "truncated.mcap",
            {
                let good = with_bad_message(0, |_| {});
                good[..good.len() - 30].to_vec()
            },
            "MCAP file ended in the middle of a record",
        ),
    ];
    for (name, bytes, needle) in &cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let out = import(&path, &db, &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(path.to_str().unwrap()) && stderr.contains(needle),
            "{name}: {stderr}"
        );
        assert_eq!(row_counts(&db, &["mag-1", "mag-2"]), [0, 0], "{name}");
    }

    let out = import_to("nope", &dir.path().join("long-string.mcap"), &db, &[]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("sensor \"nope\" of satellite \"sat-1\" not found"),
        "{stderr}"
    );

    // A good file: text report, then the same again as JSON (all duplicates), then by log time.
    let good = fixture("ros2_magneticfield_lz4.mcap");
    let out = import(&good, &db, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("5 samples imported, 0 duplicates, 0 conflicts; time source: header stamp"),
        "{stdout}"
    );
    assert!(
        stdout.contains(
            "/mag (channel 1, 5 messages) -> sensor mag-1: 5 imported, 0 duplicates, 0 conflicts"
        ),
        "{stdout}"
    );
    let out = import(&good, &db, &["--format", "json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["channels"][0]["imported"], 0);
    assert_eq!(v["channels"][0]["duplicates"], 5);
    let out = import(
        &good,
        &db,
        &[
            "--format",
            "json",
            "--time-source",
            "log",
            "--topic",
            "/mag=mag-2",
        ],
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["time_source"], "log");
    assert_eq!(v["channels"][0]["sensor"], "mag-2");
    assert_eq!(v["channels"][0]["imported"], 5);
    assert_eq!(row_counts(&db, &["mag-1", "mag-2"]), [5, 5]);
    let out = import(&good, &db, &["--topic", "/other"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("topic \"/other\" is not in the file"));
}
