//! The read-back of a sensor's telemetry: `GET /satellites/{sat}/sensors/{sensor}/telemetry`,
//! one page of a time window as CSV, a JSON array or NDJSON, streamed from the stored blocks.
//!
//! The page is read in one snapshot with its blocks kept compressed
//! ([`crate::store::TelemetryPage`]); the status, the CSV header and `X-Next-Start` come from
//! that survey, then the body is written one block (at most 4096 samples) at a time. A
//! page's memory is its compressed blocks plus one rendered block, whatever the limit.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use axum::body::{Body, Bytes};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, header};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::telemetry::{SampleView, TelemetryCsv, TelemetryNdjson};
use super::{ApiError, AppState, parse_time};
use crate::store::{Role, StoreError, TelemetryPage};
use crate::telemetry::TelemetryBatch;
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Viewer, routes!(read_telemetry)))
}

/// Query of the read-back.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct WindowQuery {
    /// Window start, RFC 3339 (inclusive; default: the beginning).
    #[param(format = DateTime)]
    pub start: Option<String>,
    /// Window end, RFC 3339 (exclusive; default: the end of time).
    #[param(format = DateTime)]
    pub end: Option<String>,
    /// `json` (default), `csv` or `ndjson`; without it, `Accept: text/csv` selects CSV and
    /// `Accept: application/x-ndjson` NDJSON.
    #[param(pattern = "^(json|csv|ndjson)$")]
    pub format: Option<String>,
    /// At most this many samples (default and maximum: the service's `--max-readback-samples`,
    /// 100 000 unless configured). When more remain in the window, the answer carries
    /// `X-Next-Start`: pass it as `start` to read the next page.
    #[param(minimum = 1)]
    pub limit: Option<u64>,
}

/// The body format of a read-back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    /// One JSON array of [`SampleView`].
    Json,
    /// A header line, then one sample per line.
    Csv,
    /// One [`SampleView`] per line.
    Ndjson,
}

impl Format {
    /// The format asked for by `format`, else by `Accept`, else JSON.
    fn select(format: Option<&str>, headers: &HeaderMap) -> Result<Self, ApiError> {
        match format {
            Some("csv") => Ok(Self::Csv),
            Some("json") => Ok(Self::Json),
            Some("ndjson") => Ok(Self::Ndjson),
            Some(other) => Err(ApiError::BadRequest(format!(
                "format must be csv, json or ndjson, not {other:?}"
            ))),
            None => {
                let accept = headers
                    .get(header::ACCEPT)
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("");
                Ok(if accept.contains("text/csv") {
                    Self::Csv
                } else if accept.contains("ndjson") {
                    Self::Ndjson
                } else {
                    Self::Json
                })
            }
        }
    }

    fn content_type(self) -> &'static str {
        match self {
            Self::Json => "application/json",
            Self::Csv => "text/csv; charset=utf-8",
            Self::Ndjson => "application/x-ndjson",
        }
    }
}

/// Reads back the stored samples of a sensor in a time window, in time order.
///
/// The body is streamed from the stored blocks, so its length is not announced; the page,
/// its channels and `X-Next-Start` are fixed by one consistent read before the first byte.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/telemetry",
    tag = "telemetry",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        WindowQuery,
    ),
    responses(
        (status = 200, description = "The first `limit` samples with `start <= time < end`, in time order. CSV has a column per channel present in the page (empty where a sample lacks it); JSON and NDJSON give `aux` on the samples that have channels.", content(
            (Vec<SampleView> = "application/json"),
            (TelemetryCsv = "text/csv"),
            (TelemetryNdjson = "application/x-ndjson"),
        ), headers(
            ("X-Next-Start" = String, description = "Present when the window holds more samples than this page: the `start` (RFC 3339) of the next page, 1 ns after the last sample of this one."),
        )),
        (status = 400, description = "`start` or `end` is not RFC 3339, `format` is not `json`, `csv` or `ndjson`, or `limit` is not a positive integer.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 422, description = "`start` is after `end`, or `limit` is above the service's maximum.", body = ErrorBody),
    )
)]
async fn read_telemetry(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
    Query(q): Query<WindowQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let start = q
        .start
        .as_deref()
        .map(|v| parse_time("start", v))
        .transpose()?
        .unwrap_or(Epoch::from_unix_ns(i64::MIN));
    let end = q
        .end
        .as_deref()
        .map(|v| parse_time("end", v))
        .transpose()?
        .unwrap_or(Epoch::from_unix_ns(i64::MAX));
    let format = Format::select(q.format.as_deref(), &headers)?;
    if start > end {
        return Err(ApiError::Unprocessable(format!(
            "start {start} is after end {end}"
        )));
    }
    let limit = page_limit(q.limit, state.config.max_readback_samples)?;
    let page = state
        .store
        .telemetry_page_blocks(sensor.key, start, end, limit)
        .await?;
    let next_start = page.next_start().map(Epoch::to_rfc3339);
    let mut response = (
        [(header::CONTENT_TYPE, format.content_type())],
        Body::from_stream(body_stream(page, format)),
    )
        .into_response();
    if let Some(next) = next_start.and_then(|n| HeaderValue::from_str(&n).ok()) {
        response
            .headers_mut()
            .insert(HeaderName::from_static("x-next-start"), next);
    }
    Ok(response)
}

