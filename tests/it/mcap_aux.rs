//! Auxiliary channels from MCAP: a `sensor_msgs/msg/Temperature` topic and a numeric member of
//! a JSON topic, joined to the magnetometer samples nearest in time within the tolerance; the
//! report counts the samples without a match; over HTTP the channels are stored and read back.

use crate::mcap_util;
use crate::support;

use std::io::Cursor;

use magcal::telemetry::mcap::{AuxJoinCounts, McapError, McapOptions, read_mcap};
use mcap_util::*;
use serde_json::json;
use support::TestServer;

const T0: i64 = 1_780_000_000_000_000_000;
const MS: i64 = 1_000_000;

/// 10 magnetometer samples every 100 ms from T0; temperatures 20, 20.5, 21 °C at 0, 300 and
/// 600 ms; a JSON housekeeping topic with `coil.a` = 0.25 k at k·100 ms + 10 ms, k = 0..4.
fn file() -> Vec<u8> {
    let channels = [
        ros2_channel("/mag"),
        temperature_channel("/temp"),
        json_channel("/hk"),
    ];
    let mut messages = Vec::new();
    for k in 0..10 {
        let t = T0 + k * 100 * MS;
        messages.push(MsgSpec {
            channel: 0,
            log_time: t as u64,
            data: mag_cdr(t, [2e-5, -1e-5, 4.5e-5], "mag", false),
        });
        if k % 3 == 0 && k <= 6 {
            messages.push(MsgSpec {
                channel: 1,
                log_time: t as u64,
                data: temperature_cdr(t, 20.0 + k as f64 / 6.0),
            });
        }
        if k <= 4 {
            let th = t + 10 * MS;
            messages.push(MsgSpec {
                channel: 2,
                log_time: th as u64,
                data: json!({"t_ns": th, "coil": {"a": 0.25 * k as f64}})
                    .to_string()
                    .into_bytes(),
            });
        }
    }
    write_mcap(ros2_options(None), &channels, &messages)
}

fn options(aux: &[&str], tolerance_ns: u64) -> McapOptions {
    McapOptions {
        aux: aux.iter().map(|a| a.parse().unwrap()).collect(),
        aux_tolerance_ns: tolerance_ns,
        ..McapOptions::default()
    }
}

fn counts(channel: &str, matched: usize, unmatched: usize) -> AuxJoinCounts {
    AuxJoinCounts {
        channel: channel.into(),
        matched,
        unmatched,
    }
}

#[test]
fn temperature_and_json_fields_join_nearest_within_the_tolerance() {
    let bytes = file();
    let c = read_mcap(
        Cursor::new(&bytes),
        &options(&["/temp=temp_c", "/hk:coil.a=coil_a"], 100 * MS as u64),
    )
    .unwrap();
    let mag = c.channels.iter().find(|ch| ch.topic == "/mag").unwrap();
    assert_eq!(mag.samples.len(), 10);
    assert_eq!(
        mag.aux_counts,
        [counts("temp_c", 8, 2), counts("coil_a", 6, 4)]
    );
    let nan = f64::NAN;
    // Sample k at k·100 ms: temperature at 0/300/600 ms within 100 ms (k = 8, 9 have none).
    let temp = [20.0, 20.0, 20.5, 20.5, 20.5, 21.0, 21.0, 21.0, nan, nan];
    // coil.a at k·100 + 10 ms for k <= 4: sample 5 is 90 ms from the last one.
    let coil = [0.0, 0.25, 0.5, 0.75, 1.0, 1.0, nan, nan, nan, nan];
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let names: Vec<&str> = mag.aux.channels().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["temp_c", "coil_a"]);
    assert_eq!(bits(&mag.aux.channels()[0].values), bits(&temp));
    assert_eq!(bits(&mag.aux.channels()[1].values), bits(&coil));
    // The auxiliary topics are reported as read, not as magnetometer data.
    let temp_ch = c.channels.iter().find(|ch| ch.topic == "/temp").unwrap();
    assert!(
        temp_ch
            .skipped
            .as_deref()
            .unwrap()
            .starts_with("auxiliary source"),
        "{:?}",
        temp_ch.skipped
    );
    let sources: Vec<(&str, u64)> = c
        .aux_sources
        .iter()
        .map(|s| (s.channel.as_str(), s.messages))
        .collect();
    assert_eq!(sources, [("temp_c", 3), ("coil_a", 5)]);

    // The default tolerance (1 s) matches every sample.
    let c = read_mcap(
        Cursor::new(&bytes),
        &options(&["/temp=temp_c"], 1_000_000_000),
    )
    .unwrap();
    let mag = c.channels.iter().find(|ch| ch.topic == "/mag").unwrap();
    assert_eq!(mag.aux_counts, [counts("temp_c", 10, 0)]);
    assert_eq!(McapOptions::default().aux_tolerance_ns, 1_000_000_000);

    // A zero tolerance matches only the exact instants (0, 300, 600 ms).
    let c = read_mcap(Cursor::new(&bytes), &options(&["/temp=temp_c"], 0)).unwrap();
    let mag = c.channels.iter().find(|ch| ch.topic == "/mag").unwrap();
    assert_eq!(mag.aux_counts, [counts("temp_c", 3, 7)]);
}

