//! Calibration versions of a sensor: list (newest first), one version with its audit trail,
//! the lifecycle transitions approve, reject and uplinked, and the uplink export of approved
//! versions (`GET .../{version}/uplink?format=json|csv|bin|h`), under
//! `/satellites/{sat}/sensors/{sensor}/calibrations`.

use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Json, Router};
use serde::{Deserialize, Serialize};

use super::auth::Caller;
use super::{ApiError, AppState};
use crate::store::{CalibrationEvent, CalibrationRecord, CalibrationStatus, Sensor};
use crate::uplink::{UplinkError, UplinkFormat, UplinkTable};

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    let base = "/satellites/{sat}/sensors/{sensor}/calibrations";
    Router::new()
        .route(base, get(list))
        .route(&format!("{base}/{{version}}"), get(get_one))
        .route(&format!("{base}/{{version}}/approve"), post(approve))
        .route(&format!("{base}/{{version}}/reject"), post(reject))
        .route(&format!("{base}/{{version}}/uplinked"), post(uplinked))
        .route(&format!("{base}/{{version}}/uplink"), get(uplink))
}

/// A version as returned by the API: its record fields and the stored parameter set.
#[derive(Debug, Serialize)]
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
    /// Estimator.
    pub method: String,
    /// Fit kind.
    pub fit: String,
    /// Computation instant.
    pub created: String,
    /// Parameters, covariance, diagnostics and provenance.
    #[serde(flatten)]
    pub body: serde_json::Value,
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
        method: r.method,
        fit: r.fit,
        created: r.created.to_rfc3339(),
        body: r.body,
        history,
    }
}

async fn list(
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

async fn get_one(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
) -> Result<Json<CalibrationView>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let record = state.store.calibration(sensor.key, version).await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    Ok(Json(view(&sensor, record, Some(history))))
}

/// Optional body of a lifecycle transition; the actor recorded is the caller's token name.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    /// A comment for the audit trail.
    pub note: Option<String>,
}

async fn transition(
    state: AppState,
    caller: Caller,
    (sat, sensor, version): (String, String, i64),
    body: Bytes,
    to: CalibrationStatus,
) -> Result<Json<CalibrationView>, ApiError> {
    let request: Transition = if body.iter().all(u8::is_ascii_whitespace) {
        Transition::default()
    } else {
        serde_json::from_slice(&body)
            .map_err(|e| ApiError::BadRequest(format!("transition body: {e}")))?
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let actor = caller.name;
    let record = state
        .store
        .transition_calibration(sensor.key, version, to, &actor, request.note.as_deref())
        .await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    tracing::info!(sensor = %sensor.id, version, to = %to, %actor, "calibration lifecycle change");
    Ok(Json(view(&sensor, record, Some(history))))
}

async fn approve(
    State(s): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, caller, p, body, CalibrationStatus::Approved).await
}

async fn reject(
    State(s): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, caller, p, body, CalibrationStatus::Rejected).await
}

async fn uplinked(
    State(s): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, caller, p, body, CalibrationStatus::Uplinked).await
}

/// Query of the uplink export.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UplinkQuery {
    /// `json` (default), `csv`, `bin` or `h`.
    pub format: Option<String>,
}

async fn uplink(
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
    let table = UplinkTable::from_version(
        &sat,
        &sensor.id,
        version,
        record.status.as_str(),
        &record.body,
    )
    .map_err(|e| match e {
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
