//! The flight model over HTTP, end to end on a simulated flight pass (the magcal-sim flight
//! profile: an orbit-periodic temperature with a bias coefficient, a ring-current field driven
//! by a written index series, auroral disturbances above 60° dipole latitude): index upload and
//! read-back, a job with the model, the version's parameters within 3σ of the truth, the
//! uplink export; an index that does not cover the window fails the job naming it; a bad index
//! CSV is a 400 with nothing stored; invalid model options are 422; a schedule carries its
//! model to the jobs it queues.

use crate::support;

use std::time::Duration;

use magcal::simulation::flight::{self, FlightEffects};
use magcal::simulation::{self, AttitudeKind, Settings};
use serde_json::{Value, json};
use support::TestServer;

/// A simulated flight pass: telemetry CSV, OEM, index CSV and the truth.
struct Pass {
    telemetry_csv: String,
    oem: String,
    index_csv: String,
    truth: Value,
    start: String,
    end: String,
}

fn flight_settings(hours: f64) -> Settings {
    let mut s = Settings::default();
    s.orbit.inclination_deg = 97.4;
    s.orbit.duration_s = hours * 3600.0;
    s.orbit.step_s = 10.0;
    s.attitude = AttitudeKind::Tumbling;
    s.tumble_rate_deg_s = 0.5;
    s.sensor = flight::flight_sensor();
    s
}

/// The pass; `with_temperature` writes the `temp_c` channel into the telemetry.
fn pass(hours: f64, seed: u64, effects: &FlightEffects, with_temperature: bool) -> Pass {
    let settings = flight_settings(hours);
    let p = flight::flight_pass(&settings, effects).unwrap();
    let mut rng = simulation::montecarlo::stream_rng(seed, 0);
    let samples = flight::measure(&p, &settings.sensor, &mut rng);
    let (_, index_csv, truth) = flight::files(&p, &samples, &settings.sensor);
    let (oem, _) = simulation::dataset::oem(&settings).unwrap();
    let mut csv = String::from(if with_temperature {
        "time,bx_nt,by_nt,bz_nt,temp_c\n"
    } else {
        "time,bx_nt,by_nt,bz_nt\n"
    });
    for (k, s) in samples.iter().enumerate() {
        let [x, y, z] = s.measured;
        csv.push_str(&format!("{},{x},{y},{z}", p.epochs[k].to_rfc3339()));
        if with_temperature {
            csv.push_str(&format!(",{}", p.temperature_c[k]));
        }
        csv.push('\n');
    }
    let first = p.epochs[0];
    let last = *p.epochs.last().unwrap();
    Pass {
        telemetry_csv: csv,
        oem,
        index_csv,
        truth,
        start: first.to_rfc3339(),
        end: last.checked_add_ns(1).unwrap().to_rfc3339(),
    }
}

