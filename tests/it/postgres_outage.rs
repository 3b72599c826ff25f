//! PostgreSQL stopped and started again under load, on a cluster of the test's own
//! (`scripts/pg-test-cluster.sh`, run when `MAGCAL_TEST_POSTGRES` says PostgreSQL is there;
//! see `support::db`): while it is down, ingests, job submissions and `/healthz` answer 503
//! with a JSON reason; no request answers 2xx without its data being stored; and once the
//! server is back the same service process answers 2xx again and runs the jobs it accepted.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::time::{Duration, Instant};

use magcal::store::{JobStatus, Store};
use magcal::time::Epoch;
use serde_json::{Value, json};

use crate::support::dataset;
use crate::support::db::postgres_server;
use crate::support::service_process::{Service, setup_sensor};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/pg-test-cluster.sh");

/// Samples per ingest request.
const PIECE: i64 = 20;

/// A PostgreSQL cluster of this test alone, removed when dropped.
struct OwnCluster {
    dir: String,
    port: u16,
}

impl OwnCluster {
    fn start() -> Self {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let dir = format!(
            "/tmp/magcal-outage-{}-{}",
            std::process::id(),
            uuid::Uuid::new_v4().simple()
        );
        let cluster = Self { dir, port };
        cluster.run("start");
        cluster
    }

    fn url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:{}/postgres", self.port)
    }

    fn run(&self, command: &str) {
        let out = Command::new("bash")
            .args([SCRIPT, command, &self.dir, &self.port.to_string()])
            .output()
            .expect("run scripts/pg-test-cluster.sh");
        assert!(
            out.status.success(),
            "pg-test-cluster.sh {command}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

impl Drop for OwnCluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .args([SCRIPT, "stop", &self.dir])
            .output();
    }
}

/// One answer: when the request was sent and answered, its status and JSON body.
#[derive(Debug, Clone)]
struct Answer {
    sent: Instant,
    answered: Instant,
    status: u16,
    body: Value,
    /// The ingest's piece number, or the job id of a 202.
    what: String,
}

fn csv(t0: Epoch, piece: i64) -> String {
    let mut out = String::from("time,bx_nt,by_nt,bz_nt\n");
    for s in piece * PIECE..(piece + 1) * PIECE {
        let t = t0.checked_add_ns(s * 1_000_000_000).unwrap();
        out.push_str(&format!("{t},{},-2,3\n", 1000.0 + s as f64));
    }
    out
}

