//! Crash recovery with the real binary: a job running when the process is killed with SIGKILL is
//! taken up again after a restart, and exactly one version results.

mod support;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use support::dataset;

/// Starts `magcal serve` on a free port; returns the child, the API base URL and the admin
/// token it printed (on the first start only).
fn spawn(db: &std::path::Path) -> (Child, String, Option<String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--workers",
            "1",
            "--database",
        ])
        .arg(db)
        .env("RUST_LOG", "warn")
        .stderr(Stdio::piped())
        .spawn()
        .expect("start magcal serve");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        // Keep reading to the end so the server never blocks on a full pipe.
        let mut token = None;
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.starts_with("magcal: created the first API token") {
                token = line.rsplit(' ').next().map(str::to_string);
            }
            if let Some(rest) = line.strip_prefix("magcal: listening on ") {
                let base = rest.split_whitespace().next().unwrap_or("").to_string();
                let _ = tx.send((base, token.take()));
            }
        }
    });
    let (base, token) = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("server address");
    (child, format!("{base}/api/v1"), token)
}

async fn get(client: &reqwest::Client, url: String) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_job_completes_after_restart_with_one_version() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("magcal.db");
    let (mut child, api, token) = spawn(&db);
    let token = token.expect("the first start prints an admin token");
    let client = support::client_with(&token);

    let data = dataset(1_000_000, 0.05, 31);
    for (path, body) in [
        ("/satellites", json!({"id": "sat"})),
        (
            "/satellites/sat/sensors",
            json!({"id": "mag", "noise_sigma_nt": data.sigma_nt}),
        ),
    ] {
        let r = client
            .post(format!("{api}{path}"))
            .json(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 201);
    }
    let r = client
        .post(format!("{api}/satellites/sat/ephemerides"))
        .header("content-type", "text/plain")
        .body(data.oem.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let r = client
        .post(format!("{api}/satellites/sat/sensors/mag/telemetry"))
        .header("content-type", "text/csv")
        .body(data.telemetry_csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let window = json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(), "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()});
    let job: Value = client
        .post(format!("{api}/jobs"))
        .json(&window)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = job["id"].as_str().unwrap().to_string();

    // Kill the process while the job runs.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let j = get(&client, format!("{api}/jobs/{id}")).await;
        if j["status"] == "running" {
            break;
        }
        assert!(Instant::now() < deadline, "job never started: {j}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let (mut child, api, again) = spawn(&db);
    assert!(
        again.is_none(),
        "a token is printed only on the first start"
    );
    let deadline = Instant::now() + Duration::from_secs(120);
    let done = loop {
        let j = get(&client, format!("{api}/jobs/{id}")).await;
        if j["status"] != "queued" && j["status"] != "running" {
            break j;
        }
        assert!(
            Instant::now() < deadline,
            "job not finished after restart: {j}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 2, "{done}");
    assert_eq!(done["calibration_version"], 1);
    let versions = get(
        &client,
        format!("{api}/satellites/sat/sensors/mag/calibrations"),
    )
    .await;
    assert_eq!(versions.as_array().unwrap().len(), 1, "{versions}");
    child.kill().unwrap();
    child.wait().unwrap();
}
