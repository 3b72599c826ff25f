//! Calibration versions of a sensor: list (newest first), one version with its audit trail,
//! the lifecycle transitions approve, reject and uplinked, and the uplink export of approved
//! versions (`GET .../{version}/uplink?format=json|csv|bin|h`), under
//! `/satellites/{sat}/sensors/{sensor}/calibrations`.

use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::auth::Caller;
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate};
use crate::store::Role;
use crate::store::{CalibrationEvent, CalibrationRecord, CalibrationStatus, Sensor, StoredVersion};
use crate::uplink::{UplinkError, UplinkFormat};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_calibrations)))
        .routes(auth::role(Role::Viewer, routes!(get_calibration)))
        .routes(auth::role(Role::Approver, routes!(approve_calibration)))
        .routes(auth::role(Role::Approver, routes!(reject_calibration)))
        .routes(auth::role(Role::Approver, routes!(mark_uplinked)))
        .routes(auth::role(Role::Approver, routes!(export_uplink)))
}

/// A version as returned by the API: its record members (`version`, `status`, `satellite`,
/// `sensor`, `job_id`, `created`, and `history` for one version) and, at the same level, the
/// stored document ([`StoredVersion`]: parameters in the order b1, b2, b3, D11, D22, D33, D12,
/// D13, D23, covariance, diagnostics, warnings and provenance).
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationView {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// The job that produced it.
    pub job_id: Option<String>,
    /// Computation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// Parameters, covariance, diagnostics and provenance.
    #[serde(flatten)]
    pub body: StoredVersion,
    /// The lifecycle changes, oldest first (single-version responses only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub history: Option<Vec<CalibrationEvent>>,
}

fn view(
    sensor: &Sensor,
    r: CalibrationRecord,
    history: Option<Vec<CalibrationEvent>>,
) -> CalibrationView {
    CalibrationView {
        version: r.version,
        status: r.status,
        satellite: sensor.satellite_id.clone(),
        sensor: sensor.id.clone(),
        job_id: r.job_id,
        created: r.created.to_rfc3339(),
        body: r.body,
        history,
    }
}

/// Lists the calibration versions of a sensor, newest first (without their history).
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
    ),
    responses(
        (status = 200, description = "The versions, newest first.", body = Vec<CalibrationView>),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
    )
)]
async fn list_calibrations(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
) -> Result<Json<Vec<CalibrationView>>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let records = state.store.calibrations(sensor.key).await?;
    Ok(Json(
        records
            .into_iter()
            .map(|r| view(&sensor, r, None))
            .collect(),
    ))
}

/// One calibration version with its lifecycle history.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    responses(
        (status = 200, description = "The version, with `history`.", body = CalibrationView),
        (status = 400, description = "`version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
    )
)]
async fn get_calibration(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
) -> Result<Json<CalibrationView>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let record = state.store.calibration(sensor.key, version).await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    Ok(Json(view(&sensor, record, Some(history))))
}

/// Optional body of a lifecycle transition (empty, `null` or this object); the actor recorded
/// is the caller's token name.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    /// A comment for the audit trail.
    pub note: Option<String>,
}

async fn transition(
    state: AppState,
    gate: Gate,
    caller: Caller,
    (sat, sensor, version): (String, String, i64),
    body: Bytes,
    to: CalibrationStatus,
) -> Result<Json<CalibrationView>, ApiError> {
    let request: Transition = if body.iter().all(u8::is_ascii_whitespace) {
        Transition::default()
    } else {
        serde_json::from_slice::<Option<Transition>>(&body)
            .map_err(|e| ApiError::BadRequest(format!("transition body: {e}")))?
            .unwrap_or_default()
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    gate.commit()?;
    let actor = caller.name;
    let record = state
        .store
        .transition_calibration(sensor.key, version, to, &actor, request.note.as_deref())
        .await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    tracing::info!(sensor = %sensor.id, version, to = %to, %actor, "calibration lifecycle change");
    Ok(Json(view(&sensor, record, Some(history))))
}

/// Approves a version for uplink; the sensor's other approved version becomes `superseded`.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/approve",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `approved` (only a `candidate` can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn approve_calibration(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Approved).await
}

/// Rejects a version.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/reject",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `rejected` (only a `candidate` or an `approved` version can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn reject_calibration(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Rejected).await
}

/// Records that a version is loaded on board; the sensor's other uplinked version becomes `superseded`.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplinked",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `uplinked` (only an `approved` version can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn mark_uplinked(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Uplinked).await
}

