//! The database a test runs on: a SQLite file in a temporary directory, or a fresh database
//! of the PostgreSQL server that `MAGCAL_TEST_POSTGRES` names (a URL such as
//! `postgres://postgres@127.0.0.1:55432/postgres`, as `scripts/pg-test-cluster.sh start`
//! prints it). Every PostgreSQL test creates its own database, so tests run in parallel.
//!
//! Without `MAGCAL_TEST_POSTGRES` the PostgreSQL variants print that they were skipped and
//! pass, except in CI (`CI` or `MAGCAL_CI` set, as `.ci/run` does), where a missing server is
//! a failure.

use std::sync::atomic::{AtomicUsize, Ordering};

use magcal::store::Store;

/// Which backend a test runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A SQLite file.
    Sqlite,
    /// A PostgreSQL database.
    Postgres,
}

/// A test's database; a SQLite file is removed with the value, a PostgreSQL database stays
/// until the throwaway cluster is stopped.
pub struct TestDb {
    /// The `--database` value: a file path or a `postgres://` URL.
    pub url: String,
    /// The backend.
    pub kind: Kind,
    /// The directory of a SQLite file (and a scratch directory on PostgreSQL).
    pub dir: tempfile::TempDir,
}

impl TestDb {
    /// A SQLite file `magcal.db` in a new temporary directory.
    pub fn sqlite() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let url = dir.path().join("magcal.db").to_string_lossy().into_owned();
        Self {
            url,
            kind: Kind::Sqlite,
            dir,
        }
    }

    /// A new, empty PostgreSQL database; `None` (with a message) when `MAGCAL_TEST_POSTGRES`
    /// is unset outside CI.
    pub async fn postgres() -> Option<Self> {
        let server = postgres_server()?;
        static SEQ: AtomicUsize = AtomicUsize::new(0);
        let name = format!(
            "magcal_test_{}_{}_{}",
            std::process::id(),
            SEQ.fetch_add(1, Ordering::Relaxed),
            uuid::Uuid::new_v4().simple()
        );
        use sqlx::Connection as _;
        let mut conn = sqlx::PgConnection::connect(&server)
            .await
            .unwrap_or_else(|e| panic!("connect to MAGCAL_TEST_POSTGRES {server}: {e}"));
        sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .execute(&mut conn)
            .await
            .unwrap();
        conn.close().await.unwrap();
        let url = match server.rsplit_once('/') {
            Some((base, _)) => format!("{base}/{name}"),
            None => panic!("MAGCAL_TEST_POSTGRES {server:?} has no database path"),
        };
        Some(Self {
            url,
            kind: Kind::Postgres,
            dir: tempfile::tempdir().unwrap(),
        })
    }

    /// The database of `kind` (`None` as [`TestDb::postgres`]).
    pub async fn of(kind: Kind) -> Option<Self> {
        match kind {
            Kind::Sqlite => Some(Self::sqlite()),
            Kind::Postgres => Self::postgres().await,
        }
    }

    /// Opens the store on it (migrations applied).
    pub async fn open(&self) -> Store {
        Store::connect(&self.url).await.unwrap()
    }
}

/// The URL of `MAGCAL_TEST_POSTGRES`; `None`, with a message that the PostgreSQL variant was
/// skipped, when it is unset outside CI (in CI, `CI` or `MAGCAL_CI` set, a failure).
pub fn postgres_server() -> Option<String> {
    let server = server_url();
    if server.is_none() {
        let ci = std::env::var_os("CI").is_some() || std::env::var_os("MAGCAL_CI").is_some();
        assert!(
            !ci,
            "MAGCAL_TEST_POSTGRES is not set: CI must run the PostgreSQL tests \
             (scripts/pg-test-cluster.sh start prints the URL)"
        );
        eprintln!(
            "SKIPPED on PostgreSQL: set MAGCAL_TEST_POSTGRES=postgres://… (see \
             scripts/pg-test-cluster.sh) to run this test on PostgreSQL too"
        );
    }
    server
}

/// `MAGCAL_TEST_POSTGRES`, without a query string.
fn server_url() -> Option<String> {
    let url = std::env::var("MAGCAL_TEST_POSTGRES").ok()?;
    let url = url.trim().to_string();
    (!url.is_empty()).then_some(url)
}

/// Runs each named `async fn NAME(db: TestDb)` as two tests, `sqlite::NAME` and
/// `postgres::NAME`.
#[macro_export]
macro_rules! on_both_backends {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    super::$name($crate::support::db::TestDb::sqlite()).await
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    if let Some(db) = $crate::support::db::TestDb::postgres().await {
                        super::$name(db).await
                    }
                }
            )*
        }
    };
}