#[test]
fn a_wrong_or_missing_auxiliary_topic_is_an_error_naming_it() {
    let bytes = file();
    let e = read_mcap(Cursor::new(&bytes), &options(&["/mag=temp_c"], 0)).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, McapError::Channel { .. }), "{text}");
    assert!(
        text.contains("\"/mag\"") && text.contains("\"temp_c\"") && text.contains("Temperature"),
        "{text}"
    );
    let e = read_mcap(Cursor::new(&bytes), &options(&["/nothing=temp_c"], 0)).unwrap_err();
    assert!(
        matches!(e, McapError::TopicNotFound { ref topic, .. } if topic == "/nothing"),
        "{e}"
    );
    let e = read_mcap(Cursor::new(&bytes), &options(&["/hk:coil.b=b"], 0)).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("\"/hk\"") && text.contains("message 0") && text.contains("coil.b"),
        "{text}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_http_import_stores_the_joined_channels_and_reports_the_unmatched() {
    let server = TestServer::start(1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let path = "/satellites/sat/sensors/mag/telemetry/mcap\
                ?aux=/temp=temp_c&aux=/hk:coil.a=coil_a&aux_tolerance_s=0.1";
    let (s, r) = server
        .post_body(path, "application/octet-stream", file())
        .await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["aux_tolerance_s"], 0.1);
    let mag = r["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/mag")
        .unwrap();
    assert_eq!(mag["imported"], 10);
    assert_eq!(
        mag["aux"],
        json!([
            {"channel": "temp_c", "matched": 8, "unmatched": 2},
            {"channel": "coil_a", "matched": 6, "unmatched": 4},
        ])
    );
    assert_eq!(
        r["aux_sources"],
        json!([
            {"channel": "temp_c", "topic": "/temp", "field": null, "messages": 3},
            {"channel": "coil_a", "topic": "/hk", "field": "coil.a", "messages": 5},
        ])
    );
    let (s, v) = server.get("/satellites/sat/sensors/mag/telemetry").await;
    assert_eq!(s, 200);
    let aux: Vec<serde_json::Value> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.get("aux").cloned().unwrap_or(serde_json::Value::Null))
        .collect();
    assert_eq!(aux[0], json!({"temp_c": 20.0, "coil_a": 0.0}));
    assert_eq!(aux[5], json!({"temp_c": 21.0, "coil_a": 1.0}));
    assert_eq!(aux[7], json!({"temp_c": 21.0}));
    assert_eq!(aux[9], serde_json::Value::Null);

    let (s, e) = server
        .post_body(
            "/satellites/sat/sensors/mag/telemetry/mcap?aux_tolerance_s=-1",
            "application/octet-stream",
            file(),
        )
        .await;
    assert_eq!(s, 400, "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("aux_tolerance_s: "),
        "{e}"
    );
    server.stop().await;
}

#[test]
fn the_cli_import_takes_aux_topics_and_a_tolerance() {
    let dir = tempfile::tempdir().unwrap();
    let (path, database) = (dir.path().join("pass.mcap"), dir.path().join("magcal.db"));
    std::fs::write(&path, file()).unwrap();
    let rt = runtime();
    rt.block_on(async { store_with(&database, &["mag-1"]).await.close().await });
    let run = |extra: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_magcal"))
            .args(["import", "mcap"])
            .arg(&path)
            .args(["--satellite", "sat-1", "--sensor", "mag-1", "--database"])
            .arg(&database)
            .args(extra)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, stdout, stderr) = run(&[
        "--aux",
        "/temp=temp_c",
        "--aux-tolerance-s",
        "0.1",
        "--format",
        "json",
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let mag = r["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/mag")
        .unwrap();
    assert_eq!(
        mag["aux"],
        json!([{"channel": "temp_c", "matched": 8, "unmatched": 2}])
    );
    // Text: the same counts, and the tolerance; a bad tolerance is exit 2 naming the flag.
    let (code, stdout, stderr) = run(&["--aux", "/temp=temp_c", "--aux-tolerance-s", "0.1"]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stdout.contains("channel temp_c: 8 samples matched, 2 without a message within 0.1 s"),
        "{stdout}"
    );
    let (code, _, stderr) = run(&["--aux-tolerance-s=-1"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--aux-tolerance-s"), "{stderr}");
    let channels = rt.block_on(async {
        let store = magcal::store::Store::open(&database).await.unwrap();
        let key = store.sensor("sat-1", "mag-1").await.unwrap().key;
        let channels = store
            .telemetry_channels(
                key,
                magcal::time::Epoch::from_unix_ns(i64::MIN),
                magcal::time::Epoch::from_unix_ns(i64::MAX),
            )
            .await
            .unwrap();
        store.close().await;
        channels
    });
    assert_eq!(channels.len(), 1);
    assert_eq!(channels[0].values[3], 20.5);
    assert!(channels[0].values[9].is_nan());
}
