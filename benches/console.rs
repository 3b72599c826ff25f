//! The requests each console page makes, on a loaded database: one sensor with 1000 versions
//! (one real job on a small simulated pass, then copied with SQL: `tests/it/console/seed.rs`).
//!
//! - fleet page: `GET /fleet`;
//! - sensor page: `GET …/sensors/{sensor}` and `GET …/calibrations?view=summary`;
//! - version page: `GET …/calibrations/{v}`, the version in force, and
//!   `GET …/calibrations/{v}/residuals?points=300`;
//! - for comparison, the full list `GET …/calibrations` the pages read before.
//!
//! Each is timed over real HTTP against a server in this process. The answer sizes are printed
//! first. Run: `cargo bench --bench console` (under a minute).

#[path = "../tests/it/support/mod.rs"]
mod support;

#[path = "../tests/it/console/seed.rs"]
mod seed;

use criterion::{Criterion, criterion_group, criterion_main};
use serde_json::json;
use support::{TestServer, dataset};

/// Versions of the loaded sensor.
const VERSIONS: i64 = 1000;

fn bench(c: &mut Criterion) {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let (server, in_force) = runtime.block_on(async {
        let server = TestServer::start(1, 64 << 20).await;
        let data = dataset(2000, 1.0, 7);
        server
            .create_sensor("sat", "mag", Some(data.sigma_nt))
            .await;
        server.upload_dataset("sat", "mag", &data).await;
        let job = server
            .run_job(
                json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(),
                "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()}),
            )
            .await;
        assert_eq!(job["status"], "succeeded", "{job}");
        let in_force =
            seed::seed_versions(&server.dir.path().join("magcal.db"), "sat", "mag", VERSIONS).await;
        (server, in_force)
    });
    let sensor = format!("{}/satellites/sat/sensors/mag", server.api);
    let pages: Vec<(&str, Vec<String>)> = vec![
        ("fleet", vec![format!("{}/fleet", server.api)]),
        (
            "sensor",
            vec![
                sensor.clone(),
                format!("{sensor}/calibrations?view=summary"),
            ],
        ),
        (
            "version",
            vec![
                format!("{sensor}/calibrations/{VERSIONS}"),
                format!("{sensor}/calibrations/{in_force}"),
                format!("{sensor}/calibrations/{VERSIONS}/residuals?points=300"),
            ],
        ),
        ("full_list", vec![format!("{sensor}/calibrations")]),
    ];
    let fetch = |url: &str| {
        let url = url.to_string();
        let client = server.client.clone();
        async move {
            let r = client.get(&url).send().await.expect("request");
            assert!(r.status().is_success(), "{url}: {}", r.status());
            r.bytes().await.expect("body").len()
        }
    };
    for (page, urls) in &pages {
        let sizes: Vec<usize> = runtime.block_on(async {
            let mut v = Vec::new();
            for u in urls {
                v.push(fetch(u).await);
            }
            v
        });
        eprintln!("console/{page}: answer sizes {sizes:?} bytes");
    }
    let mut group = c.benchmark_group(format!("console_{VERSIONS}_versions"));
    group.sample_size(20);
    for (page, urls) in &pages {
        group.bench_function(*page, |b| {
            b.iter(|| {
                runtime.block_on(async {
                    // A page makes its requests together.
                    let all = urls.iter().map(|u| fetch(u));
                    futures_util::future::join_all(all).await
                })
            })
        });
    }
    group.finish();
    runtime.block_on(server.stop());
}

criterion_group!(benches, bench);
criterion_main!(benches);
