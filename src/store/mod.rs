//! The store, on one SQLite file or one PostgreSQL database ([`Backend`]): satellites, sensors, telemetry, ephemerides, attitude histories, index series, uploaded
//! Earth-orientation tables, jobs (with
//! their flight-model options), calibration versions
//! with their audit trail and residual series, recalibration schedules with their runs, and API tokens.
//!
//! One file per table family; plain SQL through sqlx's query functions (no compile-time
//! macros, so no database is needed to build), run through sqlx's `Any` driver so one SQL text
//! and one row decoding serve both backends (the differences are in `sql.rs`). Migrations
//! under `migrations/sqlite/` and `migrations/postgres/` are embedded with `include_str!` and
//! applied by [`Store::open`] and [`Store::open_postgres`]. On SQLite the connection runs in WAL mode with `synchronous = FULL` (a
//! committed ingest survives a power cut), a busy timeout, and foreign keys on. Writers that
//! read before they write open their transaction with `BEGIN IMMEDIATE`, so they queue on the
//! busy timeout instead of failing on a stale snapshot.

mod attitudes;
mod calibrations;
mod earth_orientation;
mod ephemerides;
mod fleet;
mod indices;
mod job_leases;
mod job_model;
mod jobs;
mod mcap;
mod residuals;
mod retention;
mod satellites;
mod schedules;
mod sql;
mod telemetry;
mod telemetry_aux;
mod telemetry_blocks;
mod telemetry_page;
mod telemetry_read;
mod tokens;
mod version_document;

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::any::AnyPoolOptions;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{AnyPool, SqlSafeStr};

pub use residuals::StoredResiduals;
pub use sql::Backend;
pub(crate) use sql::{Lock, lock_named, query, query_as, query_scalar};

pub use attitudes::{AttitudeRecordStored, AttitudeUploadKind, NewAttitude};
pub use calibrations::{
    CalibrationEvent, CalibrationRecord, CalibrationStatus, DigestRecord, NewCalibration, Page,
};
pub use earth_orientation::{EarthOrientationRecord, StoredEarthOrientation};
pub use ephemerides::{EphemerisRecord, NewEphemeris, sha256_hex};
pub use fleet::{FleetSatellite, FleetSensor, VersionSummary};
pub use indices::IndexRecord;
pub use job_leases::{Claim, LeaseSweep};
pub use job_model::{AuxSpec, ExternalSpec, JobModel, MAX_MODEL_NAME_CHARS, is_slug};
pub use jobs::{Job, JobStatus, NewJob};
pub use retention::{
    MAX_RETENTION_DAYS, RemovedSpan, RetentionConfig, StoredTelemetry, SweepReport,
};
pub use satellites::{Satellite, Sensor};
pub use schedules::{NewSchedule, RunOutcome, RunStatus, Schedule, ScheduleRun};
pub use telemetry::IngestCounts;
pub use telemetry_page::TelemetryPage;
pub use tokens::{Presented, Role, Token};
pub use version_document::{
    AttitudeSpanUsed, Difference, EarthOrientationSource, EarthOrientationUsed, EphemerisSpanUsed,
    EphemerisUsed, IndexUsed, NamedParameter, ParameterDifference, StoredVersion, VersionDigest,
    VersionModel, VersionVector, VersionWindow, largest_sigma_units,
};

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
    /// The write was not committed because its [`WriteGate`] closed first (the request's
    /// deadline passed); nothing was stored.
    #[error("the deadline passed before the write committed; nothing was stored")]
    DeadlinePassed,
}

