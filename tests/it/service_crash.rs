//! Crash recovery with the real binary: a job running when the process is killed with SIGKILL is
//! taken up again after a restart (once its lease expired), and exactly one version results.

use crate::support;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use support::dataset;
use support::service_process::Service;

/// Starts `magcal serve` with one worker; the restarted service takes the job back once the
/// killed one's lease (2 s) expires.
fn spawn(db: &std::path::Path) -> Service {
    Service::spawn(db, &["--workers", "1", "--lease-s", "2"], &[])
}

async fn get(client: &reqwest::Client, url: String) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_job_completes_after_restart_with_one_version() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("magcal.db");
    let service = spawn(&db);
    let api = service.api.clone();
    let token = service
        .token
        .clone()
        .expect("the first start prints an admin token");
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
    service.kill();

    let service = spawn(&db);
    let api = service.api.clone();
    assert!(
        service.token.is_none(),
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
    service.kill();
}
