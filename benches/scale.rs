//! Telemetry at scale, measured on the real `magcal serve` binary (so with the product's
//! allocator) over real HTTP on a real SQLite file, with telemetry at an instrument resolution
//! of 0.001 nT (the simulated pass of the tests, 10 Hz, noise 5 nT, rounded as `magcal
//! simulate` writes it):
//! - CSV ingest of N samples (samples/s) and the stored size (bytes per sample, the pages the
//!   database uses, its WAL included, divided by the samples);
//! - an N-sample job from submission to success, and the server's RSS growth during it: the
//!   high-water mark after the job (`VmHWM`, reset through `/proc/PID/clear_refs` before it)
//!   minus `VmRSS` before;
//! - the streamed read-back of all N samples as CSV in one page (samples/s, and the server's
//!   RSS growth during it, as for a job);
//! - the idle RSS after the jobs (what the allocator keeps);
//! - the latency of POST /jobs (p50, p99, max) while 32 clients ingest;
//! - with `MAGCAL_BENCH_BIG=10000000`, one job of that many samples (ingested in bodies of
//!   10⁶), its time and RSS growth.
//!
//! Run: `cargo bench --bench scale` (N = `MAGCAL_BENCH_SAMPLES`, default 10⁶; a few minutes).
//! A harness benchmark: these are one-shot wall-clock figures of a whole server.

#[path = "../tests/it/support/mod.rs"]
mod support;

#[path = "common/pass.rs"]
mod pass;

#[path = "common/service.rs"]
mod service;

use std::sync::Arc;
use std::time::{Duration, Instant};

use pass::{bodies, quantized};
use serde_json::json;
use support::binary::Binary;
use support::{Dataset, dataset};

