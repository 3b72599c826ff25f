//! IGRF-14 throughput: geodetic evaluations with a different time for every point (as along
//! an ephemeris), the batch API, one shared time, and the ECEF `FieldModel` path.
//!
//! Run with `cargo bench --bench igrf`; the figure is in elements (evaluations) per second.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magcal::geodesy::Geodetic;
use magcal::geomag::{FieldModel, Igrf14};
use magcal::time::Epoch;

const POINTS: usize = 10_000;

/// A small deterministic generator (splitmix64) so the inputs are the same on every run.
struct SplitMix(u64);

impl SplitMix {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_unit()
    }
}

/// Random (epoch, position) pairs: 1900 to 2030, uniform on the sphere, 0 to 2000 km.
fn inputs() -> Vec<(Epoch, Geodetic)> {
    let from = Igrf14::VALID_FROM_EPOCH.unix_ns() as f64;
    let to = Igrf14::VALID_TO_EPOCH.unix_ns() as f64;
    let mut rng = SplitMix(20_260_615);
    (0..POINTS)
        .map(|_| {
            let epoch = Epoch::from_unix_ns(rng.uniform(from, to) as i64);
            let lat_deg = rng.uniform(-1.0, 1.0).asin().to_degrees();
            let p = Geodetic {
                lat_deg,
                lon_deg: rng.uniform(-180.0, 180.0),
                alt_km: rng.uniform(0.0, 2000.0),
            };
            (epoch, p)
        })
        .collect()
}

fn bench_igrf(c: &mut Criterion) {
    let igrf = Igrf14::get();
    let points = inputs();
    let same_time: Vec<(Epoch, Geodetic)> = points.iter().map(|&(_, p)| (points[0].0, p)).collect();
    let ecef: Vec<(Epoch, [f64; 3])> = points.iter().map(|&(t, p)| (t, p.to_ecef_km())).collect();

    let mut group = c.benchmark_group("igrf14");
    group.throughput(Throughput::Elements(POINTS as u64));
    group.bench_function("geodetic, a different time per point", |b| {
        b.iter(|| {
            for (t, p) in &points {
                black_box(igrf.field_geodetic(black_box(*t), black_box(p)).ok());
            }
        })
    });
    group.bench_function("geodetic batch, a different time per point", |b| {
        b.iter(|| black_box(igrf.field_geodetic_batch(black_box(&points))))
    });
    group.bench_function("geodetic batch, one time for all points", |b| {
        b.iter(|| black_box(igrf.field_geodetic_batch(black_box(&same_time))))
    });
    let model: &dyn FieldModel = igrf;
    group.bench_function("FieldModel ECEF, a different time per point", |b| {
        b.iter(|| {
            for (t, p) in &ecef {
                black_box(model.field_ecef_nt(black_box(*t), black_box(*p)).ok());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_igrf);
criterion_main!(benches);
