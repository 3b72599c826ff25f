//! Attitude from MCAP recordings: `geometry_msgs/msg/QuaternionStamped` and the orientation of
//! `sensor_msgs/msg/Imu` on a named topic, written with the `mcap` crate, read into an attitude
//! history, and used to rotate a reference field into the body frame.

use std::io::Cursor;

use magcal::attitude::{BodyOptions, Quaternion, reference_to_body};
use magcal::orbit::{EarthOrientation, Frame};
use magcal::telemetry::cdr_attitude::{OrientationMsg, encode_orientation};
use magcal::telemetry::mcap::attitude::{AttitudeMcapOptions, read_mcap_attitude};
use magcal::telemetry::mcap::{McapError, TimeSource};
use magcal::time::Epoch;
use magcal::timescale::TaiInstant;
use mcap::Compression;

use crate::mcap_util::{ChannelSpec, MsgSpec, mag_cdr, ros2_channel, ros2_options, write_mcap};

const T0: i64 = 1_780_000_000_000_000_000;

fn stamped_channel(topic: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: "geometry_msgs/msg/QuaternionStamped",
        schema_encoding: "ros2msg",
        schema_data: b"std_msgs/Header header\ngeometry_msgs/Quaternion quaternion\n".to_vec(),
        message_encoding: "cdr",
    }
}

fn imu_channel(topic: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: "sensor_msgs/msg/Imu",
        schema_encoding: "ros2msg",
        schema_data: b"std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n".to_vec(),
        message_encoding: "cdr",
    }
}

fn orientation(stamp_ns: i64, q: Quaternion, imu: Option<f64>) -> Vec<u8> {
    let msg = OrientationMsg {
        stamp_sec: i32::try_from(stamp_ns.div_euclid(1_000_000_000)).unwrap(),
        stamp_nanosec: u32::try_from(stamp_ns.rem_euclid(1_000_000_000)).unwrap(),
        frame_id: "st_body".into(),
        orientation: q,
        no_orientation: false,
    };
    encode_orientation(&msg, imu)
}

fn about_z(deg: f64) -> Quaternion {
    Quaternion::from_axis_angle([0.0, 0.0, 1.0], deg.to_radians()).unwrap()
}

/// A file with a magnetometer on `/mag` (channel 0) and 11 attitude messages on `/att`
/// (channel 1) turning 1° a second about z, stamps 2 ms before the log times.
fn file(channel: ChannelSpec, imu: Option<f64>, compression: Option<Compression>) -> Vec<u8> {
    let mut messages = vec![MsgSpec {
        channel: 0,
        log_time: T0 as u64,
        data: mag_cdr(T0, [2e-5, 0.0, 0.0], "mag", false),
    }];
    for k in 0..=10 {
        let log = T0 + k * 1_000_000_000;
        messages.push(MsgSpec {
            channel: 1,
            log_time: log as u64,
            data: orientation(log - 2_000_000, about_z(k as f64), imu),
        });
    }
    write_mcap(
        ros2_options(compression),
        &[ros2_channel("/mag"), channel],
        &messages,
    )
}

fn tai(ns: i64) -> TaiInstant {
    TaiInstant::from_utc(Epoch::from_unix_ns(ns)).unwrap()
}

#[test]
fn quaternion_stamped_and_imu_topics_are_read() {
    for (channel, imu, compression) in [
        (stamped_channel("/att"), None, Some(Compression::Lz4)),
        (stamped_channel("/att"), None, None),
        (imu_channel("/att"), Some(0.001), Some(Compression::Zstd)),
    ] {
        let bytes = file(channel, imu, compression);
        let got = read_mcap_attitude(
            Cursor::new(&bytes),
            &AttitudeMcapOptions::new("/att", Frame::Gcrf),
        )
        .unwrap();
        assert_eq!(got.messages, 11);
        assert_eq!(got.no_orientation, 0);
        let seg = &got.history.segments()[0];
        assert_eq!(
            (seg.frame, seg.body_name.as_str()),
            (Frame::Gcrf, "st_body")
        );
        assert_eq!(seg.records.len(), 11);
        assert_eq!(seg.records[3].tai, tai(T0 + 3_000_000_000 - 2_000_000));
        assert!(seg.records[3].ref_to_body.angle_to(about_z(3.0)) < 1e-15);
        // Half-way between two records, by SLERP.
        let (_, q) = got
            .history
            .attitude_at(tai(T0 + 4_500_000_000 - 2_000_000), 1_000_000_000)
            .unwrap();
        assert!(q.angle_to(about_z(4.5)) < 1e-14);
        // With the log time instead of the stamp.
        let mut options = AttitudeMcapOptions::new("/att", Frame::Gcrf);
        options.time_source = TimeSource::LogTime;
        let by_log = read_mcap_attitude(Cursor::new(&bytes), &options).unwrap();
        assert_eq!(
            by_log.history.segments()[0].records[3].tai,
            tai(T0 + 3_000_000_000)
        );
    }
}

