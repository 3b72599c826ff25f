//! The API the operator console builds on, through the real server: `GET /tokens/me` (who the
//! request's token is, for every role; 401 without, with an unknown and with a revoked token)
//! and the residual series of a version (`GET .../calibrations/{version}/residuals`).

use crate::support;

use serde_json::{Value, json};
use support::{TestServer, client_with};

async fn me(client: &reqwest::Client, server: &TestServer) -> (u16, Value) {
    let r = client
        .get(format!("{}/tokens/me", server.api))
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_me_names_the_callers_token_and_role() {
    let server = TestServer::start(1, 16 * 1024 * 1024).await;
    let (s, v) = me(&server.client, &server).await;
    assert_eq!(s, 200, "{v}");
    assert_eq!(v, json!({"name": "tests-admin", "role": "admin"}));
    for role in ["viewer", "operator", "approver", "admin"] {
        let name = format!("holder-{role}");
        let (s, t) = server
            .post_json("/tokens", json!({"name": name, "role": role}))
            .await;
        assert_eq!(s, 201, "{t}");
        let client = client_with(t["token"].as_str().unwrap());
        let (s, v) = me(&client, &server).await;
        assert_eq!(s, 200, "{role}: {v}");
        assert_eq!(v, json!({"name": name, "role": role}));
    }

    // Without a token, with an unknown one and with a revoked one: a JSON 401.
    let (_, t) = server
        .post_json("/tokens", json!({"name": "leaving", "role": "approver"}))
        .await;
    let leaving = client_with(t["token"].as_str().unwrap());
    assert_eq!(me(&leaving, &server).await.0, 200);
    let r = server
        .client
        .delete(format!("{}/tokens/leaving", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    for (who, client) in [
        ("none", reqwest::Client::new()),
        ("unknown", client_with("mgc_not_a_token")),
        ("revoked", leaving),
    ] {
        let (s, e) = me(&client, &server).await;
        assert_eq!(s, 401, "{who}: {e}");
        assert_eq!(e["error"]["code"], "unauthorized", "{who}: {e}");
    }

    // `me` is the route's, not a token name.
    let (s, e) = server
        .post_json("/tokens", json!({"name": "me", "role": "viewer"}))
        .await;
    assert_eq!(s, 422, "{e}");
    assert!(
        e["error"]["message"].as_str().unwrap().contains("reserved"),
        "{e}"
    );
}

/// The residuals route of a version of `sat`/`mag`.
fn residuals_path(version: i64, query: &str) -> String {
    format!("/satellites/sat/sensors/mag/calibrations/{version}/residuals{query}")
}

/// RMS over the bins of their mean residual (`which`: `before` or `after`).
fn rms_of_means(bins: &[Value], which: &str) -> f64 {
    let sum: f64 = bins
        .iter()
        .map(|b| b[which]["mean"].as_f64().unwrap().powi(2))
        .sum();
    (sum / bins.len() as f64).sqrt()
}

fn assert_ordered(stats: &Value, what: &str) {
    let (mean, min, max) = (
        stats["mean"].as_f64().unwrap(),
        stats["min"].as_f64().unwrap(),
        stats["max"].as_f64().unwrap(),
    );
    assert!(min <= mean && mean <= max, "{what}: {stats}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_stores_residuals_that_the_route_rebins() {
    let server = TestServer::start(1, 16 * 1024 * 1024).await;
    let data = support::dataset(600, 10.0, 11);
    server
        .create_sensor("sat", "mag", Some(data.sigma_nt))
        .await;
    server.upload_dataset("sat", "mag", &data).await;
    let job = server
        .run_job(
            json!({"satellite": "sat", "sensor": "mag", "start": data.first.to_rfc3339(),
                        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339()}),
        )
        .await;
    let version = server.job_version(&job).await;
    let n = version["version"].as_i64().unwrap();
    let total = version["samples"]["total"].as_u64().unwrap();
    assert_eq!(total, 600);

    let (s, r) = server.get(&residuals_path(n, "?points=50")).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(
        (r["satellite"].as_str(), r["version"].as_i64()),
        (Some("sat"), Some(n))
    );
    assert_eq!(r["points"], 50);
    let bins = r["bins"].as_array().unwrap();
    assert!(!bins.is_empty() && bins.len() <= 50, "{}", bins.len());
    let counted: u64 = bins.iter().map(|b| b["samples"].as_u64().unwrap()).sum();
    assert_eq!(counted, total, "every sample is in one time bin");
    assert_eq!(r["samples"].as_u64(), Some(total));
    // The bins cover the samples in order, the first starting at the first sample.
    assert_eq!(bins[0]["start"], data.first.to_rfc3339());
    let mut previous_end = String::new();
    for b in bins {
        assert_ordered(&b["before"], "before");
        assert_ordered(&b["after"], "after");
        let (start, end) = (b["start"].as_str().unwrap(), b["end"].as_str().unwrap());
        let (start, end) = (
            magcal::time::Epoch::parse_rfc3339(start).unwrap(),
            magcal::time::Epoch::parse_rfc3339(end).unwrap(),
        );
        assert!(start < end, "{b}");
        if !previous_end.is_empty() {
            assert!(magcal::time::Epoch::parse_rfc3339(&previous_end).unwrap() <= start);
        }
        previous_end = end.to_rfc3339();
        let lat = b["magnetic_latitude_deg"].as_f64().unwrap();
        assert!(lat.abs() <= 90.0, "{b}");
    }
    assert!(
        magcal::time::Epoch::parse_rfc3339(&previous_end).unwrap() > data.last,
        "the last bin ends after the last sample"
    );
    // The truth has a bias and a scale error: the calibration removes most of the residual.
    let before = rms_of_means(bins, "before");
    let after = rms_of_means(bins, "after");
    eprintln!("rms of the 50 bin means: before {before:.1} nT, after {after:.3} nT");
    assert!(before > 100.0, "before {before} nT");
    assert!(
        after < 0.02 * before,
        "after {after} nT, before {before} nT"
    );

    // The latitude bins hold the same samples, each mean within its bin.
    let latitude = r["latitude_bins"].as_array().unwrap();
    assert!(
        latitude.len() > 10 && latitude.len() <= 50,
        "{}",
        latitude.len()
    );
    let counted: u64 = latitude
        .iter()
        .map(|b| b["samples"].as_u64().unwrap())
        .sum();
    assert_eq!(counted, total);
    for b in latitude {
        let lat = b["magnetic_latitude_deg"].as_f64().unwrap();
        assert!(
            b["lower_deg"].as_f64().unwrap() <= lat && lat <= b["upper_deg"].as_f64().unwrap(),
            "{b}"
        );
        assert_ordered(&b["after"], "latitude after");
    }
    // The histograms count every sample, inside their range or outside it.
    for which in ["before", "after"] {
        let h = &r["histogram"][which];
        let inside: u64 = h["bins"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["samples"].as_u64().unwrap())
            .sum();
        let outside = h["below"].as_u64().unwrap() + h["above"].as_u64().unwrap();
        assert_eq!(inside + outside, total, "{which}");
        assert!(
            inside >= total * 9 / 10,
            "{which}: {inside} of {total} inside the range"
        );
    }

    // The default is 400 points; the bounds are 1 and 2000.
    let (s, d) = server.get(&residuals_path(n, "")).await;
    assert_eq!(s, 200, "{d}");
    assert_eq!(d["points"], 400);
    assert!(d["bins"].as_array().unwrap().len() <= 400);
    let (s, one) = server.get(&residuals_path(n, "?points=1")).await;
    assert_eq!(s, 200, "{one}");
    assert_eq!(one["bins"].as_array().unwrap().len(), 1);
    assert_eq!(one["bins"][0]["samples"].as_u64(), Some(total));
    for bad in ["?points=0", "?points=2001", "?points=-3"] {
        let (s, e) = server.get(&residuals_path(n, bad)).await;
        assert_eq!(s, 422, "{bad}: {e}");
        assert_eq!(e["error"]["code"], "unprocessable", "{bad}: {e}");
    }
    let (s, e) = server.get(&residuals_path(n, "?points=many")).await;
    assert_eq!(s, 400, "{e}");
    // A version that does not exist.
    let (s, e) = server.get(&residuals_path(n + 1, "")).await;
    assert_eq!(s, 404, "{e}");
    assert_eq!(e["error"]["code"], "not_found");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_version_stored_before_residual_series_has_none() {
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/store-v0");
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        std::path::Path::new(fixture).join("magcal.db"),
        dir.path().join("magcal.db"),
    )
    .unwrap();
    let server = TestServer::start_in(dir, 1, 64 << 20).await;
    let versions = "/satellites/sim-1/sensors/mag-1/calibrations";
    let (s, v) = server.get(&format!("{versions}/1")).await;
    assert_eq!(s, 200, "{v}");
    let (s, e) = server.get(&format!("{versions}/1/residuals")).await;
    assert_eq!(s, 404, "{e}");
    assert_eq!(e["error"]["code"], "not_found", "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(message.contains("no residual series"), "{message}");
}
