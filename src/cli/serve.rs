//! `magcal serve`: the HTTP service on an embedded SQLite file.

use std::path::PathBuf;
use std::time::Duration;

use tracing_subscriber::EnvFilter;

use super::CliError;
use crate::http::HttpConfig;
use crate::jobs::{EopInUse, WorkerConfig};
use crate::server::{self, ServiceConfig};
use crate::store::{EarthOrientationSource, MAX_RETENTION_DAYS, RetentionConfig};

/// Arguments of `magcal serve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address to listen on (`127.0.0.1:0` picks a free port and prints it).
    #[arg(long, env = "MAGCAL_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// The database: a SQLite file (a path or `sqlite://PATH`, created when missing) or a
    /// PostgreSQL database (`postgres://user@host:port/db`, which must exist).
    #[arg(long, env = "MAGCAL_DATABASE", default_value = "magcal.db")]
    pub database: PathBuf,
    /// Calibration workers (default: the number of cores).
    #[arg(long, env = "MAGCAL_WORKERS")]
    pub workers: Option<usize>,
    /// Largest accepted request body, MiB.
    #[arg(long, env = "MAGCAL_MAX_BODY_MB", default_value_t = 512)]
    pub max_body_mb: u64,
    /// Request time limit, seconds.
    #[arg(long, env = "MAGCAL_REQUEST_TIMEOUT_S", default_value_t = 300)]
    pub request_timeout_s: u64,
    /// Shutdown deadline, seconds: after SIGTERM or SIGINT, requests still running (a stalled
    /// upload) are cut and the process exits within it.
    #[arg(long, env = "MAGCAL_SHUTDOWN_TIMEOUT_S", default_value_t = 20)]
    pub shutdown_timeout_s: u64,
    /// Most samples one telemetry read-back answers (the default and maximum of its `limit`).
    #[arg(long, env = "MAGCAL_MAX_READBACK_SAMPLES", default_value_t = crate::http::DEFAULT_MAX_READBACK_SAMPLES)]
    pub max_readback_samples: u64,
    /// An IERS finals2000A file for Earth orientation (default: none, UT1 = UTC, < 0.5 km).
    #[arg(long, env = "MAGCAL_EOP_FILE")]
    pub eop: Option<PathBuf>,
    /// Days on either side of its epoch that a TLE serves a job (jobs and schedules may say
    /// otherwise with `tle_max_age_days`); outside it the TLE does not cover.
    #[arg(long, env = "MAGCAL_TLE_MAX_AGE_DAYS", default_value_t = crate::jobs::DEFAULT_TLE_MAX_AGE_DAYS)]
    pub tle_max_age_days: f64,
    /// Job lease, seconds: a running job whose service instance has not renewed its lease for
    /// this long is taken back by another instance (or by the next start).
    #[arg(long, env = "MAGCAL_LEASE_S", default_value_t = 30)]
    pub lease_s: u64,
    /// Times a job may stop its worker (the process died, the lease expired) before it fails.
    #[arg(long, env = "MAGCAL_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: u32,
    /// The most samples a job's window may hold.
    #[arg(long, env = "MAGCAL_MAX_JOB_SAMPLES", default_value_t = 20_000_000)]
    pub max_job_samples: u64,
    /// Days of telemetry kept per sensor (a sensor's own retention, set with `PUT
    /// …/sensors/{sensor}/retention`, wins): stored blocks whose newest sample is older are
    /// dropped by the sweep. Default: keep everything.
    #[arg(long, env = "MAGCAL_RETAIN_TELEMETRY_DAYS")]
    pub retain_telemetry_days: Option<u32>,
    /// Seconds between two retention sweeps (the first runs at start-up).
    #[arg(long, env = "MAGCAL_RETENTION_SWEEP_S", default_value_t = 3600)]
    pub retention_sweep_s: u64,
    /// Seconds an operation waits for a PostgreSQL connection (the server down or restarting,
    /// or every connection busy) before the request answers 503 (ignored on SQLite).
    #[arg(long, env = "MAGCAL_DATABASE_WAIT_S", default_value_t = 10)]
    pub database_wait_s: u64,
    /// Log format: `text` or `json` (level from RUST_LOG, default info).
    #[arg(long, env = "MAGCAL_LOG_FORMAT", default_value = "text")]
    pub log_format: String,
}

/// Blocking threads kept for requests beside one per worker (uploads parse on them).
const RESERVED_REQUEST_THREADS: usize = 4;