impl StoreError {
    /// Whether the database could not be written for lack of space or an I/O error on write
    /// (SQLite `SQLITE_FULL`, or `SQLITE_IOERR` other than a read error). The transaction was
    /// rolled back: nothing of it is stored.
    pub fn is_storage_full(&self) -> bool {
        let StoreError::Database(e) = self else {
            return false;
        };
        if let sqlx::Error::Io(io) = e {
            return io.kind() == std::io::ErrorKind::StorageFull;
        }
        let Some(db) = e.as_database_error() else {
            return false;
        };
        if let Some(pg) = db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
            // SQLSTATE 53100 disk_full.
            return pg.code() == "53100";
        }
        let Some(code) = db.code().and_then(|c| c.parse::<i32>().ok()) else {
            return false;
        };
        // Primary codes: SQLITE_FULL 13, SQLITE_IOERR 10; extended IOERR_READ 266,
        // IOERR_SHORT_READ 522 are read errors.
        match code & 0xff {
            13 => true,
            10 => !matches!(code, 266 | 522),
            _ => false,
        }
    }

    /// Whether the database server could not be reached or dropped the connection (a
    /// PostgreSQL server stopped, restarting or unreachable: SQLSTATE class 08, 57P01 to
    /// 57P03, a refused or reset connection, no connection in time). Nothing of the failed
    /// operation is stored; the pool opens new connections once the server answers again.
    pub fn is_connection_lost(&self) -> bool {
        let StoreError::Database(e) = self else {
            return false;
        };
        match e {
            sqlx::Error::Io(io) => {
                use std::io::ErrorKind::*;
                matches!(
                    io.kind(),
                    ConnectionRefused
                        | ConnectionReset
                        | ConnectionAborted
                        | BrokenPipe
                        | UnexpectedEof
                        | NotConnected
                        | TimedOut
                )
            }
            sqlx::Error::PoolTimedOut => true,
            sqlx::Error::Database(db) => db
                .try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
                .is_some_and(|pg| {
                    let code = pg.code();
                    code.starts_with("08") || matches!(code, "57P01" | "57P02" | "57P03")
                }),
            _ => false,
        }
    }

    /// Whether PostgreSQL refused a text holding a NUL character (SQLSTATE 22021,
    /// `character_not_in_repertoire`: `TEXT` cannot hold U+0000). Nothing was stored.
    pub fn is_nul_in_text(&self) -> bool {
        let StoreError::Database(sqlx::Error::Database(db)) = self else {
            return false;
        };
        db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
            .is_some_and(|pg| pg.code() == "22021")
    }

    /// Whether PostgreSQL aborted the transaction to break a deadlock or a serialization
    /// conflict (SQLSTATE 40P01, 40001): retrying it is safe.
    pub fn is_retryable_conflict(&self) -> bool {
        let StoreError::Database(sqlx::Error::Database(db)) = self else {
            return false;
        };
        db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
            .is_some_and(|pg| matches!(pg.code(), "40001" | "40P01"))
    }
}

/// Decides, once, whether a write may still commit: the request deadline
/// ([`close`](Self::close)) and the writer ([`begin_commit`](Self::begin_commit)) race for it,
/// and whichever comes first wins. A write that began committing is never abandoned, and a
/// closed gate never lets a commit through, so an answer "timed out" always means "nothing
/// stored".
#[derive(Debug, Clone, Default)]
pub struct WriteGate(Arc<AtomicU8>);

const GATE_OPEN: u8 = 0;
const GATE_COMMITTING: u8 = 1;
const GATE_CLOSED: u8 = 2;

impl WriteGate {
    /// An open gate (a write under it may commit until it is closed).
    pub fn new() -> Self {
        Self::default()
    }

    /// The writer is about to commit: true if it may (the gate can then no longer be closed),
    /// false if the gate was closed first (the writer must roll back).
    pub fn begin_commit(&self) -> bool {
        match self.0.compare_exchange(
            GATE_OPEN,
            GATE_COMMITTING,
            Ordering::AcqRel,
            Ordering::Acquire,
        ) {
            Ok(_) => true,
            Err(state) => state == GATE_COMMITTING,
        }
    }

    /// The deadline passed: true if the gate is now closed (no write under it will commit),
    /// false if a commit has already begun (its outcome must be awaited and answered).
    pub fn close(&self) -> bool {
        match self
            .0
            .compare_exchange(GATE_OPEN, GATE_CLOSED, Ordering::AcqRel, Ordering::Acquire)
        {
            Ok(_) => true,
            Err(state) => state == GATE_CLOSED,
        }
    }
}

