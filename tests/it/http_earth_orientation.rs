//! Earth orientation over the API: `PUT /earth-orientation` (finals2000A or C04) and
//! `GET /earth-orientation`, through the real server — the upload in force, its format, span
//! and SHA-256, a malformed file refused with its line while the previous upload stays, the
//! role and the media type checked.

use crate::support;

use magcal::orbit::eop::parse_iers;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use support::{TestServer, client_with};

/// Two finals2000A rows (the layout of the IERS readme; values made up).
const FINALS: &str = "161231 57753.00 I  0.017591 0.000100  0.283226 0.000100  I 0.5935430 0.0001000  1.0000 0.0001  I     0.160    0.000     0.201    0.000\n\
                      17 1 1 57754.00 I  0.017026 0.000100  0.283690 0.000100  I-0.4074680 0.0001000  1.0000 0.0001  I     0.166    0.000     0.220    0.000\n";

/// An EOP 14 C04 text: header, then three rows (values made up).
const C04: &str = " EOP (IERS) 14 C04 TIME SERIES  consistent with ITRF 2014 - sampled at 0h UTC\n\
 Reference Precession-Nutation Model: IAU 2000\n\
\n\
2020   1   1  58849   0.076600   0.280000  -0.1771000   0.0012000   0.000200  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2020   1   2  58850   0.075100   0.280100  -0.1776000   0.0012000   0.000210  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2020   1   3  58851   0.073900   0.280200  -0.1780000   0.0012000   0.000220  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n";

