//! Attitude histories of a satellite: `POST /satellites/{sat}/attitude` (a CCSDS AEM in KVN
//! form, the attitude CSV `time,qw,qx,qy,qz` with `?frame=`, or one attitude topic of an MCAP
//! recording with `?topic=&frame=`), `GET` to list them.
//!
//! An MCAP topic (`geometry_msgs/msg/QuaternionStamped` or the orientation of
//! `sensor_msgs/msg/Imu`, [`crate::telemetry::mcap::attitude`]) is stored as the attitude CSV
//! of its records (instants to the nanosecond, quaternions in shortest round-trip digits, so
//! nothing is lost), kind `csv`: the SHA-256 a version records is that of this CSV.
//!
//! As for ephemerides ([`super::ephemerides`]): the text is parsed in full before anything is
//! stored (an error names the line), so a stored history is known to be usable, and its usable
//! span is stored beside it for the vector jobs' coverage search; one statement stores it.

use std::collections::HashMap;

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate, blocking, check_content_length, media_type, read_body};
use crate::attitude::{AttitudeHistory, AttitudeKind, aem, csv, supported_frame};
use crate::orbit::Frame;
use crate::store::Role;
use crate::store::{AttitudeRecordStored, AttitudeUploadKind, NewAttitude};
use crate::telemetry::mcap::TimeSource;
use crate::telemetry::mcap::attitude::{AttitudeMcapOptions, read_mcap_attitude};
use crate::time::Epoch;
use crate::timescale::TaiInstant;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_attitudes)))
        .routes(auth::role(Role::Operator, routes!(upload_attitude)))
}

/// An attitude history as `text/plain`: a CCSDS AEM in KVN form (recognised by
/// `CCSDS_AEM_VERS`; versions 1.0 and 2.0, quaternion attitude types, both `ATTITUDE_DIR`
/// values, several segments), or an attitude CSV (recognised by a header naming `qw`).
// Documentation type (never built): the schema of a body the handler reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct AemText(pub String);

/// An attitude CSV as `text/csv`: a header naming `time` (RFC 3339 UTC) and `qw,qx,qy,qz`
/// (the reference → body quaternion, scalar first, `v_body = A(q) v_ref`), one record per
/// line, times strictly increasing, in the frame given by `?frame=`; other columns ignored.
// Documentation type (never built): the schema of a body the handler reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "time,qw,qx,qy,qz\n2026-06-01T00:00:00Z,1,0,0,0\n")]
pub struct AttitudeCsv(pub String);

/// An MCAP recording as `application/octet-stream`, its attitude on the topic `?topic=`.
// Documentation type (never built): the schema of a body the handler reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct AttitudeMcap(pub Vec<u8>);

/// What was read of an MCAP attitude topic.
#[derive(Debug, Serialize, ToSchema)]
pub struct McapAttitudeView {
    /// The topic.
    pub topic: String,
    /// Its message type: `geometry_msgs/msg/QuaternionStamped` or `sensor_msgs/msg/Imu`.
    pub schema: String,
    /// Messages on the topic.
    pub messages: u64,
    /// Imu messages without an orientation (`orientation_covariance[0] = -1`), skipped.
    pub no_orientation: u64,
}

/// An attitude history as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct AttitudeView {
    /// Store id.
    pub id: i64,
    /// `aem` or `csv`.
    pub kind: AttitudeUploadKind,
    /// The reference frames the quaternions map from (`EME2000`, `GCRF`, `ICRF` or `ITRF`),
    /// each once, in order of first use (an AEM's segments may differ).
    pub frames: Vec<String>,
    /// OBJECT_NAME of an AEM (null for a CSV).
    pub object_name: Option<String>,
    /// First usable instant, RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub start: String,
    /// Last usable instant, RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub end: String,
    /// Attitude records in all segments.
    pub records: usize,
    /// SHA-256 (lower-case hex) of the uploaded text.
    pub sha256: String,
    /// Upload instant, RFC 3339.
    #[schema(format = DateTime)]
    pub uploaded_at: String,
}

