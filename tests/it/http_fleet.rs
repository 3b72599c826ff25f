//! `GET /fleet` through the real server: every satellite and sensor with the version in force,
//! the newest candidate, the newest job and the next scheduled run, as the single-resource
//! routes give them.

use crate::support;
use crate::support::db::TestDb;

use serde_json::{Value, json};
use support::TestServer;

fn sensor<'a>(fleet: &'a Value, sat: &str, id: &str) -> &'a Value {
    let sat = fleet["satellites"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == sat)
        .unwrap_or_else(|| panic!("no satellite {sat}: {fleet}"));
    sat["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == id)
        .unwrap_or_else(|| panic!("no sensor {id}: {fleet}"))
}

async fn the_fleet_summary_names_each_sensors_versions_job_and_next_run(db: TestDb) {
    let server = TestServer::start_on(db, 1, 16 * 1024 * 1024).await;
    let data = support::dataset(300, 10.0, 3);
    server
        .create_sensor("sat-a", "mag", Some(data.sigma_nt))
        .await;
    server.create_sensor("sat-a", "mag-2", None).await;
    let (s, _) = server
        .post_json("/satellites", json!({"id": "sat-b", "name": "Bare"}))
        .await;
    assert_eq!(s, 201);
    server.upload_dataset("sat-a", "mag", &data).await;
    let window = |sensor: &str| {
        json!({"satellite": "sat-a", "sensor": sensor, "start": data.first.to_rfc3339(),
               "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()})
    };

    // Nothing run yet: every member is null.
    let (s, fleet) = server.get("/fleet").await;
    assert_eq!(s, 200, "{fleet}");
    let mag = sensor(&fleet, "sat-a", "mag");
    for member in ["in_force", "latest_candidate", "last_job", "next_run"] {
        assert!(mag[member].is_null(), "{member}: {mag}");
    }

    // v1 approved, v2 a candidate, a failed job on the other sensor, a yearly schedule.
    let first = server.run_job(window("mag")).await;
    assert_eq!(server.job_version(&first).await["version"], 1);
    let (s, r) = server
        .post_json(
            "/satellites/sat-a/sensors/mag/calibrations/1/approve",
            json!(null),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let second = server.run_job(window("mag")).await;
    assert_eq!(server.job_version(&second).await["version"], 2);
    let failed = server.run_job(window("mag-2")).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    let (s, schedule) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat-a", "sensor": "mag", "cron": "0 0 1 1 *", "window_s": 86400}),
        )
        .await;
    assert_eq!(s, 201, "{schedule}");

    let (s, fleet) = server.get("/fleet").await;
    assert_eq!(s, 200, "{fleet}");
    let ids: Vec<&str> = fleet["satellites"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["sat-a", "sat-b"]);
    let mag = sensor(&fleet, "sat-a", "mag");
    assert_eq!(mag["versions"], 2);
    assert_eq!(mag["in_force"]["version"], 1, "{mag}");
    assert_eq!(mag["in_force"]["status"], "approved");
    assert_eq!(mag["latest_candidate"]["version"], 2, "{mag}");
    assert_eq!(mag["latest_candidate"]["status"], "candidate");
    let (_, job) = server
        .get(&format!("/jobs/{}", second["id"].as_str().unwrap()))
        .await;
    assert_eq!(
        mag["last_job"], job,
        "the newest job, as GET /jobs/{{id}} gives it"
    );
    assert_eq!(mag["next_run"]["schedule_id"], schedule["id"]);
    assert_eq!(mag["next_run"]["due"], schedule["next_due"]);
    assert_eq!(mag["noise_sigma_nt"], data.sigma_nt);

    let other = sensor(&fleet, "sat-a", "mag-2");
    assert_eq!(other["last_job"]["id"], failed["id"]);
    assert_eq!(other["last_job"]["status"], "failed");
    assert!(other["in_force"].is_null() && other["latest_candidate"].is_null());
    assert!(other["next_run"].is_null());
    assert_eq!(other["versions"], 0);
    let bare = fleet["satellites"][1]["sensors"].as_array().unwrap();
    assert!(bare.is_empty(), "{fleet}");
}

crate::on_both_backends!(the_fleet_summary_names_each_sensors_versions_job_and_next_run,);
