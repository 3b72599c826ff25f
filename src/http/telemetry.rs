//! Telemetry of a sensor: `POST` ingest (CSV, JSON, NDJSON; all or nothing) and `GET` read-back
//! by time window, under `/satellites/{sat}/sensors/{sensor}/telemetry`.
//!
//! CSV and NDJSON bodies are parsed line by line as they arrive, so the text is never held;
//! the parsed samples (32 bytes each) are stored in one transaction once the whole body is
//! valid. A JSON array is held once (bounded by the body limit) and parsed at the end.

use std::fmt::Write as _;

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::ErrorBody;
use super::{
    ApiError, AppState, blocking, check_content_length, media_type, parse_time, read_body,
    too_large,
};
use crate::telemetry::csv::CsvTelemetry;
use crate::telemetry::json::{NdjsonTelemetry, parse_array};
use crate::telemetry::{LineSplitter, TelemetryError, TelemetrySample};
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(routes!(ingest_telemetry, read_telemetry))
}

/// Telemetry as CSV: a header line naming `time`, `bx_nt`, `by_nt`,
/// `bz_nt`, then one sample per line; `time` is RFC 3339, the field in nT.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "time,bx_nt,by_nt,bz_nt\n2026-06-01T00:00:00Z,21000.5,-3200.25,40100\n")]
pub struct TelemetryCsv(pub String);

/// Telemetry as NDJSON: one `SampleView` object per line,
/// `{"time": RFC 3339, "b_nt": [x, y, z]}` with the field in nT; blank lines are skipped.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "{\"time\": \"2026-06-01T00:00:00Z\", \"b_nt\": [21000.5, -3200.25, 40100.0]}\n")]
pub struct TelemetryNdjson(pub String);

/// The answer to an ingest.
#[derive(Debug, Serialize, ToSchema)]
pub struct IngestResponse {
    /// Samples in the request.
    pub received: usize,
    /// Samples newly stored.
    pub stored: usize,
    /// Samples already present (same sensor and instant), not stored again.
    pub duplicates: usize,
    /// Earliest instant in the request, RFC 3339.
    #[schema(format = DateTime)]
    pub first: String,
    /// Latest instant in the request, RFC 3339.
    #[schema(format = DateTime)]
    pub last: String,
}

#[derive(Clone, Copy)]
enum Format {
    Csv,
    Json,
    Ndjson,
}

