//! Index series for the external-field model (Dst, a ring-current index; nT), by name.
//!
//! A series is stored as its points (instant, value in nT) with a summary row: the name of its
//! value column in the uploaded CSV, its span, its point count and the SHA-256 of the uploaded
//! text. Storing a name again replaces the series in one transaction (the creation instant is
//! kept); a calibration version records the SHA-256 and span it was computed with.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::ephemerides::sha256_hex;
use super::{Lock, query, query_scalar};
use super::{Store, StoreError, now};
use crate::calibration::flight::IndexSeries;
use crate::time::Epoch;

/// A stored index series (without its points).
#[derive(Debug, Clone, PartialEq)]
pub struct IndexRecord {
    /// The name it is stored under (a slug).
    pub name: String,
    /// The header of the value column in the uploaded CSV (e.g. `dst_nt`).
    pub value_column: String,
    /// First instant.
    pub start: Epoch,
    /// Last instant.
    pub end: Epoch,
    /// Number of points.
    pub points: usize,
    /// SHA-256 (hex) of the uploaded text.
    pub sha256: String,
    /// When the name was first stored.
    pub created: Epoch,
    /// When the series was last stored (equal to `created` until replaced).
    pub updated: Epoch,
}

const COLUMNS: &str =
    "name, value_column, start_ns, end_ns, points, sha256, created_ns, updated_ns";

fn record_from(row: &AnyRow) -> Result<IndexRecord, StoreError> {
    let points: i64 = row.try_get("points")?;
    Ok(IndexRecord {
        name: row.try_get("name")?,
        value_column: row.try_get("value_column")?,
        start: Epoch::from_unix_ns(row.try_get("start_ns")?),
        end: Epoch::from_unix_ns(row.try_get("end_ns")?),
        points: usize::try_from(points)
            .map_err(|_| StoreError::Corrupt(format!("index point count {points}")))?,
        sha256: row.try_get("sha256")?,
        created: Epoch::from_unix_ns(row.try_get("created_ns")?),
        updated: Epoch::from_unix_ns(row.try_get("updated_ns")?),
    })
}

impl Store {
    /// Stores `series` (parsed from `text`) under `name`, replacing any series of that name, in
    /// one transaction under the store's gate. Returns the record and whether a series was
    /// replaced.
    pub async fn put_index(
        &self,
        name: &str,
        series: &IndexSeries,
        text: &str,
    ) -> Result<(IndexRecord, bool), StoreError> {
        let (Some(first), Some(last)) = (series.points.first(), series.points.last()) else {
            return Err(StoreError::Conflict(format!(
                "index {name:?} has no points"
            )));
        };
        let at = now();
        let sha256 = sha256_hex(text.as_bytes());
        let points = i64::try_from(series.points.len()).unwrap_or(i64::MAX);
        let mut tx = self
            .begin_write(Lock::Named(&format!("index:{name}")))
            .await?;
        let created: Option<i64> = query_scalar("SELECT created_ns FROM indices WHERE name = ?")
            .bind(name)
            .fetch_optional(&mut *tx)
            .await?;
        query("DELETE FROM index_values WHERE name = ?")
            .bind(name)
            .execute(&mut *tx)
            .await?;
        query(
            "INSERT INTO indices (name, value_column, start_ns, end_ns, points, sha256, created_ns, updated_ns) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (name) DO UPDATE SET value_column = excluded.value_column, \
             start_ns = excluded.start_ns, end_ns = excluded.end_ns, points = excluded.points, \
             sha256 = excluded.sha256, updated_ns = excluded.updated_ns",
        )
        .bind(name)
        .bind(&series.name)
        .bind(first.0.unix_ns())
        .bind(last.0.unix_ns())
        .bind(points)
        .bind(&sha256)
        .bind(at.unix_ns())
        .bind(at.unix_ns())
        .execute(&mut *tx)
        .await?;
        for (t, v) in &series.points {
            query("INSERT INTO index_values (name, t_ns, value_nt) VALUES (?, ?, ?)")
                .bind(name)
                .bind(t.unix_ns())
                .bind(*v)
                .execute(&mut *tx)
                .await?;
        }
        self.begin_commit()?;
        tx.commit().await?;
        let record = IndexRecord {
            name: name.to_string(),
            value_column: series.name.clone(),
            start: first.0,
            end: last.0,
            points: series.points.len(),
            sha256,
            created: created.map_or(at, Epoch::from_unix_ns),
            updated: at,
        };
        Ok((record, created.is_some()))
    }

    /// The stored index series, by name.
    pub async fn indices(&self) -> Result<Vec<IndexRecord>, StoreError> {
        let rows = query(format!("SELECT {COLUMNS} FROM indices ORDER BY name"))
            .fetch_all(self.pool())
            .await?;
        rows.iter().map(record_from).collect()
    }

    /// One index series' record (`NotFound` when no series has that name).
    pub async fn index_record(&self, name: &str) -> Result<IndexRecord, StoreError> {
        let row = query(format!("SELECT {COLUMNS} FROM indices WHERE name = ?"))
            .bind(name)
            .fetch_optional(self.pool())
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("index {name:?}")))?;
        record_from(&row)
    }

    /// One index series with its points, read in one transaction (`NotFound` when no series
    /// has that name). The series' `name` is its value column, as [`parse_index_csv`] gives it.
    ///
    /// [`parse_index_csv`]: crate::calibration::flight::parse_index_csv
    pub async fn index_series(&self, name: &str) -> Result<(IndexRecord, IndexSeries), StoreError> {
        let mut tx = self.begin_read().await?;
        let row = query(format!("SELECT {COLUMNS} FROM indices WHERE name = ?"))
            .bind(name)
            .fetch_optional(&mut *tx)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("index {name:?}")))?;
        let record = record_from(&row)?;
        let rows = query("SELECT t_ns, value_nt FROM index_values WHERE name = ? ORDER BY t_ns")
            .bind(name)
            .fetch_all(&mut *tx)
            .await?;
        tx.commit().await?;
        let points = rows
            .iter()
            .map(|r| {
                Ok((
                    Epoch::from_unix_ns(r.try_get("t_ns")?),
                    r.try_get::<f64, _>("value_nt")?,
                ))
            })
            .collect::<Result<Vec<_>, StoreError>>()?;
        let series = IndexSeries {
            name: record.value_column.clone(),
            points,
        };
        Ok((record, series))
    }
}
