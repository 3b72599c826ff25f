//! Speed of the paper's experiment: the 100-run Monte Carlo of each profile with the default
//! settings (10 801 samples per run, three methods per run, rayon over all cores), end to end
//! as `magcal simulate` runs it: profile (orbit propagation and IGRF-14), runs, summary.
//! Budget: at most 10 s per profile on the 2-core development machine.
//!
//! Also the pieces: building the orbital profile alone, and one run (noise plus the three
//! calibrations) on one core.
//!
//! Run: `cargo bench --bench simulation`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use magcal::simulation::{self, PreparedProfile, ProfileKind, Settings, montecarlo};

fn bench(c: &mut Criterion) {
    let settings = Settings::default();
    let mut group = c.benchmark_group("monte_carlo_100_runs");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    for kind in [ProfileKind::Orbit, ProfileKind::Spherical] {
        group.bench_function(kind.as_str(), |b| {
            b.iter(|| {
                let out = simulation::simulate(kind, black_box(&settings), &|_| {})
                    .expect("simulation runs");
                black_box(out)
            })
        });
    }
    group.finish();

    let mut group = c.benchmark_group("pieces");
    group.sample_size(20);
    group.bench_function("orbit_profile_build", |b| {
        b.iter(|| {
            black_box(PreparedProfile::build(ProfileKind::Orbit, black_box(&settings)).unwrap())
        })
    });
    for kind in [ProfileKind::Orbit, ProfileKind::Spherical] {
        let profile = PreparedProfile::build(kind, &settings).unwrap();
        group.bench_function(format!("one_run_three_methods/{kind}"), |b| {
            b.iter(|| {
                black_box(montecarlo::one_run(
                    black_box(&profile.fields_body_nt),
                    &settings.sensor,
                    &settings.monte_carlo,
                    0,
                ))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
