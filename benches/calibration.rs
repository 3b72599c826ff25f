//! Calibration speed: centered, TWOSTEP and consistent (symmetric fit, default options with
//! robust mode on) on 10³, 10⁵ and 10⁶ samples of the paper's sensor (full sphere of field
//! directions, |R| uniform in 20–50 µT, 300 nT noise). Single-threaded by construction.
//!
//! Group `flight`: 10⁶ samples with one auxiliary channel and the index-driven external field,
//! the flight model beside today's consistent fit on the same samples.
//!
//! Run: `cargo bench --bench calibration` (only the flight group: `-- flight`).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use magcal::calibration::flight::{AuxTerm, Channel, ExternalModel, ModelOptions};
use magcal::calibration::linalg;
use magcal::calibration::{
    self, Fit, FlightData, Method, Noise, Options, Params, Sample, calibrate_flight,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

fn samples(n: usize) -> Vec<Sample> {
    let truth = Params::from_p(&[7000.0, 5000.0, 9000.0, 0.8, 0.2, 0.5, 0.07, 0.08, 0.05]);
    let inv = linalg::invert(&truth.correction()).expect("invertible");
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let normal3 = |rng: &mut rand::rngs::StdRng| -> [f64; 3] {
        std::array::from_fn(|_| StandardNormal.sample(rng))
    };
    (0..n)
        .map(|_| {
            let g = normal3(&mut rng);
            let m = 20_000.0 + 30_000.0 * rng.random::<f64>();
            let h = g.map(|v| v / linalg::norm3(&g) * m);
            let e = normal3(&mut rng);
            let v: [f64; 3] = std::array::from_fn(|i| h[i] + truth.b[i] + 300.0 * e[i]);
            Sample {
                measured: linalg::mat_vec(&inv, &v),
                reference_magnitude: m,
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("calibrate");
    for n in [1_000usize, 100_000, 1_000_000] {
        let data = samples(n);
        group.throughput(Throughput::Elements(n as u64));
        if n >= 100_000 {
            group.sample_size(10);
        }
        for method in [Method::Centered, Method::TwoStep, Method::Consistent] {
            let options = Options {
                method,
                fit: Fit::Symmetric,
                ..Options::default()
            };
            group.bench_with_input(BenchmarkId::new(method.as_str(), n), &data, |b, data| {
                b.iter(|| {
                    calibration::calibrate(
                        black_box(data),
                        Noise::Isotropic { sigma: 300.0 },
                        &options,
                    )
                    .expect("fit")
                })
            });
        }
        if n == 1_000_000 {
            let options = Options {
                method: Method::TwoStep,
                robust: None,
                ..Options::default()
            };
            group.bench_with_input(
                BenchmarkId::new("twostep-no-robust", n),
                &data,
                |b, data| {
                    b.iter(|| {
                        calibration::calibrate(
                            black_box(data),
                            Noise::Isotropic { sigma: 300.0 },
                            &options,
                        )
                        .expect("fit")
                    })
                },
            );
        }
    }
    group.finish();
}

/// 10⁶ samples with a temperature channel (bias 6, −4, 8 nT/°C) and an index-driven
/// external field (q = 1): the flight model with one aux channel and `external index` beside
/// today's consistent fit on the same samples.
fn flight_data(n: usize) -> FlightData {
    let mut data = FlightData {
        dipole_axis: Some([0.05, -0.16, 0.985]),
        ..FlightData::default()
    };
    let z = [0.05, -0.16, 0.985];
    let truth = Params::from_p(&[7000.0, 5000.0, 9000.0, 0.8, 0.2, 0.5, 0.07, 0.08, 0.05]);
    let inv = linalg::invert(&truth.correction()).expect("invertible");
    let mut rng = rand::rngs::StdRng::seed_from_u64(43);
    let normal3 = |rng: &mut rand::rngs::StdRng| -> [f64; 3] {
        std::array::from_fn(|_| StandardNormal.sample(rng))
    };
    let (mut temp, mut index, mut dirs) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..n {
        let t = k as f64;
        let g = normal3(&mut rng);
        let rv = normal3(&mut rng);
        let rhat = rv.map(|v| v / linalg::norm3(&rv));
        let m = 20_000.0 + 30_000.0 * rng.random::<f64>();
        let x = 20.0 + 12.0 * (t / 570.0).sin();
        let i = -22.0 + 12.0 * (t / 8640.0).cos();
        let mag = m + i * linalg::dot(&rhat, &z);
        let h = g.map(|v| v / linalg::norm3(&g) * mag);
        let e = normal3(&mut rng);
        let c = [6.0, -4.0, 8.0];
        let v: [f64; 3] =
            std::array::from_fn(|j| h[j] + truth.b[j] + c[j] * (x - 20.0) + 300.0 * e[j]);
        data.samples.push(Sample {
            measured: linalg::mat_vec(&inv, &v),
            reference_magnitude: m,
        });
        temp.push(x);
        index.push(i);
        dirs.push(rhat);
    }
    data.channels = vec![Channel {
        name: "temp_c".into(),
        values: temp,
    }];
    data.index_nt = Some(index);
    data.reference_direction = Some(dirs);
    data
}

fn bench_flight(c: &mut Criterion) {
    let mut group = c.benchmark_group("flight");
    let n = 1_000_000;
    let data = flight_data(n);
    group.throughput(Throughput::Elements(n as u64));
    group.sample_size(10);
    let options = Options::default();
    let noise = Noise::Isotropic { sigma: 300.0 };
    group.bench_with_input(BenchmarkId::new("consistent", n), &data, |b, data| {
        b.iter(|| calibration::calibrate(black_box(&data.samples), noise, &options).expect("fit"))
    });
    let model = ModelOptions {
        aux: vec![AuxTerm {
            name: "temp_c".into(),
            reference: 20.0,
        }],
        external: ExternalModel::Index,
        ..ModelOptions::default()
    };
    group.bench_with_input(BenchmarkId::new("flight-aux-index", n), &data, |b, data| {
        b.iter(|| calibrate_flight(black_box(data), noise, &options, &model).expect("fit"))
    });
    group.finish();
}

criterion_group!(benches, bench, bench_flight);
criterion_main!(benches);
