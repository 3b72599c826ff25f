//! One page of a sensor's telemetry for a streamed read-back: the stored blocks of the page,
//! read in one snapshot and kept compressed (about 12 bytes a sample), then decoded one block
//! at a time as the response is written.
//!
//! The read first surveys the page: how many samples it holds (at most the limit), which
//! channels appear in it, and whether the window holds more. That is all a response needs
//! before its first byte (the CSV header, `X-Next-Start`). The connection goes back to the
//! pool before the body is written, so a slow client holds no database connection and no
//! read snapshot; the page's memory is its compressed blocks plus one decoded block.

use std::ops::Range;

use super::telemetry_aux::Dictionary;
use super::telemetry_blocks::decode_row;
use super::telemetry_read::{BatchBuilder, for_each_block};
use super::{Store, StoreError};
use crate::telemetry::TelemetryBatch;
use crate::time::Epoch;

/// A stored block of the page and the range of its samples inside the page.
#[derive(Debug)]
struct PageBlock {
    first_ns: i64,
    data: Vec<u8>,
    range: Range<usize>,
}

/// One page of telemetry, surveyed and ready to be decoded block by block.
#[derive(Debug)]
pub struct TelemetryPage {
    sensor_key: i64,
    blocks: Vec<PageBlock>,
    dictionary: Dictionary,
    samples: usize,
    channels: Vec<String>,
    next_start: Option<Epoch>,
}

impl TelemetryPage {
    /// The channels with at least one value in the page, in the order they first arrived at
    /// the sensor (the columns of a CSV page).
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// Where the next page starts (1 ns after this page's last sample) when the window holds
    /// more samples than this page; `None` when the page ends the window.
    pub fn next_start(&self) -> Option<Epoch> {
        self.next_start
    }

    /// The page as consecutive batches, one per stored block, in time order. A batch's `aux`
    /// holds the channels present in that batch (a subset of [`Self::channels`], in the same
    /// order). The blocks decoded once already, so an error here means the stored bytes
    /// changed under the page: it is reported, never a panic.
    pub fn batches(self) -> impl Iterator<Item = Result<TelemetryBatch, StoreError>> + Send {
        let Self {
            sensor_key,
            blocks,
            dictionary,
            ..
        } = self;
        blocks.into_iter().map(move |b| {
            let block = decode_row(sensor_key, b.first_ns, &b.data)?;
            let mut batch = BatchBuilder::default();
            batch.extend(&block, b.range);
            batch.finish(&dictionary)
        })
    }
}

impl Store {
    /// Reads the page of at most `limit` samples (at least 1) of a sensor with
    /// `start <= time < end`, in one consistent read, for a streamed read-back: the blocks stay
    /// compressed until [`TelemetryPage::batches`] decodes them.
    pub async fn telemetry_page_blocks(
        &self,
        sensor_key: i64,
        start: Epoch,
        end: Epoch,
        limit: u64,
    ) -> Result<TelemetryPage, StoreError> {
        let limit = usize::try_from(limit.max(1)).unwrap_or(usize::MAX);
        let (start_ns, end_ns) = (start.unix_ns(), end.unix_ns());
        let mut page = TelemetryPage {
            sensor_key,
            blocks: Vec::new(),
            dictionary: Dictionary::default(),
            samples: 0,
            channels: Vec::new(),
            next_start: None,
        };
        if end_ns <= start_ns {
            return Ok(page);
        }
        let mut tx = self.begin_read().await?;
        let mut channel_ids: Vec<u16> = Vec::new();
        let mut last: Option<Epoch> = None;
        for_each_block(&mut tx, sensor_key, start, end, |block, range, data| {
            if page.samples == limit {
                // The window goes on past a full page.
                page.next_start = last.and_then(|t| t.checked_add_ns(1));
                return Ok(false);
            }
            let take = range.start
                ..range
                    .end
                    .min(range.start.saturating_add(limit - page.samples));
            for c in &block.channels {
                let present = c
                    .values
                    .get(take.clone())
                    .is_some_and(|v| v.iter().any(|x| !x.is_nan()));
                if present && !channel_ids.contains(&c.id) {
                    channel_ids.push(c.id);
                }
            }
            page.samples += take.len();
            last = block.samples.get(take.end - 1).map(|s| s.time);
            if take.end < range.end {
                page.next_start = last.and_then(|t| t.checked_add_ns(1));
            }
            page.blocks.push(PageBlock {
                first_ns: block.samples.first().map_or(start_ns, |s| s.time.unix_ns()),
                data: data.to_vec(),
                range: take,
            });
            Ok(page.next_start.is_none())
        })
        .await?;
        if !channel_ids.is_empty() {
            page.dictionary = Dictionary::load(&mut tx, sensor_key).await?;
            channel_ids.sort_unstable();
            page.channels = channel_ids
                .iter()
                .map(|id| {
                    page.dictionary
                        .name(*id)
                        .map(str::to_string)
                        .ok_or_else(|| {
                            StoreError::Corrupt(format!("telemetry channel id {id} has no name"))
                        })
                })
                .collect::<Result<_, _>>()?;
        }
        tx.commit().await?;
        Ok(page)
    }
}
