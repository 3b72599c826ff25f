//! Calibration jobs: the queue handle, the worker pool, the pipeline each job runs, and the
//! [`scheduler`] that queues the jobs of recalibration schedules ([`cron`] due times, read
//! from a [`clock`]).
//!
//! Jobs live in the database ([`crate::store::Job`]). A worker claims the oldest queued job
//! atomically under a lease held by its service instance (an id generated at each process
//! start), renews the lease from a heartbeat task while the job runs, runs [`pipeline`] (CPU
//! work on blocking threads, off the async runtime) and records success (with its version,
//! in one transaction), failure or cancellation; every update names the claim, so a worker
//! whose job was taken over changes nothing. A sweep, at start-up and every half lease, takes
//! back the running jobs of other instances whose lease expired: queued again, or failed
//! once they have stopped their worker `max_attempts` times. Shutdown: workers stop
//! claiming, and a running job is dropped and released to the queue at once (not counted as
//! an attempt).

pub mod attitude;
pub mod clock;
pub mod cron;
pub mod ephemerides;
mod faults;
mod flight;
pub mod pipeline;
mod residuals;
pub mod scheduler;
mod vector;
pub mod version;
mod worker;

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

pub use clock::{Clock, ManualClock, SystemClock};
pub use scheduler::{PassReport, Scheduler, SchedulerConfig, SchedulerHandle, SchedulerWake};

use crate::metrics::Metrics;
use crate::orbit::EarthOrientation;
use crate::store::{EarthOrientationSource, EarthOrientationUsed, Store};
use worker::WorkerShared;

/// A handle to wake the workers when a job is queued.
#[derive(Debug, Clone, Default)]
pub struct JobQueue {
    notify: Arc<Notify>,
}

impl JobQueue {
    /// A new queue handle.
    pub fn new() -> Self {
        Self::default()
    }

    /// Wakes idle workers (they also poll, so a missed wake-up only delays a job).
    pub fn wake(&self) {
        self.notify.notify_waiters();
    }

    /// Completes at the next [`JobQueue::wake`].
    pub(crate) async fn notified(&self) {
        self.notify.notified().await;
    }
}

/// An Earth-orientation table and what a version records of it.
#[derive(Debug, Clone)]
pub struct EopInUse {
    /// The table.
    pub table: EarthOrientation,
    /// Its source, format, SHA-256 and date range.
    pub record: EarthOrientationUsed,
}

impl EopInUse {
    /// The table of `text` in `format` with its record; `None` when it has no rows.
    pub fn new(
        table: EarthOrientation,
        format: &str,
        text: &str,
        source: EarthOrientationSource,
    ) -> Option<Self> {
        let (first, last) = table.table_span()?;
        Some(Self {
            table,
            record: EarthOrientationUsed {
                source,
                format: format.to_string(),
                sha256: crate::store::sha256_hex(text.as_bytes()),
                first,
                last,
            },
        })
    }
}

/// Default of [`WorkerConfig::tle_max_age_days`]: SGP4 errors grow by kilometres per day
/// away from the epoch.
pub const DEFAULT_TLE_MAX_AGE_DAYS: f64 = 3.0;

/// Settings of the workers.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Number of workers (jobs run concurrently).
    pub workers: usize,
    /// How often an idle worker looks for queued jobs.
    pub poll_interval: Duration,
    /// Earth orientation from the start-up file (`serve --eop`), used when none was uploaded
    /// (default none: UT1 = UTC, < 0.5 km).
    pub earth_orientation: Option<EopInUse>,
    /// Days on either side of its epoch that a TLE serves, for jobs that do not say
    /// (default [`DEFAULT_TLE_MAX_AGE_DAYS`]).
    pub tle_max_age_days: f64,
    /// How long a claim holds a job without a renewal (default 30 s); the heartbeat renews
    /// it every quarter of this, and the sweep runs every half.
    pub lease: Duration,
    /// Attempts after which a job whose worker keeps stopping (the process dies, the lease
    /// expires) fails instead of being queued again (default 3).
    pub max_attempts: u32,
    /// The most samples a job's window may hold (default 20 000 000); counted before loading.
    pub max_job_samples: u64,
    /// The first pause before retrying after a transient database error; it doubles at each
    /// retry of the same job (default 1 s).
    pub retry_backoff: Duration,
    /// The longest such pause (default 60 s).
    pub retry_backoff_max: Duration,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        Self {
            workers: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            poll_interval: Duration::from_millis(500),
            earth_orientation: None,
            tle_max_age_days: DEFAULT_TLE_MAX_AGE_DAYS,
            lease: Duration::from_secs(30),
            max_attempts: 3,
            max_job_samples: 20_000_000,
            retry_backoff: Duration::from_secs(1),
            retry_backoff_max: Duration::from_secs(60),
        }
    }
}

/// A new service instance id: the process id and a random suffix.
fn instance_id() -> String {
    let random = uuid::Uuid::new_v4().simple().to_string();
    let short: String = random.chars().take(12).collect();
    format!("{}-{short}", std::process::id())
}

/// The running workers and the lease sweep.
pub struct WorkerPool {
    tracker: TaskTracker,
    stop: CancellationToken,
    instance: String,
}

impl WorkerPool {
    /// Starts `config.workers` workers and the lease sweep on the current runtime, as a new
    /// service instance.
    pub fn start(
        store: Store,
        queue: JobQueue,
        config: WorkerConfig,
        metrics: Arc<Metrics>,
    ) -> Self {
        let stop = CancellationToken::new();
        let instance = instance_id();
        tracing::info!(%instance, lease_s = config.lease.as_secs_f64(), max_attempts = config.max_attempts, "job workers starting");
        let workers = config.workers.max(1);
        let shared = Arc::new(WorkerShared {
            store,
            queue,
            config,
            metrics,
            instance: instance.clone(),
            stop: stop.clone(),
        });
        let tracker = TaskTracker::new();
        tracker.spawn(worker::sweeper(shared.clone()));
        for n in 0..workers {
            tracker.spawn(worker::worker(n, shared.clone()));
        }
        tracker.close();
        Self {
            tracker,
            stop,
            instance,
        }
    }

    /// This service instance's id (what `claimed_by` of its jobs says).
    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// Stops claiming, drops the running jobs and releases them to the queue, and waits up to
    /// `deadline` for that; a job whose release could not be written in time is taken back
    /// by the sweep of the next instance once its lease expires.
    pub async fn shutdown(self, deadline: Duration) {
        self.stop.cancel();
        if tokio::time::timeout(deadline, self.tracker.wait())
            .await
            .is_err()
        {
            tracing::warn!(
                "job workers still busy at the shutdown deadline; their jobs are queued again once their lease expires"
            );
        }
    }
}