#[test]
fn compressed_files_and_messages_are_read() {
    // The whole file as one zstd stream (rosbag2 `compression_mode: file`).
    let plain = file(stamped_channel("/att"), None, None);
    let whole = zstd::encode_all(plain.as_slice(), 3).unwrap();
    let options = AttitudeMcapOptions::new("/att", Frame::Eme2000);
    let a = read_mcap_attitude(Cursor::new(&plain), &options).unwrap();
    let b = read_mcap_attitude(Cursor::new(&whole), &options).unwrap();
    assert_eq!(a, b);
    // Each message one zstd frame (rosbag2 `compression_mode: message`).
    let messages: Vec<MsgSpec> = (0..3)
        .map(|k| MsgSpec {
            channel: 0,
            log_time: (T0 + k) as u64,
            data: zstd::encode_all(
                orientation(T0 + k * 1_000_000_000, about_z(k as f64), None).as_slice(),
                3,
            )
            .unwrap(),
        })
        .collect();
    let bytes = write_mcap(ros2_options(None), &[stamped_channel("/att")], &messages);
    let c = read_mcap_attitude(Cursor::new(&bytes), &options).unwrap();
    assert!(
        c.history.segments()[0].records[2]
            .ref_to_body
            .angle_to(about_z(2.0))
            < 1e-15
    );
}