/// The store: a pool of connections to one SQLite file or one PostgreSQL database.
#[derive(Debug, Clone)]
pub struct Store {
    pool: AnyPool,
    backend: Backend,
    /// The SQLite file (`None` on PostgreSQL).
    path: Option<Arc<PathBuf>>,
    gate: Option<WriteGate>,
    /// The queue of this process's frequent writers (see [`Store::queued_write`]).
    writes: Arc<tokio::sync::Mutex<()>>,
    /// The queue of its bulk writers (see [`Store::queued_bulk_write`]).
    bulk_writes: Arc<tokio::sync::Mutex<()>>,
    /// On PostgreSQL, the bulk writes that may hold a connection at once (see
    /// [`Store::queued_bulk_write`]).
    bulk_permits: Arc<tokio::sync::Semaphore>,
}

/// The turn of a bulk writer: the write turn, released first (fields drop in order), then the
/// place at the head of the bulk queue.
pub(crate) struct BulkTurn {
    _write: Option<tokio::sync::OwnedMutexGuard<()>>,
    _bulk: Option<tokio::sync::OwnedMutexGuard<()>>,
    _permit: Option<tokio::sync::OwnedSemaphorePermit>,
}

/// Connections of a PostgreSQL store's pool.
const POSTGRES_CONNECTIONS: u32 = 16;

/// How many of them bulk writes (telemetry ingests, retention sweeps) of one instance may hold
/// at once: the rest stay free for the short requests (a job submission, a token check), so
/// that 32 concurrent ingests do not make a job submission queue for a connection behind them.
const POSTGRES_BULK_WRITERS: usize = 4;

/// How long an operation waits for a PostgreSQL connection by default (see
/// [`Store::connect_waiting`]).
pub const DEFAULT_DATABASE_WAIT: Duration = Duration::from_secs(10);

/// Below this many free bytes on the database's file system, [`Store::check_writable`]
/// reports the database as not writable (1 MiB).
pub const MIN_FREE_BYTES: u64 = 1024 * 1024;

impl Store {
    /// Opens (creating if needed) the SQLite database file and applies pending migrations.
    pub async fn open(path: &Path) -> Result<Self, StoreError> {
        install_drivers();
        let url = sqlite_url(path);
        let pool = AnyPoolOptions::new()
            .max_connections(8)
            .after_connect(|conn, _| {
                Box::pin(async move {
                    // What `SqliteConnectOptions` would set: a new file takes incremental
                    // vacuum before its first table, WAL, `synchronous = FULL` (a committed
                    // ingest survives a power cut), the busy timeout, foreign keys.
                    sqlx::raw_sql(SQLITE_PRAGMAS).execute(&mut *conn).await?;
                    Ok(())
                })
            })
            .connect(&url)
            .await?;
        enable_incremental_vacuum(&pool).await?;
        migrator(SQLITE_MIGRATIONS).run(&pool).await?;
        telemetry_blocks::convert_legacy(&pool).await?;
        Ok(Self::with_pool(
            pool,
            Backend::Sqlite,
            Some(Arc::new(path.to_path_buf())),
        ))
    }

    /// Connects to `database`: a `postgres://` or `postgresql://` URL opens that PostgreSQL
    /// database (which must exist), `sqlite://PATH` or a plain path the SQLite file; then
    /// applies the backend's pending migrations.
    pub async fn connect(database: &str) -> Result<Self, StoreError> {
        Self::connect_waiting(database, DEFAULT_DATABASE_WAIT).await
    }

    /// As [`Store::connect`], with `wait` the longest an operation waits for a PostgreSQL
    /// connection (a server that is down or restarting, or every connection busy) before it
    /// fails with [`sqlx::Error::PoolTimedOut`], which the HTTP layer answers 503. SQLite
    /// ignores it.
    pub async fn connect_waiting(database: &str, wait: Duration) -> Result<Self, StoreError> {
        if database.starts_with("postgres://") || database.starts_with("postgresql://") {
            return Self::open_postgres_waiting(database, wait).await;
        }
        let path = database.strip_prefix("sqlite://").unwrap_or(database);
        let path = path.split('?').next().unwrap_or(path);
        Self::open(Path::new(path)).await
    }

    /// Connects to the PostgreSQL database at `url` and applies pending migrations. Several
    /// service instances may share the database.
    pub async fn open_postgres(url: &str) -> Result<Self, StoreError> {
        Self::open_postgres_waiting(url, DEFAULT_DATABASE_WAIT).await
    }