fn sha256(text: &str) -> String {
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

async fn put(
    client: &reqwest::Client,
    server: &TestServer,
    content_type: &str,
    body: &str,
) -> (u16, Value) {
    let r = client
        .put(format!("{}/earth-orientation", server.api))
        .header("content-type", content_type)
        .body(body.to_string())
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    if status == 201 {
        assert_eq!(r.headers()["location"], "/api/v1/earth-orientation");
    }
    (status, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_are_validated_and_the_newest_is_in_force() {
    let server = TestServer::start(1, 16 * 1024 * 1024).await;
    let admin = &server.client;

    // Nothing uploaded yet: a JSON 404.
    let (s, e) = server.get("/earth-orientation").await;
    assert_eq!(s, 404, "{e}");
    assert_eq!(e["error"]["code"], "not_found", "{e}");

    // finals2000A (as an operator).
    let (s, t) = server
        .post_json("/tokens", json!({"name": "ops", "role": "operator"}))
        .await;
    assert_eq!(s, 201, "{t}");
    let operator = client_with(t["token"].as_str().unwrap());
    let (s, v) = put(&operator, &server, "text/plain; charset=utf-8", FINALS).await;
    assert_eq!(s, 201, "{v}");
    assert_eq!(v["format"], "finals2000a");
    assert_eq!(v["first"], "2016-12-31T00:00:00Z");
    assert_eq!(v["last"], "2017-01-01T00:00:00Z");
    assert_eq!(v["first_mjd"], 57_753.0);
    assert_eq!(v["rows"], 2);
    assert_eq!(v["sha256"], sha256(FINALS));
    assert_eq!(v["uploaded_by"], "ops");
    let (s, got) = server.get("/earth-orientation").await;
    assert_eq!(s, 200, "{got}");
    assert_eq!(got, v);

    // A viewer may read but not upload.
    let (_, t) = server
        .post_json("/tokens", json!({"name": "look", "role": "viewer"}))
        .await;
    let viewer = client_with(t["token"].as_str().unwrap());
    let r = viewer
        .get(format!("{}/earth-orientation", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let (s, e) = put(&viewer, &server, "text/plain", C04).await;
    assert_eq!(s, 403, "{e}");
    assert_eq!(e["error"]["code"], "forbidden");

    // C04 (as the admin) replaces it.
    let (s, c04) = put(admin, &server, "text/plain", C04).await;
    assert_eq!(s, 201, "{c04}");
    assert_eq!(c04["format"], "c04");
    assert_eq!(c04["first"], "2020-01-01T00:00:00Z");
    assert_eq!(c04["last"], "2020-01-03T00:00:00Z");
    assert_eq!(c04["rows"], 3);
    assert_eq!(c04["sha256"], sha256(C04));
    assert_eq!(c04["uploaded_by"], "tests-admin");
    assert_eq!(server.get("/earth-orientation").await.1, c04);

    // A malformed line: 400 naming it, and the C04 upload stays in force.
    let bad = C04.replacen("0.280100", "0.28o100", 1);
    let (s, e) = put(admin, &server, "text/plain", &bad).await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(e["error"]["code"], "bad_request", "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(message.contains("line 5"), "{message}");
    assert!(message.contains("0.28o100"), "{message}");
    let (s, e) = put(admin, &server, "text/plain", "not an EOP file\n").await;
    assert_eq!(s, 400, "{e}");
    assert!(
        e["error"]["message"].as_str().unwrap().contains("line"),
        "{e}"
    );
    let (s, e) = put(admin, &server, "text/plain", "").await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(server.get("/earth-orientation").await.1, c04);

    // Other media types: 415, nothing stored.
    for content_type in ["application/json", "text/csv", "application/octet-stream"] {
        let (s, e) = put(admin, &server, content_type, FINALS).await;
        assert_eq!(s, 415, "{content_type}: {e}");
        assert_eq!(e["error"]["code"], "unsupported_media_type", "{e}");
    }
    let r = admin
        .put(format!("{}/earth-orientation", server.api))
        .body(FINALS)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 415);
    assert_eq!(server.get("/earth-orientation").await.1, c04);

    // The history stays in the store, the newest first.
    let dir = server.stop().await;
    let store = magcal::store::Store::open(&dir.path().join("magcal.db"))
        .await
        .unwrap();
    let history = store.earth_orientation_history().await.unwrap();
    assert_eq!(history.len(), 2);
    assert_eq!(history[0].sha256, sha256(C04));
    assert_eq!(history[1].sha256, sha256(FINALS));
    let current = store.earth_orientation().await.unwrap().unwrap();
    assert_eq!(current.text, C04);
    let (format, table) = magcal::orbit::eop::parse_iers(&current.text).unwrap();
    assert_eq!(format, current.record.format);
    assert_eq!(table.row_count(), current.record.rows);
    store.close().await;
}

/// An EOP 14 C04 text around the orbit epoch of the service tests, 2026-06-01 (values made up).
const C04_JUNE_2026: &str = " EOP (IERS) 14 C04 TIME SERIES  consistent with ITRF 2014 - sampled at 0h UTC\n\
2026   5  31  61191   0.120000   0.390000   0.0512000   0.0010000   0.000200  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2026   6   1  61192   0.121000   0.390500   0.0502000   0.0010000   0.000210  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n\
2026   6   2  61193   0.122000   0.391000   0.0492000   0.0010000   0.000220  -0.000050   0.000030   0.000030  0.0000100  0.0000100    0.000060    0.000060\n";

/// Runs a job over the whole pass of `sat`/`mag` and returns its version.
async fn job_version(server: &TestServer, sat: &str, data: &support::Dataset) -> Value {
    let window = json!({"satellite": sat, "sensor": "mag", "start": data.first.to_rfc3339(),
                        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()});
    let done = server.run_job(window).await;
    server.job_version(&done).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_use_the_upload_in_force_and_versions_record_it() {
    let server = TestServer::start(1, 16 * 1024 * 1024).await;
    let data = support::dataset(600, 10.0, 5);
    server
        .create_sensor("sat", "mag", Some(data.sigma_nt))
        .await;
    server.upload_dataset("sat", "mag", &data).await;

    // Before any upload (and without --eop): no table, none recorded.
    let before = job_version(&server, "sat", &data).await;
    assert!(before.get("earth_orientation").is_none(), "{before}");

    let (s, up) = put(&server.client, &server, "text/plain", C04_JUNE_2026).await;
    assert_eq!(s, 201, "{up}");
    let after = job_version(&server, "sat", &data).await;
    let eop = &after["earth_orientation"];
    assert_eq!(eop["source"], "upload", "{after}");
    assert_eq!(eop["format"], "c04");
    assert_eq!(eop["sha256"], sha256(C04_JUNE_2026));
    assert_eq!(eop["sha256"], up["sha256"]);
    assert_eq!(eop["first"], "2026-05-31T00:00:00Z");
    assert_eq!(eop["last"], "2026-06-02T00:00:00Z");
    // The job's reference is the one rotated with the uploaded table: its estimate is the one
    // computed offline along the same OEM with and without the table.
    let (_, table) = parse_iers(C04_JUNE_2026).unwrap();
    let (p_none, r_none) = offline(&data, None);
    let (p_eop, r_eop) = offline(&data, Some(table));
    let (b0, b1) = (
        support::version_parameters(&before),
        support::version_parameters(&after),
    );
    for i in 0..9 {
        let sigma = after["sigma3"][i].as_f64().unwrap() / 3.0;
        assert!((b0[i] - p_none[i]).abs() < 1e-6 * sigma, "parameter {i}");
        assert!((b1[i] - p_eop[i]).abs() < 1e-6 * sigma, "parameter {i}");
    }
    assert_ne!(b0, b1, "the table changed nothing");
    // And the positions moved by the expected amount: UT1 − UTC = 0.05 s turns the Earth by
    // 3.6 µrad (≤ 25 m at this radius) and polar motion of 0.41″ tilts it by 2.0 µrad (≤ 14 m).
    let shift_km = r_none
        .iter()
        .zip(&r_eop)
        .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    let radius_km = 6378.137 + 500.0;
    let bound_km = radius_km * (0.0502 * 7.292_115e-5 + (0.121f64.hypot(0.3905) / 206_264.8));
    eprintln!("EOP upload: largest position shift {shift_km:.4} km (bound {bound_km:.4} km)");
    assert!(
        shift_km > 0.4 * bound_km && shift_km <= bound_km * 1.01,
        "largest position shift {shift_km} km, bound {bound_km} km"
    );
    server.stop().await;
}

/// The consistent estimate and ITRF positions (km) of `data` along its OEM, computed with the
/// library, with or without an Earth-orientation table.
fn offline(
    data: &support::Dataset,
    eop: Option<magcal::orbit::EarthOrientation>,
) -> ([f64; 9], Vec<[f64; 3]>) {
    use magcal::calibration::{self, Fit, Method, Noise, Options, Sample};
    let batch = magcal::telemetry::csv::parse(&data.telemetry_csv).unwrap();
    let times: Vec<_> = batch.samples.iter().map(|s| s.time).collect();
    let mut ephemeris = magcal::orbit::Ephemeris::from_oem(&data.oem).unwrap();
    if let Some(table) = eop {
        ephemeris = ephemeris.with_earth_orientation(table);
    }
    let field =
        magcal::reference::reference_field(&ephemeris, magcal::geomag::igrf::Igrf14::get(), &times)
            .unwrap();
    let samples: Vec<Sample> = batch
        .samples
        .iter()
        .zip(&field)
        .map(|(s, r)| Sample {
            measured: s.b_nt,
            reference_magnitude: r.magnitude_nt,
        })
        .collect();
    let options = Options {
        method: Method::Consistent,
        fit: Fit::Symmetric,
        ..Options::default()
    };
    let c = calibration::calibrate(
        &samples,
        Noise::Isotropic {
            sigma: data.sigma_nt,
        },
        &options,
    )
    .unwrap();
    (
        c.parameters(),
        field.iter().map(|r| r.position_itrf_km).collect(),
    )
}
