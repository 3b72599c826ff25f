//! Helpers of the MCAP import tests: fixtures written with the `mcap` crate, and a store in a
//! temporary directory.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use magcal::store::Store;
use magcal::telemetry::TelemetrySample;
use magcal::telemetry::cdr::{
    MagneticFieldMsg, TemperatureMsg, encode_magnetic_field, encode_temperature,
};
use magcal::time::Epoch;
use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};

/// Path of a file under `tests/data/mcap`.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/mcap")
        .join(name)
}

/// The ROS 2 `MagneticField` schema text (the shared fixture's, byte-identical).
pub fn schema_text() -> Vec<u8> {
    std::fs::read(fixture("MagneticField.msg")).unwrap()
}

/// A channel of a fixture.
pub struct ChannelSpec {
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema_encoding: &'static str,
    pub schema_data: Vec<u8>,
    pub message_encoding: &'static str,
}

/// A ROS 2 MagneticField channel on `topic`.
pub fn ros2_channel(topic: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: "sensor_msgs/msg/MagneticField",
        schema_encoding: "ros2msg",
        schema_data: schema_text(),
        message_encoding: "cdr",
    }
}

/// A ROS 2 `sensor_msgs/msg/Temperature` channel on `topic`.
pub fn temperature_channel(topic: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: "sensor_msgs/msg/Temperature",
        schema_encoding: "ros2msg",
        schema_data: b"std_msgs/Header header\nfloat64 temperature\nfloat64 variance\n".to_vec(),
        message_encoding: "cdr",
    }
}

/// A CDR Temperature payload (°C).
pub fn temperature_cdr(stamp_ns: i64, celsius: f64) -> Vec<u8> {
    let msg = TemperatureMsg {
        stamp_sec: i32::try_from(stamp_ns.div_euclid(1_000_000_000)).unwrap(),
        stamp_nanosec: u32::try_from(stamp_ns.rem_euclid(1_000_000_000)).unwrap(),
        temperature_c: celsius,
        variance: 0.0,
    };
    encode_temperature(&msg, "hk")
}

/// A JSON channel on `topic` with an object JSON schema.
pub fn json_channel(topic: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: "Mag",
        schema_encoding: "jsonschema",
        schema_data: br#"{"type": "object"}"#.to_vec(),
        message_encoding: "json",
    }
}

/// One message of a fixture: the channel (index into the specs), log time, payload.
#[derive(Clone)]
pub struct MsgSpec {
    pub channel: usize,
    pub log_time: u64,
    pub data: Vec<u8>,
}

/// Writes an MCAP into memory with `options`.
pub fn write_mcap(
    options: WriteOptions,
    channels: &[ChannelSpec],
    messages: &[MsgSpec],
) -> Vec<u8> {
    write_mcap_with(options, channels, messages, |_| {})
}

/// Writes an MCAP, calling `extra` on the writer after the channels (attachments, metadata).
pub fn write_mcap_with(
    options: WriteOptions,
    channels: &[ChannelSpec],
    messages: &[MsgSpec],
    extra: impl FnOnce(&mut mcap::Writer<Cursor<Vec<u8>>>),
) -> Vec<u8> {
    let mut w = options.create(Cursor::new(Vec::new())).unwrap();
    let ids: Vec<u16> = channels
        .iter()
        .map(|c| {
            let schema = w
                .add_schema(c.schema_name, c.schema_encoding, &c.schema_data)
                .unwrap();
            w.add_channel(schema, c.topic, c.message_encoding, &BTreeMap::new())
                .unwrap()
        })
        .collect();
    extra(&mut w);
    let mut sequence = vec![0u32; ids.len()];
    for m in messages {
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: ids[m.channel],
                sequence: sequence[m.channel],
                log_time: m.log_time,
                publish_time: m.log_time,
            },
            &m.data,
        )
        .unwrap();
        sequence[m.channel] += 1;
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// Options for a ROS 2 file with the given compression.
pub fn ros2_options(compression: Option<Compression>) -> WriteOptions {
    WriteOptions::new().compression(compression).profile("ros2")
}

/// A CDR MagneticField payload (`field_t` in tesla).
pub fn mag_cdr(stamp_ns: i64, field_t: [f64; 3], frame_id: &str, big_endian: bool) -> Vec<u8> {
    let msg = MagneticFieldMsg {
        stamp_sec: i32::try_from(stamp_ns.div_euclid(1_000_000_000)).unwrap(),
        stamp_nanosec: u32::try_from(stamp_ns.rem_euclid(1_000_000_000)).unwrap(),
        field_t,
    };
    encode_magnetic_field(&msg, frame_id, &[0.0; 9], big_endian)
}

/// `n` ROS 2 messages on channel 0: stamp = log time − 1 ms, x = 2e-5 T + i nT.
pub fn ros2_series(n: usize, t0_ns: i64, big_endian: bool) -> Vec<MsgSpec> {
    (0..n)
        .map(|i| {
            let log = t0_ns + i as i64 * 10_000_000;
            MsgSpec {
                channel: 0,
                log_time: log as u64,
                data: mag_cdr(
                    log - 1_000_000,
                    [2e-5 + i as f64 * 1e-9, -1e-5, 4.5e-5],
                    "mag",
                    big_endian,
                ),
            }
        })
        .collect()
}

/// The samples `ros2_series` should import with the header stamp.
pub fn ros2_series_expected(n: usize, t0_ns: i64) -> Vec<TelemetrySample> {
    (0..n)
        .map(|i| TelemetrySample {
            time: Epoch::from_unix_ns(t0_ns + i as i64 * 10_000_000 - 1_000_000),
            b_nt: [(2e-5 + i as f64 * 1e-9) * 1e9, -1e-5 * 1e9, 4.5e-5 * 1e9],
        })
        .collect()
}

/// A multi-threaded tokio runtime for the store.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// Opens a store at `path` with satellite `sat-1` and the given sensors.
pub async fn store_with(path: &Path, sensors: &[&str]) -> Store {
    let store = Store::open(path).await.unwrap();
    store.insert_satellite("sat-1", "Test 1").await.unwrap();
    for s in sensors {
        store.insert_sensor("sat-1", s, None).await.unwrap();
    }
    store
}

/// Every stored sample of a sensor of `sat-1`, in time order.
pub async fn stored(store: &Store, sensor: &str) -> Vec<TelemetrySample> {
    let key = store.sensor("sat-1", sensor).await.unwrap().key;
    store
        .telemetry(
            key,
            Epoch::from_unix_ns(i64::MIN),
            Epoch::from_unix_ns(i64::MAX),
        )
        .await
        .unwrap()
}