async fn upload(server: &TestServer, sat: &str, sensor: &str, p: &Pass) {
    server.create_sensor(sat, sensor, Some(15.0)).await;
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/sensors/{sensor}/telemetry"),
            "text/csv",
            p.telemetry_csv.clone(),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let (s, r) = server
        .post_body(
            &format!("/satellites/{sat}/ephemerides"),
            "text/plain",
            p.oem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{r}");
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Whether the pass and the model have the temperature channel (with its bias coefficient).
const WITH_TEMPERATURE: bool = true;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flight_job_with_index_recovers_the_truth_and_exports_it() {
    let effects = if WITH_TEMPERATURE {
        FlightEffects::default()
    } else {
        FlightEffects {
            bias_nt_per_c: [0.0; 3],
            ..FlightEffects::default()
        }
    };
    let p = pass(6.0, 7, &effects, WITH_TEMPERATURE);
    let server = TestServer::start(1, 64 << 20).await;
    upload(&server, "sat", "mag", &p).await;

    // Index upload, read-back and replacement.
    let (s, created) = server
        .post_body("/indices/dst", "text/csv", p.index_csv.clone())
        .await;
    assert_eq!(s, 201, "{created}");
    assert_eq!(created["name"], "dst");
    assert_eq!(created["value_column"], "dst_nt");
    let points = p.index_csv.lines().count() - 1;
    assert_eq!(created["points"], points);
    let (s, again) = server
        .post_body("/indices/dst", "text/csv", p.index_csv.clone())
        .await;
    assert_eq!(s, 200, "re-posting a name replaces the series: {again}");
    assert_eq!(again["created"], created["created"]);
    let (s, got) = server.get("/indices/dst").await;
    assert_eq!(s, 200, "{got}");
    let values = got["values"].as_array().unwrap();
    assert_eq!(values.len(), points);
    let first_line: Vec<&str> = p.index_csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(values[0]["time"], first_line[0]);
    assert_eq!(
        values[0]["value_nt"].as_f64().unwrap(),
        first_line[1].parse::<f64>().unwrap()
    );
    let (s, list) = server.get("/indices").await;
    assert_eq!(s, 200);
    assert_eq!(list.as_array().unwrap().len(), 1);

    let mut model = json!({"external": "index:dst", "max_magnetic_latitude_deg": 55});
    if WITH_TEMPERATURE {
        model["aux"] = json!([{"name": "temp_c", "reference": 20}]);
    }
    let (s, job) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat", "sensor": "mag", "start": p.start, "end": p.end, "model": model}),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    assert_eq!(job["model"]["external"], "index:dst");
    assert_eq!(job["model"]["max_magnetic_latitude_deg"], 55.0);
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(120))
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["model"], job["model"]);

    let base = "/satellites/sat/sensors/mag/calibrations/1";
    let (s, v) = server.get(base).await;
    assert_eq!(s, 200, "{v}");
    let got = support::version_parameters(&v);
    let s3 = nums(&v["sigma3"]);
    let tb = nums(&p.truth["b_nt"]);
    let td: Vec<Vec<f64>> = p.truth["d"].as_array().unwrap().iter().map(nums).collect();
    let truth = [
        tb[0], tb[1], tb[2], td[0][0], td[1][1], td[2][2], td[0][1], td[0][2], td[1][2],
    ];
    for i in 0..9 {
        assert!(
            (got[i] - truth[i]).abs() <= s3[i],
            "parameter {i}: {} vs truth {} ± {}",
            got[i],
            truth[i],
            s3[i]
        );
    }
    let m = &v["model"];
    assert_eq!(m["options"], job["model"]);
    assert_eq!(m["index"]["name"], "dst");
    assert_eq!(m["index"]["sha256"], created["sha256"]);
    assert_eq!(m["external"]["model"], "index");
    let q = m["external"]["scale"].as_f64().unwrap();
    let qs = m["external"]["sigma3"].as_f64().unwrap();
    assert!((q - 1.0).abs() <= qs, "q {q} ± {qs}");
    let named: Vec<&str> = m["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["name"].as_str().unwrap())
        .collect();
    let q_param = &m["parameters"].as_array().unwrap()[named.len() - 1];
    assert_eq!(q_param["name"], "q");
    assert_eq!(q_param["sigma3"].as_f64().unwrap(), qs);
    assert!(m["selection"]["excluded_latitude"].as_u64().unwrap() > 0);
    assert!(m["selection"]["used"].as_u64().unwrap() > 500);
    let dim = m["parameter_names"].as_array().unwrap().len();
    assert_eq!(dim, 9 + named.len());
    assert_eq!(m["covariance_full"].as_array().unwrap().len(), dim);
    assert!(v["diagnostics"]["effective_samples"].as_f64().unwrap() > 100.0);
    if WITH_TEMPERATURE {
        let aux = &m["aux"][0];
        assert_eq!(aux["name"], "temp_c");
        let c = nums(&aux["bias_nt_per_unit"]);
        let cs = nums(&aux["sigma3"]);
        let tc = nums(&p.truth["aux"][0]["bias_nt_per_unit"]);
        for i in 0..3 {
            assert!(
                (c[i] - tc[i]).abs() <= cs[i],
                "c{i}: {} vs {} ± {}",
                c[i],
                tc[i],
                cs[i]
            );
        }
        assert!(named.contains(&"c_temp_c_1"), "{named:?}");
    }

    // Approve and export.
    let (s, a) = server
        .post_json(&format!("{base}/approve"), json!({"note": "flight model"}))
        .await;
    assert_eq!(s, 200, "{a}");
    let (s, export) = server.get(&format!("{base}/uplink?format=json")).await;
    assert_eq!(s, 200, "{export}");
    assert_eq!(nums(&export["bias_nt"]), nums(&v["bias"]));
    if WITH_TEMPERATURE {
        assert_eq!(export["format_version"], 2);
        assert_eq!(export["aux"][0]["name"], "temp_c");
        assert_eq!(export["aux"][0]["reference"].as_f64(), Some(20.0));
        assert_eq!(
            nums(&export["aux"][0]["bias_nt_per_unit"]),
            nums(&m["aux"][0]["bias_nt_per_unit"])
        );
        let bin = server
            .client
            .get(format!("{}{base}/uplink?format=bin", server.api))
            .send()
            .await
            .unwrap();
        assert_eq!(bin.status().as_u16(), 200);
        let bytes = bin.bytes().await.unwrap();
        assert_eq!(bytes.len(), 300 + 64);
        assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), 2);
        let table = magcal::uplink::from_binary(&bytes).unwrap();
        assert_eq!(table.fields().aux[0].name, "temp_c");
        assert_eq!(
            table.fields().aux[0].bias_nt_per_unit.to_vec(),
            nums(&m["aux"][0]["bias_nt_per_unit"])
        );
        let csv = server
            .client
            .get(format!("{}{base}/uplink?format=csv", server.api))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        assert!(csv.lines().next().unwrap().ends_with(
            "aux_1_name,aux_1_reference,aux_1_bias_1_nt_per_unit,aux_1_bias_2_nt_per_unit,aux_1_bias_3_nt_per_unit"
        ), "{csv}");
        assert!(csv.lines().nth(1).unwrap().contains(",temp_c,20,"), "{csv}");
    } else {
        assert_eq!(export["format_version"], 1);
        assert!(export.get("aux").is_none(), "{export}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_index_that_does_not_cover_the_window_fails_the_job_naming_it() {
    let effects = FlightEffects {
        bias_nt_per_c: [0.0; 3],
        ..FlightEffects::default()
    };
    let p = pass(2.0, 3, &effects, false);
    let server = TestServer::start(1, 64 << 20).await;
    upload(&server, "sat", "mag", &p).await;
    // The first hour only.
    let short: String = p
        .index_csv
        .lines()
        .take(8)
        .map(|l| format!("{l}\n"))
        .collect();
    let last_time = short
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    let (s, r) = server.post_body("/indices/short", "text/csv", short).await;
    assert_eq!(s, 201, "{r}");
    let (s, job) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat", "sensor": "mag", "start": p.start, "end": p.end,
                   "model": {"external": "index:short"}}),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(error.contains("index series \"short\""), "{error}");
    assert!(
        error.contains(&format!("{last_time} to")),
        "names the uncovered span: {error}"
    );
    assert!(error.contains("is not covered"), "{error}");
    // A channel the model names that the telemetry lacks fails the job naming it.
    let (s, job) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat", "sensor": "mag", "start": p.start, "end": p.end,
                   "model": {"aux": [{"name": "temp_c", "reference": 20}]}}),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(error.contains("channel \"temp_c\""), "{error}");
    let (_, versions) = server.get("/satellites/sat/sensors/mag/calibrations").await;
    assert_eq!(versions.as_array().map(Vec::len), Some(0), "{versions}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_modelled_channel_missing_on_some_samples_fails_the_job_naming_it() {
    let effects = FlightEffects::default();
    let p = pass(2.0, 5, &effects, true);
    let server = TestServer::start(1, 64 << 20).await;
    upload(&server, "sat", "mag", &p).await;
    // Ten more samples between those of the pass, without the channel (but with another one).
    let start = magcal::time::Epoch::parse_rfc3339(&p.start).unwrap();
    let mut extra = String::from("time,bx_nt,by_nt,bz_nt,mtq_on\n");
    for k in 0..10 {
        let t = start
            .checked_add_ns(5_000_000_000 + k * 10_000_000_000)
            .unwrap();
        extra.push_str(&format!("{},20000,1000,-3000,0\n", t.to_rfc3339()));
    }
    let (s, r) = server
        .post_body("/satellites/sat/sensors/mag/telemetry", "text/csv", extra)
        .await;
    assert_eq!(s, 200, "{r}");
    let (s, job) = server
        .post_json(
            "/jobs",
            json!({"satellite": "sat", "sensor": "mag", "start": p.start, "end": p.end,
                   "model": {"aux": [{"name": "temp_c", "reference": 20}]}}),
        )
        .await;
    assert_eq!(s, 202, "{job}");
    let done = server
        .wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
        .await;
    assert_eq!(done["status"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(error.contains("channel \"temp_c\""), "{error}");
    assert!(error.contains("missing on 10 of the"), "{error}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_index_csv_and_invalid_model_options_are_refused() {
    let server = TestServer::start(1, 1 << 20).await;
    server.create_sensor("sat", "mag", Some(15.0)).await;
    let cases = [
        (
            "time,dst_nt\n2026-06-01T00:00:00Z,-10\n2026-06-01T00:10:00Z,abc\n",
            "line 3",
        ),
        (
            "time,a,b\n2026-06-01T00:00:00Z,1,2\n",
            "exactly two columns",
        ),
        (
            "time,dst_nt\n2026-06-01T00:10:00Z,1\n2026-06-01T00:00:00Z,2\n",
            "increasing",
        ),
        ("dst_nt\n-10\n", "time"),
        ("time,dst_nt\n", "no values"),
    ];
    for (csv, needle) in cases {
        let (s, r) = server.post_body("/indices/dst", "text/csv", csv).await;
        assert_eq!(s, 400, "{csv:?}: {r}");
        let message = r["error"]["message"].as_str().unwrap();
        assert!(message.contains(needle), "{csv:?}: {message}");
    }
    let (s, r) = server
        .post_body(
            "/indices/dst",
            "text/csv",
            "time,dst_nt\n2026-06-01T00:00:00Z,-10\n2026-06-01T00:10:00Z,abc\n",
        )
        .await;
    assert_eq!(s, 400);
    assert!(
        r["error"]["message"].as_str().unwrap().contains("dst_nt"),
        "names the column: {r}"
    );
    let (s, _) = server.get("/indices/dst").await;
    assert_eq!(s, 404, "nothing stored");
    let (_, list) = server.get("/indices").await;
    assert_eq!(list, json!([]));
    let (s, r) = server
        .post_body(
            "/indices/dst",
            "text/plain",
            "time,dst_nt\n2026-06-01T00:00:00Z,1\n",
        )
        .await;
    assert_eq!(s, 415, "{r}");
    let (s, r) = server
        .post_body(
            "/indices/-bad",
            "text/csv",
            "time,dst_nt\n2026-06-01T00:00:00Z,1\n",
        )
        .await;
    assert_eq!(s, 422, "{r}");

    let job = |model: Value| {
        json!({"satellite": "sat", "sensor": "mag", "start": "2026-06-01T00:00:00Z",
               "end": "2026-06-01T06:00:00Z", "model": model})
    };
    let refused = [
        (
            job(json!({"external": "index:nope"})),
            422,
            "no index series \"nope\"",
        ),
        (
            job(json!({"max_magnetic_latitude_deg": 95})),
            422,
            "max_magnetic_latitude_deg",
        ),
        (
            job(json!({"max_magnetic_latitude_deg": 0})),
            422,
            "max_magnetic_latitude_deg",
        ),
        (
            job(json!({"aux": [{"name": "t"}, {"name": "t", "reference": 1}]})),
            422,
            "twice",
        ),
        (job(json!({"external": "ring"})), 400, "index:NAME"),
        (job(json!({"aux_scal": ["t"]})), 400, "aux_scal"),
    ];
    for (body, status, needle) in refused {
        let (s, r) = server.post_json("/jobs", body.clone()).await;
        assert_eq!(s, status, "{body}: {r}");
        let message = r["error"]["message"].as_str().unwrap();
        assert!(message.contains(needle), "{body}: {message}");
    }
    let mut twostep = job(json!({"external": "constant"}));
    twostep["method"] = json!("twostep");
    let (s, r) = server.post_json("/jobs", twostep).await;
    assert_eq!(s, 422, "{r}");
    assert!(
        r["error"]["message"]
            .as_str()
            .unwrap()
            .contains("consistent"),
        "{r}"
    );
    let (_, jobs) = server.get("/jobs").await;
    assert_eq!(jobs, json!([]), "no job was queued");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn schedules_carry_their_model_to_their_jobs() {
    let server = TestServer::start(1, 1 << 20).await;
    server.create_sensor("sat", "mag", Some(15.0)).await;
    let (s, r) = server
        .post_body(
            "/indices/dst",
            "text/csv",
            "time,dst_nt\n2026-06-01T00:00:00Z,-10\n2026-06-02T00:00:00Z,-20\n",
        )
        .await;
    assert_eq!(s, 201, "{r}");
    let model = json!({"aux": [{"name": "temp_c", "reference": 20.0}], "aux_scale": ["temp_c"],
                       "external": "index:dst", "max_magnetic_latitude_deg": 55.0,
                       "mask_channel": "mtq_on"});
    let (s, created) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat", "sensor": "mag", "cron": "0 3 * * *",
                   "window_s": 3600, "model": model}),
        )
        .await;
    assert_eq!(s, 201, "{created}");
    assert_eq!(created["model"], model);
    let id = created["id"].as_str().unwrap();
    let (_, got) = server.get(&format!("/schedules/{id}")).await;
    assert_eq!(got["model"], model);
    let (s, r) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat", "sensor": "mag", "cron": "0 3 * * *",
                   "window_s": 3600, "model": {"external": "index:nope"}}),
        )
        .await;
    assert_eq!(s, 422, "{r}");

    // A due time with samples in its window queues a job with the schedule's model.
    let csv = "time,bx_nt,by_nt,bz_nt\n2026-06-01T02:30:00Z,20000,1000,-3000\n";
    let (s, r) = server
        .post_body("/satellites/sat/sensors/mag/telemetry", "text/csv", csv)
        .await;
    assert_eq!(s, 200, "{r}");
    let store = magcal::store::Store::open(&server.dir.path().join("magcal.db"))
        .await
        .unwrap();
    let schedule = store.schedule(id).await.unwrap();
    let due = magcal::time::Epoch::parse_rfc3339("2026-06-01T03:00:00Z").unwrap();
    let outcome = store
        .record_due_run(&schedule, due, magcal::store::now())
        .await
        .unwrap();
    let magcal::store::RunOutcome::Enqueued { job_id } = outcome else {
        panic!("not enqueued: {outcome:?}");
    };
    store.close().await;
    let (s, job) = server.get(&format!("/jobs/{job_id}")).await;
    assert_eq!(s, 200, "{job}");
    assert_eq!(job["model"], model);
    server.stop().await;
}
