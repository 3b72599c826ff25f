//! Calibration jobs: the queue handle, the worker pool, the pipeline each job runs, and the
//! [`scheduler`] that queues the jobs of recalibration schedules ([`cron`] due times, read
//! from a [`clock`]).
//!
//! Jobs live in the database ([`crate::store::Job`]); a worker claims the oldest queued job
//! atomically, runs [`pipeline`] (CPU work on blocking threads, off the async runtime),
//! and records success (with its version, in one transaction), failure or cancellation.
//! Shutdown: workers stop claiming, and a running job stops at its next stage boundary and is
//! released to the queue; a job whose worker died with the process is queued again at the
//! next start-up ([`crate::store::Store::requeue_running_jobs`]).

pub mod clock;
pub mod cron;
pub mod pipeline;
pub mod scheduler;
mod version;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tokio::sync::Notify;
use tokio::task::JoinHandle;
use tracing::Instrument;

pub use clock::{Clock, ManualClock, SystemClock};
pub use scheduler::{PassReport, Scheduler, SchedulerConfig, SchedulerHandle, SchedulerWake};

use crate::metrics::Metrics;
use crate::orbit::EarthOrientation;
use crate::store::Store;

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
}

/// Settings of the workers.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// Number of workers (jobs run concurrently).
    pub workers: usize,
    /// How often an idle worker looks for queued jobs.
    pub poll_interval: Duration,
    /// Earth orientation for the rotation to ITRF (default none: UT1 = UTC, < 0.5 km).
    pub earth_orientation: Option<EarthOrientation>,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        Self {
            workers: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            poll_interval: Duration::from_millis(500),
            earth_orientation: None,
        }
    }
}

/// Shared stop signal.
#[derive(Debug, Default)]
pub(crate) struct Shutdown {
    flag: AtomicBool,
    notify: Notify,
}

impl Shutdown {
    pub(crate) fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }
}

/// The running workers.
pub struct WorkerPool {
    handles: Vec<JoinHandle<()>>,
    shutdown: Arc<Shutdown>,
}

impl WorkerPool {
    /// Starts `config.workers` workers on the current runtime.
    pub fn start(
        store: Store,
        queue: JobQueue,
        config: WorkerConfig,
        metrics: Arc<Metrics>,
    ) -> Self {
        let shutdown = Arc::new(Shutdown::default());
        let config = Arc::new(config);
        let handles = (0..config.workers.max(1))
            .map(|n| {
                let (store, queue, shutdown, config) = (
                    store.clone(),
                    queue.clone(),
                    shutdown.clone(),
                    config.clone(),
                );
                let metrics = metrics.clone();
                tokio::spawn(
                    async move { worker(n, store, queue, shutdown, config, metrics).await },
                )
            })
            .collect();
        Self { handles, shutdown }
    }

    /// Stops claiming, lets running jobs reach their next stage boundary (where they are
    /// released to the queue) and waits up to `grace` for the workers to end.
    pub async fn shutdown(self, grace: Duration) {
        self.shutdown.flag.store(true, Ordering::SeqCst);
        self.shutdown.notify.notify_waiters();
        let all = futures_util::future::join_all(self.handles);
        if tokio::time::timeout(grace, all).await.is_err() {
            tracing::warn!(
                "workers still busy after the shutdown grace period; their jobs are requeued at the next start"
            );
        }
    }
}

async fn worker(
    n: usize,
    store: Store,
    queue: JobQueue,
    shutdown: Arc<Shutdown>,
    config: Arc<WorkerConfig>,

    metrics: Arc<Metrics>,
) {
    tracing::debug!(worker = n, "worker started");
    while !shutdown.requested() {
        match store.claim_job().await {
            Ok(Some(job)) => {
                let span = tracing::info_span!("job", id = %job.id, worker = n);
                pipeline::run_and_record(&store, &job, &shutdown, &config, &metrics)
                    .instrument(span)
                    .await;
            }
            Ok(None) => {
                let wake = queue.notify.notified();
                let stop = shutdown.notify.notified();
                tokio::select! {
                    _ = wake => {}
                    _ = stop => {}
                    _ = tokio::time::sleep(config.poll_interval) => {}
                }
            }
            Err(e) => {
                tracing::error!(worker = n, error = %e, "cannot claim a job");
                tokio::time::sleep(config.poll_interval).await;
            }
        }
    }
    tracing::debug!(worker = n, "worker stopped");
}
