//! The SQLite store: satellites, sensors, telemetry, ephemerides, jobs, calibration versions
//! with their audit trail, recalibration schedules with their runs, and API tokens.
//!
//! One file per table family; plain SQL through sqlx's query functions (no compile-time
//! macros, so no database is needed to build). Migrations under `migrations/` are embedded with
//! `include_str!` and applied by [`Store::open`]. The connection runs in WAL mode with `synchronous = FULL` (a
//! committed ingest survives a power cut), a busy timeout, and foreign keys on. Writers that
//! read before they write open their transaction with `BEGIN IMMEDIATE`, so they queue on the
//! busy timeout instead of failing on a stale snapshot.

mod calibrations;
mod ephemerides;
mod jobs;
mod mcap;
mod satellites;
mod schedules;
mod telemetry;
mod tokens;

use std::path::Path;
use std::str::FromStr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{SqlSafeStr, SqlitePool};

pub use calibrations::{CalibrationEvent, CalibrationRecord, CalibrationStatus, NewCalibration};
pub use ephemerides::{EphemerisRecord, NewEphemeris};
pub use jobs::{Job, JobStatus, NewJob};
pub use satellites::{Satellite, Sensor};
pub use schedules::{NewSchedule, RunOutcome, RunStatus, Schedule, ScheduleRun};
pub use telemetry::IngestCounts;
pub use tokens::{Role, Token};

use crate::time::Epoch;

/// Why a store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The named resource does not exist.
    #[error("{0} not found")]
    NotFound(String),
    /// The operation conflicts with the stored state (duplicate id, invalid transition).
    #[error("{0}")]
    Conflict(String),
    /// A database error.
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    /// A migration failed at start-up.
    #[error("database migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A stored value could not be decoded (the file was edited or is from a newer version).
    #[error("corrupt stored value: {0}")]
    Corrupt(String),
}

/// The store: a pool of connections to one SQLite file.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
}

/// How long a connection waits for another writer before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(30);

impl Store {
    /// Opens (creating if needed) the database file and applies pending migrations.
    pub async fn open(path: &Path) -> Result<Self, StoreError> {
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(BUSY_TIMEOUT)
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
            .connect_with(options)
            .await?;
        migrator().run(&pool).await?;
        Ok(Self { pool })
    }

    /// Checks that the database answers.
    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query_scalar::<_, i64>("SELECT 1")
            .fetch_one(&self.pool)
            .await?;
        Ok(())
    }

    /// Closes the pool, waiting for connections to be returned.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    pub(crate) fn pool(&self) -> &SqlitePool {
        &self.pool
    }
}

/// The schema migrations, embedded from `migrations/` (numbered, applied in order, each once).
const MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "initial",
        include_str!("../../migrations/0001_initial.sql"),
    ),
    (
        2,
        "schedules",
        include_str!("../../migrations/0002_schedules.sql"),
    ),
    (
        3,
        "tokens",
        include_str!("../../migrations/0003_tokens.sql"),
    ),
];

fn migrator() -> Migrator {
    Migrator::with_migrations(
        MIGRATIONS
            .iter()
            .map(|&(version, description, sql)| {
                Migration::new(
                    version,
                    description.into(),
                    MigrationType::Simple,
                    sql.into_sql_str(),
                    false,
                )
            })
            .collect(),
    )
}

/// The current instant (UTC, from the system clock).
pub fn now() -> Epoch {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    Epoch::from_unix_ns(i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// Decodes a stored enum name.
pub(crate) fn decode<T: FromStr>(text: &str, what: &str) -> Result<T, StoreError> {
    text.parse()
        .map_err(|_| StoreError::Corrupt(format!("{what} {text:?}")))
}

/// Whether a database error is a uniqueness violation.
pub(crate) fn is_unique_violation(e: &sqlx::Error) -> bool {
    e.as_database_error()
        .is_some_and(|d| d.is_unique_violation())
}
