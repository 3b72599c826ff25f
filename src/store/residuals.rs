//! The residual series of calibration versions (`migrations/sqlite/0015_calibration_residuals.sql`,
//! and the per-axis series of vector versions, `0019_axis_residuals.sql`): the
//! stored forms of [`crate::calibration::residuals::ResidualSeries`] and
//! [`crate::calibration::axis_residuals::AxisResidualSeries`], one row per version that has a
//! series, written with the version.

use sqlx::{Any, Transaction};

use super::{Store, StoreError};
use super::{query, query_as};

/// The `format` column of the series this version writes.
const FORMAT: i64 = 1;

/// The stored residual series of a version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredResiduals {
    /// The scalar series' bytes.
    pub series: Vec<u8>,
    /// The per-axis series' bytes (vector versions stored since the per-axis series exist).
    pub axes: Option<Vec<u8>>,
}

/// Stores the series of a version being inserted, in its transaction.
pub(crate) async fn insert(
    tx: &mut Transaction<'static, Any>,
    sensor_key: i64,
    version: i64,
    series: &[u8],
    axes: Option<&[u8]>,
) -> Result<(), StoreError> {
    query(
        "INSERT INTO calibration_residuals (sensor_key, version, format, series, axes) VALUES (?, ?, ?, ?, ?)",
    )
    .bind(sensor_key)
    .bind(version)
    .bind(FORMAT)
    .bind(series)
    .bind(axes)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// The stored residual series of a version, `None` when the version has none (stored
    /// before series existed, or not computed). Does not check that the version exists.
    pub async fn calibration_residuals(
        &self,
        sensor_key: i64,
        version: i64,
    ) -> Result<Option<StoredResiduals>, StoreError> {
        let row: Option<(i64, Vec<u8>, Option<Vec<u8>>)> = query_as(
            "SELECT format, series, axes FROM calibration_residuals WHERE sensor_key = ? AND version = ?",
        )
        .bind(sensor_key)
        .bind(version)
        .fetch_optional(self.pool())
        .await?;
        match row {
            None => Ok(None),
            Some((FORMAT, series, axes)) => Ok(Some(StoredResiduals { series, axes })),
            Some((format, _, _)) => Err(StoreError::Corrupt(format!(
                "residual series of version {version}: format {format}, only {FORMAT} is known"
            ))),
        }
    }
}
