//! The residual series of calibration versions (`migrations/sqlite/0015_calibration_residuals.sql`):
//! the stored form of [`crate::calibration::residuals::ResidualSeries`], one row per version
//! that has one, written with the version.

use sqlx::{Any, Transaction};

use super::{Store, StoreError};
use super::{query, query_as};

/// The `format` column of the series this version writes.
const FORMAT: i64 = 1;

/// Stores the series of a version being inserted, in its transaction.
pub(crate) async fn insert(
    tx: &mut Transaction<'static, Any>,
    sensor_key: i64,
    version: i64,
    series: &[u8],
) -> Result<(), StoreError> {
    query(
        "INSERT INTO calibration_residuals (sensor_key, version, format, series) VALUES (?, ?, ?, ?)",
    )
    .bind(sensor_key)
    .bind(version)
    .bind(FORMAT)
    .bind(series)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// The stored residual series of a version (its bytes), `None` when the version has none
    /// (stored before series existed, or not computed). Does not check that the version
    /// exists.
    pub async fn calibration_residuals(
        &self,
        sensor_key: i64,
        version: i64,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        let row: Option<(i64, Vec<u8>)> = query_as(
            "SELECT format, series FROM calibration_residuals WHERE sensor_key = ? AND version = ?",
        )
        .bind(sensor_key)
        .bind(version)
        .fetch_optional(self.pool())
        .await?;
        match row {
            None => Ok(None),
            Some((FORMAT, series)) => Ok(Some(series)),
            Some((format, _)) => Err(StoreError::Corrupt(format!(
                "residual series of version {version}: format {format}, only {FORMAT} is known"
            ))),
        }
    }
}
