//! Reference-field throughput for 10^6 instants from an OEM ephemeris: the full reference
//! field (position, geodetic coordinates, IGRF-14 in ECEF and NED, |R|; parallel on rayon's
//! pool) and, for scale, the ITRF positions alone on one thread.
//!
//! Run: `cargo bench --bench reference`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use magcal::geomag::igrf::Igrf14;
use magcal::orbit::{Ephemeris, Frame, Method, OemRecord, OemWriter, write_kvn};
use magcal::reference::reference_field;
use magcal::time::Epoch;

const INSTANTS: usize = 1_000_000;

/// An EME2000 OEM of a 500 km, 97.4° circular orbit: one state a minute for 12 days.
fn oem() -> String {
    let mu = 398_600.441_8_f64;
    let a = 6878.137_f64;
    let n = (mu / a.powi(3)).sqrt();
    let (si, ci) = 97.4_f64.to_radians().sin_cos();
    let start = Epoch::parse_rfc3339("2026-01-01T00:00:00Z").unwrap();
    let states: Vec<OemRecord> = (0..=(12 * 1440))
        .map(|k| {
            let t = 60.0 * f64::from(k);
            let (su, cu) = (n * t).sin_cos();
            OemRecord {
                epoch: start.checked_add_ns(i64::from(k) * 60_000_000_000).unwrap(),
                position_km: [a * cu, a * su * ci, a * su * si],
                velocity_km_s: [-a * n * su, a * n * cu * ci, a * n * cu * si],
            }
        })
        .collect();
    write_kvn(&OemWriter {
        comments: &[],
        creation_date: start,
        originator: "MAGCAL-BENCH",
        object_name: "BENCH",
        object_id: "2026-001A",
        frame: Frame::Eme2000,
        interpolation: Method::Lagrange { degree: 7 },
        states: &states,
        time_decimals: 3,
        position_decimals: 6,
        velocity_decimals: 9,
    })
    .unwrap()
}

/// 10^6 instants at 1 Hz from 2026-01-01T00:00:30Z (11.6 days), with a 0.25 s offset so that
/// none falls on a tabulated state.
fn instants() -> Vec<Epoch> {
    let start = Epoch::parse_rfc3339("2026-01-01T00:00:30.25Z").unwrap();
    (0..INSTANTS as i64)
        .map(|k| start.checked_add_ns(k * 1_000_000_000).unwrap())
        .collect()
}

fn bench(c: &mut Criterion) {
    let eph = Ephemeris::from_oem(&oem()).unwrap();
    let times = instants();
    let mut group = c.benchmark_group("reference_1e6_instants");
    group.sample_size(10);
    let model = Igrf14::get();
    group.bench_function("reference_field_parallel", |b| {
        b.iter(|| black_box(reference_field(&eph, model, black_box(&times)).unwrap()))
    });
    group.bench_function("positions_itrf_sequential", |b| {
        b.iter(|| black_box(eph.positions_itrf_km(black_box(&times)).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
