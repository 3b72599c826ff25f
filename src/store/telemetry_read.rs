//! Window reads of telemetry from blocks: pages, whole windows as one [`TelemetryBatch`]
//! built straight from the decoded blocks, chunked reads for the job pipeline, and counts.
//! A window is `start <= time < end`; it may start and end inside blocks.

use futures_util::TryStreamExt;
use sqlx::{AnyConnection, Row};

use super::telemetry_aux::{Dictionary, name_columns};
use super::telemetry_blocks::decode_row;
use super::{Store, StoreError};
use super::{query, query_scalar};
use crate::calibration::flight::Channel;
use crate::telemetry::block::Block;
use crate::telemetry::{TelemetryBatch, TelemetrySample};
use crate::time::Epoch;

/// The blocks of a sensor overlapping `start <= t < end` (`end_ns > start_ns`), in time order.
const WINDOW_SQL: &str = "SELECT first_ns, last_ns, samples, data FROM telemetry_blocks \
     WHERE sensor_key = ? AND first_ns < ? AND last_ns >= ? \
     AND first_ns >= COALESCE((SELECT MAX(first_ns) FROM telemetry_blocks \
     WHERE sensor_key = ? AND first_ns <= ?), ?) ORDER BY first_ns";

/// Samples and channel columns (by stored id) gathered from blocks.
#[derive(Debug, Default)]
pub(super) struct BatchBuilder {
    samples: Vec<TelemetrySample>,
    columns: Vec<(u16, Vec<f64>)>,
}

impl BatchBuilder {
    /// Appends samples `range` of a decoded block.
    pub(super) fn extend(&mut self, block: &Block, range: std::ops::Range<usize>) {
        let offset = self.samples.len();
        self.samples
            .extend_from_slice(block.samples.get(range.clone()).unwrap_or_default());
        for c in &block.channels {
            let values = c.values.get(range.clone()).unwrap_or_default();
            if values.iter().all(|v| v.is_nan()) {
                continue;
            }
            let column = match self.columns.iter().position(|(id, _)| *id == c.id) {
                Some(i) => i,
                None => {
                    self.columns.push((c.id, Vec::new()));
                    self.columns.len() - 1
                }
            };
            if let Some((_, column)) = self.columns.get_mut(column) {
                column.resize(offset, f64::NAN);
                column.extend_from_slice(values);
            }
        }
    }

    /// The batch, its channels named from `dictionary`.
    pub(super) fn finish(self, dictionary: &Dictionary) -> Result<TelemetryBatch, StoreError> {
        let rows = self.samples.len();
        let aux = name_columns(rows, self.columns, dictionary)?;
        Ok(TelemetryBatch {
            samples: self.samples,
            aux,
        })
    }
}

/// The range of `block`'s samples with `start_ns <= t < end_ns`.
fn window_range(block: &Block, start_ns: i64, end_ns: i64) -> std::ops::Range<usize> {
    let from = block
        .samples
        .partition_point(|s| s.time.unix_ns() < start_ns);
    let to = block.samples.partition_point(|s| s.time.unix_ns() < end_ns);
    from..to.max(from)
}

/// Calls `f` with every block of the window (decoded), the range of its samples inside it
/// and its stored bytes, in time order, until `f` returns false.
pub(super) async fn for_each_block(
    conn: &mut AnyConnection,
    sensor_key: i64,
    start: Epoch,
    end: Epoch,
    mut f: impl FnMut(&Block, std::ops::Range<usize>, &[u8]) -> Result<bool, StoreError>,
) -> Result<(), StoreError> {
    let (start_ns, end_ns) = (start.unix_ns(), end.unix_ns());
    if end_ns <= start_ns {
        return Ok(());
    }
    let mut rows = query(WINDOW_SQL)
        .bind(sensor_key)
        .bind(end_ns)
        .bind(start_ns)
        .bind(sensor_key)
        .bind(start_ns)
        .bind(start_ns)
        .fetch(conn);
    while let Some(row) = rows.try_next().await? {
        let first_ns: i64 = row.try_get(0)?;
        let data: &[u8] = row.try_get(3)?;
        let block = decode_row(sensor_key, first_ns, data)?;
        let range = window_range(&block, start_ns, end_ns);
        if !range.is_empty() && !f(&block, range, data)? {
            break;
        }
    }
    Ok(())
}