/// A 503 in the JSON error shape with a reason.
fn assert_unavailable(answer: &Answer) {
    assert_eq!(answer.status, 503, "{answer:?}");
    assert_eq!(answer.body["error"]["code"], "unavailable", "{answer:?}");
    let message = answer.body["error"]["message"].as_str().unwrap_or("");
    assert!(!message.is_empty(), "a reason: {answer:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_stopped_under_load_answers_503_stores_every_2xx_and_recovers() {
    if postgres_server().is_none() {
        return;
    }
    let cluster = OwnCluster::start();
    let url = cluster.url();
    let mut service = Service::spawn(
        std::path::Path::new(&url),
        &["--workers", "1", "--database-wait-s", "1"],
        &[],
    );
    let token = service.token.clone().expect("first start prints a token");
    let client = reqwest::Client::builder()
        .default_headers(
            [(
                reqwest::header::AUTHORIZATION,
                format!("Bearer {token}").parse().unwrap(),
            )]
            .into_iter()
            .collect(),
        )
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap();
    let api = service.api.clone();
    let root = api.trim_end_matches("/api/v1").to_string();
    let data = dataset(50, 10.0, 5);
    setup_sensor(&client, &api, "sat", "mag", &data).await;
    let t0 = Epoch::parse_rfc3339("2027-01-01T00:00:00Z").unwrap();
    let window = json!({
        "satellite": "sat",
        "sensor": "mag",
        "start": data.first.to_rfc3339(),
        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339(),
    });

    let stop = Arc::new(AtomicBool::new(false));
    let next_piece = Arc::new(AtomicI64::new(0));
    let mut tasks = Vec::new();
    // Three ingest clients, one submitting jobs, one polling /healthz.
    for kind in ["ingest", "ingest", "ingest", "jobs", "healthz"] {
        let (client, api, root, stop, next_piece, window) = (
            client.clone(),
            api.clone(),
            root.clone(),
            stop.clone(),
            next_piece.clone(),
            window.clone(),
        );
        tasks.push(tokio::spawn(async move {
            let mut answers = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let sent = Instant::now();
                let (request, what) = match kind {
                    "ingest" => {
                        let piece = next_piece.fetch_add(1, Ordering::Relaxed);
                        let r = client
                            .post(format!("{api}/satellites/sat/sensors/mag/telemetry"))
                            .header("content-type", "text/csv")
                            .body(csv(t0, piece));
                        (r, piece.to_string())
                    }
                    "jobs" => (
                        client.post(format!("{api}/jobs")).json(&window),
                        String::new(),
                    ),
                    _ => (client.get(format!("{root}/healthz")), String::new()),
                };
                let r = request.send().await.expect("the service answers");
                let status = r.status().as_u16();
                let body: Value = r.json().await.unwrap_or(Value::Null);
                let what = match (kind, status) {
                    ("jobs", 202) => body["id"].as_str().unwrap().to_string(),
                    _ => what,
                };
                answers.push(Answer {
                    sent,
                    answered: Instant::now(),
                    status,
                    body,
                    what,
                });
                let pause = if kind == "ingest" { 10 } else { 100 };
                tokio::time::sleep(Duration::from_millis(pause)).await;
            }
            (kind, answers)
        }));
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    cluster.run("halt");
    let halted = Instant::now();
    tokio::time::sleep(Duration::from_secs(4)).await;
    // The server accepts connections before `pg_ctl start -w` returns (it polls): an answer
    // counts as given during the outage only when it came before the start began.
    let restarting = Instant::now();
    cluster.run("start");
    let restarted = Instant::now();
    // Load goes on until /healthz has said 200 again, then for another second.
    let deadline = restarted + Duration::from_secs(60);
    loop {
        let r = client.get(format!("{root}/healthz")).send().await.unwrap();
        if r.status().as_u16() == 200 {
            break;
        }
        assert!(Instant::now() < deadline, "/healthz never 200 again");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    stop.store(true, Ordering::Relaxed);
    let mut ingests = Vec::new();
    let mut jobs = Vec::new();
    let mut health = Vec::new();
    for task in tasks {
        let (kind, answers) = task.await.unwrap();
        match kind {
            "ingest" => ingests.extend(answers),
            "jobs" => jobs.extend(answers),
            _ => health.extend(answers),
        }
    }
    assert!(
        service.child.try_wait().unwrap().is_none(),
        "the service kept running"
    );

    // Every answer is a success or a 503 with a reason; nothing else (no 500).
    for (answers, ok) in [(&ingests, 200), (&jobs, 202), (&health, 200)] {
        for a in answers.iter().filter(|a| a.status != ok) {
            assert_unavailable(a);
        }
    }
    let during = |a: &&Answer| a.sent > halted && a.answered < restarting;
    let after = |a: &&Answer| a.sent > restarted && a.answered > restarted;
    for (name, answers, ok) in [
        ("ingest", &ingests, 200),
        ("job submission", &jobs, 202),
        ("/healthz", &health, 200),
    ] {
        let down: Vec<&Answer> = answers.iter().filter(during).collect();
        assert!(!down.is_empty(), "some {name} answered during the outage");
        for a in &down {
            assert_unavailable(a);
        }
        assert!(
            answers.iter().filter(after).any(|a| a.status == ok),
            "{name} answered {ok} again after the restart"
        );
        assert!(
            answers.iter().any(|a| a.sent < halted && a.status == ok),
            "{name} answered {ok} before the outage"
        );
    }
    for a in health.iter().filter(during) {
        let message = a.body["error"]["message"].as_str().unwrap();
        assert!(message.contains("postgres"), "names the backend: {message}");
    }
    let r = client.get(format!("{root}/healthz")).send().await.unwrap();
    let body: Value = r.json().await.unwrap();
    assert_eq!(
        (body["backend"].as_str(), body["writable"].as_bool()),
        (Some("postgres"), Some(true))
    );

    // Every 200 ingest is stored whole; a 503 stored nothing or (cut during its commit) all.
    let store = Store::connect(&url).await.unwrap();
    let sensor_key: i64 = {
        use sqlx::Connection as _;
        let mut conn = sqlx::PgConnection::connect(&url).await.unwrap();
        sqlx::query_scalar("SELECT key FROM sensors WHERE id = 'mag'")
            .fetch_one(&mut conn)
            .await
            .unwrap()
    };
    let mut accepted = 0;
    for a in &ingests {
        let piece: i64 = a.what.parse().unwrap();
        let from = t0.checked_add_ns(piece * PIECE * 1_000_000_000).unwrap();
        let to = t0
            .checked_add_ns((piece + 1) * PIECE * 1_000_000_000)
            .unwrap();
        let stored = store.telemetry_count(sensor_key, from, to).await.unwrap();
        if a.status == 200 {
            accepted += 1;
            assert_eq!(a.body["stored"], PIECE, "{a:?}");
            assert_eq!(stored, PIECE, "piece {piece} answered 200: stored whole");
        } else {
            assert!(
                stored == 0 || stored == PIECE,
                "piece {piece}: all or nothing"
            );
        }
    }
    assert!(accepted > 0);
    // Every accepted job exists and runs to success after the recovery.
    let accepted_jobs: Vec<&str> = jobs
        .iter()
        .filter(|a| a.status == 202)
        .map(|a| a.what.as_str())
        .collect();
    let deadline = Instant::now() + Duration::from_secs(120);
    for id in &accepted_jobs {
        loop {
            let job = store.job(id).await.unwrap();
            if job.status == JobStatus::Succeeded {
                break;
            }
            assert!(
                matches!(job.status, JobStatus::Queued | JobStatus::Running),
                "accepted job ends in success: {job:?}"
            );
            assert!(
                Instant::now() < deadline,
                "job {id} never finished: {job:?}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    eprintln!(
        "outage: {} ingests ({} accepted), {} job submissions ({} accepted), {} health checks; \
         {} answers 503 during the outage",
        ingests.len(),
        accepted,
        jobs.len(),
        accepted_jobs.len(),
        health.len(),
        ingests
            .iter()
            .chain(&jobs)
            .chain(&health)
            .filter(during)
            .count()
    );
    store.close().await;
    drop(service);
    drop(cluster);
}
