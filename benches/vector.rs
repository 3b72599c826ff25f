//! Vector-fit speed: 10⁶ samples with two auxiliary channels (magnetorquer currents), the
//! attitude-aided vector fit (`calibrate_vector`, default options: robust rounds, split-window
//! check, the scalar check) beside the consistent scalar fit of the same samples with the same
//! channels (`calibrate_flight`, default options) and the plain 9-parameter consistent fit.
//! The paper's sensor (300 nT noise), a 1° misalignment, field directions over the sphere.
//!
//! Run: `cargo bench --bench vector`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use magcal::calibration::flight::{AuxTerm, Channel, ModelOptions};
use magcal::calibration::linalg;
use magcal::calibration::vector::rotation;
use magcal::calibration::{
    self, FlightData, Noise, Options, Params, Sample, VectorData, VectorOptions, VectorSample,
    calibrate_flight, calibrate_vector,
};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

const N: usize = 1_000_000;
const SIGMA: f64 = 300.0;

fn data() -> (VectorData, VectorOptions) {
    let truth = Params::from_p(&[7000.0, 5000.0, 9000.0, 0.8, 0.2, 0.5, 0.07, 0.08, 0.05]);
    let inv = linalg::invert(&truth.correction()).expect("invertible");
    let q = rotation::exp(&[0.01, -0.012, 0.008]);
    let c = [[0.8, -0.3, 0.5], [-0.2, 0.6, 0.4]];
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let normal3 = |rng: &mut rand::rngs::StdRng| -> [f64; 3] {
        std::array::from_fn(|_| StandardNormal.sample(rng))
    };
    let mut currents = [Vec::with_capacity(N), Vec::with_capacity(N)];
    let mut now = [0.0; 2];
    let samples = (0..N)
        .map(|k| {
            if k % 30 == 0 {
                now = std::array::from_fn(|_| 200.0 * rng.random::<f64>() - 100.0);
            }
            currents[0].push(now[0]);
            currents[1].push(now[1]);
            let g = normal3(&mut rng);
            let m = 20_000.0 + 30_000.0 * rng.random::<f64>();
            let r = g.map(|v| v / linalg::norm3(&g) * m);
            let h = linalg::mat_vec(&linalg::transpose(&q), &r);
            let e = normal3(&mut rng);
            let v: [f64; 3] = std::array::from_fn(|i| {
                h[i] + truth.b[i] + c[0][i] * now[0] + c[1][i] * now[1] + SIGMA * e[i]
            });
            VectorSample {
                measured: linalg::mat_vec(&inv, &v),
                reference_body: r,
            }
        })
        .collect();
    let names = ["mtq_x_ma", "mtq_y_ma"];
    let [a, b] = currents;
    let channels = vec![
        Channel {
            name: names[0].into(),
            values: a,
        },
        Channel {
            name: names[1].into(),
            values: b,
        },
    ];
    let options = VectorOptions {
        aux: names
            .iter()
            .map(|n| AuxTerm {
                name: (*n).into(),
                reference: 0.0,
            })
            .collect(),
        time_shift: false,
    };
    (
        VectorData {
            samples,
            time_s: Vec::new(),
            channels,
        },
        options,
    )
}

fn bench(c: &mut Criterion) {
    let (vector, vector_options) = data();
    let scalar = FlightData {
        samples: vector
            .samples
            .iter()
            .map(|s| Sample {
                measured: s.measured,
                reference_magnitude: linalg::norm3(&s.reference_body),
            })
            .collect(),
        channels: vector.channels.clone(),
        ..FlightData::default()
    };
    let model = ModelOptions {
        aux: vector_options.aux.clone(),
        ..ModelOptions::default()
    };
    let options = Options::default();
    let noise = Noise::Isotropic { sigma: SIGMA };
    let mut group = c.benchmark_group("vector");
    group.throughput(Throughput::Elements(N as u64));
    group.sample_size(10);
    group.bench_function("vector-2aux", |b| {
        b.iter(|| {
            calibrate_vector(black_box(&vector), noise, &options, &vector_options).expect("fit")
        })
    });
    group.bench_function("consistent-2aux", |b| {
        b.iter(|| calibrate_flight(black_box(&scalar), noise, &options, &model).expect("fit"))
    });
    group.bench_function("consistent-plain", |b| {
        b.iter(|| calibration::calibrate(black_box(&scalar.samples), noise, &options).expect("fit"))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
