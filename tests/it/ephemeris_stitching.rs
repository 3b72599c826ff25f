//! Jobs over several ephemerides: three overlapping daily OEMs, a TLE plus an OEM, a gap
//! between two files, and the TLE maximum age (service default and per job), over real HTTP.

use crate::support;

use serde_json::{Value, json};
use support::{
    Dataset, TestServer, dataset, dataset_at, oem_piece, orbit_epoch, version_parameters,
};

use magcal::time::Epoch;

const HOUR_NS: i64 = 3_600_000_000_000;

fn at_hours(h: f64) -> Epoch {
    orbit_epoch()
        .checked_add_ns((h * HOUR_NS as f64) as i64)
        .unwrap()
}

/// A window of 60 hours, a sample every 120 s, and its single-file OEM (`data.oem`).
fn pass() -> Dataset {
    dataset(1801, 120.0, 11)
}

async fn sensor_with_telemetry(server: &TestServer, sat: &str, data: &Dataset) {
    server.create_sensor(sat, "mag", Some(data.sigma_nt)).await;
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/sensors/mag/telemetry"),
            "text/csv",
            data.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");
}

async fn upload(server: &TestServer, sat: &str, text: String) -> i64 {
    let (s, e) = server
        .post_body(
            &format!("/satellites/{sat}/ephemerides"),
            "text/plain",
            text,
        )
        .await;
    assert_eq!(s, 201, "{e}");
    e["id"].as_i64().unwrap()
}

