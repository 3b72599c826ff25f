//! PostgreSQL against SQLite, on the real `magcal serve` binary over HTTP (the telemetry of
//! `scale`: the simulated 10 Hz pass rounded to 0.001 nT):
//! - `ingest`: CSV ingest of N samples from one client (samples/s, best of 3 fresh
//!   databases), on each backend;
//! - `job`: an N-sample job from submission to success (best of 5), on each backend;
//! - `jobs_under_ingest`: POST /jobs latency (p50, p99, max) while 32 clients ingest bodies of
//!   20 000 samples into 32 sensors, on each backend;
//! - `drain`: 100 queued jobs of 10⁵ samples drained by one instance with 3 workers and by
//!   three instances with one worker each, on one PostgreSQL database (the same workers and
//!   cores: the difference is what coordination across instances costs), after one warm-up
//!   job per instance, twice each, alternated.
//!
//! Run: `MAGCAL_TEST_POSTGRES=postgres://… cargo bench --bench postgres` (a server as
//! `scripts/pg-test-cluster.sh start` makes one; each part takes a fresh database of it).
//! `MAGCAL_BENCH_ONLY=ingest,job` picks parts; N = `MAGCAL_BENCH_SAMPLES` (default 10⁶). A
//! harness benchmark: these are one-shot wall-clock figures of whole servers.

#[path = "../tests/it/support/mod.rs"]
mod support;

#[path = "common/pass.rs"]
mod pass;

#[path = "common/service.rs"]
mod service;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use magcal::store::{JobStatus, Store};
use pass::{bodies, quantized};
use serde_json::json;
use service::{job, setup, window};
use support::binary::Binary;
use support::db::{Kind, TestDb};
use support::{Dataset, dataset};

/// A fresh database of `kind`.
async fn fresh(kind: Kind) -> TestDb {
    TestDb::of(kind)
        .await
        .expect("MAGCAL_TEST_POSTGRES names the PostgreSQL server")
}

fn name(kind: Kind) -> &'static str {
    match kind {
        Kind::Sqlite => "sqlite",
        Kind::Postgres => "postgres",
    }
}

fn best(v: &[f64], highest: bool) -> f64 {
    let init = if highest { 0.0 } else { f64::INFINITY };
    v.iter()
        .copied()
        .fold(init, |a, b| if highest { a.max(b) } else { a.min(b) })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// One client's CSV ingest of the whole pass into fresh databases (samples/s), then jobs over
/// it on the last one (seconds).
async fn ingest_and_job(kind: Kind, csv: &str, data: &Dataset, n: usize, jobs: bool) {
    let mut rates = Vec::new();
    let mut last = None;
    for _ in 0..3 {
        let db = fresh(kind).await;
        let server = Binary::start(Path::new(&db.url), &[]);
        setup(&server, "mag", data).await;
        let t = Instant::now();
        let (s, r) = server
            .post_body(
                "/satellites/sat/sensors/mag/telemetry",
                "text/csv",
                csv.to_string(),
            )
            .await;
        let secs = t.elapsed().as_secs_f64();
        assert_eq!(s, 200, "{r}");
        assert_eq!(r["stored"].as_u64(), Some(n as u64));
        rates.push(n as f64 / secs);
        last = Some((db, server));
    }
    println!(
        "postgres/ingest_csv/{}/{n}: best {:.0} samples/s, all {:?}",
        name(kind),
        best(&rates, true),
        rates.iter().map(|r| r.round()).collect::<Vec<_>>()
    );
    if !jobs {
        return;
    }
    let (_db, server) = last.unwrap();
    let server = server.restart(&[]);
    let mut times = Vec::new();
    for _ in 0..5 {
        times.push(job(&server, "mag", data).await);
    }
    println!(
        "postgres/job_end_to_end/{}/{n}: best {:.3} s, all {:.3?}",
        name(kind),
        best(&times, false),
        times
    );
}

/// POST /jobs latencies (ms, sorted) while 32 clients ingest 10 bodies of 20 000 samples
/// each into sensors of their own.
async fn jobs_under_ingest(kind: Kind, data: &Dataset) {
    let db = fresh(kind).await;
    let server = Arc::new(Binary::start(Path::new(&db.url), &[]));
    setup(&server, "mag", data).await;
    let (s, r) = server
        .post_body(
            "/satellites/sat/sensors/mag/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let pieces: Arc<Vec<String>> = Arc::new(
        bodies(&quantized(&data.telemetry_csv), 20_000)
            .into_iter()
            .take(10)
            .collect(),
    );
    for c in 0..32 {
        setup(&server, &format!("load-{c}"), data).await;
    }
    let started = Instant::now();
    let mut clients = Vec::new();
    for c in 0..32 {
        let (server, pieces) = (server.clone(), pieces.clone());
        clients.push(tokio::spawn(async move {
            for b in pieces.iter() {
                let (s, r) = server
                    .post_body(
                        &format!("/satellites/sat/sensors/load-{c}/telemetry"),
                        "text/csv",
                        b.clone(),
                    )
                    .await;
                assert_eq!(s, 200, "{r}");
            }
        }));
    }
    let mut latencies = Vec::new();
    let one_second = json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(),
        "end": data.first.checked_add_ns(1_000_000_000).unwrap().to_rfc3339()});
    while !clients.iter().all(|c| c.is_finished()) {
        let t = Instant::now();
        let (s, v) = server.post_json("/jobs", &one_second).await;
        assert_eq!(s, 202, "{v}");
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for c in clients {
        c.await.unwrap();
    }
    let ingest_s = started.elapsed().as_secs_f64();
    latencies.sort_by(f64::total_cmp);
    println!(
        "postgres/post_jobs_under_32_ingest_clients/{}: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms \
         over {} requests (32 clients ingested {} samples in {ingest_s:.2} s)",
        name(kind),
        percentile(&latencies, 0.5),
        percentile(&latencies, 0.99),
        latencies.last().copied().unwrap_or(0.0),
        latencies.len(),
        32 * pieces.len() * 20_000,
    );
}

