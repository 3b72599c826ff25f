//! The one place where the two backends' SQL differs: the query constructors every store file
//! uses (they number the placeholders, so one SQL text serves SQLite and PostgreSQL), the
//! backend itself, and how a writer opens its transaction on each.
//!
//! Both backends run through sqlx's `Any` driver, so rows decode into the same types. The SQL
//! is written in the common subset: `?` placeholders (rewritten to `$1`, `$2`, … which both
//! accept), `ON CONFLICT … DO NOTHING` instead of `INSERT OR IGNORE`, `IS [NOT] DISTINCT FROM`
//! instead of `IS [NOT] ?`, `CAST(SUM(…) AS BIGINT)` (PostgreSQL's sum of a `BIGINT` is a
//! `NUMERIC`), `CASE` instead of the two-argument `MAX`, integers instead of booleans. The
//! PostgreSQL schema uses the same column types: `BIGINT` for `INTEGER`, `DOUBLE PRECISION`
//! for `REAL`, `BYTEA` for `BLOB`.

use std::fmt;

use sqlx::any::AnyArguments;
use sqlx::query::{Query, QueryAs, QueryScalar};
use sqlx::{Any, AnyConnection, AnyPool, AssertSqlSafe, Transaction};

use super::StoreError;

/// Which database a store runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// One SQLite file (the embedded default).
    Sqlite,
    /// A PostgreSQL database (15 or newer), possibly shared by several service instances.
    Postgres,
}

impl Backend {
    /// The backend's name as `/healthz` reports it: `sqlite` or `postgres`.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Sqlite => "sqlite",
            Backend::Postgres => "postgres",
        }
    }

    /// `FOR UPDATE` on PostgreSQL (the selected rows stay locked until the transaction
    /// ends); nothing on SQLite, whose write transaction holds the whole file.
    pub(crate) fn for_update(self) -> &'static str {
        match self {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE",
        }
    }

    /// `FOR UPDATE SKIP LOCKED` on PostgreSQL (rows another transaction holds are passed
    /// over); nothing on SQLite.
    pub(crate) fn skip_locked(self) -> &'static str {
        match self {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE SKIP LOCKED",
        }
    }

    /// The backend of a connection.
    pub(crate) fn of(conn: &AnyConnection) -> Self {
        if conn.backend_name().eq_ignore_ascii_case("postgresql") {
            Backend::Postgres
        } else {
            Backend::Sqlite
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Rewrites SQLite-style placeholders into numbered ones: `?NNN` becomes `$NNN`, and a bare
/// `?` becomes `$N` with N one more than the largest number assigned so far (SQLite's own
/// rule), so the statement means the same on SQLite and is valid on PostgreSQL. A `?` inside
/// a quoted string literal or identifier is left alone.
pub(crate) fn number_placeholders(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len() + 16);
    let mut largest = 0u32;
    let mut quote: Option<char> = None;
    let mut chars = sql.chars().peekable();
    while let Some(c) = chars.next() {
        if let Some(q) = quote {
            out.push(c);
            if c == q {
                quote = None;
            }
            continue;
        }
        match c {
            '\'' | '"' => {
                quote = Some(c);
                out.push(c);
            }
            '?' => {
                let mut digits = String::new();
                while let Some(d) = chars.peek().copied().filter(char::is_ascii_digit) {
                    digits.push(d);
                    chars.next();
                }
                let n = match digits.parse::<u32>() {
                    Ok(n) => n,
                    Err(_) => largest + 1,
                };
                largest = largest.max(n);
                out.push('$');
                out.push_str(&n.to_string());
            }
            _ => out.push(c),
        }
    }
    out
}

/// A statement (see [`number_placeholders`]).
pub(crate) fn query(sql: impl AsRef<str>) -> Query<'static, Any, AnyArguments> {
    sqlx::query(AssertSqlSafe(number_placeholders(sql.as_ref())))
}

/// A statement whose rows decode into `O` (see [`number_placeholders`]).
pub(crate) fn query_as<O>(sql: impl AsRef<str>) -> QueryAs<'static, Any, O, AnyArguments>
where
    O: for<'r> sqlx::FromRow<'r, sqlx::any::AnyRow>,
{
    sqlx::query_as(AssertSqlSafe(number_placeholders(sql.as_ref())))
}

/// A statement whose rows' first column decodes into `O` (see [`number_placeholders`]).
pub(crate) fn query_scalar<O>(sql: impl AsRef<str>) -> QueryScalar<'static, Any, O, AnyArguments>
where
    (O,): for<'r> sqlx::FromRow<'r, sqlx::any::AnyRow>,
{
    sqlx::query_scalar(AssertSqlSafe(number_placeholders(sql.as_ref())))
}

/// What a writer locks on PostgreSQL when it opens its transaction (SQLite's `BEGIN
/// IMMEDIATE` takes the one write lock of the file whatever this says).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Lock<'a> {
    /// No lock beyond the rows the statements touch.
    Rows,
    /// A transaction-scoped advisory lock on this name: writers of the same name take turns
    /// across every instance, writers of other names run in parallel.
    Named(&'a str),
}

/// Opens a write transaction: `BEGIN IMMEDIATE` on SQLite (the writer queues for the file's
/// lock before it reads, so it never fails on a stale snapshot); on PostgreSQL `BEGIN`, then
/// the advisory lock of `lock`.
pub(crate) async fn begin_write(
    pool: &AnyPool,
    backend: Backend,
    lock: Lock<'_>,
) -> Result<Transaction<'static, Any>, StoreError> {
    match backend {
        Backend::Sqlite => Ok(pool.begin_with("BEGIN IMMEDIATE").await?),
        Backend::Postgres => {
            let mut tx = pool.begin().await?;
            if let Lock::Named(name) = lock {
                lock_named(&mut tx, name).await?;
            }
            Ok(tx)
        }
    }
}

/// Inside a transaction on PostgreSQL, takes the transaction-scoped advisory lock `name`
/// (writers of the same name take turns across every instance); nothing on SQLite, whose
/// write transactions hold the file's one write lock already.
pub(crate) async fn lock_named(conn: &mut AnyConnection, name: &str) -> Result<(), StoreError> {
    if Backend::of(conn) == Backend::Postgres {
        query("SELECT pg_advisory_xact_lock(hashtextextended(?, 0))")
            .bind(name)
            .execute(&mut *conn)
            .await?;
    }
    Ok(())
}

/// Opens a read transaction that sees one snapshot throughout: a deferred transaction on
/// SQLite, `REPEATABLE READ` on PostgreSQL (whose default isolation takes a new snapshot per
/// statement).
pub(crate) async fn begin_read(
    pool: &AnyPool,
    backend: Backend,
) -> Result<Transaction<'static, Any>, StoreError> {
    match backend {
        Backend::Sqlite => Ok(pool.begin().await?),
        Backend::Postgres => Ok(pool
            .begin_with("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
            .await?),
    }
}

#[cfg(test)]
mod tests {
    use super::number_placeholders;

    #[test]
    fn numbers_bare_and_explicit_placeholders_as_sqlite_does() {
        assert_eq!(
            number_placeholders("a = ? AND b = ? AND c = '?'"),
            "a = $1 AND b = $2 AND c = '?'"
        );
        assert_eq!(
            number_placeholders("x = ?1 OR y = ?2 OR z = ?1 AND w = ?"),
            "x = $1 OR y = $2 OR z = $1 AND w = $3"
        );
        assert_eq!(
            number_placeholders("VALUES (?, ?), (?, ?)"),
            "VALUES ($1, $2), ($3, $4)"
        );
    }
}
