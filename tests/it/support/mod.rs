//! Helpers for the service tests: a simulated pass (OEM + telemetry with known truth), an
//! in-process server on an ephemeral port with a real SQLite file, and a small HTTP client.
#![allow(dead_code)]

pub mod binary;
pub mod db;
pub mod service_process;

use std::fmt::Write as _;
use std::time::Duration;

use magcal::calibration::Params;
use magcal::calibration::linalg;
use magcal::geomag::igrf::Igrf14;
use magcal::http::HttpConfig;
use magcal::jobs::WorkerConfig;
use magcal::orbit::{Ephemeris, Frame, Method, OemRecord, OemWriter, write_kvn};
use magcal::reference::reference_field;
use magcal::server::{self, ServiceConfig};
use magcal::time::Epoch;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use tokio::net::TcpListener;
use tokio::sync::oneshot;

const MU_KM3_S2: f64 = 398_600.441_8;

/// A simulated pass: an EME2000 OEM of a 500 km, 97.4° circular orbit and magnetometer
/// telemetry of a randomly tumbling spacecraft, with the truth.
pub struct Dataset {
    /// CCSDS OEM 2.0 (KVN) text.
    pub oem: String,
    /// Telemetry CSV `time,bx_nt,by_nt,bz_nt`.
    pub telemetry_csv: String,
    /// True b (nT) and D.
    pub truth: Params,
    /// Noise sigma, nT.
    pub sigma_nt: f64,
    /// First sample instant.
    pub first: Epoch,
    /// Last sample instant.
    pub last: Epoch,
    /// Number of samples.
    pub samples: usize,
}

/// Orbit start: 2026-06-01T00:00:00Z.
pub fn orbit_epoch() -> Epoch {
    Epoch::parse_rfc3339("2026-06-01T00:00:00Z").unwrap()
}

fn state(t_s: f64) -> ([f64; 3], [f64; 3]) {
    let r = 6378.137 + 500.0;
    let (inc, raan) = (97.4_f64.to_radians(), 30.0_f64.to_radians());
    let n = (MU_KM3_S2 / (r * r * r)).sqrt();
    let u = n * t_s;
    let p = [raan.cos(), raan.sin(), 0.0];
    let q = [-inc.cos() * raan.sin(), inc.cos() * raan.cos(), inc.sin()];
    let v = (MU_KM3_S2 / r).sqrt();
    let pos = std::array::from_fn(|i| r * (u.cos() * p[i] + u.sin() * q[i]));
    let vel = std::array::from_fn(|i| v * (-u.sin() * p[i] + u.cos() * q[i]));
    (pos, vel)
}

/// The OEM of the orbit from `start` for `duration_s` (plus 10 minutes each side), states every
/// 60 s.
pub fn oem_text(start: Epoch, duration_s: f64) -> String {
    let margin_ns = 600_000_000_000;
    let duration_ns = (duration_s * 1e9).ceil() as i64;
    oem_piece(
        start,
        start.checked_add_ns(-margin_ns).unwrap(),
        start.checked_add_ns(duration_ns + margin_ns).unwrap(),
    )
}

/// The OEM of the orbit of [`oem_text`]`(orbit_start, …)` between `from` and `to`: states every
/// 60 s from `from`, the last at or after `to`. Pieces of one orbit cut from different `from`
/// agree wherever they overlap, like the daily files of flight dynamics.
pub fn oem_piece(orbit_start: Epoch, from: Epoch, to: Epoch) -> String {
    let count = (to.unix_ns() - from.unix_ns() + 59_999_999_999) / 60_000_000_000 + 1;
    let states: Vec<OemRecord> = (0..count)
        .map(|k| {
            let epoch = from.checked_add_ns(k * 60_000_000_000).unwrap();
            let (position_km, velocity_km_s) = state(epoch.seconds_since(orbit_start));
            OemRecord {
                epoch,
                position_km,
                velocity_km_s,
            }
        })
        .collect();
    write_kvn(&OemWriter {
        comments: &[],
        creation_date: Epoch::parse_rfc3339("2026-05-31T00:00:00Z").unwrap(),
        originator: "MAGCAL-TESTS",
        object_name: "TESTSAT",
        object_id: "2026-001A",
        frame: Frame::Eme2000,
        interpolation: Method::Lagrange { degree: 7 },
        states: &states,
        time_decimals: 3,
        position_decimals: 6,
        velocity_decimals: 9,
    })
    .unwrap()
}