    async fn open_postgres_waiting(url: &str, wait: Duration) -> Result<Self, StoreError> {
        install_drivers();
        let pool = AnyPoolOptions::new()
            .max_connections(POSTGRES_CONNECTIONS)
            .acquire_timeout(wait.max(Duration::from_millis(100)))
            .connect(url)
            .await?;
        // Instances starting together take turns at the migrations (sqlx's own lock).
        migrator(POSTGRES_MIGRATIONS).run(&pool).await?;
        Ok(Self::with_pool(pool, Backend::Postgres, None))
    }

    fn with_pool(pool: AnyPool, backend: Backend, path: Option<Arc<PathBuf>>) -> Self {
        Self {
            pool,
            backend,
            path,
            gate: None,
            writes: Arc::new(tokio::sync::Mutex::new(())),
            bulk_writes: Arc::new(tokio::sync::Mutex::new(())),
            bulk_permits: Arc::new(tokio::sync::Semaphore::new(POSTGRES_BULK_WRITERS)),
        }
    }

    /// Which database this store runs on.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// Opens a write transaction (`BEGIN IMMEDIATE` on SQLite; on PostgreSQL `BEGIN` and the
    /// advisory lock `lock` names).
    pub(crate) async fn begin_write(
        &self,
        lock: Lock<'_>,
    ) -> Result<sqlx::Transaction<'static, sqlx::Any>, StoreError> {
        sql::begin_write(&self.pool, self.backend, lock).await
    }

    /// Opens a read transaction that sees one snapshot.
    pub(crate) async fn begin_read(
        &self,
    ) -> Result<sqlx::Transaction<'static, sqlx::Any>, StoreError> {
        sql::begin_read(&self.pool, self.backend).await
    }

    /// Waits for this process's turn to write: short writes first come first served, ahead of
    /// bulk writes (see [`Store::queued_bulk_write`]). SQLite has one writer at a time, and a
    /// connection waiting for its lock polls with growing sleeps (the busy handler), so under a
    /// stream of ingests a short write (a job submission, a job's progress) could wait for
    /// seconds. The frequent writers hold this turn around their write, so they take turns in
    /// arrival order and meet SQLite's lock only against other processes. Hold it only around
    /// the write itself, never across another call that takes it.
    ///
    /// On PostgreSQL writers of different rows run in parallel, so there is no turn (`None`).
    pub(crate) async fn queued_write(&self) -> Option<tokio::sync::OwnedMutexGuard<()>> {
        match self.backend {
            Backend::Sqlite => Some(self.writes.clone().lock_owned().await),
            Backend::Postgres => None,
        }
    }

    /// The turn of a bulk write (a telemetry ingest): bulk writes queue among themselves
    /// first, then for the write turn of [`Store::queued_write`], so a short write waits for
    /// at most the one bulk write in progress, never for the whole queue of ingests.
    ///
    /// On PostgreSQL bulk writes run in parallel, at most [`POSTGRES_BULK_WRITERS`] at once
    /// per instance.
    pub(crate) async fn queued_bulk_write(&self) -> BulkTurn {
        let (bulk, permit) = match self.backend {
            Backend::Sqlite => (Some(self.bulk_writes.clone().lock_owned().await), None),
            // The semaphore is never closed.
            Backend::Postgres => (None, self.bulk_permits.clone().acquire_owned().await.ok()),
        };
        let write = self.queued_write().await;
        BulkTurn {
            _write: write,
            _bulk: bulk,
            _permit: permit,
        }
    }

    /// This store with its long writes (telemetry, MCAP, ephemerides) and single-statement
    /// writes under `gate`: they commit only if [`WriteGate::begin_commit`] allows it, and
    /// fail with [`StoreError::DeadlinePassed`], storing nothing, otherwise.
    pub fn gated(&self, gate: &WriteGate) -> Self {
        Self {
            gate: Some(gate.clone()),
            ..self.clone()
        }
    }

    /// Claims the right to commit under this store's gate (always granted without one).
    pub(crate) fn begin_commit(&self) -> Result<(), StoreError> {
        match &self.gate {
            Some(gate) if !gate.begin_commit() => Err(StoreError::DeadlinePassed),
            _ => Ok(()),
        }
    }

    /// Whether the database can take a write now: a one-row upsert in `health_probe`
    /// (a read-only file, a lock held too long or an I/O error fail it) and at least
    /// [`MIN_FREE_BYTES`] free on the file system of the database (a full disk fails it even
    /// when SQLite could still reuse space it already holds). The error says which.
    pub async fn check_writable(&self) -> Result<(), StoreError> {
        let probe = query(
            "INSERT INTO health_probe (id, checked_ns) VALUES (1, ?) \
             ON CONFLICT (id) DO UPDATE SET checked_ns = excluded.checked_ns",
        )
        .bind(now().unix_ns())
        .execute(&self.pool)
        .await;
        if let Err(sqlx::Error::PoolTimedOut) = probe
            && self.backend == Backend::Postgres
        {
            return Err(self.why_no_connection().await);
        }
        probe?;
        if let Some(free) = self.free_bytes()
            && free < MIN_FREE_BYTES
        {
            return Err(StoreError::Database(sqlx::Error::Io(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                format!(
                    "the file system of {} has {free} bytes free (fewer than {MIN_FREE_BYTES})",
                    self.path
                        .as_deref()
                        .map_or_else(String::new, |p| p.display().to_string())
                ),
            ))));
        }
        Ok(())
    }

    /// Why no pooled connection came in time: one direct connection attempt (at most 2 s)
    /// gives the server's or the network's own error (refused, shutting down, starting up);
    /// if it connects, every pooled connection was busy ([`sqlx::Error::PoolTimedOut`]).
    async fn why_no_connection(&self) -> StoreError {
        use sqlx::ConnectOptions as _;
        use sqlx::Connection as _;
        let options = self.pool.connect_options();
        match tokio::time::timeout(Duration::from_secs(2), options.connect()).await {
            Ok(Err(e)) => StoreError::Database(e),
            Ok(Ok(conn)) => {
                let _ = conn.close().await;
                StoreError::Database(sqlx::Error::PoolTimedOut)
            }
            Err(_) => StoreError::Database(sqlx::Error::Io(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "no answer from the PostgreSQL server within 2 s",
            ))),
        }
    }

    /// Free bytes (for unprivileged users) on the file system that holds the database, when
    /// the system says.
    /// `None` on PostgreSQL (the server watches its own disk).
    pub fn free_bytes(&self) -> Option<u64> {
        let path = self.path.as_ref()?;
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let stat = rustix::fs::statvfs(&dir).ok()?;
        Some(stat.f_bavail.saturating_mul(stat.f_frsize))
    }

    /// Checks that the database answers.
    pub async fn ping(&self) -> Result<(), StoreError> {
        query_scalar::<i64>("SELECT 1")
            .fetch_one(&self.pool)
            .await?;
        Ok(())
    }

    /// Closes the pool, waiting for connections to be returned.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
    }
}

