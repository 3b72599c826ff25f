//! Telemetry retention (migration 0017): each sensor's retention in days (its own, or the
//! service's default), the sweep that drops whole stored blocks whose newest sample is older
//! than that, the record of what was dropped (so a job can tell that its window reaches into
//! removed telemetry), giving the freed pages back to the file system, and the stored
//! telemetry per sensor for `/metrics`.

use std::time::Duration;

use sqlx::Row;

use super::telemetry::lock_sensors;
use super::{Lock, query, query_as, query_scalar};
use super::{Store, StoreError, now};
use crate::time::Epoch;

/// The longest retention, days (100 years).
pub const MAX_RETENTION_DAYS: u32 = 36_500;

/// Nanoseconds in a day.
const DAY_NS: i64 = 86_400_000_000_000;

/// The retention settings of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RetentionConfig {
    /// Days of telemetry kept for a sensor without its own retention (`None`: everything).
    pub default_days: Option<u32>,
    /// Time between two sweeps (the first runs at start-up).
    pub sweep_interval: Duration,
}

impl Default for RetentionConfig {
    fn default() -> Self {
        Self {
            default_days: None,
            sweep_interval: Duration::from_secs(3600),
        }
    }
}

/// A span of a sensor's telemetry that a sweep removed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemovedSpan {
    /// First removed sample instant.
    pub first: Epoch,
    /// Last removed sample instant.
    pub last: Epoch,
    /// The sweep's cut-off: every removed block's newest sample was older than it.
    pub before: Epoch,
    /// The retention, days, that set the cut-off.
    pub days: u32,
    /// Samples removed.
    pub samples: i64,
    /// When the sweep ran.
    pub removed: Epoch,
}

/// What one sweep did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SweepReport {
    /// Sensors that lost blocks.
    pub sensors: usize,
    /// Blocks dropped.
    pub blocks: i64,
    /// Samples dropped.
    pub samples: i64,
    /// Encoded bytes dropped (the blocks' data).
    pub bytes: i64,
    /// Database pages given back to the file system (SQLite incremental vacuum).
    pub pages_freed: i64,
}

/// The telemetry stored for one sensor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredTelemetry {
    /// Satellite id.
    pub satellite_id: String,
    /// Sensor id.
    pub sensor_id: String,
    /// Samples stored.
    pub samples: i64,
    /// Encoded bytes of its blocks.
    pub bytes: i64,
}

/// A `telemetry_removed` row read as `first_ns, last_ns, before_ns, days, samples, removed_ns`.
fn removed_span(r: &sqlx::any::AnyRow) -> Result<RemovedSpan, StoreError> {
    Ok(RemovedSpan {
        first: Epoch::from_unix_ns(r.try_get(0)?),
        last: Epoch::from_unix_ns(r.try_get(1)?),
        before: Epoch::from_unix_ns(r.try_get(2)?),
        days: stored_days(r.try_get(3)?)?,
        samples: r.try_get(4)?,
        removed: Epoch::from_unix_ns(r.try_get(5)?),
    })
}

/// A stored retention in days.
fn stored_days(days: i64) -> Result<u32, StoreError> {
    u32::try_from(days).map_err(|_| StoreError::Corrupt(format!("retention of {days} days")))
}

impl Store {
    /// Sets a sensor's own retention in days (`None`: the service's default applies).
    pub async fn set_sensor_retention(
        &self,
        sensor_key: i64,
        days: Option<u32>,
    ) -> Result<(), StoreError> {
        let _turn = self.queued_write().await;
        self.begin_commit()?;
        let changed = query("UPDATE sensors SET retain_telemetry_days = ? WHERE key = ?")
            .bind(days.map(i64::from))
            .bind(sensor_key)
            .execute(self.pool())
            .await?
            .rows_affected();
        if changed == 0 {
            return Err(StoreError::NotFound(format!("sensor #{sensor_key}")));
        }
        Ok(())
    }

    /// A sensor's own retention in days (`None`: it follows the service's default).
    pub async fn sensor_retention(&self, sensor_key: i64) -> Result<Option<u32>, StoreError> {
        let days: Option<Option<i64>> =
            query_scalar("SELECT retain_telemetry_days FROM sensors WHERE key = ?")
                .bind(sensor_key)
                .fetch_optional(self.pool())
                .await?;
        let days = days.ok_or_else(|| StoreError::NotFound(format!("sensor #{sensor_key}")))?;
        days.map(stored_days).transpose()
    }