impl Store {
    /// The samples of a sensor with `start <= time < end`, in time order.
    pub async fn telemetry(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<TelemetrySample>, StoreError> {
        self.telemetry_page(sensor_key, start, end, None).await
    }

    /// The first `limit` samples (all with `None`) of a sensor with `start <= time < end`, in
    /// time order.
    pub async fn telemetry_page(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        limit: Option<u64>,
    ) -> Result<Vec<TelemetrySample>, StoreError> {
        let limit = limit.map_or(usize::MAX, |l| usize::try_from(l).unwrap_or(usize::MAX));
        let mut samples = Vec::new();
        let mut conn = self.pool().acquire().await?;
        for_each_block(&mut conn, sensor_key, start, end, |block, range, _| {
            let room = limit.saturating_sub(samples.len());
            let take = range.start..range.end.min(range.start.saturating_add(room));
            samples.extend_from_slice(block.samples.get(take).unwrap_or_default());
            Ok(samples.len() < limit)
        })
        .await?;
        Ok(samples)
    }

    /// The samples of a sensor with `start <= time < end` in time order, at most `limit` (`None`:
    /// all), with their auxiliary channels (one consistent read: row `k` of `aux` belongs to
    /// `samples[k]`), built directly from the decoded blocks. The channels are those present in
    /// the returned samples, in the order they first arrived at the sensor; a sample lacking
    /// one holds `NAN` in its column.
    pub async fn telemetry_batch_page(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        limit: Option<u64>,
    ) -> Result<TelemetryBatch, StoreError> {
        let limit = limit.map_or(usize::MAX, |l| usize::try_from(l).unwrap_or(usize::MAX));
        // One read transaction: the blocks and the dictionary from the same snapshot.
        let mut tx = self.begin_read().await?;
        let mut builder = BatchBuilder::default();
        for_each_block(&mut tx, sensor_key, start, end, |block, range, _| {
            let room = limit.saturating_sub(builder.samples.len());
            builder.extend(
                block,
                range.start..range.end.min(range.start.saturating_add(room)),
            );
            Ok(builder.samples.len() < limit)
        })
        .await?;
        let dictionary = if builder.columns.is_empty() {
            Dictionary::default()
        } else {
            Dictionary::load(&mut tx, sensor_key).await?
        };
        tx.commit().await?;
        builder.finish(&dictionary)
    }

    /// The whole window `start <= time < end` of a sensor as one [`TelemetryBatch`] (as
    /// [`Self::telemetry_batch_page`] without a limit).
    pub async fn telemetry_window(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<TelemetryBatch, StoreError> {
        self.telemetry_batch_page(sensor_key, start, end, None)
            .await
    }

    /// Reads the window `start <= time < end` of a sensor in time order as consecutive chunks
    /// of at most `max_samples_per_chunk` samples (at least 1), calling `f` with each (one
    /// consistent read; at most one chunk and one block are decoded in memory at a time). A
    /// chunk's `aux` holds the channels present in that chunk, in the order they first arrived
    /// at the sensor. An error of `f` stops the read and is returned.
    pub async fn telemetry_chunks<E: From<StoreError>>(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        max_samples_per_chunk: usize,
        mut f: impl FnMut(TelemetryBatch) -> Result<(), E>,
    ) -> Result<(), E> {
        let max = max_samples_per_chunk.max(1);
        let mut tx = self.begin_read().await?;
        let dictionary = Dictionary::load(&mut tx, sensor_key).await?;
        let mut builder = BatchBuilder::default();
        let mut failure: Option<E> = None;
        let read = for_each_block(&mut tx, sensor_key, start, end, |block, range, _| {
            let mut from = range.start;
            while from < range.end {
                let room = max - builder.samples.len();
                let to = range.end.min(from + room);
                builder.extend(block, from..to);
                from = to;
                if builder.samples.len() == max {
                    let full = std::mem::take(&mut builder).finish(&dictionary)?;
                    if let Err(e) = f(full) {
                        failure = Some(e);
                        return Ok(false);
                    }
                }
            }
            Ok(true)
        })
        .await;
        read?;
        if let Some(e) = failure {
            return Err(e);
        }
        if !builder.samples.is_empty() {
            f(builder.finish(&dictionary)?)?;
        }
        tx.commit().await.map_err(StoreError::from)?;
        Ok(())
    }

    /// The samples and channels of a sensor with `start <= time < end`, from one consistent
    /// read: the samples are those of [`Self::telemetry`] in the same order, and the channels
    /// those of [`Self::telemetry_channels`] (one value per sample, `NAN` where absent).
    pub async fn telemetry_with_channels(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<(Vec<TelemetrySample>, Vec<Channel>), StoreError> {
        let batch = self.telemetry_window(sensor_key, start, end).await?;
        Ok((batch.samples, batch.aux.into_channels()))
    }

    /// The auxiliary channels of the samples [`Self::telemetry`] returns for the same
    /// arguments: one [`Channel`] per channel present in the window, in the order the channels
    /// first arrived at the sensor, each with one value per sample in the same (time) order;
    /// a sample lacking the channel holds `f64::NAN` (stored values are always finite). Empty
    /// when no sample of the window has a channel.
    ///
    /// Two separate calls see two snapshots: an ingest between them can change the window.
    /// To get samples and channels that certainly belong together, call
    /// [`Self::telemetry_with_channels`].
    pub async fn telemetry_channels(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<Vec<Channel>, StoreError> {
        Ok(self
            .telemetry_with_channels(sensor_key, start, end)
            .await?
            .1)
    }

    /// Number of samples of a sensor with `start <= time < end`: the sample counts of the
    /// blocks inside the window, plus the samples inside it of the (at most two) blocks it
    /// starts or ends in.
    pub async fn telemetry_count(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
    ) -> Result<i64, StoreError> {
        let (start_ns, end_ns) = (start.unix_ns(), end.unix_ns());
        if end_ns <= start_ns {
            return Ok(0);
        }
        let mut tx = self.begin_read().await?;
        let inside: i64 = query_scalar(
            "SELECT CAST(COALESCE(SUM(samples), 0) AS BIGINT) FROM telemetry_blocks \
             WHERE sensor_key = ? AND first_ns >= ? AND last_ns < ?",
        )
        .bind(sensor_key)
        .bind(start_ns)
        .bind(end_ns)
        .fetch_one(&mut *tx)
        .await?;
        let edges = query(
            "SELECT first_ns, data FROM telemetry_blocks WHERE sensor_key = ? \
             AND first_ns < ? AND last_ns >= ? AND (first_ns < ? OR last_ns >= ?) \
             AND first_ns >= COALESCE((SELECT MAX(first_ns) FROM telemetry_blocks \
             WHERE sensor_key = ? AND first_ns <= ?), ?)",
        )
        .bind(sensor_key)
        .bind(end_ns)
        .bind(start_ns)
        .bind(start_ns)
        .bind(end_ns)
        .bind(sensor_key)
        .bind(start_ns)
        .bind(start_ns)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        let mut count = inside;
        for row in &edges {
            let block = decode_row(sensor_key, row.try_get(0)?, row.try_get(1)?)?;
            let range = window_range(&block, start_ns, end_ns);
            count += i64::try_from(range.len()).unwrap_or(i64::MAX);
        }
        Ok(count)
    }
}