/// 100 jobs over a pass of 10⁵ samples, submitted round-robin to `instances` instances of
/// `workers` workers each on one fresh PostgreSQL database; returns the seconds from the
/// first submission to the last success.
async fn drain(instances: usize, workers: usize, data: &Dataset) -> f64 {
    let db = fresh(Kind::Postgres).await;
    let workers = workers.to_string();
    let mut servers = vec![Binary::start(Path::new(&db.url), &[])];
    setup(&servers[0], "mag", data).await;
    let (s, r) = servers[0]
        .post_body(
            "/satellites/sat/sensors/mag/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    // The other instances (and the first, again) with the wanted worker count.
    let token = servers[0].token.clone();
    servers.clear();
    for _ in 0..instances {
        servers.push(Binary::spawn(
            Path::new(&db.url),
            token.clone(),
            &["--workers", &workers],
            &[],
        ));
    }
    let store = Store::connect(&db.url).await.unwrap();
    // One job through each instance first, so that no process's first-job costs (its heap,
    // the field model's tables) are timed.
    for server in &servers {
        job(server, "mag", data).await;
    }
    let t = Instant::now();
    for k in 0..100 {
        let (s, v) = servers[k % instances]
            .post_json("/jobs", &window("mag", data))
            .await;
        assert_eq!(s, 202, "{v}");
    }
    loop {
        let jobs = store.jobs(None, 1000).await.unwrap();
        if jobs
            .iter()
            .all(|j| !matches!(j.status, JobStatus::Queued | JobStatus::Running))
        {
            assert!(jobs.iter().all(|j| j.status == JobStatus::Succeeded));
            assert_eq!(jobs.len(), 100 + instances);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let secs = t.elapsed().as_secs_f64();
    // Where the time went: the timed jobs' own run time (claim to end) against the span, so
    // that a difference between the configurations shows as slower jobs or as idle workers.
    let jobs = store.jobs(None, 1000).await.unwrap();
    let runs: Vec<f64> = jobs
        .iter()
        .rev()
        .skip(instances)
        .filter_map(|j| Some(j.finished?.seconds_since(j.started?)))
        .collect();
    let mean_ms = 1e3 * runs.iter().sum::<f64>() / runs.len().max(1) as f64;
    let slots = (instances * workers.parse::<usize>().unwrap_or(1)) as f64;
    eprintln!(
        "drain: {instances} instance(s) x {workers} worker(s): {secs:.2} s, mean job run \
         {mean_ms:.1} ms, workers busy {:.0} %",
        100.0 * runs.iter().sum::<f64>() / (slots * secs)
    );
    store.close().await;
    secs
}

fn main() {
    let env = |k: &str| std::env::var(k).ok();
    let n: usize = env("MAGCAL_BENCH_SAMPLES")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let only = env("MAGCAL_BENCH_ONLY");
    let part = |p: &str| only.as_deref().is_none_or(|o| o.split(',').any(|x| x == p));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(async move {
        if part("ingest") || part("job") || part("jobs_under_ingest") {
            eprintln!("generating a {n}-sample pass ...");
            let data = dataset(n, 0.1, 7);
            let csv = quantized(&data.telemetry_csv);
            for kind in [Kind::Sqlite, Kind::Postgres] {
                if part("ingest") || part("job") {
                    ingest_and_job(kind, &csv, &data, n, part("job")).await;
                }
            }
            if part("jobs_under_ingest") {
                for kind in [Kind::Sqlite, Kind::Postgres] {
                    jobs_under_ingest(kind, &data).await;
                }
            }
        }
        if part("drain") {
            let data = dataset(100_000, 0.1, 13);
            let (mut one, mut three) = (Vec::new(), Vec::new());
            // Alternated, so that a change of the machine's load affects both alike.
            for _ in 0..2 {
                one.push(drain(1, 3, &data).await);
                three.push(drain(3, 1, &data).await);
            }
            println!(
                "postgres/drain_100_jobs_of_100000: one instance x 3 workers best {:.2} s \
                 {one:.2?}, three instances x 1 worker best {:.2} s {three:.2?} ({:.2}x)",
                best(&one, false),
                best(&three, false),
                best(&three, false) / best(&one, false)
            );
        }
    });
}
