//! MCAP import: `POST /satellites/{sat}/sensors/{sensor}/telemetry/mcap` with an
//! `application/octet-stream` body, streamed to a temporary file (never held in memory), read
//! with [`crate::telemetry::mcap::read_mcap`] on a blocking thread, and stored in one
//! transaction for all channels. Query: `time_source=header|log` (default header), and
//! `topic=/mag=mag-1` (repeatable) to map several topics to sensors; without it the file's one
//! magnetometer topic goes to the sensor of the path. `aux=/temp=temp_c` or
//! `aux=/hk:coil_a=coil_a` (repeatable) reads auxiliary channels, joined within
//! `aux_tolerance_s` (default 1 s).

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::HeaderMap;
use futures_util::StreamExt;
use tokio::io::AsyncWriteExt;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate, blocking, check_content_length, media_type, too_large};
use crate::store::Role;
use crate::telemetry::mcap::{
    AuxMapping, McapImportReport, McapOptions, TimeSource, TopicMapping, TopicSelection,
    parse_tolerance_s, read_mcap,
};

/// The body of an MCAP import: the bytes of an MCAP file, chunked or not,
/// lz4-, zstd- or un-compressed, with or without a summary section.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(utoipa::ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct McapFile(pub Vec<u8>);

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Operator, routes!(import_mcap)))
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
            "aux" => options.aux.push(
                value
                    .parse::<AuxMapping>()
                    .map_err(|e| ApiError::BadRequest(format!("aux: {e}")))?,
            ),
            "aux_tolerance_s" => {
                options.aux_tolerance_ns = parse_tolerance_s(value)
                    .map_err(|e| ApiError::BadRequest(format!("aux_tolerance_s: {e}")))?;
            }
            other => {
                return Err(ApiError::BadRequest(format!(
                    "unknown query parameter {other:?} (time_source, topic, aux, aux_tolerance_s)"
                )));
            }
        }
    }
    if !mappings.is_empty() {
        options.topics = TopicSelection::Map(mappings);
    }
    Ok(options)
}

/// Imports the magnetometer channels of an MCAP recording, all or nothing.
///
/// Recognised channels: CDR `sensor_msgs/msg/MagneticField` (ROS 2; tesla converted to nT)
/// and JSON messages carrying a time and a field; every other channel is reported as skipped
/// with the reason. All samples of all channels are stored in one transaction.
///
/// Auxiliary channels (`aux`): a `sensor_msgs/msg/Temperature` topic (CDR; °C) or a numeric
/// member of every message of a JSON topic, stored as a named channel of every imported
/// magnetometer sample: the value of the source's message nearest in time, if it is within
/// `aux_tolerance_s`; otherwise the sample lacks the channel, and the report counts it in the
/// channel's `unmatched`.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/telemetry/mcap",
    tag = "telemetry",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id: where the file's one magnetometer topic goes when no `topic` is given."),
        ("time_source" = Option<String>, Query, pattern = "^(header|log)$", description = "`header` (default): the time each message carries (ROS `header.stamp`, JSON time); `log`: the MCAP log time."),
        ("topic" = Option<Vec<String>>, Query, explode, description = "Repeatable `TOPIC=SENSOR` mapping, e.g. `/mag=mag-1`: import these topics into these sensors of the satellite (all must exist)."),
        ("aux" = Option<Vec<String>>, Query, explode, description = "Repeatable auxiliary channel: `TOPIC=CHANNEL` for a CDR `sensor_msgs/msg/Temperature` topic (°C), `TOPIC:FIELD=CHANNEL` for a numeric member of a JSON topic (`a.b` for a nested one), e.g. `/hk/temp=temp_c`."),
        ("aux_tolerance_s" = Option<f64>, Query, minimum = 0, maximum = 86400, description = "Join tolerance, s (default 1): a sample gets an auxiliary value when a message of the source is at most this far in time."),
    ),
    request_body(
        description = "An MCAP file (chunked or not; lz4, zstd or uncompressed); `application/x-mcap` is accepted too.",
        content((McapFile = "application/octet-stream")),
    ),
    responses(
        (status = 200, description = "Imported: per channel, messages, samples stored and duplicates, or why it was skipped.", body = McapImportReport),
        (status = 400, description = "A malformed MCAP file, a bad CRC, a magnetometer or auxiliary message that does not decode, no magnetometer channel, an auxiliary topic missing or of the wrong kind, or a bad query parameter (the message starts with `MCAP:` for file errors).", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor (the path's, or one named by `topic`).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `application/octet-stream` (or `application/x-mcap`).", body = ErrorBody),
    )
)]
async fn import_mcap(
    State(state): State<AppState>,
    Gate(gate): Gate,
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
            return Err(too_large(limit));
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
    let store = state.store.gated(&gate);
    let (sat_id, sensor_id) = (sat.clone(), sensor.clone());
    let report =
        super::write(async move { store.import_mcap(&sat_id, &sensor_id, &contents).await })
            .await?;
    let stored: u64 = report.channels.iter().map(|c| c.imported as u64).sum();
    state.metrics.add_samples(stored);
    tracing::info!(sensor = %sensor, stored, bytes = received, "MCAP imported");
    Ok(Json(report))
}
