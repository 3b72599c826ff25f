//! The real `magcal serve` binary as a child process: start it on a free port with extra flags
//! and environment, read its address and first admin token from stderr, and set up a sensor
//! with telemetry and an ephemeris over HTTP.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use super::Dataset;

/// A running `magcal serve` (killed when dropped, also when a test fails).
pub struct Service {
    /// The process.
    pub child: Child,
    /// `http://127.0.0.1:PORT/api/v1`.
    pub api: String,
    /// The admin token printed on the first start of a database.
    pub token: Option<String>,
}

impl Service {
    /// Starts `magcal serve --listen 127.0.0.1:0 --database DB ARGS…` with `env` set; waits
    /// until it listens.
    pub fn spawn(db: &Path, args: &[&str], env: &[(&str, &str)]) -> Self {
        Self::spawn_command(Command::new(env!("CARGO_BIN_EXE_magcal")), db, args, env)
    }

    /// As [`Service::spawn`], with the program and its first arguments given by `command`
    /// (for example `sh -c 'ulimit -v …; exec "$0" "$@"' magcal`).
    pub fn spawn_command(
        mut command: Command,
        db: &Path,
        args: &[&str],
        env: &[(&str, &str)],
    ) -> Self {
        command
            .args(["serve", "--listen", "127.0.0.1:0", "--database"])
            .arg(db)
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        for (k, v) in env {
            command.env(k, v);
        }
        let mut child = command.spawn().expect("start magcal serve");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            // Keep reading to the end so the server never blocks on a full pipe.
            let mut token = None;
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if line.starts_with("magcal: created the first API token") {
                    token = line.rsplit(' ').next().map(str::to_string);
                }
                if let Some(rest) = line.strip_prefix("magcal: listening on ") {
                    let base = rest.split_whitespace().next().unwrap_or("").to_string();
                    let _ = tx.send((base, token.take()));
                }
                if std::env::var_os("MAGCAL_TEST_SHOW_LOGS").is_some() {
                    eprintln!("[serve] {line}");
                }
            }
        });
        let (base, token) = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("server address");
        Self {
            child,
            api: format!("{base}/api/v1"),
            token,
        }
    }

    /// The process id (the first part of the instance id in `claimed_by`).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kills the process with SIGKILL and reaps it.
    pub fn kill(self) {
        drop(self);
    }

    /// Sends SIGTERM and waits up to `timeout` for the process to exit; returns how long it
    /// took, `None` if it did not exit (it is then killed).
    pub fn terminate(mut self, timeout: Duration) -> Option<Duration> {
        let sent = Instant::now();
        let status = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(status.success());
        while sent.elapsed() < timeout {
            if self.child.try_wait().expect("wait").is_some() {
                return Some(sent.elapsed());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        // Does nothing to a process already reaped.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// GETs JSON.
pub async fn get(client: &reqwest::Client, url: &str) -> Value {
    client.get(url).send().await.unwrap().json().await.unwrap()
}

/// POSTs JSON; returns status and body.
pub async fn post(client: &reqwest::Client, url: &str, body: &Value) -> (u16, Value) {
    let r = client.post(url).json(body).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// Creates satellite `sat` (unless it exists) with its ephemeris, and sensor `sensor` with
/// the telemetry of `data`.
pub async fn setup_sensor(
    client: &reqwest::Client,
    api: &str,
    sat: &str,
    sensor: &str,
    data: &Dataset,
) {
    let (s, b) = post(client, &format!("{api}/satellites"), &json!({"id": sat})).await;
    assert!(s == 201 || s == 409, "satellite: {s} {b}");
    if s == 201 {
        let r = client
            .post(format!("{api}/satellites/{sat}/ephemerides"))
            .header("content-type", "text/plain")
            .body(data.oem.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 201);
    }
    let (s, b) = post(
        client,
        &format!("{api}/satellites/{sat}/sensors"),
        &json!({"id": sensor, "noise_sigma_nt": data.sigma_nt}),
    )
    .await;
    assert_eq!(s, 201, "sensor: {b}");
    let r = client
        .post(format!("{api}/satellites/{sat}/sensors/{sensor}/telemetry"))
        .header("content-type", "text/csv")
        .body(data.telemetry_csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
}

/// Queues a job over the whole of `data`; returns its id.
pub async fn submit_job(
    client: &reqwest::Client,
    api: &str,
    sat: &str,
    sensor: &str,
    data: &Dataset,
) -> String {
    let window = json!({
        "satellite": sat,
        "sensor": sensor,
        "start": data.first.to_rfc3339(),
        "end": data.last.checked_add_ns(1).unwrap().to_rfc3339(),
    });
    let (s, job) = post(client, &format!("{api}/jobs"), &window).await;
    assert_eq!(s, 202, "{job}");
    job["id"].as_str().unwrap().to_string()
}

/// Polls a job until it leaves queued/running (at most `timeout`).
pub async fn wait_job(client: &reqwest::Client, api: &str, id: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let j = get(client, &format!("{api}/jobs/{id}")).await;
        if j["status"] != "queued" && j["status"] != "running" {
            return j;
        }
        assert!(Instant::now() < deadline, "job {id} not finished: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
