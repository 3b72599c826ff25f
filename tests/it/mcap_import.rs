//! MCAP import: the files written by the independent Python library (values of their README),
//! and files written here with the `mcap` crate for every variant: compressions, unchunked, no
//! summary, big-endian CDR, several channels with a topic mapping, JSON channels of each
//! accepted shape, non-magnetometer channels skipped with the reason, provenance records.

use crate::mcap_util;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::Cursor;

use magcal::telemetry::TelemetrySample;
use magcal::telemetry::mcap::{
    McapContents, McapError, McapOptions, TimeSource, TopicMapping, TopicSelection, read_mcap,
};
use magcal::time::Epoch;
use mcap::{Attachment, Compression, WriteOptions};
use mcap_util::*;

fn read(bytes: &[u8], options: &McapOptions) -> Result<McapContents, McapError> {
    read_mcap(Cursor::new(bytes), options)
}

fn with_time(time_source: TimeSource) -> McapOptions {
    McapOptions {
        time_source,
        ..McapOptions::default()
    }
}

fn mapped(pairs: &[&str]) -> McapOptions {
    McapOptions {
        topics: TopicSelection::Map(pairs.iter().map(|p| p.parse().unwrap()).collect()),
        ..McapOptions::default()
    }
}

#[test]
fn python_ros2_lz4_file_has_the_readme_values() {
    let bytes = std::fs::read(fixture("ros2_magneticfield_lz4.mcap")).unwrap();
    let x_bits: [u64; 5] = [
        0x3ef4f8b588e368f1,
        0x3ef4f8fa4113098c,
        0x3ef4f93ef942aa28,
        0x3ef4f983b1724ac3,
        0x3ef4f9c869a1eb5e,
    ];
    let (y_t, z_t) = (
        f64::from_bits(0xbee4f8b588e368f1),
        f64::from_bits(0x3f0797cc39ffd60f),
    );
    assert_eq!((y_t, z_t), (-1e-5, 4.5e-5));
    for source in [TimeSource::HeaderStamp, TimeSource::LogTime] {
        let c = read(&bytes, &with_time(source)).unwrap();
        assert_eq!(c.time_source, source);
        assert_eq!(c.profile, "ros2");
        assert_eq!(c.library, "mcap-python/1.6.0 mcap-ros2-support/0.6.0");
        assert!(c.attachments.is_empty() && c.metadata.is_empty());
        assert_eq!(c.channels.len(), 1);
        let ch = &c.channels[0];
        assert_eq!(
            (
                ch.channel_id,
                ch.topic.as_str(),
                ch.message_encoding.as_str()
            ),
            (1, "/mag", "cdr")
        );
        assert_eq!(
            (ch.schema_name.as_str(), ch.schema_encoding.as_str()),
            ("sensor_msgs/msg/MagneticField", "ros2msg")
        );
        assert_eq!((ch.messages, ch.skipped.as_deref()), (5, None));
        assert_eq!(ch.samples.len(), 5);
        for (i, s) in ch.samples.iter().enumerate() {
            // Header stamp (1700000000 s, i·100000000 ns) and log time coincide in this file.
            assert_eq!(
                s.time.unix_ns(),
                1_700_000_000_000_000_000 + i as i64 * 100_000_000
            );
            let x_t = f64::from_bits(x_bits[i]);
            assert_eq!(s.b_nt, [x_t * 1e9, y_t * 1e9, z_t * 1e9]);
            let nominal = [20000.0 + i as f64, -10000.0, 45000.0];
            for (got, want) in s.b_nt.iter().zip(nominal) {
                assert!((got - want).abs() < 1e-6, "{i}: {:?}", s.b_nt);
            }
        }
    }
}

