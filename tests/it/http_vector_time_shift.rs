//! The time shift of a vector job or schedule over HTTP (issue 23: "optionally a time shift δt
//! of the magnetometer's time tags"): `"time_shift": true` is refused (422 naming the member)
//! for every method but `vector`; on the simulated vector case with the telemetry's time tags
//! half a second late, a vector job with the time shift recovers δt = −0.5 s within its 3σ
//! (`vector.time_shift_s`, `time_shift_sigma3_s`, `dt_s` in the full covariance) and fits
//! better than the same job without it, which reports no δt; a schedule keeps the option and
//! passes it to the job it queues, which runs to the same δt; the console's version page
//! shows δt. On SQLite and PostgreSQL.

use std::time::Duration;

use crate::console::node;
use crate::http_vector::{after, dataset, nums, span, upload_telemetry_and_orbit};
use crate::on_both_backends;
use crate::support::{TestServer, db::TestDb};

use magcal::time::Epoch;
use serde_json::{Value, json};

/// The error in the simulated time tags, s: a sample taken at t is tagged t + 0.5 s, so the
/// fit's δt (the sample tagged t was taken at t + δt) is −0.5 s.
const LATE_S: f64 = 0.5;

/// The telemetry CSV with every time tag `LATE_S` late; the last row, which would fall after
/// the attitude and the ephemeris, is left out.
fn late(telemetry: &str) -> String {
    let rows = telemetry.lines().count();
    let mut out = String::new();
    for (i, line) in telemetry.lines().take(rows - 1).enumerate() {
        if i == 0 {
            out.push_str(line);
        } else {
            let (time, rest) = line.split_once(',').unwrap();
            let t = Epoch::parse_rfc3339(time)
                .unwrap()
                .checked_add_ns((LATE_S * 1e9) as i64)
                .unwrap();
            out.push_str(&format!("{},{rest}", t.to_rfc3339()));
        }
        out.push('\n');
    }
    out
}