#[test]
fn imu_messages_without_orientation_are_skipped_and_counted() {
    let bytes = file(imu_channel("/att"), Some(-1.0), None);
    match read_mcap_attitude(
        Cursor::new(&bytes),
        &AttitudeMcapOptions::new("/att", Frame::Itrf),
    ) {
        Err(McapError::Channel { detail, .. }) => {
            assert!(detail.contains("11 without orientation"), "{detail}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_body_field_of_a_recorded_attitude() {
    // 90° about z in ITRF: a field along x has body components along −y.
    let messages = vec![
        MsgSpec {
            channel: 0,
            log_time: T0 as u64,
            data: orientation(T0, about_z(90.0), None),
        },
        MsgSpec {
            channel: 0,
            log_time: (T0 + 1_000_000_000) as u64,
            data: orientation(T0 + 1_000_000_000, about_z(90.0), None),
        },
    ];
    let bytes = write_mcap(ros2_options(None), &[stamped_channel("/att")], &messages);
    let got = read_mcap_attitude(
        Cursor::new(&bytes),
        &AttitudeMcapOptions::new("/att", Frame::Itrf),
    )
    .unwrap();
    let t = Epoch::from_unix_ns(T0 + 500_000_000);
    let r = reference_to_body(
        &got.history,
        &EarthOrientation::none(),
        &[t],
        &[[30_000.0, 0.0, 0.0]],
        &BodyOptions::default(),
    )
    .unwrap();
    let b = r.field_body_nt[0].unwrap();
    assert!(
        (b[0]).abs() < 1e-9 && (b[1] + 30_000.0).abs() < 1e-9 && b[2].abs() < 1e-9,
        "{b:?}"
    );
}

#[test]
fn errors_name_the_topic_and_the_message() {
    let good = file(stamped_channel("/att"), None, None);
    let options = AttitudeMcapOptions::new("/att", Frame::Gcrf);
    // A topic that is not there, and one that is not attitude.
    match read_mcap_attitude(
        Cursor::new(&good),
        &AttitudeMcapOptions::new("/nope", Frame::Gcrf),
    ) {
        Err(McapError::TopicNotFound { topic, available }) => {
            assert_eq!(topic, "/nope");
            assert!(available.contains(&"\"/att\"".to_string()), "{available:?}");
        }
        other => panic!("{other:?}"),
    }
    match read_mcap_attitude(
        Cursor::new(&good),
        &AttitudeMcapOptions::new("/mag", Frame::Gcrf),
    ) {
        Err(e @ McapError::Channel { .. }) => {
            assert!(e.to_string().contains("MagneticField"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // A non-unit quaternion is refused naming the message index within the topic.
    let mut messages: Vec<MsgSpec> = (0..4)
        .map(|k| MsgSpec {
            channel: 0,
            log_time: (T0 + k) as u64,
            data: orientation(T0 + k * 1_000_000_000, Quaternion::IDENTITY, None),
        })
        .collect();
    messages[2].data = orientation(
        T0 + 2_000_000_000,
        Quaternion::new(2.0, 0.0, 0.0, 0.0),
        None,
    );
    let bad = write_mcap(ros2_options(None), &[stamped_channel("/att")], &messages);
    match read_mcap_attitude(Cursor::new(&bad), &options) {
        Err(e @ McapError::Message { .. }) => {
            assert!(
                e.to_string().contains("message 2") && e.to_string().contains("norm"),
                "{e}"
            )
        }
        other => panic!("{other:?}"),
    }
    // A truncated message, and a truncated file.
    messages[2].data = orientation(T0 + 2_000_000_000, Quaternion::IDENTITY, None)[..40].to_vec();
    let bad = write_mcap(ros2_options(None), &[stamped_channel("/att")], &messages);
    match read_mcap_attitude(Cursor::new(&bad), &options) {
        Err(e @ McapError::Message { .. }) => assert!(e.to_string().contains("message 2"), "{e}"),
        other => panic!("{other:?}"),
    }
    let cut = &good[..good.len() - 30];
    assert!(matches!(
        read_mcap_attitude(Cursor::new(cut), &options),
        Err(McapError::Format { .. } | McapError::Record { .. })
    ));
    // Repeated instants.
    let twice = vec![messages[0].clone(), messages[0].clone()];
    let bad = write_mcap(ros2_options(None), &[stamped_channel("/att")], &twice);
    match read_mcap_attitude(Cursor::new(&bad), &options) {
        Err(e @ McapError::Message { .. }) => assert!(e.to_string().contains("repeats"), "{e}"),
        other => panic!("{other:?}"),
    }
    // TEME is not an attitude frame.
    assert!(matches!(
        read_mcap_attitude(
            Cursor::new(&good),
            &AttitudeMcapOptions::new("/att", Frame::Teme)
        ),
        Err(McapError::Mapping(_))
    ));
}

/// Over HTTP: `POST /satellites/{sat}/attitude` with an MCAP body and `?topic=&frame=` stores
/// the topic's records as their attitude CSV (the instants to the nanosecond, the quaternions
/// exactly); a missing topic or frame, or a topic not in the file, is a 400 with nothing stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_mcap_attitude_topic_is_uploaded_as_its_attitude_csv() {
    let server = crate::support::TestServer::start(1, 64 << 20).await;
    server.create_sensor("sat", "mag", None).await;
    let bytes = file(stamped_channel("/att"), None, None);
    let path = "/satellites/sat/attitude";
    let mcap = "application/octet-stream";
    let (s, r) = server
        .post_body(&format!("{path}?frame=GCRF"), mcap, bytes.clone())
        .await;
    assert_eq!(s, 400, "{r}");
    assert!(
        r["error"]["message"].as_str().unwrap().contains("topic"),
        "{r}"
    );
    let (s, r) = server
        .post_body(&format!("{path}?topic=/att"), mcap, bytes.clone())
        .await;
    assert_eq!(s, 400, "{r}");
    let (s, r) = server
        .post_body(
            &format!("{path}?topic=/none&frame=GCRF"),
            mcap,
            bytes.clone(),
        )
        .await;
    assert_eq!(s, 400, "{r}");
    assert!(
        r["error"]["message"].as_str().unwrap().starts_with("MCAP:"),
        "{r}"
    );
    let (s, list) = server.get(path).await;
    assert_eq!((s, list), (200, serde_json::json!([])));

    let (s, r) = server
        .post_body(&format!("{path}?topic=/att&frame=GCRF"), mcap, bytes)
        .await;
    assert_eq!(s, 201, "{r}");
    assert_eq!(r["kind"], "csv");
    assert_eq!(r["frames"], serde_json::json!(["GCRF"]));
    assert_eq!(r["records"], 11);
    assert_eq!(r["mcap"]["topic"], "/att");
    assert_eq!(r["mcap"]["schema"], "geometry_msgs/msg/QuaternionStamped");
    assert_eq!(r["mcap"]["messages"], 11);
    // Header stamps: 2 ms before the log times.
    assert_eq!(r["start"], Epoch::from_unix_ns(T0 - 2_000_000).to_rfc3339());
    assert_eq!(
        r["end"],
        Epoch::from_unix_ns(T0 + 10_000_000_000 - 2_000_000).to_rfc3339()
    );
    let (s, list) = server.get(path).await;
    assert_eq!(s, 200);
    assert_eq!(list[0]["sha256"], r["sha256"]);
    server.stop().await;
}
