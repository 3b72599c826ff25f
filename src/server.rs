//! The service assembled: store, job workers and the HTTP API, with a clean shutdown.
//!
//! Start-up: open the database (migrations applied), create and print an admin token if there is
//! none, start the workers, the telemetry retention sweep (whose lease sweep queues again the jobs of dead instances once their
//! lease expires) and the schedule scheduler, serve HTTP. Shutdown (SIGINT, SIGTERM or the caller's future) has one deadline,
//! [`ServiceConfig::shutdown_timeout`] from the signal: stop accepting connections, let the
//! requests in flight finish while the scheduler and the workers stop (a running job is dropped
//! and released to the queue at once), cut the requests still running shortly before the
//! deadline (a stalled upload is dropped; a write that began committing ends in its own task),
//! close the database.

use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use hyper_util::rt::TokioIo;
use hyper_util::service::TowerToHyperService;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::http::{self, AppState, HttpConfig};
use crate::jobs::{
    JobQueue, Scheduler, SchedulerConfig, SchedulerWake, SystemClock, WorkerConfig, WorkerPool,
};
use crate::metrics::Metrics;
use crate::store::{RetentionConfig, Role, Store, StoreError};

/// Everything the service needs to start.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// The database: a SQLite file (created when missing), or a `postgres://` URL (see
    /// [`Store::connect`]).
    pub database: PathBuf,
    /// HTTP settings.
    pub http: HttpConfig,
    /// Worker settings.
    pub workers: WorkerConfig,
    /// Telemetry retention: the default days and the sweep interval.
    pub retention: RetentionConfig,
    /// How long shutdown waits for running jobs to reach a stage boundary (capped by
    /// `shutdown_timeout`).
    pub shutdown_grace: Duration,
    /// The whole shutdown's deadline, from the signal: requests still running are cut and the
    /// service returns within it.
    pub shutdown_timeout: Duration,
    /// How long an operation waits for a PostgreSQL connection before it fails (a request
    /// then answers 503); see [`Store::connect_waiting`].
    pub database_wait: Duration,
}