/// A field of `/proc/PID/status` in KiB.
fn status_kib(pid: u32, field: &str) -> u64 {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix(field)?.trim().strip_suffix("kB"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0)
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

/// Creates satellite `sat` (once) and its sensor `sensor` with the dataset's noise.
async fn setup(server: &Binary, sensor: &str, data: &Dataset) {
    let (s, v) = server.post_json("/satellites", &json!({"id": "sat"})).await;
    assert!(s == 201 || s == 409, "satellite: {s} {v}");
    service::create_sensor(server, sensor, data).await;
}

/// Ingests `bodies` into `sensor`; returns the seconds it took.
async fn ingest(server: &Binary, sensor: &str, bodies: &[String]) -> f64 {
    let t = Instant::now();
    for b in bodies {
        let (s, r) = server
            .post_body(
                &format!("/satellites/sat/sensors/{sensor}/telemetry"),
                "text/csv",
                b.clone(),
            )
            .await;
        assert_eq!(s, 200, "{r}");
    }
    t.elapsed().as_secs_f64()
}

/// Runs a job over the whole dataset; returns (seconds, RSS growth in KiB).
async fn job(server: &Binary, sensor: &str, data: &Dataset) -> (f64, u64) {
    let pid = server.child.id();
    std::fs::write(format!("/proc/{pid}/clear_refs"), "5").unwrap();
    let before = status_kib(pid, "VmRSS:");
    let secs = service::job(server, sensor, data).await;
    let peak = status_kib(pid, "VmHWM:");
    (secs, peak.saturating_sub(before))
}

/// Reads the whole sensor back as one CSV page; returns (seconds, RSS growth in KiB, lines).
async fn read_back(server: &Binary, sensor: &str, samples: usize) -> (f64, u64, usize) {
    let pid = server.child.id();
    std::fs::write(format!("/proc/{pid}/clear_refs"), "5").unwrap();
    let before = status_kib(pid, "VmRSS:");
    let t = Instant::now();
    let mut r = server
        .client
        .get(format!(
            "{}/satellites/sat/sensors/{sensor}/telemetry?format=csv&limit={samples}",
            server.api
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let mut lines = 0;
    while let Some(chunk) = r.chunk().await.unwrap() {
        lines += chunk.iter().filter(|&&b| b == b'\n').count();
    }
    let secs = t.elapsed().as_secs_f64();
    let peak = status_kib(pid, "VmHWM:");
    (secs, peak.saturating_sub(before), lines)
}

/// Bytes per stored sample: the pages in use of the database (as a reader sees it, the WAL
/// included), divided by the samples.
async fn stored_bytes(server: &Binary, samples: usize) -> f64 {
    use sqlx::sqlite::SqliteConnectOptions;
    let options = SqliteConnectOptions::new()
        .filename(&server.database)
        .read_only(true);
    let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
    let bytes: i64 = sqlx::query_scalar(
        "SELECT (c.page_count - f.freelist_count) * s.page_size \
         FROM pragma_page_count() c, pragma_freelist_count() f, pragma_page_size() s",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    pool.close().await;
    bytes as f64 / samples as f64
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// POST /jobs latencies (ms, sorted) while 32 clients ingest bodies of 20 000 samples.
async fn jobs_under_ingest(server: Arc<Binary>, data: &Dataset) -> Vec<f64> {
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
    while !clients.iter().all(|c| c.is_finished()) {
        let t = Instant::now();
        let (s, v) = server
            .post_json(
                "/jobs",
                &json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(),
                        "end": data.first.checked_add_ns(1_000_000_000).unwrap().to_rfc3339()}),
            )
            .await;
        assert_eq!(s, 202, "{v}");
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for c in clients {
        c.await.unwrap();
    }
    eprintln!(
        "32 clients ingested {} samples in {:.2} s",
        32 * pieces.len() * 20_000,
        started.elapsed().as_secs_f64()
    );
    latencies.sort_by(f64::total_cmp);
    latencies
}

fn main() {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<usize>().ok());
    let n = env("MAGCAL_BENCH_SAMPLES").unwrap_or(1_000_000);
    let big = env("MAGCAL_BENCH_BIG");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(async move {
        eprintln!("generating a {n}-sample pass ...");
        let data = dataset(n, 0.1, 7);
        let csv = quantized(&data.telemetry_csv);
        let dir = tempfile::tempdir().unwrap();
        let server = Binary::start(&dir.path().join("magcal.db"), &[]);
        setup(&server, "mag", &data).await;
        let (s, v) = server
            .post_body("/satellites/sat/ephemerides", "text/plain", data.oem.clone())
            .await;
        assert_eq!(s, 201, "{v}");
        let one = vec![csv.clone()];
        let secs = ingest(&server, "mag", &one).await;
        println!("scale/ingest_csv/{n}: {:.0} samples/s ({secs:.2} s)", n as f64 / secs);
        println!(
            "scale/stored_bytes_per_sample/{n}: {:.1}",
            stored_bytes(&server, n).await
        );
        // A fresh process for the read-back and one for the jobs, so that their RSS growth is
        // not hidden by memory the allocator kept from what came before.
        let limit = n.to_string();
        let server = server.restart(&["--max-readback-samples", &limit]);
        let (secs, kib, lines) = read_back(&server, "mag", n).await;
        assert_eq!(lines, n + 1, "the header and every sample");
        println!(
            "scale/read_back_csv/{n}: {:.0} samples/s ({secs:.2} s); RSS growth {:.0} MiB",
            n as f64 / secs,
            mib(kib)
        );
        let server = server.restart(&[]);
        let pid = server.child.id();
        let idle = status_kib(pid, "VmRSS:");
        let mut times = Vec::new();
        let mut growth = Vec::new();
        for _ in 0..5 {
            let (secs, kib) = job(&server, "mag", &data).await;
            times.push(secs);
            growth.push(mib(kib));
        }
        println!(
            "scale/job_end_to_end/{n}: best {:.2} s, all {times:.2?}; RSS growth {growth:.0?} MiB",
            times.iter().copied().fold(f64::INFINITY, f64::min)
        );
        tokio::time::sleep(Duration::from_secs(2)).await;
        println!(
            "scale/idle_rss: {:.0} MiB before the jobs, {:.0} MiB after 5 jobs (anonymous {:.0} MiB, file-backed {:.0} MiB)",
            mib(idle),
            mib(status_kib(pid, "VmRSS:")),
            mib(status_kib(pid, "RssAnon:")),
            mib(status_kib(pid, "RssFile:"))
        );
        let server = Arc::new(server);
        let latencies = jobs_under_ingest(server.clone(), &data).await;
        println!(
            "scale/post_jobs_under_32_ingest_clients: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms over {} requests",
            percentile(&latencies, 0.5),
            percentile(&latencies, 0.99),
            latencies.last().copied().unwrap_or(0.0),
            latencies.len()
        );
        drop(server);
        if let Some(big) = big {
            eprintln!("generating a {big}-sample pass ...");
            let data = dataset(big, 0.1, 11);
            let pieces = bodies(&quantized(&data.telemetry_csv), 1_000_000);
            let dir = tempfile::tempdir().unwrap();
            let server = Binary::start(&dir.path().join("magcal.db"), &[]);
            setup(&server, "mag", &data).await;
            let (s, v) = server
                .post_body("/satellites/sat/ephemerides", "text/plain", data.oem.clone())
                .await;
            assert_eq!(s, 201, "{v}");
            let secs = ingest(&server, "mag", &pieces).await;
            println!(
                "scale/ingest_csv/{big}: {:.0} samples/s ({secs:.2} s); stored {:.1} bytes/sample",
                big as f64 / secs,
                stored_bytes(&server, big).await
            );
            let server = server.restart(&[]);
            let (secs, kib) = job(&server, "mag", &data).await;
            println!(
                "scale/job_end_to_end/{big}: {secs:.2} s, RSS growth {:.0} MiB",
                mib(kib)
            );
        }
    });
}
