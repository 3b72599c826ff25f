//! The whole service flow over real HTTP and a real SQLite file: satellite and sensor,
//! telemetry and OEM ingest, a job, its version within 3 sigma of the truth, the lifecycle with
//! its audit trail, and a second version compared with the approved one.

use crate::support;
use crate::support::db::TestDb;

use std::time::Duration;

use serde_json::json;
use support::{TestServer, dataset, version_parameters};

async fn ingest_calibrate_approve_uplink(db: TestDb) {
    let server = TestServer::start_on(db, 2, 64 * 1024 * 1024).await;
    let data = dataset(6000, 4.0, 1);
    server
        .create_sensor("sat-1", "mag-1", Some(data.sigma_nt))
        .await;

    let (s, ingest) = server
        .post_body(
            "/satellites/sat-1/sensors/mag-1/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{ingest}");
    assert_eq!(ingest["stored"], 6000);
    let (s, eph) = server
        .post_body(
            "/satellites/sat-1/ephemerides",
            "text/plain",
            data.oem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{eph}");
    assert_eq!(eph["kind"], "oem");
    assert_eq!(eph["object_name"], "TESTSAT");

    let window = json!({"satellite": "sat-1", "sensor": "mag-1", "start": data.first.to_rfc3339(),
                        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()});
    let (s, job) = server.post_json("/jobs", window.clone()).await;
    assert_eq!(s, 202, "{job}");
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap().to_string();
    let done = server.wait_job(&id, Duration::from_secs(60)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["calibration_version"], 1);

    let (s, v) = server
        .get("/satellites/sat-1/sensors/mag-1/calibrations/1")
        .await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v["status"], "candidate");
    assert_eq!(v["method"], "consistent");
    assert_eq!(v["fit"], "symmetric");
    let got = version_parameters(&v);
    let truth = data.truth.to_p9();
    for i in 0..9 {
        let s3 = v["sigma3"][i].as_f64().unwrap();
        assert!(
            (got[i] - truth[i]).abs() < s3,
            "parameter {i}: {} vs {} ± {s3}",
            got[i],
            truth[i]
        );
    }
    assert_eq!(v["covariance"].as_array().unwrap().len(), 9);
    assert_eq!(
        v["correction"][0][0].as_f64().unwrap(),
        1.0 + v["d"][0][0].as_f64().unwrap()
    );
    assert_eq!(v["field_model"], "IGRF-14");
    assert_eq!(v["ephemeris"]["kind"], "oem");
    assert_eq!(v["window"]["samples"], 6000);
    assert_eq!(v["samples"]["used"], 6000);
    assert_eq!(v["input_sha256"].as_str().unwrap().len(), 64);
    assert!(
        v["software_version"]
            .as_str()
            .unwrap()
            .starts_with("magcal ")
    );
    assert!(v["difference_to_approved"].is_null());
    assert!(
        v["chi_square"]["consistent"].as_bool().unwrap(),
        "{}",
        v["chi_square"]
    );
    assert_eq!(v["history"][0]["to"], "candidate");

    // Lifecycle: approve, then an invalid transition, then a second version compared with it.
    let (s, a) = server
        .post_json("/tokens", json!({"name": "alice", "role": "approver"}))
        .await;
    assert_eq!(s, 201, "{a}");
    let alice = support::client_with(a["token"].as_str().unwrap());
    let r = alice
        .post(format!(
            "{}/satellites/sat-1/sensors/mag-1/calibrations/1/approve",
            server.api
        ))
        .json(&json!({"note": "looks good"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let a: serde_json::Value = r.json().await.unwrap();
    assert_eq!(a["status"], "approved");
    assert_eq!(a["history"][1]["actor"], "alice");
    assert_eq!(a["history"][1]["note"], "looks good");
    let (s, e) = server
        .post_json(
            "/satellites/sat-1/sensors/mag-1/calibrations/1/approve",
            json!({}),
        )
        .await;
    assert_eq!(s, 409, "{e}");
    assert_eq!(e["error"]["code"], "conflict");

    let (s, job2) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat-1", "sensor": "mag-1", "start": data.first.to_rfc3339(),
        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339(), "method": "twostep"}),
        )
        .await;
    assert_eq!(s, 202);
    let done2 = server
        .wait_job(job2["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done2["calibration_version"], 2, "{done2}");
    let (_, v2) = server
        .get("/satellites/sat-1/sensors/mag-1/calibrations/2")
        .await;
    let diff = &v2["difference_to_approved"];
    assert_eq!(diff["version"], 1);
    let max = diff["max_abs_sigma_units"].as_f64().unwrap();
    assert!(
        max > 0.0 && max < 3.0,
        "twostep vs consistent on the same data: {diff}"
    );
    assert_eq!(v2["input_sha256"], v["input_sha256"]);

    let (_, list) = server
        .get("/satellites/sat-1/sensors/mag-1/calibrations")
        .await;
    let versions: Vec<i64> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["version"].as_i64().unwrap())
        .collect();
    assert_eq!(versions, vec![2, 1], "newest first");

    let (s, u) = server
        .post_json(
            "/satellites/sat-1/sensors/mag-1/calibrations/1/uplinked",
            json!({"note": "loaded in pass 42"}),
        )
        .await;
    assert_eq!(s, 200, "{u}");
    assert_eq!(u["status"], "uplinked");
    let last = u["history"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(
        (last["actor"].as_str(), last["to"].as_str()),
        (Some("tests-admin"), Some("uplinked"))
    );
    assert!(
        last["at"].as_str().unwrap().starts_with("20"),
        "who and when: {last}"
    );
    let (s, _) = server
        .post_json(
            "/satellites/sat-1/sensors/mag-1/calibrations/2/uplinked",
            json!({}),
        )
        .await;
    assert_eq!(s, 409, "a candidate cannot be uplinked");
    let (s, r) = server
        .post_body(
            "/satellites/sat-1/sensors/mag-1/calibrations/2/reject",
            "application/json",
            "",
        )
        .await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["status"], "rejected");
    let (s, _) = server
        .get("/satellites/sat-1/sensors/mag-1/calibrations/9")
        .await;
    assert_eq!(s, 404);
    server.stop().await;
}

async fn failed_jobs_say_why(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    let data = dataset(400, 10.0, 2);
    server.create_sensor("sat-2", "mag-1", None).await;
    let (s, _) = server
        .post_body(
            "/satellites/sat-2/sensors/mag-1/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200);
    let window = |start: &str, end: &str| json!({"satellite": "sat-2", "sensor": "mag-1", "start": start, "end": end});
    let (first, end) = (
        data.first.to_rfc3339(),
        data.last.checked_add_ns(1).unwrap().to_rfc3339(),
    );

    // No ephemeris yet.
    let (_, job) = server.post_json("/jobs", window(&first, &end)).await;
    let failed = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    assert_eq!(failed["status"], "failed");
    assert!(
        failed["error"]
            .as_str()
            .unwrap()
            .starts_with("no ephemeris for satellite"),
        "{failed}"
    );

    // An ephemeris that ends before the samples do.
    let short = support::oem_text(data.first, 600.0);
    let (s, _) = server
        .post_body("/satellites/sat-2/ephemerides", "text/plain", short)
        .await;
    assert_eq!(s, 201);
    let (_, job) = server.post_json("/jobs", window(&first, &end)).await;
    let failed = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    let reason = failed["error"].as_str().unwrap();
    assert!(
        reason.starts_with("no ephemeris covers the gap from 2026-06-01T00:2")
            && reason.contains(&format!(" to {} (", data.last)),
        "{reason}"
    );

    // Too few samples in the window.
    let (_, job) = server
        .post_json("/jobs", window(&first, "2026-06-01T00:01:00Z"))
        .await;
    let failed = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(30))
        .await;
    assert!(
        failed["error"]
            .as_str()
            .unwrap()
            .starts_with("too few samples: 6"),
        "{failed}"
    );

    // Bad job requests.
    let (s, e) = server.post_json("/jobs", window(&end, &first)).await;
    assert_eq!(s, 422, "{e}");
    let (s, _) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat-2", "sensor": "nope", "start": first, "end": end}),
        )
        .await;
    assert_eq!(s, 404);
    let (s, _) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat-2", "sensor": "mag-1", "start": "yesterday", "end": end}),
        )
        .await;
    assert_eq!(s, 400);
    let (s, _) = server.post_json("/jobs", json!({"satellite": "sat-2", "sensor": "mag-1", "start": first, "end": end, "method": "magic"})).await;
    assert_eq!(s, 422);
    server.stop().await;
}

