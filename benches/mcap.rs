//! MCAP import throughput on 10^6 ROS 2 `sensor_msgs/msg/MagneticField` messages (zstd
//! chunks of 1 MiB, a 10 Hz series with `frame_id = "mag_body"`, 124-byte messages), read
//! from a file written once into a temporary directory:
//! - `parse`: [`read_mcap`] from the file (CRC checks, zstd, CDR decoding, tesla → nT);
//! - `parse_and_store`: the same, then `Store::import_mcap` into a fresh SQLite file (one
//!   transaction), i.e. what `magcal import mcap` does.
//!
//! Run: `cargo bench --bench mcap`.

use std::collections::BTreeMap;
use std::fs::File;
use std::hint::black_box;
use std::io::BufReader;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magcal::store::Store;
use magcal::telemetry::cdr::{MagneticFieldMsg, encode_magnetic_field};
use magcal::telemetry::mcap::{McapOptions, read_mcap};
use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};

const MESSAGES: usize = 1_000_000;

/// Writes the benchmark file: 10^6 messages at 10 Hz from 2026-01-01T00:00:00Z.
fn write_file(path: &Path) {
    let schema = include_bytes!("../tests/data/mcap/MagneticField.msg");
    let file = std::io::BufWriter::new(File::create(path).unwrap());
    let mut w = WriteOptions::new()
        .profile("ros2")
        .compression(Some(Compression::Zstd))
        .create(file)
        .unwrap();
    let schema_id = w
        .add_schema("sensor_msgs/msg/MagneticField", "ros2msg", schema)
        .unwrap();
    let channel = w
        .add_channel(schema_id, "/mag", "cdr", &BTreeMap::new())
        .unwrap();
    let t0: i64 = 1_767_225_600_000_000_000;
    let cov = [1e-18, 0.0, 0.0, 0.0, 1e-18, 0.0, 0.0, 0.0, 1e-18];
    for i in 0..MESSAGES {
        let t = t0 + i as i64 * 100_000_000;
        let phase = i as f64 * 1e-3;
        let msg = MagneticFieldMsg {
            stamp_sec: (t / 1_000_000_000) as i32,
            stamp_nanosec: (t % 1_000_000_000) as u32,
            field_t: [
                2e-5 * phase.cos(),
                2e-5 * phase.sin(),
                -4e-5 + 1e-9 * (i % 7) as f64,
            ],
        };
        let data = encode_magnetic_field(&msg, "mag_body", &cov, false);
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence: i as u32,
                log_time: t as u64,
                publish_time: t as u64,
            },
            &data,
        )
        .unwrap();
    }
    w.finish().unwrap();
}

fn parse(path: &Path) -> magcal::telemetry::mcap::McapContents {
    let reader = BufReader::with_capacity(1 << 16, File::open(path).unwrap());
    let contents = read_mcap(reader, &McapOptions::default()).unwrap();
    assert_eq!(contents.channels[0].samples.len(), MESSAGES);
    contents
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.mcap");
    write_file(&path);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();

    let mut group = c.benchmark_group("mcap_1e6_magneticfield_zstd");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    group.throughput(Throughput::Elements(MESSAGES as u64));
    group.bench_function("parse", |b| b.iter(|| black_box(parse(&path))));
    group.bench_function("parse_and_store", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for k in 0..iters {
                let db = dir.path().join(format!("bench-{k}.db"));
                let store = runtime.block_on(async {
                    let store = Store::open(&db).await.unwrap();
                    store.insert_satellite("sat-1", "Bench").await.unwrap();
                    store.insert_sensor("sat-1", "mag-1", None).await.unwrap();
                    store
                });
                let start = Instant::now();
                let contents = parse(&path);
                let report = runtime
                    .block_on(store.import_mcap("sat-1", "mag-1", &contents))
                    .unwrap();
                total += start.elapsed();
                assert_eq!(report.channels[0].imported, MESSAGES);
                runtime.block_on(store.close());
                drop(store);
                for suffix in ["", "-wal", "-shm"] {
                    let _ = std::fs::remove_file(format!("{}{suffix}", db.display()));
                }
            }
            total
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
