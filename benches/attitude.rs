//! Throughput of rotating the reference field into the body frame ([`reference_to_body`]):
//! 10^6 samples at 10 Hz (27.8 h) against an EME2000 attitude with a record every second
//! (a star tracker at 1 Hz, tumbling at 1°/s about a tilted axis), so every sample is a SLERP
//! between records and a SLERP on the 60 s ITRF → EME2000 grid, then two quaternion
//! transforms. Also the same with the attitude in ITRF (no frame rotation), and the AEM parse
//! of the 100 000-record file.
//!
//! On a shared machine wall-clock throughput follows the load, so the bench also prints the
//! thread CPU time per sample of a one-thread pass (slices below the parallel threshold, CPU
//! time from `/proc/thread-self/schedstat`), which does not.
//!
//! Run: `cargo bench --bench attitude`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magcal::attitude::{BodyOptions, Quaternion, aem, reference_to_body};
use magcal::orbit::EarthOrientation;
use magcal::time::Epoch;

const SAMPLES: usize = 1_000_000;

/// A 2.0 AEM from `frame` to the body with a record every second for 28 h.
fn aem_text(frame: &str) -> String {
    let start = Epoch::parse_rfc3339("2026-01-01T00:00:00Z").unwrap();
    let records = 28 * 3600 + 1;
    let mut text = format!(
        "CCSDS_AEM_VERS = 2.0\nCREATION_DATE = 2026-01-01T00:00:00\nORIGINATOR = MAGCAL-BENCH\n\
         META_START\nOBJECT_NAME = BENCH\nOBJECT_ID = 2026-001A\nREF_FRAME_A = {frame}\n\
         REF_FRAME_B = SC_BODY_1\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-01-01T00:00:00\n\
         STOP_TIME = 2026-01-02T04:00:00\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n"
    );
    for k in 0..records {
        let q = Quaternion::from_axis_angle([0.3, -0.5, 0.8], (k as f64).to_radians()).unwrap();
        let t = start.checked_add_ns(k as i64 * 1_000_000_000).unwrap();
        let (y, mo, d, h, mi, s, _) = t.to_utc_fields();
        text.push_str(&format!(
            "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02} {:.15} {:.15} {:.15} {:.15}\n",
            q.x, q.y, q.z, q.w
        ));
    }
    text.push_str("DATA_STOP\n");
    text
}

fn bench(c: &mut Criterion) {
    let start = Epoch::parse_rfc3339("2026-01-01T00:00:00.05Z").unwrap();
    let times: Vec<Epoch> = (0..SAMPLES as i64)
        .map(|k| start.checked_add_ns(k * 100_000_000).unwrap())
        .collect();
    let fields: Vec<[f64; 3]> = (0..SAMPLES)
        .map(|k| {
            let a = k as f64 * 1e-3;
            [20_000.0 * a.cos(), 20_000.0 * a.sin(), -35_000.0]
        })
        .collect();
    let eop = EarthOrientation::none();
    let options = BodyOptions::default();
    let eme = aem_text("EME2000");
    let mut group = c.benchmark_group("attitude");
    group.sample_size(10);
    group.throughput(Throughput::Elements(SAMPLES as u64));
    for (name, text) in [("eme2000", &eme), ("itrf", &aem_text("ITRF"))] {
        let history = aem::parse(text).unwrap().history;
        let r = reference_to_body(&history, &eop, &times, &fields, &options).unwrap();
        assert_eq!(r.used, SAMPLES);
        group.bench_function(format!("reference_to_body_{name}_1e6"), |b| {
            b.iter(|| {
                reference_to_body(&history, &eop, black_box(&times), &fields, &options).unwrap()
            })
        });
    }
    for (name, text) in [("eme2000", &eme), ("itrf", &aem_text("ITRF"))] {
        let history = aem::parse(text).unwrap().history;
        let slice = 50_000;
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let before = thread_cpu_ns();
            for (ts, fs) in times.chunks(slice).zip(fields.chunks(slice)) {
                black_box(reference_to_body(&history, &eop, ts, fs, &options).unwrap());
            }
            best = best.min((thread_cpu_ns() - before) as f64 / SAMPLES as f64);
        }
        println!(
            "attitude/{name}: one thread, {best:.1} ns CPU per sample = {:.2} M samples/s per core",
            1e3 / best
        );
    }
    group.throughput(Throughput::Elements(28 * 3600 + 1));
    group.bench_function("aem_parse_100k_records", |b| {
        b.iter(|| aem::parse(black_box(&eme)).unwrap())
    });
    group.finish();
}

/// CPU time of the calling thread, ns (Linux: the first field of
/// `/proc/thread-self/schedstat`).
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .expect("/proc/thread-self/schedstat")
}

criterion_group!(benches, bench);
criterion_main!(benches);