fn random_rotation(rng: &mut impl RngExt) -> [[f64; 3]; 3] {
    let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let [w, x, y, z] = q.map(|v| v / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The default truth of the service tests: b = [120, −80, 200] nT and a small symmetric D.
pub fn truth() -> Params {
    Params::from_p(&[
        120.0, -80.0, 200.0, 0.02, -0.01, 0.015, 0.003, -0.002, 0.004,
    ])
}

/// A pass of `samples` samples every `step_s` seconds from the orbit epoch.
pub fn dataset(samples: usize, step_s: f64, seed: u64) -> Dataset {
    dataset_at(orbit_epoch(), samples, step_s, seed)
}

/// A pass of `samples` samples every `step_s` seconds from `first`, along the orbit of
/// [`dataset`] (`oem` covers it with 10 minutes each side).
pub fn dataset_at(first: Epoch, samples: usize, step_s: f64, seed: u64) -> Dataset {
    let duration_ns = (step_s * 1e9) as i64 * samples.saturating_sub(1) as i64;
    let margin_ns = 600_000_000_000;
    let oem = oem_piece(
        orbit_epoch(),
        first.checked_add_ns(-margin_ns).unwrap(),
        first.checked_add_ns(duration_ns + margin_ns).unwrap(),
    );
    let times: Vec<Epoch> = (0..samples)
        .map(|k| {
            first
                .checked_add_ns((k as f64 * step_s * 1e9) as i64)
                .unwrap()
        })
        .collect();
    let ephemeris = Ephemeris::from_oem(&oem).unwrap();
    let field = reference_field(&ephemeris, Igrf14::get(), &times).unwrap();
    let truth = truth();
    let sigma_nt = 5.0;
    let inverse = linalg::invert(&truth.correction()).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut csv = String::with_capacity(samples * 80);
    csv.push_str("time,bx_nt,by_nt,bz_nt\n");
    for (t, r) in times.iter().zip(&field) {
        let h = linalg::mat_vec(&random_rotation(&mut rng), &r.field_ecef_nt);
        let noise: [f64; 3] = std::array::from_fn(|_| {
            let g: f64 = StandardNormal.sample(&mut rng);
            sigma_nt * g
        });
        let v: [f64; 3] = std::array::from_fn(|i| h[i] + truth.b[i] + noise[i]);
        let b = linalg::mat_vec(&inverse, &v);
        let _ = writeln!(csv, "{t},{},{},{}", b[0], b[1], b[2]);
    }
    Dataset {
        oem,
        telemetry_csv: csv,
        truth,
        sigma_nt,
        first: times[0],
        last: times[samples - 1],
        samples,
    }
}

/// A service running in this process on an ephemeral port, on a SQLite file in a temp dir.
pub struct TestServer {
    /// `http://127.0.0.1:PORT/api/v1`.
    pub api: String,
    /// `http://127.0.0.1:PORT`.
    pub root: String,
    /// The HTTP client, sending the admin token.
    pub client: reqwest::Client,
    /// The admin token the client sends.
    pub admin_token: String,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<tokio::task::JoinHandle<Result<(), server::ServiceError>>>,
    /// Keeps the database directory alive.
    pub dir: tempfile::TempDir,
}

impl TestServer {
    /// Starts a server with `workers` workers and a body limit of `max_body_bytes`.
    pub async fn start(workers: usize, max_body_bytes: u64) -> Self {
        let dir = tempfile::tempdir().unwrap();
        Self::start_in(dir, workers, max_body_bytes).await
    }

    /// Starts a server on the database in `dir`.
    pub async fn start_in(dir: tempfile::TempDir, workers: usize, max_body_bytes: u64) -> Self {
        Self::start_with_retention(
            dir,
            workers,
            max_body_bytes,
            magcal::store::RetentionConfig::default(),
        )
        .await
    }

    /// Starts a server on the database in `dir` with the telemetry retention `retention`.
    pub async fn start_with_retention(
        dir: tempfile::TempDir,
        workers: usize,
        max_body_bytes: u64,
        retention: magcal::store::RetentionConfig,
    ) -> Self {
        let database = dir.path().join("magcal.db");
        Self::launch(database, dir, workers, max_body_bytes, retention).await
    }

    /// Starts a server on the test database `db` (SQLite or PostgreSQL).
    pub async fn start_on(db: db::TestDb, workers: usize, max_body_bytes: u64) -> Self {
        let database = std::path::PathBuf::from(&db.url);
        Self::launch(
            database,
            db.dir,
            workers,
            max_body_bytes,
            magcal::store::RetentionConfig::default(),
        )
        .await
    }

    async fn launch(
        database: std::path::PathBuf,
        dir: tempfile::TempDir,
        workers: usize,
        max_body_bytes: u64,
        retention: magcal::store::RetentionConfig,
    ) -> Self {
        let admin_token = admin_token(&database).await;
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let config = ServiceConfig {
            database,
            http: HttpConfig {
                max_body_bytes,
                request_timeout: Duration::from_secs(120),
                max_readback_samples: magcal::http::DEFAULT_MAX_READBACK_SAMPLES,
            },
            workers: WorkerConfig {
                workers,
                poll_interval: Duration::from_millis(50),
                ..WorkerConfig::default()
            },
            retention,
            shutdown_grace: Duration::from_secs(20),
            shutdown_timeout: Duration::from_secs(30),
            database_wait: magcal::store::DEFAULT_DATABASE_WAIT,
        };
        let (tx, rx) = oneshot::channel::<()>();
        let shutdown = async {
            let _ = rx.await;
        };
        let handle = tokio::spawn(server::run(config, listener, shutdown, |_| {}));
        let root = format!("http://{addr}");
        Self {
            api: format!("{root}/api/v1"),
            root,
            client: client_with(&admin_token),
            admin_token,
            stop: Some(tx),
            handle: Some(handle),
            dir,
        }
    }

    /// Shuts the server down cleanly and returns its database directory.
    pub async fn stop(mut self) -> tempfile::TempDir {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.handle.take() {
            h.await.unwrap().unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        std::mem::replace(&mut self.dir, dir)
    }

    /// POSTs JSON; returns status and body.
    pub async fn post_json(&self, path: &str, body: serde_json::Value) -> (u16, serde_json::Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.api))
            .json(&body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(serde_json::Value::Null))
    }

    /// POSTs a raw body with a content type; returns status and JSON body.
    pub async fn post_body(
        &self,
        path: &str,
        content_type: &str,
        body: impl Into<reqwest::Body>,
    ) -> (u16, serde_json::Value) {
        let r = self
            .client
            .post(format!("{}{path}", self.api))
            .header("content-type", content_type)
            .body(body)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(serde_json::Value::Null))
    }

    /// GETs JSON; returns status and body.
    pub async fn get(&self, path: &str) -> (u16, serde_json::Value) {
        let r = self
            .client
            .get(format!("{}{path}", self.api))
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(serde_json::Value::Null))
    }

    /// Creates a satellite and a sensor.
    pub async fn create_sensor(&self, sat: &str, sensor: &str, sigma: Option<f64>) {
        let (s, _) = self
            .post_json("/satellites", serde_json::json!({"id": sat, "name": sat}))
            .await;
        assert!(s == 201 || s == 409, "satellite: {s}");
        let body = match sigma {
            Some(sg) => serde_json::json!({"id": sensor, "noise_sigma_nt": sg}),
            None => serde_json::json!({"id": sensor}),
        };
        let (s, b) = self
            .post_json(&format!("/satellites/{sat}/sensors"), body)
            .await;
        assert_eq!(s, 201, "sensor: {b}");
    }

    /// Uploads a dataset's telemetry (CSV) to `sat`/`sensor` and its OEM to `sat`; both must
    /// succeed.
    pub async fn upload_dataset(&self, sat: &str, sensor: &str, data: &Dataset) {
        let (s, r) = self
            .post_body(
                &format!("/satellites/{sat}/sensors/{sensor}/telemetry"),
                "text/csv",
                data.telemetry_csv.clone(),
            )
            .await;
        assert_eq!(s, 200, "{r}");
        let (s, r) = self
            .post_body(
                &format!("/satellites/{sat}/ephemerides"),
                "text/plain",
                data.oem.clone(),
            )
            .await;
        assert_eq!(s, 201, "{r}");
    }

    /// Submits the job `body` (`POST /jobs`), waits for it (at most 60 s) and returns its end
    /// state.
    pub async fn run_job(&self, body: serde_json::Value) -> serde_json::Value {
        let (s, job) = self.post_json("/jobs", body).await;
        assert_eq!(s, 202, "{job}");
        self.wait_job(job["id"].as_str().unwrap(), Duration::from_secs(60))
            .await
    }

    /// The version a succeeded job produced (asserts that it succeeded).
    pub async fn job_version(&self, job: &serde_json::Value) -> serde_json::Value {
        assert_eq!(job["status"], "succeeded", "{job}");
        let n = job["calibration_version"].as_i64().unwrap();
        let path = format!(
            "/satellites/{}/sensors/{}/calibrations/{n}",
            job["satellite"].as_str().unwrap(),
            job["sensor"].as_str().unwrap()
        );
        let (s, v) = self.get(&path).await;
        assert_eq!(s, 200, "{v}");
        v
    }

    /// Polls a job until it leaves queued/running (at most `timeout`).
    pub async fn wait_job(&self, id: &str, timeout: Duration) -> serde_json::Value {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let (s, job) = self.get(&format!("/jobs/{id}")).await;
            assert_eq!(s, 200, "{job}");
            let status = job["status"].as_str().unwrap_or("").to_string();
            if status != "queued" && status != "running" {
                return job;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "job {id} still {status} after {timeout:?}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// A token named `tests-admin` with role admin in the database (created on first use).
async fn admin_token(database: &std::path::Path) -> String {
    use std::sync::Mutex;
    static TOKENS: Mutex<Vec<(std::path::PathBuf, String)>> = Mutex::new(Vec::new());
    if let Some((_, t)) = TOKENS.lock().unwrap().iter().find(|(p, _)| p == database) {
        return t.clone();
    }
    let store = magcal::store::Store::connect(&database.to_string_lossy())
        .await
        .unwrap();
    let (_, secret) = store
        .create_token("tests-admin", magcal::store::Role::Admin)
        .await
        .unwrap();
    store.close().await;
    TOKENS
        .lock()
        .unwrap()
        .push((database.to_path_buf(), secret.clone()));
    secret
}

/// Every route of the API (method, a concrete path, the role it needs; `None`: public): the
/// authorization matrix of `tests/it/http_ops.rs`, and the route list the OpenAPI document must
/// cover exactly (`tests/it/openapi.rs`).
pub fn routes() -> Vec<(reqwest::Method, &'static str, Option<&'static str>)> {
    use reqwest::Method as M;
    let s = "/api/v1/satellites/sat/sensors/mag";
    let leak = |p: String| -> &'static str { Box::leak(p.into_boxed_str()) };
    vec![
        (M::GET, "/healthz", None),
        (M::GET, "/api/v1/healthz", None),
        (M::GET, "/metrics", Some("viewer")),
        (M::GET, "/api/v1/metrics", Some("viewer")),
        (M::GET, "/openapi.json", Some("viewer")),
        (M::GET, "/api/v1/openapi.json", Some("viewer")),
        (M::GET, "/api/v1/satellites", Some("viewer")),
        (M::GET, "/api/v1/fleet", Some("viewer")),
        (M::POST, "/api/v1/satellites", Some("operator")),
        (M::GET, "/api/v1/satellites/sat", Some("viewer")),
        (M::GET, "/api/v1/satellites/sat/sensors", Some("viewer")),
        (M::POST, "/api/v1/satellites/sat/sensors", Some("operator")),
        (M::GET, leak(s.to_string()), Some("viewer")),
        (M::GET, leak(format!("{s}/retention")), Some("viewer")),
        (M::PUT, leak(format!("{s}/retention")), Some("operator")),
        (M::GET, leak(format!("{s}/telemetry")), Some("viewer")),
        (M::POST, leak(format!("{s}/telemetry")), Some("operator")),
        (
            M::POST,
            leak(format!("{s}/telemetry/mcap")),
            Some("operator"),
        ),
        (M::GET, "/api/v1/satellites/sat/ephemerides", Some("viewer")),
        (
            M::POST,
            "/api/v1/satellites/sat/ephemerides",
            Some("operator"),
        ),
        (M::GET, "/api/v1/satellites/sat/attitude", Some("viewer")),
        (M::POST, "/api/v1/satellites/sat/attitude", Some("operator")),
        (
            M::GET,
            "/api/v1/field?time=2026-01-01T00:00:00Z&lat=0&lon=0&alt_km=0",
            Some("viewer"),
        ),
        (M::GET, "/api/v1/indices", Some("viewer")),
        (M::GET, "/api/v1/indices/dst", Some("viewer")),
        (M::POST, "/api/v1/indices/dst", Some("operator")),
        (M::GET, "/api/v1/earth-orientation", Some("viewer")),
        (M::PUT, "/api/v1/earth-orientation", Some("operator")),
        (M::GET, "/api/v1/jobs", Some("viewer")),
        (M::POST, "/api/v1/jobs", Some("operator")),
        (M::GET, "/api/v1/jobs/none", Some("viewer")),
        (M::POST, "/api/v1/jobs/none/cancel", Some("operator")),
        (M::GET, leak(format!("{s}/calibrations")), Some("viewer")),
        (M::GET, leak(format!("{s}/calibrations/9")), Some("viewer")),
        (
            M::POST,
            leak(format!("{s}/calibrations/9/approve")),
            Some("approver"),
        ),
        (
            M::POST,
            leak(format!("{s}/calibrations/9/reject")),
            Some("approver"),
        ),
        (
            M::POST,
            leak(format!("{s}/calibrations/9/uplinked")),
            Some("approver"),
        ),
        (
            M::GET,
            leak(format!("{s}/calibrations/9/uplink")),
            Some("approver"),
        ),
        (
            M::GET,
            leak(format!("{s}/calibrations/9/residuals")),
            Some("viewer"),
        ),
        (M::GET, "/api/v1/schedules", Some("viewer")),
        (M::POST, "/api/v1/schedules", Some("operator")),
        (
            M::GET,
            "/api/v1/schedules/preview?cron=0%203%20*%20*%20*",
            Some("viewer"),
        ),
        (M::GET, "/api/v1/schedules/none", Some("viewer")),
        (M::DELETE, "/api/v1/schedules/none", Some("operator")),
        (M::GET, "/api/v1/tokens", Some("admin")),
        (M::POST, "/api/v1/tokens", Some("admin")),
        (M::DELETE, "/api/v1/tokens/nobody", Some("admin")),
        (M::GET, "/api/v1/tokens/me", Some("viewer")),
    ]
}

/// An HTTP client that sends `token` as a bearer token.
pub fn client_with(token: &str) -> reqwest::Client {
    let mut headers = reqwest::header::HeaderMap::new();
    headers.insert(
        reqwest::header::AUTHORIZATION,
        format!("Bearer {token}").parse().unwrap(),
    );
    reqwest::Client::builder()
        .default_headers(headers)
        .build()
        .unwrap()
}

/// The nine parameters of a version body.
pub fn version_parameters(v: &serde_json::Value) -> [f64; 9] {
    let b: Vec<f64> = v["bias"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let d = |i: usize, j: usize| v["d"][i][j].as_f64().unwrap();
    [
        b[0],
        b[1],
        b[2],
        d(0, 0),
        d(1, 1),
        d(2, 2),
        d(0, 1),
        d(0, 2),
        d(1, 2),
    ]
}