/// The `json` uplink table: canonical JSON (RFC 8785 form: members sorted,
/// no whitespace) `{bias_nt: [3] (nT), correction: [[3×3]] (C = I + D), fit, format:
/// "magcal-uplink", format_version: 1, input_sha256, method, satellite, sensor, sha256,
/// valid_from (RFC 3339), valid_to (RFC 3339 or null: open-ended), version}`; `sha256` is the
/// SHA-256 of the same canonical object without the `sha256` member.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = Object)]
pub struct UplinkJson(pub serde_json::Value);

/// The `csv` uplink table: a header line and one record, each ended by
/// `\n`: `satellite,sensor,version,method,fit,valid_from,valid_to,correction_11,…,correction_33,
/// bias_1_nt,bias_2_nt,bias_3_nt,input_sha256` (`valid_to` empty when open-ended).
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct UplinkCsv(pub String);

/// The `bin` uplink table: 292 bytes, little-endian, format version 1:
/// magic `MAGC`, version, length, method, fit, calibration version, sensor and satellite ids
/// (64 bytes each, NUL-padded), valid from/to (i64 ns since the Unix epoch; `i64::MAX`:
/// open-ended), C = I + D (9 × f64, row-major), b (3 × f64, nT), SHA-256 of the input samples,
/// and a CRC-32 (ISO-HDLC) of bytes 0..288.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct UplinkBinary(pub Vec<u8>);

/// The `h` uplink table: a C header with the table's constants and the
/// `bin` table as a byte array.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct UplinkCHeader(pub String);

/// Query of the uplink export.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct UplinkQuery {
    /// `json` (default), `csv`, `bin` or `h`.
    #[param(pattern = "^(json|csv|bin|h)$")]
    pub format: Option<String>,
}

/// Exports an approved or uplinked version as a flight table.
///
/// The table holds the correction matrix C = I + D, the bias b (nT), the validity window (from
/// the end of the data window, open-ended) and the provenance (method, fit, SHA-256 of the
/// input samples). On board a raw sample B is calibrated as C·B − b.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplink",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
        UplinkQuery,
    ),
    responses(
        (status = 200, description = "The table in the requested format, as an attachment.", content(
            (UplinkJson = "application/json"),
            (UplinkCsv = "text/csv"),
            (UplinkBinary = "application/octet-stream"),
            (UplinkCHeader = "text/x-c"),
        ), headers(
            ("Content-Disposition" = String, description = "`attachment; filename=\"...\"`."),
        )),
        (status = 400, description = "An unknown `format`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version is not `approved` or `uplinked`.", body = ErrorBody),
        (status = 422, description = "The stored version lacks a field the table needs.", body = ErrorBody),
    )
)]
async fn export_uplink(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
    Query(q): Query<UplinkQuery>,
) -> Result<Response, ApiError> {
    let format: UplinkFormat = match q.format.as_deref() {
        Some(f) => f
            .parse()
            .map_err(|e: UplinkError| ApiError::BadRequest(e.to_string()))?,
        None => UplinkFormat::default(),
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let record = state.store.calibration(sensor.key, version).await?;
    let table = record.uplink_table(&sat, &sensor.id).map_err(|e| match e {
        UplinkError::NotExportable { .. } => ApiError::Conflict(e.to_string()),
        UplinkError::Field { .. } => ApiError::Unprocessable(e.to_string()),
        other => ApiError::Internal(other.to_string()),
    })?;
    let disposition = format!("attachment; filename=\"{}\"", format.file_name(&table));
    let headers = [
        (header::CONTENT_TYPE, format.media_type().to_string()),
        (header::CONTENT_DISPOSITION, disposition),
    ];
    Ok((headers, format.encode(&table)).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::Epoch;

    #[test]
    fn a_view_repeats_no_member_of_the_stored_body() {
        let sensor = Sensor {
            key: 1,
            satellite_id: "sat".into(),
            id: "mag".into(),
            noise_sigma_nt: None,
            created: Epoch::from_unix_ns(0),
        };
        let stored: StoredVersion =
            serde_json::from_str(include_str!("../../tests/data/store-v0/v1.json")).unwrap();
        let record = CalibrationRecord {
            sensor_key: 1,
            version: 3,
            status: CalibrationStatus::Candidate,
            job_id: None,
            start: Epoch::from_unix_ns(0),
            end: Epoch::from_unix_ns(1),
            body: stored,
            created: Epoch::from_unix_ns(0),
        };
        let text = serde_json::to_string(&view(&sensor, record, None)).unwrap();
        for member in ["\"method\"", "\"fit\"", "\"status\"", "\"bias\""] {
            assert_eq!(text.matches(member).count(), 1, "{member} in {text}");
        }
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["version"], 3, "the record's version: {text}");
        assert_eq!(v["method"], "consistent");
    }
}