impl From<AttitudeRecordStored> for AttitudeView {
    fn from(r: AttitudeRecordStored) -> Self {
        Self {
            id: r.id,
            kind: r.kind,
            frames: r.frames,
            object_name: r.object_name,
            start: r.start.to_rfc3339(),
            end: r.end.to_rfc3339(),
            records: r.records,
            sha256: r.sha256,
            uploaded_at: r.created.to_rfc3339(),
        }
    }
}

/// The answer to an upload: the stored history plus the gaps between its segments.
#[derive(Debug, Serialize, ToSchema)]
pub struct AttitudeUploadView {
    /// The stored history.
    #[serde(flatten)]
    pub attitude: AttitudeView,
    /// Segments in the history.
    pub segments: usize,
    /// Spans between segments that no segment covers, `[start, end]` pairs of RFC 3339
    /// instants (samples there get no attitude).
    #[schema(value_type = Vec<Vec<String>>)]
    pub gaps: Vec<[String; 2]>,
    /// For an MCAP upload: the topic read (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mcap: Option<McapAttitudeView>,
}

/// Lists the attitude histories of a satellite, newest first.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/attitude",
    tag = "attitude",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id.")),
    responses(
        (status = 200, description = "The attitude histories, newest first.", body = Vec<AttitudeView>),
        (status = 404, description = "No such satellite.", body = ErrorBody),
    )
)]
async fn list_attitudes(
    State(state): State<AppState>,
    Path(sat): Path<String>,
) -> Result<Json<Vec<AttitudeView>>, ApiError> {
    Ok(Json(
        state
            .store
            .attitudes(&sat)
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// Uploads an attitude history of a satellite.
///
/// The text is parsed in full before it is stored (all or nothing); vector jobs search the
/// stored spans for histories covering their samples, the newest upload covering an instant
/// serving it.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/attitude",
    tag = "attitude",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("frame" = Option<String>, Query, pattern = "^(EME2000|GCRF|ICRF|ITRF)$", description = "The reference frame of an attitude CSV or of the MCAP orientations (required for them, refused for an AEM, which names its own): `EME2000`, `GCRF`, `ICRF` or `ITRF`."),
        ("topic" = Option<String>, Query, description = "MCAP only (required): the topic carrying the attitude, exactly, e.g. `/star_tracker/attitude`."),
        ("time_source" = Option<String>, Query, pattern = "^(header|log)$", description = "MCAP only: `header` (default, the message's header stamp) or `log` (the MCAP log time)."),
    ),
    request_body(
        description = "UTF-8 text: a CCSDS AEM (KVN) or an attitude CSV as `text/plain` (told by the content), or an attitude CSV as `text/csv`; or an MCAP recording as `application/octet-stream` (`application/x-mcap` accepted) with `?topic=` and `?frame=`.",
        content(
            (AemText = "text/plain"),
            (AttitudeCsv = "text/csv"),
            (AttitudeMcap = "application/octet-stream"),
        ),
    ),
    responses(
        (status = 201, description = "Stored: the history, its usable span, segments and gaps.", body = AttitudeUploadView),
        (status = 400, description = "The text does not parse (the message names the line and the keyword or column), is not UTF-8, is neither an AEM nor an attitude CSV, or `frame` is missing (CSV, MCAP), unknown or given for an AEM; an MCAP file that does not read, a missing `topic`, a topic absent or of another type, or a message that does not decode (the message starts with `MCAP:` and names the channel and message).", body = ErrorBody),
        (status = 404, description = "No such satellite.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/plain`, `text/csv` or `application/octet-stream`.", body = ErrorBody),
        (status = 422, description = "The usable span cannot be stated in UTC.", body = ErrorBody),
    )
)]
async fn upload_attitude(
    State(state): State<AppState>,
    gate: Gate,
    Path(sat): Path<String>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    body: Body,
) -> Result<(StatusCode, Json<AttitudeUploadView>), ApiError> {
    state.store.satellite(&sat).await?;
    let frame = query
        .get("frame")
        .map(|f| {
            supported_frame(f).ok_or_else(|| {
                ApiError::BadRequest(format!(
                    "unknown attitude frame {f:?} (expected EME2000, GCRF, ICRF or ITRF)"
                ))
            })
        })
        .transpose()?;
    let is_csv = match media_type(&headers).as_deref() {
        Some("text/csv") => true,
        Some("text/plain") => false,
        Some("application/octet-stream" | "application/x-mcap") => {
            return upload_mcap(&state, gate, &sat, &query, frame, &headers, body).await;
        }
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an attitude history is text/plain (CCSDS AEM, or an attitude CSV), text/csv (attitude CSV) or application/octet-stream (MCAP), not {}",
                other.unwrap_or("(none)")
            )));
        }
    };
    check_content_length(&headers, state.config.max_body_bytes)?;
    let text =
        String::from_utf8(read_body(body, state.config.max_body_bytes).await?).map_err(|e| {
            ApiError::BadRequest(format!(
                "attitude text is not UTF-8 (byte {})",
                e.utf8_error().valid_up_to()
            ))
        })?;
    let kind = if is_csv {
        AttitudeKind::Csv
    } else {
        AttitudeKind::detect(&text).ok_or_else(|| {
            ApiError::BadRequest(
                "text/plain body is neither a CCSDS AEM (CCSDS_AEM_VERS first) nor an attitude CSV (a header naming time,qw,qx,qy,qz)"
                    .into(),
            )
        })?
    };
    let frame = match (kind, frame) {
        (AttitudeKind::Csv, Some(f)) => Some(f),
        (AttitudeKind::Csv, None) => {
            return Err(ApiError::BadRequest(
                "an attitude CSV needs its reference frame: add ?frame=EME2000|GCRF|ICRF|ITRF"
                    .into(),
            ));
        }
        (AttitudeKind::Aem, None) => None,
        (AttitudeKind::Aem, Some(_)) => {
            return Err(ApiError::BadRequest(
                "?frame= is only for attitude CSVs; an AEM states REF_FRAME_A and REF_FRAME_B"
                    .into(),
            ));
        }
    };
    let (text, parsed) = blocking(move || {
        let parsed = parse(&text, kind, frame);
        (text, parsed)
    })
    .await?;
    let parsed = parsed?;
    gate.commit()?;
    let record = state
        .store
        .insert_attitude(&NewAttitude {
            satellite_id: &sat,
            kind: parsed.kind,
            frames: parsed.frames,
            object_name: parsed.object_name.as_deref(),
            start: parsed.start,
            end: parsed.end,
            records: parsed.records,
            text: &text,
        })
        .await?;
    let view = AttitudeUploadView {
        attitude: record.into(),
        segments: parsed.segments,
        gaps: parsed.gaps,
        mcap: None,
    };
    Ok((StatusCode::CREATED, Json(view)))
}

