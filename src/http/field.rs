//! `GET /field?time&lat&lon&alt_km`: IGRF-14 at one point (WGS84 geodetic input).

use std::collections::HashMap;

use axum::extract::Query;
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;

use super::{ApiError, AppState, parse_time};
use crate::geodesy::Geodetic;
use crate::geomag::igrf::Igrf14;

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new().route("/field", get(field))
}

/// The field at a point.
#[derive(Debug, Serialize)]
pub struct FieldView {
    /// Model name.
    pub model: &'static str,
    /// Instant, RFC 3339.
    pub time: String,
    /// Geodetic latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, km.
    pub alt_km: f64,
    /// Geodetic north component, nT.
    pub north_nt: f64,
    /// East component, nT.
    pub east_nt: f64,
    /// Down component, nT.
    pub down_nt: f64,
    /// Total intensity F, nT.
    pub total_nt: f64,
    /// Horizontal intensity H, nT.
    pub horizontal_nt: f64,
    /// Declination D, deg.
    pub declination_deg: f64,
    /// Inclination I, deg.
    pub inclination_deg: f64,
    /// The field in ECEF axes, nT.
    pub ecef_nt: [f64; 3],
}

fn number(q: &HashMap<String, String>, name: &str) -> Result<f64, ApiError> {
    let text = q
        .get(name)
        .ok_or_else(|| ApiError::BadRequest(format!("missing query parameter {name}")))?;
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| ApiError::BadRequest(format!("{name}: {text:?} is not a number")))?;
    if !v.is_finite() {
        return Err(ApiError::BadRequest(format!(
            "{name}: {text:?} is not finite"
        )));
    }
    Ok(v)
}

async fn field(Query(q): Query<HashMap<String, String>>) -> Result<Json<FieldView>, ApiError> {
    let time = parse_time(
        "time",
        q.get("time")
            .ok_or_else(|| ApiError::BadRequest("missing query parameter time".into()))?,
    )?;
    let (lat, lon, alt) = (
        number(&q, "lat")?,
        number(&q, "lon")?,
        number(&q, "alt_km")?,
    );
    let point = Geodetic::new(lat, lon, alt).map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let f = Igrf14::get()
        .field_geodetic(time, &point)
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    Ok(Json(FieldView {
        model: Igrf14::NAME,
        time: time.to_rfc3339(),
        lat_deg: lat,
        lon_deg: lon,
        alt_km: alt,
        north_nt: f.north_nt,
        east_nt: f.east_nt,
        down_nt: f.down_nt,
        total_nt: f.total_nt(),
        horizontal_nt: f.horizontal_nt(),
        declination_deg: f.declination_deg(),
        inclination_deg: f.inclination_deg(),
        ecef_nt: f.ecef_nt,
    }))
}
