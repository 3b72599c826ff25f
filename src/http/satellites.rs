//! Satellites and their magnetometers: `/satellites`, `/satellites/{sat}`,
//! `/satellites/{sat}/sensors`, `/satellites/{sat}/sensors/{sensor}`.

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

use super::{ApiError, ApiJson, AppState, check_id};
use crate::store::{Satellite, Sensor};

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/satellites", get(list_satellites).post(create_satellite))
        .route("/satellites/{sat}", get(get_satellite))
        .route(
            "/satellites/{sat}/sensors",
            get(list_sensors).post(create_sensor),
        )
        .route("/satellites/{sat}/sensors/{sensor}", get(get_sensor))
}

/// Request body of `POST /satellites`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewSatellite {
    /// Client-chosen slug.
    pub id: String,
    /// Human-readable name (defaults to the id).
    pub name: Option<String>,
}

/// A satellite as returned by the API.
#[derive(Debug, Serialize)]
pub struct SatelliteView {
    /// Slug.
    pub id: String,
    /// Name.
    pub name: String,
    /// Creation instant, RFC 3339.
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
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewSensor {
    /// Client-chosen slug, unique per satellite.
    pub id: String,
    /// Isotropic noise sigma, nT (optional; estimated from the data when absent).
    pub noise_sigma_nt: Option<f64>,
}

/// A sensor as returned by the API.
#[derive(Debug, Serialize)]
pub struct SensorView {
    /// Slug.
    pub id: String,
    /// The satellite's id.
    pub satellite: String,
    /// Noise sigma, nT, if known.
    pub noise_sigma_nt: Option<f64>,
    /// Creation instant, RFC 3339.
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

async fn create_satellite(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewSatellite>,
) -> Result<(StatusCode, Json<SatelliteView>), ApiError> {
    check_id("satellite", &body.id)?;
    let name = body.name.unwrap_or_else(|| body.id.clone());
    let sat = state.store.insert_satellite(&body.id, &name).await?;
    Ok((StatusCode::CREATED, Json(sat.into())))
}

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

async fn get_satellite(
    State(state): State<AppState>,
    Path(sat): Path<String>,
) -> Result<Json<SatelliteView>, ApiError> {
    Ok(Json(state.store.satellite(&sat).await?.into()))
}

async fn create_sensor(
    State(state): State<AppState>,
    Path(sat): Path<String>,
    ApiJson(body): ApiJson<NewSensor>,
) -> Result<(StatusCode, Json<SensorView>), ApiError> {
    check_id("sensor", &body.id)?;
    if let Some(s) = body.noise_sigma_nt.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(ApiError::Unprocessable(format!(
            "noise_sigma_nt must be positive, got {s}"
        )));
    }
    let sensor = state
        .store
        .insert_sensor(&sat, &body.id, body.noise_sigma_nt)
        .await?;
    Ok((StatusCode::CREATED, Json(sensor.into())))
}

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

async fn get_sensor(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
) -> Result<Json<SensorView>, ApiError> {
    Ok(Json(state.store.sensor(&sat, &sensor).await?.into()))
}