#[test]
fn python_json_zstd_file_has_the_readme_values() {
    let bytes = std::fs::read(fixture("json_magnetometer_zstd.mcap")).unwrap();
    for source in [TimeSource::HeaderStamp, TimeSource::LogTime] {
        let c = read(&bytes, &with_time(source)).unwrap();
        assert_eq!((c.profile.as_str(), c.library.as_str()), ("", "py-probe"));
        let ch = &c.channels[0];
        assert_eq!(c.channels.len(), 1);
        assert_eq!(
            (
                ch.channel_id,
                ch.topic.as_str(),
                ch.message_encoding.as_str()
            ),
            (1, "/mag_json", "json")
        );
        assert_eq!(
            (ch.schema_name.as_str(), ch.schema_encoding.as_str()),
            ("MagSample", "jsonschema")
        );
        let times: Vec<i64> = ch.samples.iter().map(|s| s.time.unix_ns()).collect();
        // Beyond 2^53: exact integers, three distinct instants 1 ns apart.
        assert_eq!(
            times,
            [
                1_700_000_000_000_000_000,
                1_700_000_000_000_000_001,
                1_700_000_000_000_000_002
            ]
        );
        for s in &ch.samples {
            assert_eq!(s.b_nt, [20000.0, -10000.0, 45000.0]);
        }
        assert_eq!(c.attachments.len(), 1);
        let a = &c.attachments[0];
        assert_eq!(
            (a.name.as_str(), a.media_type.as_str(), a.bytes),
            ("calib_v1.json", "application/json", 13)
        );
        assert_eq!(c.metadata.len(), 1);
        assert_eq!(c.metadata[0].name, "mission");
        assert_eq!(
            c.metadata[0].metadata,
            BTreeMap::from([("spacecraft".to_string(), "TEST-1".to_string())])
        );
    }
}

#[test]
fn python_files_store_every_sample_and_count_duplicates() {
    let dir = tempfile::tempdir().unwrap();
    let rt = runtime();
    rt.block_on(async {
        let store = store_with(&dir.path().join("t.db"), &["mag-1", "mag-2"]).await;
        let ros = std::fs::read(fixture("ros2_magneticfield_lz4.mcap")).unwrap();
        let json = std::fs::read(fixture("json_magnetometer_zstd.mcap")).unwrap();
        let ros = read(&ros, &McapOptions::default()).unwrap();
        let json = read(&json, &McapOptions::default()).unwrap();
        let r = store.import_mcap("sat-1", "mag-1", &ros).await.unwrap();
        assert_eq!((r.channels[0].imported, r.channels[0].duplicates), (5, 0));
        let r = store.import_mcap("sat-1", "mag-2", &json).await.unwrap();
        assert_eq!((r.channels[0].imported, r.channels[0].duplicates), (3, 0));
        assert_eq!(stored(&store, "mag-1").await, ros.channels[0].samples);
        assert_eq!(stored(&store, "mag-2").await, json.channels[0].samples);
        // Again: everything is a duplicate, nothing is stored twice.
        let r = store.import_mcap("sat-1", "mag-1", &ros).await.unwrap();
        assert_eq!((r.channels[0].imported, r.channels[0].duplicates), (0, 5));
        assert_eq!(stored(&store, "mag-1").await.len(), 5);
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["time_source"], "header");
        assert_eq!(v["channels"][0]["topic"], "/mag");
        assert_eq!(v["channels"][0]["sensor"], "mag-1");
        assert_eq!(v["channels"][0]["imported"], 0);
        assert_eq!(v["channels"][0]["duplicates"], 5);
        assert!(v["channels"][0]["skipped"].is_null());
        assert!(v["attachments"].as_array().unwrap().is_empty());
        store.close().await;
    });
}

