//! Telemetry ingest of a sensor: `POST /satellites/{sat}/sensors/{sensor}/telemetry` (CSV,
//! JSON, NDJSON; all or nothing). The read-back of the same path is [`super::telemetry_read`].
//!
//! CSV and NDJSON bodies are parsed as they arrive, so the text is never held whole. A CSV
//! body is cut into pieces of about 1 MiB of whole lines, parsed on the blocking pool while
//! the rest arrives (at most a few pieces in flight) and put together in order, so the result
//! and the first error by line are those of reading it line by line. NDJSON is read line by
//! line. The parsed samples (32 bytes each, plus 8 bytes per auxiliary channel) are sorted,
//! deduplicated and encoded on the blocking pool, then stored in one transaction once the
//! whole body is valid. A JSON array is held once (bounded by the body limit) and parsed at the
//! end.
//!
//! Auxiliary channels: CSV columns beyond `time,bx_nt,by_nt,bz_nt`, the `aux` object of a JSON
//! or NDJSON sample. They are read back the same way (an empty CSV cell, or no member, where a
//! sample lacks a channel others in the page have).

use std::collections::{BTreeMap, VecDeque};

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use futures_util::StreamExt;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{
    ApiError, AppState, Gate, blocking, check_content_length, media_type, read_body, too_large,
};
use crate::store::Role;
use crate::task::BlockingError;
use crate::telemetry::csv_chunks::{CsvChunk, CsvIngest, CsvPiece};
use crate::telemetry::json::{NdjsonTelemetry, parse_array};
use crate::telemetry::{LineSplitter, TelemetryBatch, TelemetryError};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Operator, routes!(ingest_telemetry)))
}

/// Telemetry as CSV: a header line naming `time`, `bx_nt`, `by_nt`,
/// `bz_nt`, then one sample per line; `time` is RFC 3339, the field in nT.
/// Every other column is an auxiliary channel named by its header (a letter or `_`, then
/// letters, digits, `_`, `.`, `-`; at most 64 bytes and 64 channels): a finite number, or an
/// empty cell where the sample lacks the channel.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "time,bx_nt,by_nt,bz_nt,temp_c\n2026-06-01T00:00:00Z,21000.5,-3200.25,40100,21.5\n")]
pub struct TelemetryCsv(pub String);

/// Telemetry as NDJSON: one `SampleView` object per line,
/// `{"time": RFC 3339, "b_nt": [x, y, z], "aux": {...}}` with the field in nT and `aux`
/// optional; blank lines are skipped.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "{\"time\": \"2026-06-01T00:00:00Z\", \"b_nt\": [21000.5, -3200.25, 40100.0], \"aux\": {\"temp_c\": 21.5}}\n")]
pub struct TelemetryNdjson(pub String);

