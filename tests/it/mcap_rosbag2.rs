//! rosbag2 folders through `magcal import mcap FOLDER`: a folder in the layout `ros2 bag record`
//! writes (`metadata.yaml` plus numbered storage files), with file and per-message zstd
//! compression, read in `metadata.yaml` order in one transaction, duplicates across the files
//! counted as in one file; a bad folder stores nothing.

use std::path::Path;

use crate::mcap_util::*;
use mcap::Compression;

const T0: i64 = 1_700_000_000_000_000_000;

/// The `metadata.yaml` of a bag with these storage files (the layout of rosbag2's writer,
/// with the keys the importer ignores).
fn metadata(files: &[&str]) -> String {
    let mut s = String::from(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  duration:\n    nanoseconds: 6000000000\n  starting_time:\n    nanoseconds_since_epoch: 1700000000000000000\n  message_count: 600\n  topics_with_message_count:\n    - topic_metadata:\n        name: /mag\n        type: sensor_msgs/msg/MagneticField\n        serialization_format: cdr\n      message_count: 600\n  compression_format: zstd\n  compression_mode: FILE\n  relative_file_paths:\n",
    );
    for f in files {
        s.push_str(&format!("    - {f}\n"));
    }
    s.push_str("  files:\n");
    for f in files {
        s.push_str(&format!("    - path: {f}\n      message_count: 300\n"));
    }
    s
}

/// `n` messages of the series from message `from` (10 ms apart), optionally each payload
/// compressed as its own zstd frame.
fn part(from: usize, n: usize, per_message_zstd: bool) -> Vec<MsgSpec> {
    ros2_series(from + n, T0, false)
        .into_iter()
        .skip(from)
        .map(|m| MsgSpec {
            data: if per_message_zstd {
                zstd::encode_all(m.data.as_slice(), 3).unwrap()
            } else {
                m.data
            },
            ..m
        })
        .collect()
}

fn import(folder: &Path, database: &Path) -> (Option<i32>, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(["import", "mcap"])
        .arg(folder)
        .args([
            "--satellite",
            "sat-1",
            "--sensor",
            "mag-1",
            "--format",
            "json",
            "--database",
        ])
        .arg(database)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_rosbag2_folder_imports_in_recording_order_with_duplicates_across_files() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("rosbag2_2023_11_14");
    std::fs::create_dir(&bag).unwrap();
    // File 0: messages 0..300, per-message zstd; file 1: messages 250..600 (50 overlap),
    // lz4 chunks, the whole file compressed with zstd. Listed in reverse name order in
    // metadata.yaml on purpose: the list, not the names, gives the order.
    let f0 = write_mcap(
        ros2_options(None),
        &[ros2_channel("/mag")],
        &part(0, 300, true),
    );
    let f1 = write_mcap(
        ros2_options(Some(Compression::Lz4)),
        &[ros2_channel("/mag")],
        &part(250, 350, false),
    );
    std::fs::write(bag.join("b_0.mcap"), f0).unwrap();
    std::fs::write(
        bag.join("a_1.mcap.zstd"),
        zstd::encode_all(f1.as_slice(), 3).unwrap(),
    )
    .unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        metadata(&["b_0.mcap", "a_1.mcap.zstd"]),
    )
    .unwrap();
    let database = dir.path().join("magcal.db");
    let rt = runtime();
    rt.block_on(async { store_with(&database, &["mag-1"]).await.close().await });

    let (code, stdout, stderr) = import(&bag, &database);
    assert_eq!(code, Some(0), "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let files = r["files"].as_array().unwrap();
    let names: Vec<&str> = files.iter().map(|f| f["file"].as_str().unwrap()).collect();
    assert_eq!(names, ["b_0.mcap", "a_1.mcap.zstd"]);
    let counts = |i: usize, key: &str| files[i]["report"]["channels"][0][key].as_u64().unwrap();
    assert_eq!((counts(0, "imported"), counts(0, "duplicates")), (300, 0));
    assert_eq!((counts(1, "imported"), counts(1, "duplicates")), (300, 50));
    let stored = rt.block_on(async {
        let store = magcal::store::Store::open(&database).await.unwrap();
        let s = stored(&store, "mag-1").await;
        store.close().await;
        s
    });
    assert_eq!(stored, ros2_series_expected(600, T0));

    // Again: everything is a duplicate now, across both files.
    let (code, stdout, stderr) = import(&bag, &database);
    assert_eq!(code, Some(0), "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let dups: Vec<u64> = r["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["report"]["channels"][0]["duplicates"].as_u64().unwrap())
        .collect();
    assert_eq!(dups, [300, 350]);
}

#[test]
fn a_bad_rosbag2_folder_stores_nothing_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let database = dir.path().join("magcal.db");
    let rt = runtime();
    rt.block_on(async { store_with(&database, &["mag-1"]).await.close().await });
    let good = write_mcap(
        ros2_options(None),
        &[ros2_channel("/mag")],
        &part(0, 100, false),
    );
    let cases: [(&str, Option<String>, &str); 3] = [
        ("no-metadata", None, "not a rosbag2 folder"),
        (
            "missing-file",
            Some(metadata(&["rec_0.mcap", "rec_1.mcap"])),
            "rec_1.mcap: cannot open",
        ),
        (
            "escaping",
            Some(metadata(&["rec_0.mcap", "../outside.mcap"])),
            "is not inside the bag folder",
        ),
    ];
    for (name, meta, want) in cases {
        let bag = dir.path().join(name);
        std::fs::create_dir(&bag).unwrap();
        std::fs::write(bag.join("rec_0.mcap"), &good).unwrap();
        if let Some(meta) = meta {
            std::fs::write(bag.join("metadata.yaml"), meta).unwrap();
        }
        let (code, _, stderr) = import(&bag, &database);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(stderr.contains(want), "{name}: {stderr}");
    }
    let stored = rt.block_on(async {
        let store = magcal::store::Store::open(&database).await.unwrap();
        let s = stored(&store, "mag-1").await;
        store.close().await;
        s
    });
    assert!(stored.is_empty(), "{} samples stored", stored.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_http_the_files_of_a_folder_are_posted_in_turn_with_duplicates_across_them() {
    let server = crate::support::TestServer::start(1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry/mcap";
    // The two files of the folder test: per-message zstd, then file zstd with 50 overlapping.
    let f0 = write_mcap(
        ros2_options(None),
        &[ros2_channel("/mag")],
        &part(0, 300, true),
    );
    let f1 = write_mcap(
        ros2_options(Some(Compression::Lz4)),
        &[ros2_channel("/mag")],
        &part(250, 350, false),
    );
    let f1 = zstd::encode_all(f1.as_slice(), 3).unwrap();
    let mut answers = Vec::new();
    for body in [f0, f1] {
        let (s, r) = server
            .post_body(path, "application/octet-stream", body)
            .await;
        assert_eq!(s, 200, "{r}");
        answers.push((
            r["channels"][0]["imported"].clone(),
            r["channels"][0]["duplicates"].clone(),
        ));
    }
    assert_eq!(answers, [(300.into(), 0.into()), (300.into(), 50.into())]);
    let (s, v) = server
        .get("/satellites/sat/sensors/mag/telemetry?start=2023-11-14T00:00:00Z&end=2023-11-15T00:00:00Z")
        .await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v.as_array().map(Vec::len), Some(600));
}