#[test]
fn every_compression_and_layout() {
    let n = 60;
    let t0 = 1_750_000_000_000_000_000;
    let variants: Vec<(&str, WriteOptions)> = vec![
        ("lz4", ros2_options(Some(Compression::Lz4))),
        ("zstd", ros2_options(Some(Compression::Zstd))),
        ("none", ros2_options(None)),
        ("unchunked", ros2_options(None).use_chunks(false)),
        (
            "no summary",
            ros2_options(Some(Compression::Zstd))
                .emit_summary_records(false)
                .emit_summary_offsets(false),
        ),
        (
            "unchunked, no summary",
            ros2_options(None)
                .use_chunks(false)
                .emit_summary_records(false)
                .emit_summary_offsets(false),
        ),
        (
            "many small lz4 chunks",
            ros2_options(Some(Compression::Lz4)).chunk_size(Some(300)),
        ),
        (
            "no CRCs",
            ros2_options(Some(Compression::Zstd))
                .calculate_chunk_crcs(false)
                .calculate_data_section_crc(false)
                .calculate_summary_section_crc(false),
        ),
    ];
    let expected = ros2_series_expected(n, t0);
    for (name, options) in variants {
        let bytes = write_mcap(options, &[ros2_channel("/mag")], &ros2_series(n, t0, false));
        let c = read(&bytes, &McapOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(c.channels.len(), 1, "{name}");
        assert_eq!(c.channels[0].samples, expected, "{name}");
        assert_eq!(c.profile, "ros2", "{name}");
        let log = read(&bytes, &with_time(TimeSource::LogTime)).unwrap();
        let log_times: Vec<i64> = log.channels[0]
            .samples
            .iter()
            .map(|s| s.time.unix_ns())
            .collect();
        let want: Vec<i64> = (0..n as i64).map(|i| t0 + i * 10_000_000).collect();
        assert_eq!(log_times, want, "{name}");
    }
}

#[test]
fn big_endian_cdr() {
    let t0 = 1_700_000_000_000_000_000;
    let bytes = write_mcap(
        ros2_options(Some(Compression::Lz4)),
        &[ros2_channel("/mag")],
        &ros2_series(25, t0, true),
    );
    let c = read(&bytes, &McapOptions::default()).unwrap();
    assert_eq!(c.channels[0].samples, ros2_series_expected(25, t0));
}

/// /mag_a and /mag_b (ROS 2), /imu (another ROS 2 type), /diag (JSON, no field), /pb.
fn several_channels() -> Vec<u8> {
    let imu = ChannelSpec {
        schema_name: "sensor_msgs/msg/Imu",
        ..ros2_channel("/imu")
    };
    let diag = json_channel("/diag");
    let pb = ChannelSpec {
        topic: "/pb",
        schema_name: "pkg.Mag",
        schema_encoding: "protobuf",
        schema_data: vec![1, 2, 3],
        message_encoding: "protobuf",
    };
    let mut messages = Vec::new();
    for i in 0..10u64 {
        let t = 1_700_000_000_000_000_000 + i as i64 * 1_000_000;
        for (channel, x) in [(0, 1e-5), (1, 2e-5)] {
            messages.push(MsgSpec {
                channel,
                log_time: t as u64,
                data: mag_cdr(t, [x, i as f64 * 1e-9, 0.0], "body", i % 2 == 1),
            });
        }
        messages.push(MsgSpec {
            channel: 2,
            log_time: t as u64,
            data: vec![0, 1, 0, 0, 9],
        });
        messages.push(MsgSpec {
            channel: 3,
            log_time: t as u64,
            data: br#"{"cpu": 0.5}"#.to_vec(),
        });
        messages.push(MsgSpec {
            channel: 4,
            log_time: t as u64,
            data: vec![8, 1],
        });
    }
    write_mcap(
        ros2_options(Some(Compression::Zstd)).chunk_size(Some(512)),
        &[
            ros2_channel("/mag_a"),
            ros2_channel("/mag_b"),
            imu,
            diag,
            pb,
        ],
        &messages,
    )
}

#[test]
fn several_channels_need_a_mapping() {
    let bytes = several_channels();
    let e = read(&bytes, &McapOptions::default()).unwrap_err();
    assert!(
        matches!(&e, McapError::SeveralTopics { topics } if topics == &["/mag_a", "/mag_b"]),
        "{e}"
    );
    assert!(e.to_string().contains("/mag_a, /mag_b"), "{e}");

    let c = read(&bytes, &mapped(&["/mag_a=mag-a", "/mag_b"])).unwrap();
    let by_topic = |t: &str| c.channels.iter().find(|ch| ch.topic == t).unwrap();
    assert_eq!(c.channels.len(), 5);
    assert_eq!(by_topic("/mag_a").sensor("mag-1"), Some("mag-a"));
    assert_eq!(by_topic("/mag_b").sensor("mag-1"), Some("mag-1"));
    assert_eq!(by_topic("/mag_a").samples.len(), 10);
    assert_eq!(
        by_topic("/mag_b").samples[3].b_nt,
        [2e4, 3.0 * 1e-9 * 1e9, 0.0]
    );
    let imu = by_topic("/imu");
    assert_eq!(imu.messages, 10);
    assert!(imu.samples.is_empty());
    assert!(
        imu.skipped
            .as_deref()
            .unwrap()
            .contains("sensor_msgs/msg/Imu"),
        "{:?}",
        imu.skipped
    );
    // Unmapped JSON channels are not decoded at all.
    assert_eq!(
        by_topic("/diag").skipped.as_deref(),
        Some("topic not in the topic mapping")
    );
    assert!(
        by_topic("/pb")
            .skipped
            .as_deref()
            .unwrap()
            .contains("\"protobuf\" is not supported")
    );

    let only_a = read(&bytes, &mapped(&["/mag_a=mag-a"])).unwrap();
    let b = only_a
        .channels
        .iter()
        .find(|ch| ch.topic == "/mag_b")
        .unwrap();
    assert_eq!(b.skipped.as_deref(), Some("topic not in the topic mapping"));
    assert_eq!(only_a.batches("mag-1").len(), 1);

    let e = read(&bytes, &mapped(&["/nope=mag-a"])).unwrap_err();
    assert!(
        matches!(&e, McapError::TopicNotFound { topic, .. } if topic == "/nope"),
        "{e}"
    );
    let e = read(&bytes, &mapped(&["/imu=mag-a"])).unwrap_err();
    assert!(
        matches!(&e, McapError::TopicNotMagnetometer { topic, .. } if topic == "/imu"),
        "{e}"
    );
    let e = read(&bytes, &mapped(&["/diag=mag-a"])).unwrap_err();
    assert!(
        e.to_string()
            .contains("channel \"/diag\" (id 4), message 0"),
        "{e}"
    );
    let e = read(&bytes, &mapped(&["/mag_a=x", "/mag_a=y"])).unwrap_err();
    assert!(matches!(e, McapError::Mapping(_)), "{e}");
}

#[test]
fn several_channels_into_their_sensors_in_one_import() {
    let bytes = several_channels();
    let c = read(&bytes, &mapped(&["/mag_a=mag-a", "/mag_b=mag-b"])).unwrap();
    let dir = tempfile::tempdir().unwrap();
    runtime().block_on(async {
        let store = store_with(&dir.path().join("t.db"), &["mag-1", "mag-a", "mag-b"]).await;
        let r = store.import_mcap("sat-1", "mag-1", &c).await.unwrap();
        let counts: Vec<(&str, Option<&str>, usize)> = r
            .channels
            .iter()
            .map(|ch| (ch.topic.as_str(), ch.sensor.as_deref(), ch.imported))
            .collect();
        assert_eq!(
            counts,
            [
                ("/mag_a", Some("mag-a"), 10),
                ("/mag_b", Some("mag-b"), 10),
                ("/imu", None, 0),
                ("/diag", None, 0),
                ("/pb", None, 0)
            ]
        );
        assert!(r.channels[2].skipped.is_some());
        let a = stored(&store, "mag-a").await;
        assert!(a.iter().all(|s| s.b_nt[0] == 1e-5 * 1e9));
        assert_eq!(stored(&store, "mag-b").await.len(), 10);
        assert!(stored(&store, "mag-1").await.is_empty());
        // A sensor the satellite does not have: nothing is stored.
        let other = read(&bytes, &mapped(&["/mag_a=mag-a", "/mag_b=ghost"])).unwrap();
        let e = store
            .import_mcap("sat-1", "mag-1", &other)
            .await
            .unwrap_err();
        assert!(e.to_string().contains("ghost"), "{e}");
        assert_eq!(stored(&store, "mag-a").await.len(), 10);
        store.close().await;
    });
}

fn json_file(messages: &[&str]) -> Vec<u8> {
    let specs: Vec<MsgSpec> = messages
        .iter()
        .enumerate()
        .map(|(i, m)| MsgSpec {
            channel: 0,
            log_time: 1_000 + i as u64,
            data: m.as_bytes().to_vec(),
        })
        .collect();
    write_mcap(WriteOptions::new(), &[json_channel("/j")], &specs)
}

#[test]
fn json_channels_of_every_accepted_shape() {
    let cases: [(&str, i64, [f64; 3]); 4] = [
        (
            r#"{"t_ns": 1700000000000000007, "b_nt": [1.5, -2, 3e4]}"#,
            1_700_000_000_000_000_007,
            [1.5, -2.0, 3e4],
        ),
        (
            r#"{"t_ns": 5, "b_nT": [1, 2, 3], "sensor_id": "x", "temp_C": 20}"#,
            5,
            [1.0, 2.0, 3.0],
        ),
        (
            r#"{"time": "2026-03-01T12:00:00.25Z", "magnetic_field": {"x": 2e-5, "y": -1e-5, "z": 4.5e-5}}"#,
            Epoch::parse_rfc3339("2026-03-01T12:00:00.25Z")
                .unwrap()
                .unix_ns(),
            [2e-5 * 1e9, -1e-5 * 1e9, 4.5e-5 * 1e9],
        ),
        (
            r#"{"header": {"stamp": {"sec": 1700000000, "nanosec": 12}, "frame_id": "m"}, "magnetic_field": {"x": 0, "y": 1e-6, "z": 0}}"#,
            1_700_000_000_000_000_012,
            [0.0, 1e-6 * 1e9, 0.0],
        ),
    ];
    for (text, t_ns, b_nt) in cases {
        let c = read(&json_file(&[text, text]), &McapOptions::default()).unwrap();
        let want = TelemetrySample {
            time: Epoch::from_unix_ns(t_ns),
            b_nt,
        };
        assert_eq!(c.channels[0].samples, [want, want], "{text}");
        let log = read(&json_file(&[text]), &with_time(TimeSource::LogTime)).unwrap();
        assert_eq!(log.channels[0].samples[0].time.unix_ns(), 1_000, "{text}");
    }
    // Without a time, only the log time can date the samples.
    let timeless = json_file(&[r#"{"b_nt": [1, 2, 3]}"#, r#"{"b_nt": [4, 5, 6]}"#]);
    let log = read(&timeless, &with_time(TimeSource::LogTime)).unwrap();
    assert_eq!(log.channels[0].samples[1].time.unix_ns(), 1_001);
    let e = read(&timeless, &McapOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("channel \"/j\" (id 1), message 0 (log time 1000 ns): no time"),
        "{e}"
    );
    // Recognised from the first message, so a later bad message is an error, not a skip.
    let e = read(
        &json_file(&[
            r#"{"t_ns": 1, "b_nt": [1, 2, 3]}"#,
            r#"{"t_ns": 2, "b_nt": [1, 2]}"#,
        ]),
        &McapOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("message 1 "), "{e}");
    // A JSON channel without a field member is skipped; alone, the file has no magnetometer.
    let e = read(
        &json_file(&[r#"{"t_ns": 1, "temp_C": 3}"#]),
        &McapOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&e, McapError::NoMagnetometer { skipped } if skipped[0].0 == "/j"),
        "{e}"
    );
    assert!(e.to_string().contains("no field member"), "{e}");
}

#[test]
fn non_magnetometer_files_are_rejected_with_the_reasons() {
    let imu = ChannelSpec {
        schema_name: "sensor_msgs/msg/Imu",
        ..ros2_channel("/imu")
    };
    let bytes = write_mcap(
        WriteOptions::new(),
        &[imu],
        &[MsgSpec {
            channel: 0,
            log_time: 1,
            data: vec![0, 1, 0, 0],
        }],
    );
    let e = read(&bytes, &McapOptions::default()).unwrap_err();
    assert!(
        e.to_string()
            .contains("\"/imu\": schema \"sensor_msgs/msg/Imu\""),
        "{e}"
    );
    let empty = write_mcap(WriteOptions::new(), &[ros2_channel("/mag")], &[]);
    let e = read(&empty, &McapOptions::default()).unwrap_err();
    assert!(e.to_string().contains("\"/mag\": no messages"), "{e}");
}

#[test]
fn attachments_and_metadata_are_reported() {
    let t0 = 1_700_000_000_000_000_000;
    let bytes = write_mcap_with(
        ros2_options(Some(Compression::Lz4)),
        &[ros2_channel("/mag")],
        &ros2_series(3, t0, false),
        |w| {
            w.attach(&Attachment {
                log_time: 1,
                create_time: 2,
                name: "cal.bin".into(),
                media_type: "application/octet-stream".into(),
                data: Cow::Borrowed(&[7u8; 100]),
            })
            .unwrap();
            w.write_metadata(&mcap::records::Metadata {
                name: "pass".into(),
                metadata: BTreeMap::from([("station".into(), "KSAT".into())]),
            })
            .unwrap();
        },
    );
    let c = read(&bytes, &McapOptions::default()).unwrap();
    assert_eq!(c.attachments[0].name, "cal.bin");
    assert_eq!(c.attachments[0].bytes, 100);
    assert_eq!(c.metadata[0].metadata["station"], "KSAT");
    let r = serde_json::to_value(c.report(
        "mag-1",
        &[magcal::telemetry::mcap::StoredCounts {
            imported: 3,
            duplicates: 0,
            conflicts: 0,
        }],
    ))
    .unwrap();
    assert_eq!(
        r["attachments"][0]["media_type"],
        "application/octet-stream"
    );
    assert_eq!(r["metadata"][0]["name"], "pass");
    assert_eq!(r["channels"][0]["imported"], 3);
}

#[test]
fn topic_mapping_syntax() {
    let m: TopicMapping = "/a/b=mag-1".parse().unwrap();
    assert_eq!(
        (m.topic.as_str(), m.sensor.as_deref()),
        ("/a/b", Some("mag-1"))
    );
    let m: TopicMapping = "/mag".parse().unwrap();
    assert_eq!((m.topic.as_str(), m.sensor), ("/mag", None));
    assert!("=mag-1".parse::<TopicMapping>().is_err());
    assert!("/mag=".parse::<TopicMapping>().is_err());
    let t: TimeSource = serde_json::from_str("\"log\"").unwrap();
    assert_eq!(t, TimeSource::LogTime);
    assert_eq!(
        serde_json::to_string(&TimeSource::HeaderStamp).unwrap(),
        "\"header\""
    );
}

/// `n` ROS 2 messages 10 ms apart in log time whose header stamp is `stamp(i)`.
fn ros2_with_stamps(n: usize, stamp: impl Fn(i64) -> i64) -> Vec<u8> {
    let t0 = 1_700_000_000_000_000_000_i64;
    let messages: Vec<MsgSpec> = (0..n as i64)
        .map(|i| MsgSpec {
            channel: 0,
            log_time: (t0 + i * 10_000_000) as u64,
            data: mag_cdr(
                stamp(i),
                [2e-5 + i as f64 * 1e-9, -1e-5, 4.5e-5],
                "mag",
                false,
            ),
        })
        .collect();
    write_mcap(ros2_options(None), &[ros2_channel("/mag")], &messages)
}

#[test]
fn header_stamps_that_do_not_move_are_refused_with_the_log_time_suggested() {
    let t0 = 1_700_000_000_000_000_000_i64;
    let n = 500;
    // A driver that never sets the stamp (all zero), and one that updates it only every
    // fifth message (4 of 5 repeat the previous one).
    for (what, bytes) in [
        ("zero stamps", ros2_with_stamps(n, |_| 0)),
        (
            "stale stamps",
            ros2_with_stamps(n, |i| t0 + (i / 5) * 50_000_000),
        ),
    ] {
        let err = read(&bytes, &McapOptions::default()).unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(err, McapError::StampsRepeat { .. }),
            "{what}: {err:?}"
        );
        assert!(
            text.contains("\"/mag\"") && text.contains("time_source=log"),
            "{what}: {text}"
        );
        assert!(text.contains(&format!("of {n} messages")), "{what}: {text}");
        // The log time gives every sample, exactly.
        let log = read(&bytes, &with_time(TimeSource::LogTime)).unwrap();
        let times: Vec<i64> = log.channels[0]
            .samples
            .iter()
            .map(|s| s.time.unix_ns())
            .collect();
        let want: Vec<i64> = (0..n as i64).map(|i| t0 + i * 10_000_000).collect();
        assert_eq!(times, want, "{what}");
    }
    // At most a tenth repeated (a few stuck stamps in a good recording) still imports by
    // header stamp; one more is refused.
    let every_tenth = ros2_with_stamps(n, |i| t0 + (i - i64::from(i % 10 == 9)) * 10_000_000);
    assert_eq!(
        read(&every_tenth, &McapOptions::default())
            .unwrap()
            .channels[0]
            .samples
            .len(),
        n
    );
    let one_more = ros2_with_stamps(n, |i| {
        t0 + (i - i64::from(i % 10 == 9 || i == 4)) * 10_000_000
    });
    assert!(matches!(
        read(&one_more, &McapOptions::default()),
        Err(McapError::StampsRepeat {
            stuck: 51,
            messages: 500,
            ..
        })
    ));
}

#[test]
fn json_t_ns_as_a_decimal_string_is_read_exactly() {
    let bytes = json_file(&[
        r#"{"t_ns": "1700000000000000001", "b_nt": [1, 2, 3]}"#,
        r#"{"t_ns": 1700000000000000002, "b_nt": [4, 5, 6]}"#,
    ]);
    let c = read(&bytes, &McapOptions::default()).unwrap();
    let times: Vec<i64> = c.channels[0]
        .samples
        .iter()
        .map(|s| s.time.unix_ns())
        .collect();
    assert_eq!(
        times,
        [1_700_000_000_000_000_001, 1_700_000_000_000_000_002]
    );
    let err = read(
        &json_file(&[r#"{"t_ns": "17e17", "b_nt": [1, 2, 3]}"#]),
        &McapOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("t_ns \"17e17\"") && err.contains("message 0"),
        "{err}"
    );
}

#[test]
fn a_file_compressed_as_a_whole_reads_as_the_plain_file() {
    let (n, t0) = (300, 1_700_000_000_000_000_000_i64);
    for options in [ros2_options(None), ros2_options(Some(Compression::Lz4))] {
        let plain = write_mcap(options, &[ros2_channel("/mag")], &ros2_series(n, t0, false));
        let whole = zstd::encode_all(plain.as_slice(), 3).unwrap();
        assert_ne!(whole, plain);
        let c = read(&whole, &McapOptions::default()).unwrap();
        assert_eq!(c.channels[0].samples, ros2_series_expected(n, t0));
        // A truncated compressed file is an error, not a shorter import.
        let cut = whole.get(..whole.len() - 7).unwrap();
        assert!(read(cut, &McapOptions::default()).is_err());
    }
}

#[test]
fn messages_compressed_one_by_one_read_exactly_and_bad_frames_are_named() {
    let (n, t0) = (200, 1_700_000_000_000_000_000_i64);
    // rosbag2's `compression_mode: message`: every payload is its own zstd frame.
    let compressed: Vec<MsgSpec> = ros2_series(n, t0, false)
        .into_iter()
        .map(|m| MsgSpec {
            data: zstd::encode_all(m.data.as_slice(), 3).unwrap(),
            ..m
        })
        .collect();
    let bytes = write_mcap(ros2_options(None), &[ros2_channel("/mag")], &compressed);
    let c = read(&bytes, &McapOptions::default()).unwrap();
    assert_eq!(c.channels[0].samples, ros2_series_expected(n, t0));

    // A frame that does not decompress, at message 3.
    let mut bad = compressed.clone();
    let frame = &mut bad[3].data;
    let len = frame.len();
    frame.truncate(len - 4);
    let e = read(
        &write_mcap(ros2_options(None), &[ros2_channel("/mag")], &bad),
        &McapOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("message 3") && e.contains("zstd"), "{e}");

    // A frame that inflates past the record limit is refused, not inflated.
    let bomb = zstd::encode_all(vec![0u8; 4 << 20].as_slice(), 19).unwrap();
    let mut big = compressed;
    big[0].data = bomb;
    let options = McapOptions {
        max_record_bytes: 1 << 20,
        ..McapOptions::default()
    };
    let e = read(
        &write_mcap(ros2_options(None), &[ros2_channel("/mag")], &big),
        &options,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("message 0") && e.contains("max_record_bytes"),
        "{e}"
    );
}