/// The MCAP form of an upload: the attitude on `?topic=` in `frame`, stored as its attitude
/// CSV (module docs). The file is read whole before anything is stored.
async fn upload_mcap(
    state: &AppState,
    gate: Gate,
    sat: &str,
    query: &HashMap<String, String>,
    frame: Option<Frame>,
    headers: &HeaderMap,
    body: Body,
) -> Result<(StatusCode, Json<AttitudeUploadView>), ApiError> {
    let topic = query.get("topic").cloned().ok_or_else(|| {
        ApiError::BadRequest(
            "an MCAP attitude upload needs ?topic=TOPIC (a geometry_msgs/msg/QuaternionStamped or sensor_msgs/msg/Imu topic)".into(),
        )
    })?;
    let frame = frame.ok_or_else(|| {
        ApiError::BadRequest(
            "an MCAP attitude upload needs ?frame=EME2000|GCRF|ICRF|ITRF (the fixed frame of the orientations)".into(),
        )
    })?;
    let mut options = AttitudeMcapOptions::new(&topic, frame);
    if let Some(source) = query.get("time_source") {
        options.time_source = match source.as_str() {
            "header" => TimeSource::HeaderStamp,
            "log" => TimeSource::LogTime,
            other => {
                return Err(ApiError::BadRequest(format!(
                    "time_source must be header or log, not {other:?}"
                )));
            }
        };
    }
    check_content_length(headers, state.config.max_body_bytes)?;
    let bytes = read_body(body, state.config.max_body_bytes).await?;
    let read = blocking(move || -> Result<_, ApiError> {
        let m = read_mcap_attitude(std::io::Cursor::new(bytes), &options)
            .map_err(|e| ApiError::BadRequest(format!("MCAP: {e}")))?;
        let text = history_csv(&m.history)?;
        // The stored text must read back as the history it came from.
        let history = csv::parse(&text, frame)
            .map_err(|e| ApiError::Internal(format!("the attitude CSV of the MCAP topic: {e}")))?;
        let parsed = summary(&history, None, AttitudeUploadKind::Csv)?;
        let view = McapAttitudeView {
            topic: options.topic.clone(),
            schema: m.schema,
            messages: m.messages,
            no_orientation: m.no_orientation,
        };
        Ok((text, parsed, view))
    })
    .await?;
    let (text, parsed, view) = read?;
    gate.commit()?;
    let record = state
        .store
        .insert_attitude(&NewAttitude {
            satellite_id: sat,
            kind: parsed.kind,
            frames: parsed.frames,
            object_name: None,
            start: parsed.start,
            end: parsed.end,
            records: parsed.records,
            text: &text,
        })
        .await?;
    let answer = AttitudeUploadView {
        attitude: record.into(),
        segments: parsed.segments,
        gaps: parsed.gaps,
        mcap: Some(view),
    };
    Ok((StatusCode::CREATED, Json(answer)))
}

