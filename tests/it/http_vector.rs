//! The attitude-aided vector fit over HTTP, end to end on the simulated vector case (magcal-sim:
//! a sensor misaligned by 1° about an oblique axis, coupled to two magnetorquer currents,
//! tumbling; an AEM from a star tracker): attitude upload (AEM and CSV) and listing, bad
//! attitude refused naming the line with nothing stored, a vector job with the currents as
//! `aux`, the version's misalignment and couplings within 3σ of the truth with the attitude
//! source and its SHA-256, approval and the uplink export of C = Q (I + D); a window the
//! attitude does not cover fails the job naming the uncovered samples. On SQLite and
//! PostgreSQL.

use crate::on_both_backends;
use crate::support::{TestServer, db::TestDb};

use magcal::simulation::vector::{self, VectorCase};
use magcal::simulation::{AttitudeKind, Settings};
use serde_json::{Value, json};

/// The simulated vector data set: 1 h at 2 s, tumbling, 20 nT of sensor noise, 2 arcsec of
/// star-tracker noise.
pub(crate) fn dataset() -> vector::VectorDataset {
    let mut s = Settings::default();
    s.orbit.duration_s = 3600.0;
    s.orbit.step_s = 2.0;
    s.attitude = AttitudeKind::Tumbling;
    s.sensor.noise_sigma_nt = 20.0;
    let case = VectorCase {
        star_tracker_sigma_arcsec: 2.0,
        ..VectorCase::default()
    };
    vector::pass(&s, &case).unwrap()
}

pub(crate) fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The first and last sample instants of the telemetry CSV.
pub(crate) fn span(telemetry: &str) -> (String, String) {
    let times: Vec<&str> = telemetry
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    (times[0].to_string(), times[times.len() - 1].to_string())
}

/// The end of a window that includes `last` (1 ns after it).
pub(crate) fn after(last: &str) -> String {
    magcal::time::Epoch::parse_rfc3339(last)
        .unwrap()
        .checked_add_ns(1)
        .unwrap()
        .to_rfc3339()
}

/// Creates `sat/mag` (σ 20 nT) and uploads the telemetry and the OEM.
pub(crate) async fn upload_telemetry_and_orbit(
    server: &TestServer,
    sat: &str,
    d: &vector::VectorDataset,
) {
    server.create_sensor(sat, "mag", Some(20.0)).await;
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/sensors/mag/telemetry"),
            "text/csv",
            d.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(r["stored"], d.samples, "{r}");
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/ephemerides"),
            "text/plain",
            d.oem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{r}");
}

on_both_backends!(
    attitude_uploads_are_parsed_whole_listed_and_refused_naming_the_line,
    vector_job_recovers_the_misalignment_and_exports_the_correction,
    a_window_spanning_two_attitude_uploads_is_stitched,
);

/// The AEM with only the records `from..to` (0-based), its START_TIME and STOP_TIME moved to
/// their first and last epochs.
fn aem_part(aem: &str, from: usize, to: usize) -> (String, String, String) {
    let lines: Vec<&str> = aem.lines().collect();
    let start = lines.iter().position(|l| *l == "DATA_START").unwrap() + 1;
    let stop = lines.iter().position(|l| *l == "DATA_STOP").unwrap();
    let records = &lines[start..stop][from..to];
    let epoch = |l: &str| l.split(' ').next().unwrap().to_string();
    let (first, last) = (epoch(records[0]), epoch(records[records.len() - 1]));
    let mut out = String::new();
    for l in &lines[..start] {
        let l = if l.starts_with("START_TIME") {
            format!("START_TIME = {first}")
        } else if l.starts_with("STOP_TIME") {
            format!("STOP_TIME = {last}")
        } else {
            l.to_string()
        };
        out.push_str(&l);
        out.push('\n');
    }
    for l in records {
        out.push_str(l);
        out.push('\n');
    }
    out.push_str("DATA_STOP\n");
    (out, format!("{first}Z"), format!("{last}Z"))
}

