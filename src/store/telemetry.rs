//! Telemetry samples: all-or-nothing ingest with duplicate counting, and window reads.

use sqlx::Row;

use super::{Store, StoreError};
use crate::telemetry::TelemetrySample;
use crate::time::Epoch;

/// What an ingest did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct IngestCounts {
    /// Samples in the request.
    pub received: usize,
    /// Samples newly stored.
    pub stored: usize,
    /// Samples not stored because the sensor already had a sample at that instant (or the
    /// request repeated it).
    pub duplicates: usize,
}

/// Rows per INSERT statement (5 parameters each; SQLite allows 32 766).
const ROWS_PER_STATEMENT: usize = 1000;

fn insert_sql(rows: usize) -> String {
    let mut sql = String::with_capacity(64 + rows * 12);
    sql.push_str("INSERT OR IGNORE INTO telemetry (sensor_key, t_ns, bx_nt, by_nt, bz_nt) VALUES ");
    for i in 0..rows {
        if i > 0 {
            sql.push(',');
        }
        sql.push_str("(?,?,?,?,?)");
    }
    sql
}

impl Store {
    /// Stores samples of a sensor in one transaction: all or nothing. A sample at an instant
    /// the sensor already has (or that the request repeats) is counted as a duplicate.
    pub async fn insert_telemetry(
        &self,
        sensor_key: i64,
        samples: &[TelemetrySample],
    ) -> Result<IngestCounts, StoreError> {
        let counts = self.insert_telemetry_many(&[(sensor_key, samples)]).await?;
        Ok(counts[0])
    }

    /// Stores the samples of several sensors in one transaction (all or nothing), returning
    /// the counts per entry.
    pub async fn insert_telemetry_many(
        &self,
        batches: &[(i64, &[TelemetrySample])],
    ) -> Result<Vec<IngestCounts>, StoreError> {
        let mut tx = self.pool().begin_with("BEGIN IMMEDIATE").await?;
        let full_sql = insert_sql(ROWS_PER_STATEMENT);
        let mut counts = Vec::with_capacity(batches.len());
        for &(sensor_key, samples) in batches {
            let mut stored = 0u64;
            for chunk in samples.chunks(ROWS_PER_STATEMENT) {
                let sql = if chunk.len() == ROWS_PER_STATEMENT {
                    full_sql.clone()
                } else {
                    insert_sql(chunk.len())
                };
                let mut query = sqlx::query(sqlx::AssertSqlSafe(sql));
                for s in chunk {
                    query = query
                        .bind(sensor_key)
                        .bind(s.time.unix_ns())
                        .bind(s.b_nt[0])
                        .bind(s.b_nt[1])
                        .bind(s.b_nt[2]);
                }
                stored += query.execute(&mut *tx).await?.rows_affected();
            }
            let stored = stored as usize;
            counts.push(IngestCounts {
                received: samples.len(),
                stored,
                duplicates: samples.len() - stored,
            });
        }
        tx.commit().await?;
        Ok(counts)
    }

    /// The samples of a sensor with `start <= time < end`, in time order.
    pub async fn telemetry(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<TelemetrySample>, StoreError> {
        let rows = sqlx::query(
            "SELECT t_ns, bx_nt, by_nt, bz_nt FROM telemetry WHERE sensor_key = ? AND t_ns >= ? AND t_ns < ? ORDER BY t_ns",
        )
        .bind(sensor_key)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .fetch_all(self.pool())
        .await?;
        rows.iter()
            .map(|r| {
                Ok(TelemetrySample {
                    time: Epoch::from_unix_ns(r.try_get(0)?),
                    b_nt: [r.try_get(1)?, r.try_get(2)?, r.try_get(3)?],
                })
            })
            .collect()
    }

    /// Number of samples of a sensor with `start <= time < end`.
    pub async fn telemetry_count(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT COUNT(*) FROM telemetry WHERE sensor_key = ? AND t_ns >= ? AND t_ns < ?",
        )
        .bind(sensor_key)
        .bind(start.unix_ns())
        .bind(end.unix_ns())
        .fetch_one(self.pool())
        .await?)
    }
}
