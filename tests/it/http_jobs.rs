//! Jobs on the worker pool: two sensors calibrated in parallel, and cancellation of a queued and
//! of a running job (no version results from either).

use crate::support;
use crate::support::db::TestDb;

use std::time::Duration;

use serde_json::{Value, json};
use support::{TestServer, dataset};

async fn prepare(server: &TestServer, sat: &str, sensor: &str, samples: usize, seed: u64) -> Value {
    let data = dataset(samples, 0.5, seed);
    server.create_sensor(sat, sensor, Some(data.sigma_nt)).await;
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/sensors/{sensor}/telemetry"),
            "text/csv",
            data.telemetry_csv,
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/ephemerides"),
            "text/plain",
            data.oem,
        )
        .await;
    assert_eq!(s, 201, "{r}");
    json!({"satellite": sat, "sensor": sensor, "start": data.first.to_rfc3339(), "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()})
}

fn instant(v: &Value) -> i64 {
    magcal::time::Epoch::parse_rfc3339(v.as_str().unwrap())
        .unwrap()
        .unix_ns()
}

async fn two_sensors_in_parallel(db: TestDb) {
    let server = TestServer::start_on(db, 2, 256 * 1024 * 1024).await;
    let a = prepare(&server, "sat", "mag-a", 200_000, 11).await;
    let b = prepare(&server, "sat", "mag-b", 200_000, 12).await;
    let (_, ja) = server.post_json("/jobs", a).await;
    let (_, jb) = server.post_json("/jobs", b).await;
    let da = server
        .wait_job(ja["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    let db = server
        .wait_job(jb["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(
        (da["status"].as_str(), db["status"].as_str()),
        (Some("succeeded"), Some("succeeded")),
        "{da} {db}"
    );
    assert_eq!(
        (
            da["calibration_version"].as_i64(),
            db["calibration_version"].as_i64()
        ),
        (Some(1), Some(1))
    );
    // Both ran at the same time on the two workers.
    let overlap = instant(&da["started"]) < instant(&db["finished"])
        && instant(&db["started"]) < instant(&da["finished"]);
    assert!(overlap, "jobs did not overlap: {da} {db}");
    let (_, list) = server.get("/jobs?status=succeeded").await;
    assert_eq!(list.as_array().unwrap().len(), 2);
    server.stop().await;
}

async fn cancel_queued_and_running_jobs(db: TestDb) {
    let server = TestServer::start_on(db, 1, 256 * 1024 * 1024).await;
    let long = prepare(&server, "sat", "mag-long", 600_000, 21).await;
    let short = prepare(&server, "sat", "mag-short", 2_000, 22).await;
    let (_, running) = server.post_json("/jobs", long).await;
    let running_id = running["id"].as_str().unwrap().to_string();
    let (_, queued) = server.post_json("/jobs", short.clone()).await;
    let queued_id = queued["id"].as_str().unwrap().to_string();

    // Wait until the long job runs (one worker: the short one stays queued behind it).
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let (_, j) = server.get(&format!("/jobs/{running_id}")).await;
        if j["status"] == "running" {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "never started: {j}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let (s, c) = server
        .post_json(&format!("/jobs/{queued_id}/cancel"), json!({}))
        .await;
    assert_eq!((s, c["status"].as_str()), (200, Some("cancelled")), "{c}");
    let (s, c) = server
        .post_json(&format!("/jobs/{running_id}/cancel"), json!({}))
        .await;
    assert_eq!((s, c["status"].as_str()), (200, Some("cancelled")), "{c}");
    let (s, c) = server
        .post_json(&format!("/jobs/{running_id}/cancel"), json!({}))
        .await;
    assert_eq!(s, 409, "cancelling twice: {c}");

    // The worker notices, stores nothing, and takes the next job.
    let (_, next) = server.post_json("/jobs", short).await;
    let done = server
        .wait_job(next["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    for (sensor, expected) in [("mag-long", 0), ("mag-short", 1)] {
        let (_, versions) = server
            .get(&format!("/satellites/sat/sensors/{sensor}/calibrations"))
            .await;
        assert_eq!(
            versions.as_array().unwrap().len(),
            expected,
            "{sensor}: {versions}"
        );
    }
    let (_, j) = server.get(&format!("/jobs/{running_id}")).await;
    assert_eq!(j["status"], "cancelled");
    assert!(j["calibration_version"].is_null());
    let (s, _) = server
        .post_json(
            "/jobs/00000000-0000-0000-0000-000000000000/cancel",
            json!({}),
        )
        .await;
    assert_eq!(s, 404);
    server.stop().await;
}

crate::on_both_backends!(two_sensors_in_parallel, cancel_queued_and_running_jobs,);