fn model() -> Value {
    json!({"aux": [{"name": "mtq_x_ma"}, {"name": "mtq_y_ma"}]})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn time_shift_is_refused_for_the_scalar_methods() {
    let server = TestServer::start(0, 1 << 20).await;
    server.create_sensor("sat", "mag", Some(20.0)).await;
    let window = json!({"satellite": "sat", "sensor": "mag",
        "start": "2026-06-01T00:00:00Z", "end": "2026-06-01T01:00:00Z"});
    let with = |extra: Value| {
        let mut body = window.clone();
        body.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        body
    };
    for method in [None, Some("consistent"), Some("twostep"), Some("centered")] {
        let mut extra = json!({"time_shift": true});
        if let Some(m) = method {
            extra["method"] = json!(m);
        }
        let (s, e) = server.post_json("/jobs", with(extra.clone())).await;
        assert_eq!(s, 422, "{method:?}: {e}");
        assert_eq!(e["error"]["code"], "unprocessable", "{e}");
        let message = e["error"]["message"].as_str().unwrap();
        assert!(
            message.starts_with("time_shift") && message.contains("vector"),
            "{message}"
        );
        let mut schedule = json!({"satellite": "sat", "sensor": "mag", "cron": "0 3 * * *",
            "window_s": 3600});
        schedule
            .as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        let (s, e) = server.post_json("/schedules", schedule).await;
        assert_eq!(s, 422, "{method:?}: {e}");
        assert!(
            e["error"]["message"]
                .as_str()
                .unwrap()
                .starts_with("time_shift"),
            "{e}"
        );
    }
    // `false` is the default, accepted for any method; a string is not a boolean.
    let (s, j) = server
        .post_json("/jobs", with(json!({"time_shift": false})))
        .await;
    assert_eq!(s, 202, "{j}");
    assert_eq!(j["time_shift"], false);
    let (s, e) = server
        .post_json(
            "/jobs",
            with(json!({"method": "vector", "time_shift": "yes"})),
        )
        .await;
    assert_eq!(s, 400, "{e}");
    let (s, j) = server
        .post_json(
            "/jobs",
            with(json!({"method": "vector", "time_shift": true})),
        )
        .await;
    assert_eq!(s, 202, "{j}");
    assert_eq!(j["time_shift"], true);
    let (_, again) = server
        .get(&format!("/jobs/{}", j["id"].as_str().unwrap()))
        .await;
    assert_eq!(again["time_shift"], true, "{again}");
    server.stop().await;
}

on_both_backends!(a_vector_job_and_schedule_recover_a_known_time_shift);

async fn a_vector_job_and_schedule_recover_a_known_time_shift(db: TestDb) {
    let url = db.url.clone();
    let mut d = dataset();
    d.telemetry_csv = late(&d.telemetry_csv);
    d.samples -= 1;
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    upload_telemetry_and_orbit(&server, "sat", &d).await;
    let (s, r) = server
        .post_body(
            "/satellites/sat/attitude",
            "text/plain",
            d.attitude_aem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{r}");
    let (first, last) = span(&d.telemetry_csv);
    let job = json!({"satellite": "sat", "sensor": "mag", "start": first, "end": after(&last),
        "method": "vector", "model": model(), "time_shift": true});

    let done = server.run_job(job.clone()).await;
    assert_eq!(done["time_shift"], true, "{done}");
    let v = server.job_version(&done).await;
    let vector = &v["vector"];
    let dt = vector["time_shift_s"].as_f64().unwrap();
    let s3 = vector["time_shift_sigma3_s"].as_f64().unwrap();
    eprintln!("time shift {dt:.5} s, 3σ {s3:.5} s (truth {} s)", -LATE_S);
    assert!(
        (dt + LATE_S).abs() <= s3,
        "δt {dt} s not within 3σ {s3} s of {}",
        -LATE_S
    );
    assert!(s3 > 0.0 && s3 < 0.1, "3σ {s3} s");
    let names = vector["parameter_names"].as_array().unwrap();
    assert_eq!(names.len(), 9 + 3 + 6 + 1, "{names:?}");
    assert_eq!(names.last().unwrap(), "dt_s");
    let cov = vector["covariance_full"].as_array().unwrap();
    assert_eq!(cov.len(), 19);
    let var = cov[18][18].as_f64().unwrap();
    assert!(
        (3.0 * var.sqrt() - s3).abs() <= 1e-9 * s3,
        "3σ from the covariance {} vs {s3}",
        3.0 * var.sqrt()
    );
    let with_rms = nums(&vector["residual_rms_nt"]);
    // The console's version page says it.
    let token = server.admin_token.clone();
    let page = node::render(
        &server,
        &token,
        "version.js",
        json!({"sat": "sat", "sensor": "mag", "version": v["version"]}),
    )
    .await;
    assert_eq!(page["errors"], json!([]), "{}", page["errors"]);
    let shown = node::text(node::by_id(&page["page"], "time-shift").expect("the time shift"));
    let value: f64 = shown.split(' ').next().unwrap().parse().unwrap();
    assert!((value - dt).abs() <= 1e-5 * dt.abs(), "{shown} for {dt}");

    // The same job without the time shift: no δt, and a worse fit on every axis.
    let mut plain = job.clone();
    plain.as_object_mut().unwrap().remove("time_shift");
    let done = server.run_job(plain).await;
    assert_eq!(done["time_shift"], false, "{done}");
    let p = server.job_version(&done).await;
    assert!(p["vector"].get("time_shift_s").is_none(), "{}", p["vector"]);
    assert!(p["vector"].get("time_shift_sigma3_s").is_none());
    assert_eq!(p["vector"]["parameter_names"].as_array().unwrap().len(), 18);
    let without_rms = nums(&p["vector"]["residual_rms_nt"]);
    eprintln!("residual rms with δt {with_rms:?} nT, without {without_rms:?} nT");
    for i in 0..3 {
        assert!(
            with_rms[i] < without_rms[i],
            "{with_rms:?} vs {without_rms:?}"
        );
    }

    // A schedule keeps the option and passes it to the job it queues.
    let (s, sc) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat", "sensor": "mag", "cron": "0 0 1 1 *",
                "window_s": 4000, "method": "vector", "model": model(), "time_shift": true}),
        )
        .await;
    assert_eq!(s, 201, "{sc}");
    assert_eq!(sc["time_shift"], true);
    let id = sc["id"].as_str().unwrap();
    let (_, again) = server.get(&format!("/schedules/{id}")).await;
    assert_eq!(again["time_shift"], true, "{again}");
    // Its due time at the end of the samples, recorded as the scheduler does.
    let store = magcal::store::Store::connect(&url).await.unwrap();
    let schedule = store.schedule(id).await.unwrap();
    assert!(schedule.time_shift);
    let due = Epoch::parse_rfc3339(&after(&last)).unwrap();
    let outcome = store
        .record_due_run(&schedule, due, magcal::store::now())
        .await
        .unwrap();
    let magcal::store::RunOutcome::Enqueued { job_id } = outcome else {
        panic!("{outcome:?}");
    };
    let done = server.wait_job(&job_id, Duration::from_secs(60)).await;
    assert_eq!(done["time_shift"], true, "{done}");
    assert_eq!(done["method"], "vector");
    let sv = server.job_version(&done).await;
    assert_eq!(sv["samples"]["total"], v["samples"]["total"]);
    let scheduled_dt = sv["vector"]["time_shift_s"].as_f64().unwrap();
    assert!(
        (scheduled_dt - dt).abs() <= 1e-9,
        "the scheduled job's δt {scheduled_dt} s, the job's {dt} s"
    );
    server.stop().await;
}
