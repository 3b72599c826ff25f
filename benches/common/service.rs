//! A service for the benchmarks that time jobs, shared by `postgres` and `cli`: a satellite
//! with the dataset's ephemeris and a sensor, and one job over the whole dataset timed from
//! its submission to its success.
#![allow(dead_code)]

use std::time::{Duration, Instant};

use serde_json::json;

use crate::support::Dataset;
use crate::support::binary::Binary;

/// Creates satellite `sat` (once, with the dataset's ephemeris) and sensor `sensor`.
pub async fn setup(server: &Binary, sensor: &str, data: &Dataset) {
    let (s, v) = server.post_json("/satellites", &json!({"id": "sat"})).await;
    assert!(s == 201 || s == 409, "satellite: {s} {v}");
    if s == 201 {
        let (s, v) = server
            .post_body(
                "/satellites/sat/ephemerides",
                "text/plain",
                data.oem.clone(),
            )
            .await;
        assert_eq!(s, 201, "{v}");
    }
    create_sensor(server, sensor, data).await;
}

/// Creates sensor `sensor` of satellite `sat` with the dataset's noise σ.
pub async fn create_sensor(server: &Binary, sensor: &str, data: &Dataset) {
    let (s, v) = server
        .post_json(
            "/satellites/sat/sensors",
            &json!({"id": sensor, "noise_sigma_nt": data.sigma_nt}),
        )
        .await;
    assert_eq!(s, 201, "sensor: {v}");
}

/// The window of a job over the whole dataset for `sensor`.
pub fn window(sensor: &str, data: &Dataset) -> serde_json::Value {
    json!({"satellite": "sat", "sensor": sensor, "start": data.first.to_rfc3339(),
           "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()})
}

/// Submits a job over the whole dataset and waits for its success; returns the seconds.
pub async fn job(server: &Binary, sensor: &str, data: &Dataset) -> f64 {
    let t = Instant::now();
    let (s, job) = server.post_json("/jobs", &window(sensor, data)).await;
    assert_eq!(s, 202, "{job}");
    let id = job["id"].as_str().unwrap().to_string();
    let done = loop {
        let (_, j) = server.get(&format!("/jobs/{id}")).await;
        if j["status"] != "queued" && j["status"] != "running" {
            break j;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    assert_eq!(done["status"], "succeeded", "{done}");
    t.elapsed().as_secs_f64()
}