/// The attitude CSV of a history: every record, instants RFC 3339 UTC to the nanosecond,
/// quaternions (reference → body, scalar first) in shortest round-trip digits.
fn history_csv(history: &AttitudeHistory) -> Result<String, ApiError> {
    use std::fmt::Write as _;
    let mut out = String::from("time,qw,qx,qy,qz\n");
    for segment in history.segments() {
        for r in &segment.records {
            let q = r.ref_to_body;
            let _ = writeln!(
                out,
                "{},{},{},{},{}",
                utc(r.tai)?.to_rfc3339(),
                q.w,
                q.x,
                q.y,
                q.z
            );
        }
    }
    Ok(out)
}

/// What an upload's parse gives the store and the answer.
struct Parsed {
    kind: AttitudeUploadKind,
    frames: Vec<String>,
    object_name: Option<String>,
    start: Epoch,
    end: Epoch,
    records: usize,
    segments: usize,
    gaps: Vec<[String; 2]>,
}

/// Parses an upload of `kind` in full (400 naming the line, 422 for a span outside UTC).
fn parse(text: &str, kind: AttitudeKind, frame: Option<Frame>) -> Result<Parsed, ApiError> {
    let (history, object_name, stored_kind) = match (kind, frame) {
        (AttitudeKind::Aem, _) => {
            let a = aem::parse(text).map_err(|e| ApiError::BadRequest(format!("AEM: {e}")))?;
            let object = a.metadata.first().map(|m| m.object_name.clone());
            (a.history, object, AttitudeUploadKind::Aem)
        }
        (AttitudeKind::Csv, Some(f)) => (
            csv::parse(text, f).map_err(|e| ApiError::BadRequest(format!("attitude CSV: {e}")))?,
            None,
            AttitudeUploadKind::Csv,
        ),
        (AttitudeKind::Csv, None) => {
            return Err(ApiError::BadRequest(
                "an attitude CSV needs its reference frame".into(),
            ));
        }
    };
    summary(&history, object_name, stored_kind)
}

fn utc(t: TaiInstant) -> Result<Epoch, ApiError> {
    t.to_utc()
        .map_err(|e| ApiError::Unprocessable(format!("attitude span instant not in UTC: {e}")))
}

/// The stored summary of a parsed history.
fn summary(
    history: &AttitudeHistory,
    object_name: Option<String>,
    kind: AttitudeUploadKind,
) -> Result<Parsed, ApiError> {
    let (first, last) = history.span();
    let mut frames: Vec<String> = Vec::new();
    let mut gaps = Vec::new();
    let mut previous_stop: Option<TaiInstant> = None;
    for s in history.segments() {
        let name = s.frame.name().to_string();
        if !frames.contains(&name) {
            frames.push(name);
        }
        if let Some(stop) = previous_stop
            && s.usable_start > stop
        {
            gaps.push([utc(stop)?.to_rfc3339(), utc(s.usable_start)?.to_rfc3339()]);
        }
        previous_stop = Some(s.usable_stop);
    }
    Ok(Parsed {
        kind,
        frames,
        object_name,
        start: utc(first)?,
        end: utc(last)?,
        records: history.record_count(),
        segments: history.segments().len(),
        gaps,
    })
}
