//! Telemetry of a sensor: `POST` ingest (CSV, JSON, NDJSON; all or nothing) and `GET` read-back
//! by time window, under `/satellites/{sat}/sensors/{sensor}/telemetry`.
//!
//! CSV and NDJSON bodies are parsed line by line as they arrive, so the text is never held;
//! the parsed samples (32 bytes each) are stored in one transaction once the whole body is
//! valid. A JSON array is held once (bounded by the body limit) and parsed at the end.

use std::fmt::Write as _;

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::{Json, Router};
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};

use super::{ApiError, AppState, blocking, check_content_length, media_type, parse_time};
use crate::telemetry::csv::CsvTelemetry;
use crate::telemetry::json::{NdjsonTelemetry, parse_array};
use crate::telemetry::{LineSplitter, TelemetryError, TelemetrySample};
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new().route(
        "/satellites/{sat}/sensors/{sensor}/telemetry",
        post(ingest).get(read_back),
    )
}

/// The answer to an ingest.
#[derive(Debug, Serialize)]
pub struct IngestResponse {
    /// Samples in the request.
    pub received: usize,
    /// Samples newly stored.
    pub stored: usize,
    /// Samples already present (same sensor and instant), not stored again.
    pub duplicates: usize,
    /// Earliest instant in the request.
    pub first: String,
    /// Latest instant in the request.
    pub last: String,
}

#[derive(Clone, Copy)]
enum Format {
    Csv,
    Json,
    Ndjson,
}

async fn ingest(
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
            let bytes = collect(body, limit).await?;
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

fn too_large(limit: u64) -> ApiError {
    ApiError::PayloadTooLarge(format!("request body exceeds the limit of {limit} bytes"))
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

/// Collects a body up to `limit` bytes.
async fn collect(body: Body, limit: u64) -> Result<Vec<u8>, ApiError> {
    let mut stream = body.into_data_stream();
    let mut out = Vec::new();
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        if (out.len() + chunk.len()) as u64 > limit {
            return Err(too_large(limit));
        }
        out.extend_from_slice(&chunk);
    }
    Ok(out)
}

/// Query of the read-back.
#[derive(Debug, Deserialize)]
pub struct WindowQuery {
    /// Window start, RFC 3339 (inclusive; default: the beginning).
    pub start: Option<String>,
    /// Window end, RFC 3339 (exclusive; default: the end of time).
    pub end: Option<String>,
    /// `json` (default) or `csv`; `Accept: text/csv` also selects CSV.
    pub format: Option<String>,
}

/// One sample in JSON.
#[derive(Debug, Serialize)]
pub struct SampleView {
    /// RFC 3339 instant.
    pub time: String,
    /// Raw field, nT.
    pub b_nt: [f64; 3],
}

async fn read_back(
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