/// The answer to an ingest.
#[derive(Debug, Serialize, ToSchema)]
pub struct IngestResponse {
    /// Samples in the request.
    pub received: usize,
    /// Samples newly stored.
    pub stored: usize,
    /// Samples not stored because the sensor already had (or the request repeated) the instant
    /// with the same field values.
    pub duplicates: usize,
    /// Samples not stored because the sensor already had (or the request repeated) the instant
    /// with different field values: the first stored value is kept.
    pub conflicts: usize,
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
/// request (400, naming the line and field, or the line and channel) and stores nothing.
/// Auxiliary channels (CSV: the columns beyond `time,bx_nt,by_nt,bz_nt`; JSON and NDJSON:
/// `aux`) are stored with the samples; a channel value must be a finite number. A sample at an instant the
/// sensor already has (or that the request repeats) is not stored again: it is counted in
/// `duplicates` when its values (field and channels) are the stored ones, in `conflicts` when
/// they differ (the first stored sample is kept). The answer tells the truth about the commit: 200 means everything
/// counted as stored is stored, and an error (408 timeout, 507 storage full, …) means nothing is.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/telemetry",
    tag = "telemetry",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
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
        (status = 400, description = "Malformed CSV, JSON or NDJSON (the message names the line, element or field, or the line and channel).", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 409, description = "The sensor cannot take a new channel (it has 65 535).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/csv`, `application/json` or `application/x-ndjson`.", body = ErrorBody),
        (status = 422, description = "The body holds no samples.", body = ErrorBody),
    )
)]
async fn ingest_telemetry(
    State(state): State<AppState>,
    Gate(gate): Gate,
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
    let TelemetryBatch { samples, aux } = match format {
        Format::Csv => read_csv(body, limit).await?,
        Format::Ndjson => read_ndjson(body, limit).await?,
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
    let store = state.store.gated(&gate);
    let key = sensor.key;
    let batch = TelemetryBatch { samples, aux };
    let counts =
        super::write(async move { store.insert_telemetry_batch(key, batch).await }).await?;
    state.metrics.add_samples(counts.stored as u64);
    tracing::info!(sensor = %sensor.id, stored = counts.stored, duplicates = counts.duplicates, conflicts = counts.conflicts, "telemetry ingested");
    Ok(Json(IngestResponse {
        received: counts.received,
        stored: counts.stored,
        duplicates: counts.duplicates,
        conflicts: counts.conflicts,
        first: first.to_rfc3339(),
        last: last.to_rfc3339(),
    }))
}

/// Pieces of a CSV body parsed at once on the blocking pool (two cores: two parse while a
/// third arrives); the oldest is awaited before another is handed out, which bounds the text
/// held to about this many pieces of
/// [`PIECE_BYTES`](crate::telemetry::csv_chunks::PIECE_BYTES).
const CSV_PIECES_IN_FLIGHT: usize = 3;

/// A piece of a CSV body being parsed on the ingest threads.
type Parsing = crate::task::IngestTask<Result<CsvChunk, TelemetryError>>;

/// Takes the result of the oldest piece in flight (the order they were cut in).
async fn accept_oldest(
    ingest: &mut CsvIngest,
    in_flight: &mut VecDeque<Parsing>,
) -> Result<(), ApiError> {
    let Some(task) = in_flight.pop_front() else {
        return Ok(());
    };
    let parsed = task.join().await.map_err(|e| {
        ApiError::from(match e {
            BlockingError::Panicked(m) => {
                BlockingError::Panicked(format!("parsing a CSV piece: {m}"))
            }
            cancelled => cancelled,
        })
    })?;
    ingest
        .accept(parsed)
        .map_err(|e| ApiError::BadRequest(e.to_string()))
}

/// Parses a CSV body as it streams in: the lines up to the header here, then pieces of about
/// [`PIECE_BYTES`](crate::telemetry::csv_chunks::PIECE_BYTES) of whole lines on the blocking pool, in parallel with the arrival of the
/// rest, put together in order (`magcal_core::telemetry::csv_chunks`). The answer is the one
/// the line-by-line reader gives: the same samples, or the first error by line.
async fn read_csv(body: Body, limit: u64) -> Result<TelemetryBatch, ApiError> {
    let mut stream = body.into_data_stream();
    let mut ingest = CsvIngest::default();
    let mut in_flight: VecDeque<Parsing> = VecDeque::new();
    let mut received = 0u64;
    let mut ended = false;
    let bad = |e: TelemetryError| ApiError::BadRequest(e.to_string());
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        received += chunk.len() as u64;
        if received > limit {
            // A bad line that arrived before the limit was passed is the answer, as when
            // every line is parsed on arrival.
            in_flight.extend(ingest.flush().map(spawn_piece));
            while !in_flight.is_empty() {
                accept_oldest(&mut ingest, &mut in_flight).await?;
            }
            return Err(too_large(limit));
        }
        let piece = match ingest.push(&chunk) {
            Ok(piece) => piece,
            Err(e) => {
                // Read the rest before answering: a server that closes with unread bytes makes
                // the kernel reset the connection, and the client may never see the 400.
                super::discard_rest(&mut stream, limit.saturating_sub(received)).await;
                return Err(bad(e));
            }
        };
        let Some(piece) = piece else { continue };
        ended = piece.ends_input();
        in_flight.push_back(spawn_piece(piece));
        // Take what is done (an error ends the request early), and wait for the oldest when
        // too many are in flight or when the input ends here.
        loop {
            let done = in_flight.front().is_some_and(|t| t.is_finished());
            if in_flight.is_empty() || !(ended || done || in_flight.len() > CSV_PIECES_IN_FLIGHT) {
                break;
            }
            if let Err(e) = accept_oldest(&mut ingest, &mut in_flight).await {
                super::discard_rest(&mut stream, limit.saturating_sub(received)).await;
                return Err(e);
            }
        }
        if ended {
            break;
        }
    }
    if !ended {
        in_flight.extend(ingest.finish().map_err(bad)?.map(spawn_piece));
    }
    while !in_flight.is_empty() {
        accept_oldest(&mut ingest, &mut in_flight).await?;
    }
    if !ingest.has_header() {
        return Err(ApiError::BadRequest(
            "empty body: expected a CSV header time,bx_nt,by_nt,bz_nt".into(),
        ));
    }
    ingest.into_batch().map_err(bad)
}

/// Starts parsing a piece on the ingest threads (at a lower priority than requests).
fn spawn_piece(piece: CsvPiece) -> Parsing {
    crate::task::spawn_ingest(move || piece.parse())
}

/// Parses an NDJSON body line by line as it streams in.
async fn read_ndjson(body: Body, limit: u64) -> Result<TelemetryBatch, ApiError> {
    let mut stream = body.into_data_stream();
    let mut splitter = LineSplitter::new();
    let mut ndjson = NdjsonTelemetry::new();
    let mut samples = Vec::new();
    let mut received = 0u64;
    let mut on_line = |line: usize, text: &str| -> Result<(), TelemetryError> {
        samples.extend(ndjson.line(line, text)?);
        Ok(())
    };
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        received += chunk.len() as u64;
        if received > limit {
            return Err(too_large(limit));
        }
        if let Err(e) = splitter.push(&chunk, &mut on_line) {
            // Read the rest before answering: a server that closes with unread bytes makes the
            // kernel reset the connection, and the client may never see the 400.
            super::discard_rest(&mut stream, limit.saturating_sub(received)).await;
            return Err(ApiError::BadRequest(e.to_string()));
        }
    }
    splitter
        .finish(&mut on_line)
        .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    Ok(TelemetryBatch {
        samples,
        aux: ndjson.into_aux(),
    })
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
    /// Auxiliary channels of the sample, by name: finite numbers in the channel's unit
    /// (absent: the sample has none; a channel the sample lacks has no member).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(example = json!({"temp_c": 21.5}))]
    pub aux: Option<BTreeMap<String, f64>>,
}
