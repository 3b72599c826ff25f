//! Telemetry retention of a sensor: `GET` and `PUT /satellites/{sat}/sensors/{sensor}/retention`.

use axum::Json;
use axum::extract::{Path, State};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, ApiJson, AppState, Gate};
use crate::store::{MAX_RETENTION_DAYS, RemovedSpan, Role, Sensor};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(get_retention)))
        .routes(auth::role(Role::Operator, routes!(put_retention)))
}

/// Request body of `PUT …/retention`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RetentionRequest {
    /// Days of telemetry kept for this sensor, 1 to 36500: the sweep drops stored blocks whose
    /// newest sample is older than this many days before now. `null` (or absent): the
    /// service's default (`serve --retain-telemetry-days`) applies.
    #[schema(value_type = Option<u32>, minimum = 1, maximum = 36500, example = 90)]
    pub days: Option<f64>,
}

impl RetentionRequest {
    /// The days asked for: a whole number from 1 to [`MAX_RETENTION_DAYS`] (JSON Schema counts
    /// `90.0` as an integer too), or `None`; 422 otherwise.
    fn days(&self) -> Result<Option<u32>, ApiError> {
        let Some(days) = self.days else {
            return Ok(None);
        };
        if days.fract() == 0.0 && (1.0..=f64::from(MAX_RETENTION_DAYS)).contains(&days) {
            // Whole and in range: the conversion is exact.
            Ok(Some(days as u32))
        } else {
            Err(ApiError::Unprocessable(format!(
                "days must be a whole number from 1 to {MAX_RETENTION_DAYS}, got {days}"
            )))
        }
    }
}

/// A span of telemetry the retention sweep removed.
#[derive(Debug, Serialize, ToSchema)]
pub struct RemovedSpanView {
    /// First removed sample, RFC 3339.
    #[schema(format = DateTime)]
    pub first: String,
    /// Last removed sample, RFC 3339.
    #[schema(format = DateTime)]
    pub last: String,
    /// The sweep's cut-off: every removed block's newest sample was older, RFC 3339.
    #[schema(format = DateTime)]
    pub before: String,
    /// The retention, days, that set the cut-off.
    pub days: u32,
    /// Samples removed.
    pub samples: i64,
    /// When the sweep ran, RFC 3339.
    #[schema(format = DateTime)]
    pub removed: String,
}

impl From<RemovedSpan> for RemovedSpanView {
    fn from(r: RemovedSpan) -> Self {
        Self {
            first: r.first.to_rfc3339(),
            last: r.last.to_rfc3339(),
            before: r.before.to_rfc3339(),
            days: r.days,
            samples: r.samples,
            removed: r.removed.to_rfc3339(),
        }
    }
}

/// The retention of a sensor.
#[derive(Debug, Serialize, ToSchema)]
pub struct RetentionView {
    /// The satellite's id.
    pub satellite: String,
    /// The sensor's id.
    pub sensor: String,
    /// The sensor's own retention, days (`null`: it follows the service's default).
    pub days: Option<u32>,
    /// The service's default, days (`null`: keep everything).
    pub default_days: Option<u32>,
    /// The retention in force for this sensor, days (`null`: everything is kept).
    pub effective_days: Option<u32>,
    /// The spans the sweep removed so far, oldest first; a job whose window reaches into one
    /// fails with the reason.
    pub removed: Vec<RemovedSpanView>,
}

async fn retention_view(
    state: &AppState,
    sensor: Sensor,
    days: Option<u32>,
) -> Result<RetentionView, ApiError> {
    let removed = state.store.removed_spans(sensor.key).await?;
    let default_days = state.retention.default_days;
    Ok(RetentionView {
        satellite: sensor.satellite_id,
        sensor: sensor.id,
        days,
        default_days,
        effective_days: days.or(default_days),
        removed: removed.into_iter().map(Into::into).collect(),
    })
}

/// The telemetry retention of a sensor and what the sweep removed.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/retention",
    tag = "satellites",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
    ),
    responses(
        (status = 200, description = "The retention.", body = RetentionView),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
    )
)]
async fn get_retention(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
) -> Result<Json<RetentionView>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let days = state.store.sensor_retention(sensor.key).await?;
    Ok(Json(retention_view(&state, sensor, days).await?))
}

/// Sets the telemetry retention of a sensor.
///
/// The next sweep (at most `serve --retention-sweep-s` away) drops the stored blocks whose
/// newest sample is older than `days` before now. Versions keep their window, input SHA-256,
/// parameters and residual series; a job over removed telemetry fails with the reason.
#[utoipa::path(
    put,
    path = "/satellites/{sat}/sensors/{sensor}/retention",
    tag = "satellites",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
    ),
    request_body = RetentionRequest,
    responses(
        (status = 200, description = "The retention now in force.", body = RetentionView),
        (status = 400, description = "Malformed JSON, or an unknown or mistyped field.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 422, description = "`days` is not a whole number from 1 to 36500.", body = ErrorBody),
    )
)]
async fn put_retention(
    State(state): State<AppState>,
    gate: Gate,
    Path((sat, sensor)): Path<(String, String)>,
    ApiJson(body): ApiJson<RetentionRequest>,
) -> Result<Json<RetentionView>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let days = body.days()?;
    gate.commit()?;
    state.store.set_sensor_retention(sensor.key, days).await?;
    Ok(Json(retention_view(&state, sensor, days).await?))
}
