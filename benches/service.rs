//! Service throughput, measured end to end over real HTTP on a real SQLite file:
//! CSV ingest of 10⁶ samples (samples/s), the same with one auxiliary channel (`temp_c`), and a
//! 10⁶-sample calibration job from submission to success (seconds), each repeated a few times. A harness benchmark (`harness = false`): the
//! quantities are one-shot wall-clock figures of a whole server, not micro-benchmarks.
//!
//! Run: `cargo bench --bench service` (about a minute; set MAGCAL_BENCH_SAMPLES to change N).
//! On PostgreSQL: `MAGCAL_BENCH_BACKEND=postgres MAGCAL_TEST_POSTGRES=postgres://…` (a fresh
//! database of that server per round, as the tests make them; see
//! `scripts/pg-test-cluster.sh`).

#[path = "../tests/it/support/mod.rs"]
mod support;

use std::time::{Duration, Instant};

use serde_json::json;
use support::{TestServer, dataset};

fn main() {
    // `cargo bench` passes `--bench`; ignore any arguments.
    let n: usize = std::env::var("MAGCAL_BENCH_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let rounds: usize = std::env::var("MAGCAL_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    // RUST_LOG=magcal=info shows the job's stage timings.
    if std::env::var_os("RUST_LOG").is_some() {
        tracing_subscriber::fmt()
            .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
            .with_writer(std::io::stderr)
            .init();
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(async move {
        eprintln!("generating a {n}-sample pass ...");
        let data = dataset(n, 0.1, 7);
        let mut ingest = Vec::new();
        let mut ingest_aux = Vec::new();
        let mut jobs = Vec::new();
        let mut with_aux = String::with_capacity(data.telemetry_csv.len() + n * 12);
        for (k, line) in data.telemetry_csv.lines().enumerate() {
            with_aux.push_str(line);
            if k == 0 {
                with_aux.push_str(",temp_c\n");
            } else {
                with_aux.push_str(&format!(",{}\n", 20.0 + (k % 1000) as f64 * 1e-3));
            }
        }
        for round in 0..rounds {
            let server = if std::env::var("MAGCAL_BENCH_BACKEND").as_deref() == Ok("postgres") {
                let db = support::db::TestDb::postgres()
                    .await
                    .expect("MAGCAL_TEST_POSTGRES names the server");
                TestServer::start_on(db, 2, 1024 * 1024 * 1024).await
            } else {
                TestServer::start(2, 1024 * 1024 * 1024).await
            };
            server
                .create_sensor("sat", "mag", Some(data.sigma_nt))
                .await;
            let (s, _) = server
                .post_body(
                    "/satellites/sat/ephemerides",
                    "text/plain",
                    data.oem.clone(),
                )
                .await;
            assert_eq!(s, 201);
            let body = data.telemetry_csv.clone();
            let t = Instant::now();
            let (s, r) = server
                .post_body("/satellites/sat/sensors/mag/telemetry", "text/csv", body)
                .await;
            let secs = t.elapsed().as_secs_f64();
            assert_eq!(s, 200, "{r}");
            assert_eq!(r["stored"].as_u64(), Some(n as u64));
            ingest.push(n as f64 / secs);
            server.create_sensor("sat", "mag-aux", None).await;
            let t = Instant::now();
            let (s, r) = server
                .post_body(
                    "/satellites/sat/sensors/mag-aux/telemetry",
                    "text/csv",
                    with_aux.clone(),
                )
                .await;
            let aux_secs = t.elapsed().as_secs_f64();
            assert_eq!(s, 200, "{r}");
            assert_eq!(r["stored"].as_u64(), Some(n as u64));
            ingest_aux.push(n as f64 / aux_secs);
            let t = Instant::now();
            let (s, job) = server
                .post_json(
                    "/jobs",
                    json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(),
                           "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()}),
                )
                .await;
            assert_eq!(s, 202);
            let done = server
                .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(300))
                .await;
            let job_secs = t.elapsed().as_secs_f64();
            assert_eq!(done["status"], "succeeded", "{done}");
            jobs.push(job_secs);
            eprintln!(
                "round {round}: ingest {:.0} samples/s ({secs:.2} s), with temp_c {:.0} samples/s ({aux_secs:.2} s), job {job_secs:.2} s",
                n as f64 / secs,
                n as f64 / aux_secs
            );
            server.stop().await;
        }
        let best = |v: &[f64], max: bool| {
            v.iter()
                .copied()
                .fold(if max { 0.0 } else { f64::INFINITY }, |a, b| {
                    if max { a.max(b) } else { a.min(b) }
                })
        };
        println!(
            "service/ingest_csv/{n}: best {:.0} samples/s, all {:?}",
            best(&ingest, true),
            ingest.iter().map(|v| v.round()).collect::<Vec<_>>()
        );
        println!(
            "service/ingest_csv_aux/{n}: best {:.0} samples/s, all {:?}",
            best(&ingest_aux, true),
            ingest_aux.iter().map(|v| v.round()).collect::<Vec<_>>()
        );
        println!(
            "service/job_end_to_end/{n}: best {:.2} s, all {:?}",
            best(&jobs, false),
            jobs.iter()
                .map(|v| (v * 100.0).round() / 100.0)
                .collect::<Vec<_>>()
        );
    });
}
