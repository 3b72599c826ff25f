//! The per-axis residuals of a vector version (issue 23: "the per-axis residuals against
//! time"): a vector job on the simulated vector case stores the residual along each body axis
//! with its scalar series; `GET .../residuals` serves it as `body_axes` (three axes per time
//! bin, every sample the fit used in one bin, the RMS over the bins equal to the version's
//! `vector.residual_rms_nt`), `null` for a scalar version of the same samples. On SQLite and
//! PostgreSQL. And the console's version page, rendered in Node from the service's own
//! modules, draws the three series against time (SQLite).

use crate::console::node;
use crate::http_vector::{after, dataset, nums, span, upload_telemetry_and_orbit};
use crate::on_both_backends;
use crate::support::{TestServer, db::TestDb};

use serde_json::{Value, json};

const VERSIONS: &str = "/satellites/sat/sensors/mag/calibrations";

/// Uploads the vector case (telemetry, OEM, AEM) and runs a vector job with both currents as
/// `aux` and a consistent job on the same window: (vector version, scalar version).
async fn vector_and_scalar_versions(server: &TestServer) -> (Value, Value) {
    let d = dataset();
    upload_telemetry_and_orbit(server, "sat", &d).await;
    let (s, r) = server
        .post_body(
            "/satellites/sat/attitude",
            "text/plain",
            d.attitude_aem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{r}");
    let (first, last) = span(&d.telemetry_csv);
    let model = json!({"aux": [{"name": "mtq_x_ma"}, {"name": "mtq_y_ma"}]});
    let done = server
        .run_job(
            json!({"satellite": "sat", "sensor": "mag", "start": first, "end": after(&last),
            "method": "vector", "model": model}),
        )
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let vector = server.job_version(&done).await;
    let done = server
        .run_job(json!({"satellite": "sat", "sensor": "mag", "start": first, "end": after(&last)}))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let scalar = server.job_version(&done).await;
    (vector, scalar)
}

/// sqrt(Σ samples·rms² / Σ samples) of one axis over the bins.
fn rms_over_bins(bins: &[Value], axis: &str) -> f64 {
    let (mut sum, mut n) = (0.0, 0.0);
    for b in bins {
        let w = b["samples"].as_f64().unwrap();
        let r = b[axis]["rms"].as_f64().unwrap();
        sum += w * r * r;
        n += w;
    }
    (sum / n).sqrt()
}

on_both_backends!(a_vector_version_serves_its_per_axis_residuals_against_time);

async fn a_vector_version_serves_its_per_axis_residuals_against_time(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    let (v, scalar) = vector_and_scalar_versions(&server).await;
    let n = v["version"].as_i64().unwrap();
    let used = v["samples"]["used"].as_u64().unwrap();
    let total = v["samples"]["total"].as_u64().unwrap();
    assert!(used > 1000 && used <= total, "{}", v["samples"]);
    let want = nums(&v["vector"]["residual_rms_nt"]);
    assert!(v["residuals"] == true, "{v}");

    for points in [1, 50, 400, 2000] {
        let (s, r) = server
            .get(&format!("{VERSIONS}/{n}/residuals?points={points}"))
            .await;
        assert_eq!(s, 200, "{r}");
        let axes = &r["body_axes"];
        assert!(axes.is_object(), "points {points}: {axes}");
        let bins = axes["bins"].as_array().unwrap();
        assert!(!bins.is_empty() && bins.len() <= points, "{}", bins.len());
        // Every sample the fit used is in exactly one bin.
        let counted: u64 = bins.iter().map(|b| b["samples"].as_u64().unwrap()).sum();
        assert_eq!(counted, used, "points {points}");
        assert_eq!(axes["samples"].as_u64(), Some(used));
        assert_eq!(axes["skipped"], 0);
        let mut previous_end = String::new();
        for b in bins {
            assert!(
                b["start"].as_str().unwrap() < b["end"].as_str().unwrap(),
                "{b}"
            );
            assert!(previous_end.as_str() <= b["start"].as_str().unwrap(), "{b}");
            previous_end = b["end"].as_str().unwrap().to_string();
            for axis in ["x", "y", "z"] {
                let a = &b[axis];
                let (mean, min, max, rms) = (
                    a["mean"].as_f64().unwrap(),
                    a["min"].as_f64().unwrap(),
                    a["max"].as_f64().unwrap(),
                    a["rms"].as_f64().unwrap(),
                );
                assert!(min <= mean && mean <= max, "{axis}: {a}");
                assert!(rms >= mean.abs() * (1.0 - 1e-6), "{axis}: {a}");
                assert!(
                    rms <= min.abs().max(max.abs()) * (1.0 + 1e-6),
                    "{axis}: {a}"
                );
            }
        }
        // The RMS over the bins is the version's residual RMS of each body axis.
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            let got = rms_over_bins(bins, axis);
            assert!(
                (got - want[i]).abs() <= 1e-4 * want[i],
                "points {points}, axis {axis}: {got} nT over the bins, version {} nT",
                want[i]
            );
        }
        if points == 2000 {
            // 2 s samples in fine bins of 1.8 s: one sample a bin.
            assert_eq!(bins.len() as u64, used, "one bin per sample");
        }
        if used == total {
            // The same samples as the scalar series: the same time bins.
            let scalar_bins = r["bins"].as_array().unwrap();
            assert_eq!(scalar_bins.len(), bins.len(), "points {points}");
            for (a, b) in scalar_bins.iter().zip(bins) {
                assert_eq!((&a["start"], &a["end"]), (&b["start"], &b["end"]));
            }
        }
    }
    // The residuals are the sensor noise (20 nT per axis) and the star tracker's: tens of nT.
    for r in &want {
        assert!(*r > 10.0 && *r < 40.0, "{want:?}");
    }

    // A scalar version has no per-axis series.
    let (s, r) = server
        .get(&format!(
            "{VERSIONS}/{}/residuals",
            scalar["version"].as_i64().unwrap()
        ))
        .await;
    assert_eq!(s, 200, "{r}");
    assert!(r["body_axes"].is_null(), "{}", r["body_axes"]);
    assert!(!r["bins"].as_array().unwrap().is_empty());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_plots_a_vector_versions_residual_per_body_axis() {
    let server = TestServer::start(1, 64 << 20).await;
    let (v, scalar) = vector_and_scalar_versions(&server).await;
    let n = v["version"].as_i64().unwrap();
    let (_, series) = server
        .get(&format!("{VERSIONS}/{n}/residuals?points=300"))
        .await;
    let bins = series["body_axes"]["bins"].as_array().unwrap().len();
    let token = server.admin_token.clone();
    let out = node::render(
        &server,
        &token,
        "version.js",
        json!({"sat": "sat", "sensor": "mag", "version": n}),
    )
    .await;
    assert_eq!(out["errors"], json!([]), "{}", out["errors"]);
    let page = &out["page"];
    assert_eq!(page["dataset"]["rendered"], "version");
    let section = node::by_id(page, "axis-residuals").expect("the per-axis section");
    let figure = node::by_id(section, "axis-residual-plot").expect("the per-axis plot");
    assert_eq!(figure["attrs"]["data-axes"], "x y z");
    let svgs = node::by_tag(figure, "svg");
    assert_eq!(svgs.len(), 1);
    assert_eq!(
        svgs[0]["attrs"]["aria-label"],
        "Residual per body axis against time"
    );
    // Three lines, one per axis, a vertex per bin of the series the page asked for.
    let lines = node::by_tag(svgs[0], "polyline");
    let classes: Vec<&str> = lines
        .iter()
        .map(|l| l["attrs"]["class"].as_str().unwrap())
        .collect();
    assert_eq!(
        classes,
        ["line series-0", "line series-1", "line series-2"],
        "{classes:?}"
    );
    for l in &lines {
        let vertices = l["attrs"]["points"].as_str().unwrap().split(' ').count();
        assert_eq!(vertices, bins, "{}", l["attrs"]["class"]);
    }
    let legend: Vec<String> = node::by_tag(svgs[0], "g")
        .into_iter()
        .filter(|g| {
            g["attrs"]["class"]
                .as_str()
                .is_some_and(|c| c.starts_with("legend series-"))
        })
        .map(node::text)
        .collect();
    assert_eq!(
        legend,
        ["body z", "body y", "body x"],
        "drawn right to left"
    );
    // The RMS line says the version's residual RMS per axis.
    let rms: Vec<f64> = node::by_id(section, "axis-rms").unwrap()["attrs"]["data-rms"]
        .as_str()
        .unwrap()
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    let want = nums(&v["vector"]["residual_rms_nt"]);
    for i in 0..3 {
        assert!(
            (rms[i] - want[i]).abs() <= 1e-4 * want[i],
            "{rms:?} vs {want:?}"
        );
    }
    // The scalar residual plots are still there, and the misalignment table.
    let scalar_plots = node::by_tag(node::by_id(page, "residuals").unwrap(), "svg");
    assert_eq!(scalar_plots.len(), 4);
    assert!(node::by_id(page, "misalignment").is_some());

    // A scalar version's page has no per-axis section.
    let out = node::render(
        &server,
        &token,
        "version.js",
        json!({"sat": "sat", "sensor": "mag", "version": scalar["version"]}),
    )
    .await;
    assert_eq!(out["errors"], json!([]), "{}", out["errors"]);
    assert_eq!(out["page"]["dataset"]["rendered"], "version");
    assert!(node::by_id(&out["page"], "axis-residuals").is_none());
    assert_eq!(
        node::by_tag(node::by_id(&out["page"], "residuals").unwrap(), "svg").len(),
        4
    );
    server.stop().await;
}