async fn a_window_spanning_two_attitude_uploads_is_stitched(db: TestDb) {
    let d = dataset();
    let truth: Value = serde_json::from_str(&d.truth_json).unwrap();
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    upload_telemetry_and_orbit(&server, "sat", &d).await;
    let k = d.samples / 3;
    // Two AEMs that meet at record k: the later upload serves the record they share.
    let (early, first, _) = aem_part(&d.attitude_aem, 0, k + 1);
    let (late, boundary, last) = aem_part(&d.attitude_aem, k, d.samples);
    let mut ids = Vec::new();
    for text in [early, late] {
        let (s, r) = server
            .post_body("/satellites/sat/attitude", "text/plain", text)
            .await;
        assert_eq!(s, 201, "{r}");
        ids.push(r["id"].clone());
    }
    let model = json!({"aux": [{"name": "mtq_x_ma"}, {"name": "mtq_y_ma"}]});
    let done = server
        .run_job(json!({"satellite": "sat", "sensor": "mag", "start": first, "end": after(&last), "method": "vector", "model": model}))
        .await;
    let v = server.job_version(&done).await;
    let used = v["vector"]["attitudes"].as_array().unwrap();
    assert_eq!(used.len(), 2, "{used:?}");
    assert_eq!(used[0]["id"], ids[0]);
    assert_eq!(used[0]["first"], first);
    assert_eq!(used[0]["samples"], k);
    assert_eq!(used[1]["id"], ids[1]);
    assert_eq!(used[1]["first"], boundary);
    assert_eq!(used[1]["last"], last);
    assert_eq!(used[1]["samples"], d.samples - k);
    let theta = nums(&v["vector"]["misalignment"]["rotation_vector_deg"]);
    let theta_s3 = nums(&v["vector"]["misalignment"]["sigma3_deg"]);
    let want = nums(&truth["misalignment"]["rotation_vector_deg"]);
    for i in 0..3 {
        assert!(
            (theta[i] - want[i]).abs() <= theta_s3[i],
            "theta {i}: {theta:?}"
        );
    }
    server.stop().await;
}