/// Puts the file in `auto_vacuum = INCREMENTAL` mode, so the retention sweep can give freed
/// pages back to the file system ([`Store::reclaim_space`]). A new file takes the mode from
/// the connection options before its first table; a file created before (mode `NONE`) is
/// rewritten once by a `VACUUM` (it needs as much free space as the file, and time in
/// proportion to its size).
async fn enable_incremental_vacuum(pool: &AnyPool) -> Result<(), StoreError> {
    const INCREMENTAL: i64 = 2;
    let mode: i64 = query_scalar("PRAGMA auto_vacuum").fetch_one(pool).await?;
    if mode == INCREMENTAL {
        return Ok(());
    }
    let mut conn = pool.acquire().await?;
    query("PRAGMA auto_vacuum = INCREMENTAL")
        .execute(&mut *conn)
        .await?;
    tracing::info!("converting the database to incremental vacuum (a one-time VACUUM)");
    query("VACUUM").execute(&mut *conn).await?;
    Ok(())
}

/// Installs sqlx's `Any` drivers (SQLite and PostgreSQL) once per process.
fn install_drivers() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(sqlx::any::install_default_drivers);
}

/// The URL of the SQLite file at `path`, created if missing (`mode=rwc`); the path is
/// percent-encoded, so any file name works.
fn sqlite_url(path: &Path) -> String {
    let mut encoded = String::new();
    for b in path.as_os_str().as_encoded_bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' | b'~' => {
                encoded.push(char::from(*b))
            }
            _ => encoded.push_str(&format!("%{b:02X}")),
        }
    }
    format!("sqlite://{encoded}?mode=rwc")
}