/// Runs `magcal serve` until SIGINT or SIGTERM.
pub fn run(args: &Args) -> Result<(), CliError> {
    init_tracing(&args.log_format)?;
    let mut workers = WorkerConfig::default();
    if let Some(n) = args.workers {
        if n == 0 {
            return Err(CliError::BadInput("--workers must be at least 1".into()));
        }
        workers.workers = n;
    }
    for (flag, value) in [
        ("--lease-s", args.lease_s),
        ("--max-attempts", u64::from(args.max_attempts)),
        ("--max-job-samples", args.max_job_samples),
        ("--retention-sweep-s", args.retention_sweep_s),
        ("--database-wait-s", args.database_wait_s),
    ] {
        if value == 0 {
            return Err(CliError::BadInput(format!("{flag} must be at least 1")));
        }
    }
    workers.lease = Duration::from_secs(args.lease_s);
    workers.max_attempts = args.max_attempts;
    workers.max_job_samples = args.max_job_samples;
    if !(args.tle_max_age_days > 0.0 && args.tle_max_age_days <= 365.0) {
        return Err(CliError::BadInput(format!(
            "--tle-max-age-days must be in (0, 365], got {}",
            args.tle_max_age_days
        )));
    }
    workers.tle_max_age_days = args.tle_max_age_days;
    if let Some(days) = args
        .retain_telemetry_days
        .filter(|d| !(1..=MAX_RETENTION_DAYS).contains(d))
    {
        return Err(CliError::BadInput(format!(
            "--retain-telemetry-days must be from 1 to {MAX_RETENTION_DAYS}, got {days}"
        )));
    }
    let retention = RetentionConfig {
        default_days: args.retain_telemetry_days,
        sweep_interval: Duration::from_secs(args.retention_sweep_s),
    };
    if let Some(path) = &args.eop {
        let text = super::read_input(path)?;
        let (format, eop) = crate::orbit::eop::parse_iers(&text)
            .map_err(|e| CliError::BadInput(format!("{}: {e}", path.display())))?;
        workers.earth_orientation = Some(
            EopInUse::new(eop, format.as_str(), &text, EarthOrientationSource::File).ok_or_else(
                || CliError::BadInput(format!("{}: no Earth-orientation rows", path.display())),
            )?,
        );
    }
    let config = ServiceConfig {
        database: args.database.clone(),
        http: HttpConfig {
            max_body_bytes: args.max_body_mb.saturating_mul(1024 * 1024),
            request_timeout: Duration::from_secs(args.request_timeout_s.max(1)),
            max_readback_samples: args.max_readback_samples,
        },
        workers,
        retention,
        shutdown_grace: Duration::from_secs(30),
        shutdown_timeout: Duration::from_secs(args.shutdown_timeout_s.max(1)),
        database_wait: Duration::from_secs(args.database_wait_s),
    };
    if args.max_readback_samples == 0 {
        return Err(CliError::BadInput(
            "--max-readback-samples must be at least 1".into(),
        ));
    }
    // The threads the service computes on are made at start-up and kept: rayon's pool, and
    // as many blocking threads as can run at once (a stage of each worker, plus requests that
    // parse uploads). A job that exhausts the memory cannot then leave the service without a
    // thread to run the next stage on (a new thread's stack needs memory too).
    if let Err(e) = rayon::ThreadPoolBuilder::new().build_global() {
        return Err(CliError::Failed(format!(
            "cannot start the compute threads: {e}"
        )));
    }
    let blocking_threads = config.workers.workers + RESERVED_REQUEST_THREADS;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_keep_alive(Duration::from_secs(365 * 86_400))
        .build()
        .map_err(|e| CliError::Failed(format!("cannot start the runtime: {e}")))?;
    let result = runtime.block_on(async {
        crate::task::reserve_blocking_threads(blocking_threads).await;
        let listener = tokio::net::TcpListener::bind(&args.listen)
            .await
            .map_err(|e| CliError::BadInput(format!("--listen {}: {e}", args.listen)))?;
        let database = crate::store::redacted(&args.database.to_string_lossy());
        let ready =
            move |address| eprintln!("magcal: listening on http://{address} (database {database})");
        server::run(config, listener, server::shutdown_signal(), ready)
            .await
            .map_err(|e| CliError::Failed(e.to_string()))
    });
    // Work still on blocking threads past the deadline (a job between stage boundaries) is not
    // waited for: its job is queued again at the next start.
    runtime.shutdown_background();
    result
}

fn init_tracing(format: &str) -> Result<(), CliError> {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let result = match format {
        "text" => builder.try_init(),
        "json" => builder.json().try_init(),
        other => {
            return Err(CliError::BadInput(format!(
                "--log-format must be text or json, not {other:?}"
            )));
        }
    };
    result.map_err(|e| CliError::Failed(format!("cannot start logging: {e}")))
}
