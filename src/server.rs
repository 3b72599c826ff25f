//! The service assembled: store, job workers and the HTTP API, with a clean shutdown.
//!
//! Start-up: open the database (migrations applied), create and print an admin token if there is
//! none, queue again the jobs a dead process left running, start the workers and the schedule
//! scheduler, serve HTTP. Shutdown (SIGINT, SIGTERM or the caller's future): stop accepting
//! connections and finish in-flight requests, stop the scheduler and the workers (a running job
//! is released to the queue at its next stage boundary), close the database.

use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tokio::net::TcpListener;

use crate::http::{self, AppState, HttpConfig};
use crate::jobs::{
    JobQueue, Scheduler, SchedulerConfig, SchedulerWake, SystemClock, WorkerConfig, WorkerPool,
};
use crate::metrics::Metrics;
use crate::store::{Role, Store, StoreError};

/// Everything the service needs to start.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// The SQLite file (created when missing).
    pub database: PathBuf,
    /// HTTP settings.
    pub http: HttpConfig,
    /// Worker settings.
    pub workers: WorkerConfig,
    /// How long shutdown waits for running jobs to reach a stage boundary.
    pub shutdown_grace: Duration,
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
    let store = Store::open(&config.database).await?;
    bootstrap_admin_token(&store).await?;
    let requeued = store.requeue_running_jobs().await?;
    if requeued > 0 {
        tracing::warn!(
            requeued,
            "jobs left running by a previous process are queued again"
        );
    }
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
    let state = AppState {
        store: store.clone(),
        jobs: queue,
        schedules: wake,
        metrics,
        config: Arc::new(config.http.clone()),
    };
    let address = listener.local_addr()?;
    tracing::info!(%address, database = %config.database.display(), "serving");
    on_ready(address);
    let served = axum::serve(listener, http::router(state))
        .with_graceful_shutdown(shutdown)
        .await;
    tracing::info!("shutting down: stopping the scheduler and the workers");
    scheduler.shutdown(config.shutdown_grace).await;
    pool.shutdown(config.shutdown_grace).await;
    store.close().await;
    served?;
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
