//! MCAP import: `POST /satellites/{sat}/sensors/{sensor}/telemetry/mcap` with an
//! `application/octet-stream` body, streamed to a temporary file (never held in memory), read
//! with [`crate::telemetry::mcap::read_mcap`] on a blocking thread, and stored in one
//! transaction for all channels. Query: `time_source=header|log` (default header), and
//! `topic=/mag=mag-1` (repeatable) to map several topics to sensors; without it the file's one
//! magnetometer topic goes to the sensor of the path.

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::HeaderMap;
use axum::routing::post;
use axum::{Json, Router};
use futures_util::StreamExt;
use tokio::io::AsyncWriteExt;

use super::{ApiError, AppState, blocking, check_content_length, media_type};
use crate::telemetry::mcap::{
    McapImportReport, McapOptions, TimeSource, TopicMapping, TopicSelection, read_mcap,
};

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new().route(
        "/satellites/{sat}/sensors/{sensor}/telemetry/mcap",
        post(import),
    )
}

fn options(query: &[(String, String)]) -> Result<McapOptions, ApiError> {
    let mut options = McapOptions::default();
    let mut mappings = Vec::new();
    for (key, value) in query {
        match key.as_str() {
            "time_source" => {
                options.time_source = match value.as_str() {
                    "header" => TimeSource::HeaderStamp,
                    "log" => TimeSource::LogTime,
                    other => {
                        return Err(ApiError::BadRequest(format!(
                            "time_source must be header or log, not {other:?}"
                        )));
                    }
                }
            }
            "topic" => mappings.push(
                value
                    .parse::<TopicMapping>()
                    .map_err(|e| ApiError::BadRequest(format!("topic: {e}")))?,
            ),
            other => {
                return Err(ApiError::BadRequest(format!(
                    "unknown query parameter {other:?} (time_source, topic)"
                )));
            }
        }
    }
    if !mappings.is_empty() {
        options.topics = TopicSelection::Map(mappings);
    }
    Ok(options)
}

async fn import(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
    Query(query): Query<Vec<(String, String)>>,
    headers: HeaderMap,
    body: Body,
) -> Result<Json<McapImportReport>, ApiError> {
    state.store.sensor(&sat, &sensor).await?;
    match media_type(&headers).as_deref() {
        Some("application/octet-stream" | "application/x-mcap") => {}
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an MCAP upload is application/octet-stream, not {}",
                other.unwrap_or("(none)")
            )));
        }
    }
    let options = options(&query)?;
    let limit = state.config.max_body_bytes;
    check_content_length(&headers, limit)?;
    let file = tempfile::NamedTempFile::new()
        .map_err(|e| ApiError::Internal(format!("temporary file: {e}")))?;
    let writer = file
        .reopen()
        .map_err(|e| ApiError::Internal(format!("temporary file: {e}")))?;
    let mut writer = tokio::io::BufWriter::new(tokio::fs::File::from_std(writer));
    let mut stream = body.into_data_stream();
    let mut received = 0u64;
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        received += chunk.len() as u64;
        if received > limit {
            return Err(ApiError::PayloadTooLarge(format!(
                "request body exceeds the limit of {limit} bytes"
            )));
        }
        writer
            .write_all(&chunk)
            .await
            .map_err(|e| ApiError::Internal(format!("temporary file: {e}")))?;
    }
    writer
        .flush()
        .await
        .map_err(|e| ApiError::Internal(format!("temporary file: {e}")))?;
    drop(writer);
    let contents = blocking(move || {
        let reader = file.reopen().map(std::io::BufReader::new);
        reader.map(|r| read_mcap(r, &options))
    })
    .await?
    .map_err(|e| ApiError::Internal(format!("temporary file: {e}")))?
    .map_err(|e| ApiError::BadRequest(format!("MCAP: {e}")))?;
    let report = state.store.import_mcap(&sat, &sensor, &contents).await?;
    let stored: u64 = report.channels.iter().map(|c| c.imported as u64).sum();
    state.metrics.add_samples(stored);
    tracing::info!(sensor = %sensor, stored, bytes = received, "MCAP imported");
    Ok(Json(report))
}