/// Runs a job over the whole pass of `sat` (with `extra` members in the body) to its end.
async fn run_job(server: &TestServer, sat: &str, data: &Dataset, extra: Value) -> Value {
    let mut body = json!({"satellite": sat, "sensor": "mag", "start": data.first.to_rfc3339(),
                          "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()});
    if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
        b.extend(e.clone());
    }
    server.run_job(body).await
}

/// `(id, kind, first, last, samples)` of each ephemeris a version lists.
fn listed(v: &Value) -> Vec<(i64, String, String, String, u64)> {
    v["ephemerides"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["id"].as_i64().unwrap(),
                e["kind"].as_str().unwrap().to_string(),
                e["first"].as_str().unwrap().to_string(),
                e["last"].as_str().unwrap().to_string(),
                e["samples"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_overlapping_daily_oems_serve_one_window() {
    let server = TestServer::start(2, 64 * 1024 * 1024).await;
    let data = pass();
    // The reference: the same samples along one OEM covering everything.
    sensor_with_telemetry(&server, "single", &data).await;
    upload(&server, "single", data.oem.clone()).await;
    let single = server
        .job_version(&run_job(&server, "single", &data, json!({})).await)
        .await;
    assert_eq!(listed(&single).len(), 1);

    // Three daily files, each overlapping the next by two hours, uploaded in date order.
    sensor_with_telemetry(&server, "daily", &data).await;
    let start = orbit_epoch();
    let mut ids = Vec::new();
    for day in 0..3 {
        let from = at_hours(24.0 * day as f64 - 1.0);
        let to = at_hours(24.0 * (day + 1) as f64 + 1.0);
        ids.push(upload(&server, "daily", oem_piece(start, from, to)).await);
    }
    let stitched = server
        .job_version(&run_job(&server, "daily", &data, json!({})).await)
        .await;

    // The newest file covering an instant serves it: day 2 from 23:00 on day 1, day 3 from
    // 23:00 on day 2; every sample is served once.
    let list = listed(&stitched);
    assert_eq!(
        list.iter().map(|e| e.0).collect::<Vec<_>>(),
        ids,
        "{stitched}"
    );
    assert!(list.iter().all(|e| e.1 == "oem"));
    assert_eq!(list[0].2, data.first.to_rfc3339());
    assert_eq!(list[1].2, at_hours(23.0).to_rfc3339());
    assert_eq!(list[2].2, at_hours(47.0).to_rfc3339());
    assert_eq!(list[2].3, data.last.to_rfc3339());
    assert_eq!(list.iter().map(|e| e.4).sum::<u64>(), data.samples as u64);
    assert_eq!(stitched["ephemeris"]["id"], ids[0]);
    for e in stitched["ephemerides"].as_array().unwrap() {
        assert_eq!(e["sha256"].as_str().unwrap().len(), 64, "{e}");
    }

    // Where the files agree, so does the reference field, and with it the calibration.
    let (a, b) = (version_parameters(&single), version_parameters(&stitched));
    let sigma3 = single["sigma3"].as_array().unwrap();
    for i in 0..9 {
        let sigma = sigma3[i].as_f64().unwrap() / 3.0;
        assert!(
            (a[i] - b[i]).abs() <= 1e-3 * sigma,
            "parameter {i}: single {} vs stitched {} (sigma {sigma})",
            a[i],
            b[i]
        );
    }
    assert_eq!(single["input_sha256"], stitched["input_sha256"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gap_between_two_files_fails_the_job_naming_it() {
    let server = TestServer::start(1, 64 * 1024 * 1024).await;
    let data = pass();
    sensor_with_telemetry(&server, "gap", &data).await;
    let start = orbit_epoch();
    upload(
        &server,
        "gap",
        oem_piece(start, at_hours(-1.0), at_hours(30.0)),
    )
    .await;
    upload(
        &server,
        "gap",
        oem_piece(start, at_hours(30.0 + 10.0 / 60.0), at_hours(61.0)),
    )
    .await;
    let job = run_job(&server, "gap", &data, json!({})).await;
    assert_eq!(job["status"], "failed", "{job}");
    let reason = job["error"].as_str().unwrap();
    let expected = format!(
        "no ephemeris covers the gap from {} to {}",
        at_hours(30.0),
        at_hours(30.0 + 10.0 / 60.0)
    );
    assert!(reason.starts_with(&expected), "{reason}");
    // Samples every 2 minutes: 30:02, 30:04, 30:06 and 30:08 fall in it.
    assert!(reason.contains("(4 sample instants in it"), "{reason}");
    server.stop().await;
}

/// A TLE line with its checksum (digits, and 1 for each minus sign, modulo 10).
fn with_checksum(line: &str) -> String {
    let sum: u32 = line
        .chars()
        .map(|c| match c {
            '-' => 1,
            c => c.to_digit(10).unwrap_or(0),
        })
        .sum();
    format!("{line}{}", sum % 10)
}

/// An element set near the test orbit (500 km, 97.4°, RAAN 30°) with its epoch at
/// 2026-06-01T00:00:00Z (day 152).
fn tle_near_the_test_orbit() -> String {
    let line1 =
        with_checksum("1 99999U 26001A   26152.00000000  .00000000  00000-0  00000-0 0  999");
    let line2 =
        with_checksum("2 99999  97.4000  30.0000 0000001   0.0000   0.0000 15.21951000    1");
    format!("TESTSAT TLE\n{line1}\n{line2}\n")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tle_and_an_oem_serve_one_window_within_the_tle_age() {
    let server = TestServer::start(1, 64 * 1024 * 1024).await;
    let data = pass();
    sensor_with_telemetry(&server, "mixed", &data).await;
    let tle = upload(&server, "mixed", tle_near_the_test_orbit()).await;
    // The newer OEM covers all but the first half hour, which the TLE (epoch at the window
    // start) serves.
    let oem = upload(
        &server,
        "mixed",
        oem_piece(orbit_epoch(), at_hours(0.5), at_hours(61.0)),
    )
    .await;
    let v = server
        .job_version(&run_job(&server, "mixed", &data, json!({})).await)
        .await;
    let list = listed(&v);
    assert_eq!(
        list.iter().map(|e| (e.0, e.1.as_str())).collect::<Vec<_>>(),
        vec![(tle, "tle"), (oem, "oem")],
        "{v}"
    );
    assert_eq!(list[0].2, data.first.to_rfc3339());
    assert_eq!(list[1].2, at_hours(0.5).to_rfc3339());
    assert_eq!(list[0].4, 15);
    assert_eq!(list[0].4 + list[1].4, data.samples as u64);

    // A window that ends more than three days after the TLE's epoch, with an OEM that stops
    // ten minutes short of it: the TLE no longer covers the end, unless the job allows an
    // older element set.
    let late = dataset_at(at_hours(48.0), 1801, 120.0, 12);
    sensor_with_telemetry(&server, "old-tle", &late).await;
    upload(&server, "old-tle", tle_near_the_test_orbit()).await;
    let oem_end = at_hours(108.0 - 10.0 / 60.0);
    upload(
        &server,
        "old-tle",
        oem_piece(orbit_epoch(), at_hours(47.0), oem_end),
    )
    .await;
    let failed = run_job(&server, "old-tle", &late, json!({})).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    let reason = failed["error"].as_str().unwrap();
    assert!(
        reason.starts_with(&format!(
            "no ephemeris covers the gap from {oem_end} to {}",
            late.last
        )),
        "{reason}"
    );
    assert!(reason.contains("3 days either side"), "{reason}");
    let allowed = run_job(&server, "old-tle", &late, json!({"tle_max_age_days": 5})).await;
    assert_eq!(allowed["tle_max_age_days"], 5.0, "{allowed}");
    let v = server.job_version(&allowed).await;
    let list = listed(&v);
    assert_eq!(list.len(), 2, "{v}");
    assert_eq!((list[1].1.as_str(), list[1].4), ("tle", 5));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tle_max_age_out_of_range_is_422() {
    let server = TestServer::start(1, 8 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    for days in [json!(0), json!(-1), json!(400)] {
        let body = json!({"satellite": "sat", "sensor": "mag", "start": "2026-06-01T00:00:00Z",
                          "end": "2026-06-02T00:00:00Z", "tle_max_age_days": days});
        let (s, e) = server.post_json("/jobs", body).await;
        assert_eq!(s, 422, "{days}: {e}");
        assert!(
            e["error"]["message"]
                .as_str()
                .unwrap()
                .starts_with("tle_max_age_days"),
            "{e}"
        );
        let schedule = json!({"satellite": "sat", "sensor": "mag", "cron": "0 0 * * *",
                              "window_s": 86400, "tle_max_age_days": days});
        let (s, e) = server.post_json("/schedules", schedule).await;
        assert_eq!(s, 422, "{days}: {e}");
    }
    server.stop().await;
}