/// Ingests magnetometer samples of a sensor, all or nothing.
///
/// The whole body is parsed before anything is stored; one bad line or element rejects the
/// request (400, naming the line and field) and stores nothing. A sample at an instant the
/// sensor already has is counted in `duplicates` and not stored again.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/telemetry",
    tag = "telemetry",
    params(
        ("sat" = String, Path, description = "Satellite id."),
        ("sensor" = String, Path, description = "Sensor id."),
    ),
    request_body(
        description = "Samples, raw field in nT in the sensor frame, instants in RFC 3339 (UTC).",
        content(
            (TelemetryCsv = "text/csv"),
            (Vec<SampleView> = "application/json"),
            (TelemetryNdjson = "application/x-ndjson"),
        ),
    ),
    responses(
        (status = 200, description = "Stored: the counts and the time span of the request.", body = IngestResponse),
        (status = 400, description = "Malformed CSV, JSON or NDJSON (the message names the line, element or field).", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/csv`, `application/json` or `application/x-ndjson`.", body = ErrorBody),
        (status = 422, description = "The body holds no samples.", body = ErrorBody),
    )
)]
async fn ingest_telemetry(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
    headers: HeaderMap,
    body: Body,
) -> Result<Json<IngestResponse>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let format = match media_type(&headers).as_deref() {
        Some("text/csv") => Format::Csv,
        Some("application/json") => Format::Json,
        Some("application/x-ndjson" | "application/ndjson") => Format::Ndjson,
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "telemetry must be text/csv, application/json or application/x-ndjson, not {}",
                other.unwrap_or("(none)")
            )));
        }
    };
    let limit = state.config.max_body_bytes;
    check_content_length(&headers, limit)?;
    let samples = match format {
        Format::Csv | Format::Ndjson => read_lines(body, limit, format).await?,
        Format::Json => {
            let bytes = read_body(body, limit).await?;
            blocking(move || parse_array(&bytes))
                .await?
                .map_err(|e| ApiError::BadRequest(e.to_string()))?
        }
    };
    let (Some(first), Some(last)) = (
        samples.iter().map(|s| s.time).min(),
        samples.iter().map(|s| s.time).max(),
    ) else {
        return Err(ApiError::Unprocessable(
            "no samples in the request body".into(),
        ));
    };
    let counts = state.store.insert_telemetry(sensor.key, &samples).await?;
    state.metrics.add_samples(counts.stored as u64);
    tracing::info!(sensor = %sensor.id, stored = counts.stored, duplicates = counts.duplicates, "telemetry ingested");
    Ok(Json(IngestResponse {
        received: counts.received,
        stored: counts.stored,
        duplicates: counts.duplicates,
        first: first.to_rfc3339(),
        last: last.to_rfc3339(),
    }))
}

/// Parses a line-oriented body (CSV or NDJSON) as it streams in.
async fn read_lines(
    body: Body,
    limit: u64,
    format: Format,
) -> Result<Vec<TelemetrySample>, ApiError> {
    let mut stream = body.into_data_stream();
    let mut splitter = LineSplitter::new();
    let mut csv = CsvTelemetry::new();
    let mut ndjson = NdjsonTelemetry;
    let mut samples = Vec::new();
    let mut received = 0u64;
    let mut on_line = |line: usize, text: &str| -> Result<(), TelemetryError> {
        let sample = match format {
            Format::Csv => csv.line(line, text)?,
            _ => ndjson.line(line, text)?,
        };
        samples.extend(sample);
        Ok(())
    };
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        received += chunk.len() as u64;
        if received > limit {
            return Err(too_large(limit));
        }
        splitter
            .push(&chunk, &mut on_line)
            .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    }
    splitter
        .finish(&mut on_line)
        .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    if matches!(format, Format::Csv) && !csv.has_header() {
        return Err(ApiError::BadRequest(
            "empty body: expected a CSV header time,bx_nt,by_nt,bz_nt".into(),
        ));
    }
    Ok(samples)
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
    /// `json` (default) or `csv`; without it, `Accept: text/csv` selects CSV.
    #[param(pattern = "^(json|csv)$")]
    pub format: Option<String>,
}

/// One sample in JSON (the element of a JSON ingest and of the JSON read-back).
#[derive(Debug, Serialize, ToSchema)]
pub struct SampleView {
    /// RFC 3339 instant (UTC).
    #[schema(format = DateTime, example = "2026-06-01T00:00:00Z")]
    pub time: String,
    /// Raw field `[x, y, z]` in the sensor frame, nT.
    #[schema(min_items = 3, max_items = 3, example = json!([21000.5, -3200.25, 40100.0]))]
    pub b_nt: [f64; 3],
}

/// Reads back the stored samples of a sensor in a time window, in time order.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/telemetry",
    tag = "telemetry",
    params(
        ("sat" = String, Path, description = "Satellite id."),
        ("sensor" = String, Path, description = "Sensor id."),
        WindowQuery,
    ),
    responses(
        (status = 200, description = "The samples with `start <= time < end`, in time order.", content(
            (Vec<SampleView> = "application/json"),
            (TelemetryCsv = "text/csv"),
        )),
        (status = 400, description = "`start` or `end` is not RFC 3339, or `format` is not `json` or `csv`.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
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
    let wants_csv = match q.format.as_deref() {
        Some("csv") => true,
        Some("json") => false,
        Some(other) => {
            return Err(ApiError::BadRequest(format!(
                "format must be csv or json, not {other:?}"
            )));
        }
        None => headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.contains("text/csv")),
    };
    let samples = state.store.telemetry(sensor.key, start, end).await?;
    if wants_csv {
        let mut text = String::with_capacity(samples.len() * 64 + 32);
        text.push_str("time,bx_nt,by_nt,bz_nt\n");
        for s in &samples {
            let _ = writeln!(text, "{},{},{},{}", s.time, s.b_nt[0], s.b_nt[1], s.b_nt[2]);
        }
        return Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], text).into_response());
    }
    let view: Vec<SampleView> = samples
        .iter()
        .map(|s| SampleView {
            time: s.time.to_rfc3339(),
            b_nt: s.b_nt,
        })
        .collect();
    Ok(Json(view).into_response())
}
