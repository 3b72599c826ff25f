//! The real `magcal serve` binary in a child process, for the tests that need the process
//! itself: signals, its exit, its logs, its command-line flags.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A `magcal serve` child process on a free port, with an admin token.
pub struct Binary {
    /// The child process.
    pub child: Child,
    /// `http://127.0.0.1:PORT/api/v1`.
    pub api: String,
    /// `http://127.0.0.1:PORT`.
    pub root: String,
    /// `127.0.0.1:PORT`.
    pub address: String,
    /// The admin token.
    pub token: String,
    /// A client sending the admin token.
    pub client: reqwest::Client,
    /// The database file.
    pub database: PathBuf,
    /// Every line the process wrote on stderr so far.
    pub stderr: Arc<Mutex<Vec<String>>>,
}

/// Runs `magcal` with `args`; returns its exit code, stdout and stderr.
pub fn magcal(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_magcal"))
        .args(args)
        .output()
        .expect("run magcal");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

impl Binary {
    /// Creates an admin token `tests-admin` in `database` (with `magcal token create`), then
    /// starts `magcal serve --listen 127.0.0.1:0 --workers 1 --database DATABASE EXTRA…`.
    pub fn start(database: &Path, extra: &[&str]) -> Self {
        Self::start_with_env(database, extra, &[])
    }

    /// As [`Binary::start`], with extra environment variables for the server process.
    pub fn start_with_env(database: &Path, extra: &[&str], env: &[(&str, &str)]) -> Self {
        let token = Self::create_admin_token(database);
        Self::spawn(database, token, extra, env)
    }

    /// Stops the process and starts `magcal serve` again on the same database, with the same
    /// token and flags `extra` (a fresh process: its memory starts from nothing).
    pub fn restart(mut self, extra: &[&str]) -> Self {
        let _ = self.child.kill();
        let _ = self.child.wait();
        Self::spawn(&self.database.clone(), self.token.clone(), extra, &[])
    }

    /// Creates the admin token `tests-admin` in `database` with `magcal token create`.
    fn create_admin_token(database: &Path) -> String {
        let db = database.to_str().expect("UTF-8 path");
        let (code, stdout, stderr) = magcal(&[
            "token",
            "create",
            "--name",
            "tests-admin",
            "--role",
            "admin",
            "--database",
            db,
        ]);
        assert_eq!(code, 0, "token create: {stderr}");
        stdout.trim().to_string()
    }

    /// Starts `magcal serve` on `database` with `token` for the client (one worker unless
    /// `extra` says `--workers`).
    pub fn spawn(database: &Path, token: String, extra: &[&str], env: &[(&str, &str)]) -> Self {
        let db = database.to_str().expect("UTF-8 path");
        let workers: &[&str] = if extra.contains(&"--workers") {
            &[]
        } else {
            &["--workers", "1"]
        };
        let mut child = Command::new(env!("CARGO_BIN_EXE_magcal"))
            .args(["serve", "--listen", "127.0.0.1:0", "--database", db])
            .args(workers)
            .args(extra)
            .envs(env.iter().copied())
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start magcal serve");
        let pipe = child.stderr.take().expect("stderr");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel();
        let keep = lines.clone();
        std::thread::spawn(move || {
            // Read to the end so that the server never blocks on a full pipe.
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                if let Some(rest) = line.strip_prefix("magcal: listening on http://") {
                    let address = rest.split_whitespace().next().unwrap_or("").to_string();
                    let _ = tx.send(address);
                }
                keep.lock().unwrap().push(line);
            }
        });
        let address = rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the server prints its address");
        let root = format!("http://{address}");
        Self {
            child,
            api: format!("{root}/api/v1"),
            root,
            address,
            client: super::client_with(&token),
            token,
            database: database.to_path_buf(),
            stderr: lines,
        }
    }

    /// A request with the admin token; returns the status, the headers and the body as JSON
    /// (`Null` if it is not JSON). Panics if the connection fails (no answer).
    pub async fn send(
        &self,
        request: reqwest::RequestBuilder,
    ) -> (u16, reqwest::header::HeaderMap, Value) {
        let r = request.send().await.expect("an answer");
        let status = r.status().as_u16();
        let headers = r.headers().clone();
        let text = r.text().await.expect("a body");
        (
            status,
            headers,
            serde_json::from_str(&text).unwrap_or(Value::Null),
        )
    }

    /// `GET {api}{path}`.
    pub async fn get(&self, path: &str) -> (u16, Value) {
        let (s, _, v) = self
            .send(self.client.get(format!("{}{path}", self.api)))
            .await;
        (s, v)
    }

    /// `POST {api}{path}` with a JSON body.
    pub async fn post_json(&self, path: &str, body: &Value) -> (u16, Value) {
        let (s, _, v) = self
            .send(self.client.post(format!("{}{path}", self.api)).json(body))
            .await;
        (s, v)
    }

    /// `POST {api}{path}` with a body of a content type.
    pub async fn post_body(
        &self,
        path: &str,
        content_type: &str,
        body: impl Into<reqwest::Body>,
    ) -> (u16, Value) {
        let (s, _, v) = self
            .send(
                self.client
                    .post(format!("{}{path}", self.api))
                    .header("content-type", content_type)
                    .body(body),
            )
            .await;
        (s, v)
    }

    /// Creates satellite `sat` and its sensor `sensor`.
    pub async fn create_sensor(&self, sat: &str, sensor: &str) {
        let (s, v) = self
            .post_json("/satellites", &serde_json::json!({"id": sat}))
            .await;
        assert!(s == 201 || s == 409, "satellite: {s} {v}");
        let (s, v) = self
            .post_json(
                &format!("/satellites/{sat}/sensors"),
                &serde_json::json!({"id": sensor}),
            )
            .await;
        assert_eq!(s, 201, "sensor: {v}");
    }

    /// Sends SIGTERM to the process.
    pub fn sigterm(&self) {
        let status = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("run kill");
        assert!(status.success(), "kill -TERM failed");
    }

    /// Waits up to `limit` for the process to exit; returns how long it took, or `None`.
    pub fn wait_exit(&mut self, limit: Duration) -> Option<Duration> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if self.child.try_wait().expect("try_wait").is_some() {
                return Some(t0.elapsed());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    /// The stderr lines so far, joined.
    pub fn log(&self) -> String {
        self.stderr.lock().unwrap().join("\n")
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