async fn attitude_uploads_are_parsed_whole_listed_and_refused_naming_the_line(db: TestDb) {
    let d = dataset();
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    server.create_sensor("sat", "mag", Some(20.0)).await;

    let (s, r) = server
        .post_body(
            "/satellites/sat/attitude",
            "text/plain",
            d.attitude_aem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{r}");
    assert_eq!(r["kind"], "aem");
    assert_eq!(r["frames"], json!(["ITRF"]));
    assert_eq!(r["object_name"], "MAGCAL-SIM");
    assert_eq!(r["records"], d.samples);
    assert_eq!(r["segments"], 1);
    assert_eq!(r["gaps"], json!([]));
    let (first, last) = span(&d.telemetry_csv);
    assert_eq!(r["start"], first);
    assert_eq!(r["end"], last);
    assert_eq!(
        r["sha256"],
        magcal::store::sha256_hex(d.attitude_aem.as_bytes())
    );

    // A non-unit quaternion: 400 naming its line, nothing stored.
    let lines: Vec<&str> = d.attitude_aem.lines().collect();
    let data_start = lines.iter().position(|l| *l == "DATA_START").unwrap();
    let bad_line = data_start + 3; // 0-based index of the third record
    let mut bad: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let epoch = bad[bad_line].split(' ').next().unwrap().to_string();
    bad[bad_line] = format!("{epoch} 0.5 0.5 0.5 0.9");
    let (s, r) = server
        .post_body(
            "/satellites/sat/attitude",
            "text/plain",
            bad.join("\n") + "\n",
        )
        .await;
    assert_eq!(s, 400, "{r}");
    let message = r["error"]["message"].as_str().unwrap();
    assert!(
        message.contains(&format!("line {}", bad_line + 1)),
        "{message}"
    );
    assert_eq!(r["error"]["code"], "bad_request", "{r}");

    // The attitude CSV needs its frame; with it, it is stored.
    let csv = format!("time,qw,qx,qy,qz\n{first},1,0,0,0\n{last},1,0,0,0\n");
    let (s, r) = server
        .post_body("/satellites/sat/attitude", "text/csv", csv.clone())
        .await;
    assert_eq!(s, 400, "{r}");
    assert!(
        r["error"]["message"].as_str().unwrap().contains("frame"),
        "{r}"
    );
    let (s, r) = server
        .post_body("/satellites/sat/attitude?frame=GCRF", "text/csv", csv)
        .await;
    assert_eq!(s, 201, "{r}");
    assert_eq!(r["kind"], "csv");
    assert_eq!(r["frames"], json!(["GCRF"]));
    assert_eq!(r["records"], 2);
    let bad_csv = format!("time,qw,qx,qy,qz\n{first},1,0,0,0\n{last},1,0,x,0\n");
    let (s, r) = server
        .post_body("/satellites/sat/attitude?frame=GCRF", "text/csv", bad_csv)
        .await;
    assert_eq!(s, 400, "{r}");
    assert!(
        r["error"]["message"].as_str().unwrap().contains("line 3"),
        "{r}"
    );

    let (s, list) = server.get("/satellites/sat/attitude").await;
    assert_eq!(s, 200, "{list}");
    let list = list.as_array().unwrap();
    assert_eq!(list.len(), 2, "{list:?}");
    assert_eq!(list[0]["kind"], "csv", "newest first");
    assert_eq!(list[1]["kind"], "aem");
    let (s, r) = server.get("/satellites/nosat/attitude").await;
    assert_eq!(s, 404, "{r}");
    server.stop().await;
}

async fn vector_job_recovers_the_misalignment_and_exports_the_correction(db: TestDb) {
    let d = dataset();
    let truth: Value = serde_json::from_str(&d.truth_json).unwrap();
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    upload_telemetry_and_orbit(&server, "sat", &d).await;
    let (first, last) = span(&d.telemetry_csv);
    let model = json!({"aux": [{"name": "mtq_x_ma"}, {"name": "mtq_y_ma", "reference": 0}]});
    let job_body = json!({"satellite": "sat", "sensor": "mag", "start": first, "end": after(&last), "method": "vector", "model": model});

    // No attitude yet: the job fails saying so.
    let done = server.run_job(job_body.clone()).await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("no attitude history") && error.contains("/attitude"),
        "{error}"
    );

    // Attitude over the first half only: the job fails naming the uncovered samples.
    let mid = d.telemetry_csv.lines().nth(d.samples / 2).unwrap();
    let mid = mid.split(',').next().unwrap().to_string();
    let half = format!("time,qw,qx,qy,qz\n{first},1,0,0,0\n{mid},1,0,0,0\n");
    let (s, r) = server
        .post_body("/satellites/sat/attitude?frame=ITRF", "text/csv", half)
        .await;
    assert_eq!(s, 201, "{r}");
    let done = server.run_job(job_body.clone()).await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("covers the samples from") && error.contains(&last),
        "{error}"
    );

    // The star tracker's AEM (newer: it serves every sample).
    let (s, aem) = server
        .post_body(
            "/satellites/sat/attitude",
            "text/plain",
            d.attitude_aem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{aem}");
    let done = server.run_job(job_body).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["method"], "vector");
    let v = server.job_version(&done).await;
    assert_eq!(v["method"], "vector", "{v}");
    let vector = &v["vector"];
    let attitudes = vector["attitudes"].as_array().unwrap();
    assert_eq!(attitudes.len(), 1, "{attitudes:?}");
    assert_eq!(attitudes[0]["id"], aem["id"]);
    assert_eq!(attitudes[0]["sha256"], aem["sha256"]);
    assert_eq!(attitudes[0]["samples"], d.samples);
    assert_eq!(attitudes[0]["first"], first);
    assert_eq!(attitudes[0]["last"], last);
    assert_eq!(vector["excluded_attitude_gap"], 0);

    // The misalignment and the couplings within 3σ of the truth.
    let theta = nums(&vector["misalignment"]["rotation_vector_deg"]);
    let theta_s3 = nums(&vector["misalignment"]["sigma3_deg"]);
    let want = nums(&truth["misalignment"]["rotation_vector_deg"]);
    for i in 0..3 {
        assert!(
            (theta[i] - want[i]).abs() <= theta_s3[i],
            "theta {i}: {} vs truth {} ± {}",
            theta[i],
            want[i],
            theta_s3[i]
        );
        assert!(theta_s3[i] > 0.0 && theta_s3[i] < 0.05, "{theta_s3:?}");
    }
    for (j, name) in ["mtq_x_ma", "mtq_y_ma"].iter().enumerate() {
        let a = &vector["aux"][j];
        assert_eq!(a["name"], *name);
        let c = nums(&a["bias_nt_per_unit"]);
        let s3 = nums(&a["sigma3"]);
        let want = nums(&truth["aux"][j]["bias_nt_per_unit"]);
        for i in 0..3 {
            assert!(
                (c[i] - want[i]).abs() <= s3[i],
                "c_{name} {i}: {} vs {} ± {}",
                c[i],
                want[i],
                s3[i]
            );
        }
    }
    let b = nums(&v["bias"]);
    let s3 = nums(&v["sigma3"]);
    let b_true = nums(&truth["b_nt"]);
    for i in 0..3 {
        assert!(
            (b[i] - b_true[i]).abs() <= s3[i],
            "b {i}: {} vs {} ± {}",
            b[i],
            b_true[i],
            s3[i]
        );
    }
    let check = &vector["scalar_check"];
    assert!(check["max_abs_z"].as_f64().unwrap() < 4.0, "{check}");
    let names: Vec<&str> = vector["parameter_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 9 + 3 + 6, "{names:?}");
    assert_eq!(vector["covariance_full"].as_array().unwrap().len(), 18);
    // C = Q (I + D): the stored correction against the truth's.
    let c: Vec<Vec<f64>> = v["correction"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    let c_true: Vec<Vec<f64>> = truth["correction"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (c[i][j] - c_true[i][j]).abs() < 1e-3,
                "C[{i}][{j}]: {} vs {}",
                c[i][j],
                c_true[i][j]
            );
        }
    }

    // Approve and export C.
    let base = format!(
        "/satellites/sat/sensors/mag/calibrations/{}",
        v["version"].as_i64().unwrap()
    );
    let (s, a) = server
        .post_json(&format!("{base}/approve"), json!({"note": "vector"}))
        .await;
    assert_eq!(s, 200, "{a}");
    let (s, export) = server.get(&format!("{base}/uplink?format=json")).await;
    assert_eq!(s, 200, "{export}");
    assert_eq!(export["method"], "vector");
    let exported: Vec<Vec<f64>> = export["correction"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    assert_eq!(exported, c, "the export carries C = Q (I + D) as stored");
    assert_eq!(export["format_version"], 3, "{export}");
    assert_eq!(
        export["misalignment_deg"],
        vector["misalignment"]["rotation_vector_deg"]
    );
    // The bias and couplings of the table are in the body frame: Q b, Q c_j.
    let q: Vec<Vec<f64>> = vector["rotation"]
        .as_array()
        .unwrap()
        .iter()
        .map(nums)
        .collect();
    let rotate = |v: &[f64]| -> Vec<f64> {
        (0..3)
            .map(|i| q[i][0] * v[0] + q[i][1] * v[1] + q[i][2] * v[2])
            .collect()
    };
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
    assert!(close(&nums(&export["bias_nt"]), &rotate(&b)), "{export}");
    let aux = export["aux"].as_array().unwrap();
    assert_eq!(aux.len(), 2, "{export}");
    for (j, a) in aux.iter().enumerate() {
        assert_eq!(a["name"], vector["aux"][j]["name"]);
        let c = nums(&vector["aux"][j]["bias_nt_per_unit"]);
        assert!(close(&nums(&a["bias_nt_per_unit"]), &rotate(&c)), "{a}");
    }
    let bin = server
        .client
        .get(format!("{}{base}/uplink?format=bin", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(bin.status().as_u16(), 200);
    let bytes = bin.bytes().await.unwrap();
    assert_eq!(bytes.len(), 324 + 2 * 64);
    let table = magcal::uplink::from_binary(&bytes).unwrap();
    assert_eq!(table.fields().correction.map(|r| r.to_vec()).to_vec(), c);
    assert_eq!(
        table.fields().misalignment_deg.map(|t| t.to_vec()),
        Some(theta.clone())
    );
    let h = server
        .client
        .get(format!("{}{base}/uplink?format=h", server.api))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(h.contains("MAGCAL_MAG_MISALIGNMENT_DEG[3]"), "{h}");
    server.stop().await;
}
