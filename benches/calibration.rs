//! Calibration speed: centered, TWOSTEP and consistent (symmetric fit, default options with
//! robust mode on) on 10³, 10⁵ and 10⁶ samples of the paper's sensor (full sphere of field
//! directions, |R| uniform in 20–50 µT, 300 nT noise). Single-threaded by construction.
//!
//! Run: `cargo bench --bench calibration`.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use magcal::calibration::linalg;
use magcal::calibration::{self, Fit, Method, Noise, Options, Params, Sample};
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

criterion_group!(benches, bench);
criterion_main!(benches);