    /// The newest removed span of a sensor that overlaps `[start, end)`, if any: a job over
    /// that window would miss telemetry that was stored once.
    pub async fn removed_telemetry(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Option<RemovedSpan>, StoreError> {
        let row = query(
            "SELECT first_ns, last_ns, before_ns, days, samples, removed_ns FROM telemetry_removed \
             WHERE sensor_key = ? AND first_ns < ? AND last_ns >= ? \
             ORDER BY before_ns DESC LIMIT 1",
        )
        .bind(sensor_key)
        .bind(end.unix_ns())
        .bind(start.unix_ns())
        .fetch_optional(self.pool())
        .await?;
        row.as_ref().map(removed_span).transpose()
    }

    /// Every removed span of a sensor, oldest first.
    pub async fn removed_spans(&self, sensor_key: i64) -> Result<Vec<RemovedSpan>, StoreError> {
        let rows = query(
            "SELECT first_ns, last_ns, before_ns, days, samples, removed_ns FROM telemetry_removed \
             WHERE sensor_key = ? ORDER BY first_ns",
        )
        .bind(sensor_key)
        .fetch_all(self.pool())
        .await?;
        rows.iter().map(removed_span).collect()
    }

    /// One retention sweep at the instant `at`: for every sensor with a retention (its own,
    /// else `default_days`), drops the stored blocks whose newest sample is older than `at`
    /// less that many days, and records their span, one transaction per sensor (in turn with
    /// the ingests, so an ingest is never half swept). Then gives the freed pages back to the
    /// file system.
    pub async fn sweep_telemetry(
        &self,
        default_days: Option<u32>,
        at: Epoch,
    ) -> Result<SweepReport, StoreError> {
        let sensors: Vec<(i64, Option<i64>)> =
            query_as("SELECT key, retain_telemetry_days FROM sensors ORDER BY key")
                .fetch_all(self.pool())
                .await?;
        let mut report = SweepReport::default();
        for (key, own) in sensors {
            let days = match own {
                Some(d) => stored_days(d)?,
                None => match default_days {
                    Some(d) => d,
                    None => continue,
                },
            };
            let before_ns = at.unix_ns().saturating_sub(i64::from(days) * DAY_NS);
            let dropped = self.sweep_sensor(key, days, before_ns).await?;
            if let Some((blocks, samples, bytes)) = dropped {
                report.sensors += 1;
                report.blocks += blocks;
                report.samples += samples;
                report.bytes += bytes;
            }
        }
        if report.blocks > 0 {
            report.pages_freed = self.reclaim_space().await?;
        }
        Ok(report)
    }

    /// Drops a sensor's blocks whose newest sample is before `before_ns`; returns (blocks,
    /// samples, bytes) dropped, `None` when there were none.
    async fn sweep_sensor(
        &self,
        sensor_key: i64,
        days: u32,
        before_ns: i64,
    ) -> Result<Option<(i64, i64, i64)>, StoreError> {
        let _turn = self.queued_bulk_write().await;
        let mut tx = self.begin_write(Lock::Rows).await?;
        lock_sensors(&mut tx, &[sensor_key]).await?;
        let row = query(
            "SELECT COUNT(*), MIN(first_ns), MAX(last_ns), CAST(COALESCE(SUM(samples), 0) AS BIGINT), \
             CAST(COALESCE(SUM(LENGTH(data)), 0) AS BIGINT) FROM telemetry_blocks \
             WHERE sensor_key = ? AND last_ns < ?",
        )
        .bind(sensor_key)
        .bind(before_ns)
        .fetch_one(&mut *tx)
        .await?;
        let blocks: i64 = row.try_get(0)?;
        if blocks == 0 {
            return Ok(None);
        }
        let first_ns: i64 = row.try_get(1)?;
        let last_ns: i64 = row.try_get(2)?;
        let samples: i64 = row.try_get(3)?;
        let bytes: i64 = row.try_get(4)?;
        query("DELETE FROM telemetry_blocks WHERE sensor_key = ? AND last_ns < ?")
            .bind(sensor_key)
            .bind(before_ns)
            .execute(&mut *tx)
            .await?;
        query(
            "INSERT INTO telemetry_removed (sensor_key, first_ns, last_ns, before_ns, days, \
             blocks, samples, bytes, removed_ns) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(sensor_key)
        .bind(first_ns)
        .bind(last_ns)
        .bind(before_ns)
        .bind(i64::from(days))
        .bind(blocks)
        .bind(samples)
        .bind(bytes)
        .bind(now().unix_ns())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some((blocks, samples, bytes)))
    }

    /// Gives the database's free pages back to the file system: an incremental vacuum (the
    /// file is in `auto_vacuum = INCREMENTAL` mode, see [`Store::open`]) and a truncating WAL
    /// checkpoint, so the file itself shrinks. Returns the pages freed.
    ///
    /// On PostgreSQL nothing: autovacuum makes the dead rows' space reusable for new blocks
    /// (the files do not shrink; `VACUUM FULL` would, under an exclusive lock), so 0.
    pub async fn reclaim_space(&self) -> Result<i64, StoreError> {
        if self.backend() == super::Backend::Postgres {
            return Ok(0);
        }
        let _turn = self.queued_bulk_write().await;
        let mut conn = self.pool().acquire().await?;
        let free: i64 = query_scalar("PRAGMA freelist_count")
            .fetch_one(&mut *conn)
            .await?;
        query("PRAGMA incremental_vacuum")
            .execute(&mut *conn)
            .await?;
        // Busy readers may keep the checkpoint from truncating now; the next one will.
        query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&mut *conn)
            .await?;
        let left: i64 = query_scalar("PRAGMA freelist_count")
            .fetch_one(&mut *conn)
            .await?;
        Ok(free - left)
    }

    /// The telemetry stored per sensor (every sensor, zero when it has none), by satellite
    /// and sensor id.
    pub async fn stored_telemetry(&self) -> Result<Vec<StoredTelemetry>, StoreError> {
        let rows = query(
            "SELECT s.satellite_id, s.id, CAST(COALESCE(SUM(b.samples), 0) AS BIGINT), \
             CAST(COALESCE(SUM(LENGTH(b.data)), 0) AS BIGINT) FROM sensors s \
             LEFT JOIN telemetry_blocks b ON b.sensor_key = s.key \
             GROUP BY s.key ORDER BY s.satellite_id, s.id",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(StoredTelemetry {
                    satellite_id: r.try_get(0)?,
                    sensor_id: r.try_get(1)?,
                    samples: r.try_get(2)?,
                    bytes: r.try_get(3)?,
                })
            })
            .collect()
    }
}