/// Why the service stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The database could not be opened or migrated.
    #[error("{0}")]
    Store(#[from] StoreError),
    /// The HTTP server failed.
    #[error("HTTP server: {0}")]
    Io(#[from] std::io::Error),
}

/// Runs the service on `listener` until `shutdown` completes; `on_ready` is called with the
/// address once the database is open and the workers run, just before requests are served.
pub async fn run(
    config: ServiceConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_ready: impl FnOnce(SocketAddr) + Send,
) -> Result<(), ServiceError> {
    let store =
        Store::connect_waiting(&config.database.to_string_lossy(), config.database_wait).await?;
    bootstrap_admin_token(&store).await?;
    let queue = JobQueue::new();
    let metrics = Arc::new(Metrics::new());
    let pool = WorkerPool::start(
        store.clone(),
        queue.clone(),
        config.workers.clone(),
        metrics.clone(),
    );
    let wake = SchedulerWake::new();
    let scheduler = Scheduler::new(
        store.clone(),
        queue.clone(),
        SystemClock,
        wake.clone(),
        SchedulerConfig::default(),
    )
    .start();
    let stop_sweeps = CancellationToken::new();
    let sweeps = tokio::spawn(sweep_telemetry(
        store.clone(),
        config.retention,
        stop_sweeps.clone(),
    ));
    let state = AppState {
        store: store.clone(),
        jobs: queue,
        schedules: wake,
        metrics,
        config: Arc::new(config.http.clone()),
        retention: config.retention,
    };
    let address = listener.local_addr()?;
    let database = crate::store::redacted(&config.database.to_string_lossy());
    tracing::info!(%address, %database, "serving");
    on_ready(address);
    // Time kept after the cut for closing the database (and, in `magcal serve`, the runtime).
    let reserve = (config.shutdown_timeout / 5).min(Duration::from_secs(1));
    let budget = config.shutdown_timeout.saturating_sub(reserve);
    let stop = CancellationToken::new();
    let signal = stop.clone();
    tokio::spawn(async move {
        shutdown.await;
        signal.cancel();
    });
    let served = serve(listener, http::router(state), stop.clone(), budget);
    let stopping = async {
        stop.cancelled().await;
        tracing::info!(
            deadline_s = config.shutdown_timeout.as_secs_f64(),
            "shutting down: draining requests, stopping the scheduler and the workers"
        );
        let grace = config.shutdown_grace.min(budget);
        stop_sweeps.cancel();
        let sweeps = async {
            let _ = sweeps.await;
        };
        tokio::join!(scheduler.shutdown(grace), pool.shutdown(grace), sweeps);
    };
    let (served, ()) = tokio::join!(served, stopping);
    if tokio::time::timeout(reserve, store.close()).await.is_err() {
        tracing::warn!("database connections still busy at the shutdown deadline");
    }
    served?;
    Ok(())
}

/// The retention sweep: at start-up and then every [`RetentionConfig::sweep_interval`] until
/// `stop`, drops the blocks older than each sensor's retention ([`Store::sweep_telemetry`]).
/// A failed sweep is logged and tried again at the next interval.
async fn sweep_telemetry(store: Store, retention: RetentionConfig, stop: CancellationToken) {
    loop {
        let sweep = store.sweep_telemetry(retention.default_days, crate::store::now());
        tokio::select! {
            result = sweep => match result {
                Ok(report) if report.blocks > 0 => tracing::info!(
                    sensors = report.sensors,
                    blocks = report.blocks,
                    samples = report.samples,
                    bytes = report.bytes,
                    pages_freed = report.pages_freed,
                    "retention sweep removed telemetry"
                ),
                Ok(_) => tracing::debug!("retention sweep: nothing to remove"),
                Err(e) => tracing::warn!(error = %e, "retention sweep failed"),
            },
            () = stop.cancelled() => return,
        }
        tokio::select! {
            () = tokio::time::sleep(retention.sweep_interval) => {}
            () = stop.cancelled() => return,
        }
    }
}

/// Serves HTTP/1.1 connections on `listener` until `stop`; then stops accepting, lets each
/// connection finish its request in flight and close, and after `drain` cuts those still open
/// (their handlers are dropped).
async fn serve(
    listener: TcpListener,
    app: axum::Router,
    stop: CancellationToken,
    drain: Duration,
) -> std::io::Result<()> {
    let connections = TaskTracker::new();
    let cut = CancellationToken::new();
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors and the like: wait, do not spin.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = stop.cancelled() => break,
        };
        let _ = stream.set_nodelay(true);
        let service = TowerToHyperService::new(app.clone());
        let (stop, cut) = (stop.clone(), cut.clone());
        connections.spawn(async move {
            let connection = hyper::server::conn::http1::Builder::new()
                .serve_connection(TokioIo::new(stream), service);
            tokio::pin!(connection);
            tokio::select! {
                _ = connection.as_mut() => return,
                () = stop.cancelled() => connection.as_mut().graceful_shutdown(),
            }
            tokio::select! {
                _ = connection.as_mut() => {}
                () = cut.cancelled() => {}
            }
        });
    }
    drop(listener);
    connections.close();
    if tokio::time::timeout(drain, connections.wait())
        .await
        .is_err()
    {
        tracing::warn!(
            connections = connections.len(),
            "shutdown deadline: cutting the requests still in flight"
        );
        cut.cancel();
        connections.wait().await;
    }
    Ok(())
}

/// On the first start (no live token in the database), creates an admin token and prints it
/// once on stderr: without it nobody could create the others.
async fn bootstrap_admin_token(store: &Store) -> Result<(), ServiceError> {
    if store.live_token_count().await? > 0 {
        return Ok(());
    }
    for n in 1.. {
        let name = if n == 1 {
            "admin".to_string()
        } else {
            format!("admin-{n}")
        };
        match store.create_token(&name, Role::Admin).await {
            Ok((_, secret)) => {
                eprintln!(
                    "magcal: created the first API token {name:?} with role admin (shown once, keep it): {secret}"
                );
                tracing::warn!(%name, "no API token existed: created an admin token");
                return Ok(());
            }
            Err(StoreError::Conflict(_)) => continue,
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// Completes on SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "cannot listen for Ctrl-C");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = terminate => {}
    }
}