/// The page size: `limit` when given (at least 1, at most `max`), else `max`.
fn page_limit(limit: Option<u64>, max: u64) -> Result<u64, ApiError> {
    match limit {
        None => Ok(max),
        Some(0) => Err(ApiError::BadRequest("limit must be at least 1".into())),
        Some(l) if l > max => Err(ApiError::Unprocessable(format!(
            "limit {l} is above this service's maximum of {max} samples per read-back"
        ))),
        Some(l) => Ok(l),
    }
}

/// The body: the opening (CSV header, `[`), one piece per stored block, the closing (`]`).
fn body_stream(
    page: TelemetryPage,
    format: Format,
) -> impl futures_util::Stream<Item = Result<Bytes, StoreError>> + Send {
    let channels = page.channels().to_vec();
    let opening = match format {
        Format::Csv => csv_header(&channels),
        Format::Json => "[".to_string(),
        Format::Ndjson => String::new(),
    };
    let closing = (format == Format::Json).then(|| Ok(Bytes::from_static(b"]")));
    let mut first = true;
    let pieces = futures_util::stream::iter(page.batches()).map(move |batch| {
        let batch = batch?;
        let text = match format {
            Format::Csv => csv_rows(&batch, &channels),
            Format::Json | Format::Ndjson => json_rows(&batch, format, &mut first),
        };
        Ok(Bytes::from(text))
    });
    futures_util::stream::once(async move { Ok(Bytes::from(opening)) })
        .chain(pieces)
        .chain(futures_util::stream::iter(closing))
}

/// The CSV header: the vector columns, then the page's channels.
fn csv_header(channels: &[String]) -> String {
    let mut text = String::from("time,bx_nt,by_nt,bz_nt");
    for name in channels {
        text.push(',');
        text.push_str(name);
    }
    text.push('\n');
    text
}

/// The CSV lines of a batch, a cell per page channel (empty where the sample lacks it).
fn csv_rows(batch: &TelemetryBatch, channels: &[String]) -> String {
    let (samples, aux) = (&batch.samples, batch.aux.channels());
    // The batch's column of each page channel, if the batch has it.
    let columns: Vec<Option<&[f64]>> = channels
        .iter()
        .map(|name| {
            aux.iter()
                .find(|c| &c.name == name)
                .map(|c| c.values.as_slice())
        })
        .collect();
    let mut text = String::with_capacity(samples.len() * (64 + 16 * channels.len()));
    for (k, s) in samples.iter().enumerate() {
        let _ = write!(text, "{},{},{},{}", s.time, s.b_nt[0], s.b_nt[1], s.b_nt[2]);
        for column in &columns {
            text.push(',');
            if let Some(v) = column.and_then(|c| c.get(k)).filter(|v| !v.is_nan()) {
                let _ = write!(text, "{v}");
            }
        }
        text.push('\n');
    }
    text
}

/// The JSON elements of a batch: comma-separated array members (`first` is whether none
/// was written yet) or NDJSON lines.
fn json_rows(batch: &TelemetryBatch, format: Format, first: &mut bool) -> String {
    let mut text = String::with_capacity(batch.samples.len() * 96);
    for (k, s) in batch.samples.iter().enumerate() {
        let channels: BTreeMap<String, f64> =
            batch.aux.row(k).map(|(n, v)| (n.to_string(), v)).collect();
        let view = SampleView {
            time: s.time.to_rfc3339(),
            b_nt: s.b_nt,
            aux: (!channels.is_empty()).then_some(channels),
        };
        if format == Format::Json && !std::mem::take(first) {
            text.push(',');
        }
        // A SampleView holds only strings and finite numbers: serializing it cannot fail.
        if let Ok(json) = serde_json::to_string(&view) {
            text.push_str(&json);
        }
        if format == Format::Ndjson {
            text.push('\n');
        }
    }
    text
}
