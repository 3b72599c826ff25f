//! Reference-field throughput for 10^6 instants from an OEM ephemeris: the full reference
//! field (position, geodetic coordinates, IGRF-14 in ECEF and NED, |R|; parallel on rayon's
//! pool) and, for scale, the ITRF positions alone on one thread.
//!
//! Run: `cargo bench --bench reference`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use magcal::geomag::igrf::Igrf14;
use magcal::orbit::Ephemeris;
use magcal::reference::reference_field;
use magcal::time::Epoch;

const INSTANTS: usize = 1_000_000;

/// An EME2000 OEM of a 500 km, 97.4° circular orbit: one state a minute for 12 days.
fn oem() -> String {
    let mu = 398_600.441_8_f64;
    let a = 6878.137_f64;
    let n = (mu / a.powi(3)).sqrt();
    let (si, ci) = 97.4_f64.to_radians().sin_cos();
    let mut s = String::from(
        "CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2026-01-01T00:00:00\nORIGINATOR = MAGCAL-BENCH\n\
         META_START\nOBJECT_NAME = BENCH\nOBJECT_ID = 2026-001A\nCENTER_NAME = EARTH\n\
         REF_FRAME = EME2000\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-01-01T00:00:00\n\
         STOP_TIME = 2026-01-13T00:00:00\nINTERPOLATION = LAGRANGE\nINTERPOLATION_DEGREE = 7\n\
         META_STOP\n",
    );
    let start = Epoch::parse_rfc3339("2026-01-01T00:00:00Z").unwrap();
    for k in 0..=(12 * 1440) {
        let t = 60.0 * f64::from(k);
        let (su, cu) = (n * t).sin_cos();
        let p = [a * cu, a * su * ci, a * su * si];
        let v = [-a * n * su, a * n * cu * ci, a * n * cu * si];
        let label = start
            .checked_add_ns(i64::from(k) * 60_000_000_000)
            .unwrap()
            .to_rfc3339();
        s.push_str(&format!(
            "{} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9}\n",
            label.trim_end_matches('Z'),
            p[0],
            p[1],
            p[2],
            v[0],
            v[1],
            v[2]
        ));
    }
    s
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
