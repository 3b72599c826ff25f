//! Satellites and their magnetometers: `/satellites`, `/satellites/{sat}`,
//! `/satellites/{sat}/sensors`, `/satellites/{sat}/sensors/{sensor}`.

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, ApiJson, AppState, Gate, check_id, check_name};
use crate::store::Role;
use crate::store::{Satellite, Sensor};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_satellites)))
        .routes(auth::role(Role::Operator, routes!(create_satellite)))
        .routes(auth::role(Role::Viewer, routes!(get_satellite)))
        .routes(auth::role(Role::Viewer, routes!(list_sensors)))
        .routes(auth::role(Role::Operator, routes!(create_sensor)))
        .routes(auth::role(Role::Viewer, routes!(get_sensor)))
}

/// Request body of `POST /satellites`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewSatellite {
    /// Client-chosen slug: 1 to 64 letters, digits, `.`, `_` or `-`, starting with a letter or
    /// digit.
    #[schema(
        example = "sat-1",
        pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$",
        min_length = 1,
        max_length = 64
    )]
    pub id: String,
    /// Human-readable name (defaults to the id), at most 256 characters.
    #[schema(max_length = 256)]
    pub name: Option<String>,
}

/// A satellite as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct SatelliteView {
    /// Slug.
    pub id: String,
    /// Name.
    pub name: String,
    /// Creation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
}

impl From<Satellite> for SatelliteView {
    fn from(s: Satellite) -> Self {
        Self {
            id: s.id,
            name: s.name,
            created: s.created.to_rfc3339(),
        }
    }
}

/// Request body of `POST /satellites/{sat}/sensors`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewSensor {
    /// Client-chosen slug, unique per satellite (same rules as a satellite id).
    #[schema(
        example = "mag-1",
        pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$",
        min_length = 1,
        max_length = 64
    )]
    pub id: String,
    /// Isotropic noise sigma, nT, positive (optional; estimated from the data when absent).
    #[schema(exclusive_minimum = 0.0)]
    pub noise_sigma_nt: Option<f64>,
}

/// A sensor as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct SensorView {
    /// Slug.
    pub id: String,
    /// The satellite's id.
    pub satellite: String,
    /// Noise sigma, nT, if known.
    pub noise_sigma_nt: Option<f64>,
    /// Creation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
}

impl From<Sensor> for SensorView {
    fn from(s: Sensor) -> Self {
        Self {
            id: s.id,
            satellite: s.satellite_id,
            noise_sigma_nt: s.noise_sigma_nt,
            created: s.created.to_rfc3339(),
        }
    }
}

/// Creates a satellite.
#[utoipa::path(
    post,
    path = "/satellites",
    tag = "satellites",
    request_body = NewSatellite,
    responses(
        (status = 201, description = "Created.", body = SatelliteView),
        (status = 400, description = "Malformed JSON, or an unknown or mistyped field.", body = ErrorBody),
        (status = 409, description = "A satellite with this id exists.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 422, description = "The id is not a valid slug, or the name is longer than 256 characters.", body = ErrorBody),
    )
)]
async fn create_satellite(
    State(state): State<AppState>,
    gate: Gate,
    ApiJson(body): ApiJson<NewSatellite>,
) -> Result<(StatusCode, Json<SatelliteView>), ApiError> {
    check_id("satellite", &body.id)?;
    let name = body.name.unwrap_or_else(|| body.id.clone());
    check_name("satellite", &name)?;
    gate.commit()?;
    let sat = state.store.insert_satellite(&body.id, &name).await?;
    Ok((StatusCode::CREATED, Json(sat.into())))
}

/// Lists the satellites.
#[utoipa::path(
    get,
    path = "/satellites",
    tag = "satellites",
    responses(
        (status = 200, description = "All satellites.", body = Vec<SatelliteView>),
    )
)]
async fn list_satellites(
    State(state): State<AppState>,
) -> Result<Json<Vec<SatelliteView>>, ApiError> {
    Ok(Json(
        state
            .store
            .satellites()
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// One satellite.
#[utoipa::path(
    get,
    path = "/satellites/{sat}",
    tag = "satellites",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id.")),
    responses(
        (status = 200, description = "The satellite.", body = SatelliteView),
        (status = 404, description = "No such satellite.", body = ErrorBody),
    )
)]
async fn get_satellite(
    State(state): State<AppState>,
    Path(sat): Path<String>,
) -> Result<Json<SatelliteView>, ApiError> {
    Ok(Json(state.store.satellite(&sat).await?.into()))
}

/// Adds a magnetometer to a satellite.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors",
    tag = "satellites",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id.")),
    request_body = NewSensor,
    responses(
        (status = 201, description = "Created.", body = SensorView),
        (status = 400, description = "Malformed JSON, or an unknown or mistyped field.", body = ErrorBody),
        (status = 404, description = "No such satellite.", body = ErrorBody),
        (status = 409, description = "The satellite has a sensor with this id.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 422, description = "The id is not a valid slug, or `noise_sigma_nt` is not positive.", body = ErrorBody),
    )
)]
async fn create_sensor(
    State(state): State<AppState>,
    gate: Gate,
    Path(sat): Path<String>,
    ApiJson(body): ApiJson<NewSensor>,
) -> Result<(StatusCode, Json<SensorView>), ApiError> {
    check_id("sensor", &body.id)?;
    if let Some(s) = body.noise_sigma_nt.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(ApiError::Unprocessable(format!(
            "noise_sigma_nt must be positive, got {s}"
        )));
    }
    gate.commit()?;
    let sensor = state
        .store
        .insert_sensor(&sat, &body.id, body.noise_sigma_nt)
        .await?;
    Ok((StatusCode::CREATED, Json(sensor.into())))
}

/// Lists the sensors of a satellite, newest first.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors",
    tag = "satellites",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id.")),
    responses(
        (status = 200, description = "The sensors, newest first.", body = Vec<SensorView>),
        (status = 404, description = "No such satellite.", body = ErrorBody),
    )
)]
async fn list_sensors(
    State(state): State<AppState>,
    Path(sat): Path<String>,
) -> Result<Json<Vec<SensorView>>, ApiError> {
    Ok(Json(
        state
            .store
            .sensors(&sat)
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// One sensor.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}",
    tag = "satellites",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."), ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id (unique within the satellite).")),
    responses(
        (status = 200, description = "The sensor.", body = SensorView),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
    )
)]
async fn get_sensor(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
) -> Result<Json<SensorView>, ApiError> {
    Ok(Json(state.store.sensor(&sat, &sensor).await?.into()))
}