/// The settings of every SQLite connection.
const SQLITE_PRAGMAS: &str = "PRAGMA auto_vacuum = INCREMENTAL; PRAGMA journal_mode = WAL; \
     PRAGMA synchronous = FULL; PRAGMA busy_timeout = 30000; PRAGMA foreign_keys = ON;";

/// The PostgreSQL schema, embedded from `migrations/postgres/`.
const POSTGRES_MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "initial",
        include_str!("../../migrations/postgres/0001_initial.sql"),
    ),
    (
        2,
        "attitudes",
        include_str!("../../migrations/postgres/0002_attitudes.sql"),
    ),
    (
        3,
        "axis residuals",
        include_str!("../../migrations/postgres/0003_axis_residuals.sql"),
    ),
    (
        4,
        "time shift",
        include_str!("../../migrations/postgres/0004_time_shift.sql"),
    ),
];

/// The SQLite schema migrations, embedded from `migrations/sqlite/` (numbered, applied in
/// order, each once).
const SQLITE_MIGRATIONS: &[(i64, &str, &str)] = &[
    (
        1,
        "initial",
        include_str!("../../migrations/sqlite/0001_initial.sql"),
    ),
    (
        2,
        "schedules",
        include_str!("../../migrations/sqlite/0002_schedules.sql"),
    ),
    (
        3,
        "tokens",
        include_str!("../../migrations/sqlite/0003_tokens.sql"),
    ),
    (
        4,
        "job leases",
        include_str!("../../migrations/sqlite/0004_job_leases.sql"),
    ),
    (
        5,
        "health probe",
        include_str!("../../migrations/sqlite/0005_health_probe.sql"),
    ),
    (
        9,
        "typed versions",
        include_str!("../../migrations/sqlite/0009_typed_versions.sql"),
    ),
    (
        10,
        "telemetry aux",
        include_str!("../../migrations/sqlite/0010_telemetry_aux.sql"),
    ),
    (
        11,
        "indices and models",
        include_str!("../../migrations/sqlite/0011_indices_and_models.sql"),
    ),
    (
        12,
        "tle max age",
        include_str!("../../migrations/sqlite/0012_tle_max_age.sql"),
    ),
    (
        13,
        "earth orientation",
        include_str!("../../migrations/sqlite/0013_earth_orientation.sql"),
    ),
    (
        14,
        "telemetry blocks",
        include_str!("../../migrations/sqlite/0014_telemetry_blocks.sql"),
    ),
    (
        15,
        "calibration residuals",
        include_str!("../../migrations/sqlite/0015_calibration_residuals.sql"),
    ),
    (
        16,
        "token expiry",
        include_str!("../../migrations/sqlite/0016_token_expiry.sql"),
    ),
    (
        17,
        "telemetry retention",
        include_str!("../../migrations/sqlite/0017_telemetry_retention.sql"),
    ),
    (
        18,
        "attitudes",
        include_str!("../../migrations/sqlite/0018_attitudes.sql"),
    ),
    (
        19,
        "axis residuals",
        include_str!("../../migrations/sqlite/0019_axis_residuals.sql"),
    ),
    (
        20,
        "time shift",
        include_str!("../../migrations/sqlite/0020_time_shift.sql"),
    ),
];

fn migrator(migrations: &'static [(i64, &'static str, &'static str)]) -> Migrator {
    Migrator::with_migrations(
        migrations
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

/// `database` (a path or URL) with the password of a URL replaced by `***`, for logs.
pub fn redacted(database: &str) -> String {
    let Some((scheme, rest)) = database.split_once("://") else {
        return database.to_string();
    };
    let Some((userinfo, host)) = rest.split_once('@') else {
        return database.to_string();
    };
    match userinfo.split_once(':') {
        Some((user, _)) => format!("{scheme}://{user}:***@{host}"),
        None => database.to_string(),
    }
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