/// The pass's orbit as WGS84 geodetic positions every 10 s, as a GPS receiver logs them.
fn geodetic_positions(data: &support::Dataset) -> String {
    use magcal::geomag::igrf::Igrf14;
    use magcal::orbit::Ephemeris;
    use magcal::reference::reference_field;
    let ephemeris = Ephemeris::from_oem(&data.oem).unwrap();
    let start = data.first.checked_add_ns(-300_000_000_000).unwrap();
    let count = (data.last.unix_ns() - start.unix_ns()) / 10_000_000_000 + 31;
    let times: Vec<_> = (0..count)
        .map(|k| start.checked_add_ns(k * 10_000_000_000).unwrap())
        .collect();
    let field = reference_field(&ephemeris, Igrf14::get(), &times).unwrap();
    let mut out = String::from("time,lat_deg,lon_deg,alt_km\n");
    for (t, r) in times.iter().zip(&field) {
        let g = r.geodetic;
        out.push_str(&format!("{t},{},{},{}\n", g.lat_deg, g.lon_deg, g.alt_km));
    }
    out
}

async fn geodetic_positions_are_an_ephemeris_for_jobs(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    let data = dataset(3000, 2.0, 11);
    server
        .create_sensor("gps-sat", "mag-1", Some(data.sigma_nt))
        .await;
    let (s, r) = server
        .post_body(
            "/satellites/gps-sat/sensors/mag-1/telemetry",
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");

    // A bad line is named; a frame other than ITRF is refused.
    let bad = "time,lat_deg,lon_deg,alt_km\n2026-06-01T00:00:00Z,10,0,500\n2026-06-01T00:00:10Z,-91,0,500\n";
    let (s, e) = server
        .post_body(
            "/satellites/gps-sat/ephemerides",
            "text/csv",
            bad.to_string(),
        )
        .await;
    assert_eq!(s, 400, "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(
        message.contains("line 3") && message.contains("lat_deg"),
        "{message}"
    );
    let positions = geodetic_positions(&data);
    let (s, e) = server
        .post_body(
            "/satellites/gps-sat/ephemerides?frame=GCRF",
            "text/csv",
            positions.clone(),
        )
        .await;
    assert_eq!(s, 400, "{e}");

    let (s, eph) = server
        .post_body("/satellites/gps-sat/ephemerides", "text/csv", positions)
        .await;
    assert_eq!(s, 201, "{eph}");
    assert_eq!(eph["kind"], "csv");
    assert_eq!(eph["frame"], "ITRF");

    let window = json!({"satellite": "gps-sat", "sensor": "mag-1", "start": data.first.to_rfc3339(),
                        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()});
    let done = server.run_job(window).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let v = server.job_version(&done).await;
    assert_eq!(v["ephemeris"]["kind"], "csv");
    let got = version_parameters(&v);
    let truth = data.truth.to_p9();
    for i in 0..9 {
        let s3 = v["sigma3"][i].as_f64().unwrap();
        assert!(
            (got[i] - truth[i]).abs() < s3,
            "parameter {i}: {} vs {} ± {s3}",
            got[i],
            truth[i]
        );
    }
    server.stop().await;
}

crate::on_both_backends!(
    ingest_calibrate_approve_uplink,
    failed_jobs_say_why,
    geodetic_positions_are_an_ephemeris_for_jobs,
);
