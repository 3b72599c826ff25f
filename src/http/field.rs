//! `GET /field?time&lat&lon&alt_km`: IGRF-14 at one point (WGS84 geodetic input).

use std::collections::HashMap;

use axum::Json;
use axum::extract::Query;
use serde::Serialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, AppState, parse_time};
use crate::geodesy::Geodetic;
use crate::geomag::igrf::Igrf14;
use crate::store::Role;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Viewer, routes!(get_field)))
}

/// The field at a point.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct FieldView {
    /// Model name.
    #[schema(example = "IGRF-14")]
    pub model: &'static str,
    /// Instant, RFC 3339.
    #[schema(format = DateTime)]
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
    /// The field in ECEF axes `[x, y, z]`, nT.
    #[schema(min_items = 3, max_items = 3)]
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

/// The IGRF-14 main field at one point (WGS84 geodetic position, UTC instant).
#[utoipa::path(
    get,
    path = "/field",
    tag = "field",
    params(
        ("time" = String, Query, format = DateTime, description = "Instant, RFC 3339.", example = "2026-01-01T00:00:00Z"),
        ("lat" = f64, Query, minimum = -90.0, maximum = 90.0, description = "Geodetic latitude, deg (−90 to 90)."),
        ("lon" = f64, Query, minimum = -360.0, maximum = 360.0, description = "Longitude, deg (east positive, −360 to 360)."),
        ("alt_km" = f64, Query, minimum = -1000.0, maximum = 100000.0, description = "Height above the WGS84 ellipsoid, km (−1 000 to 100 000)."),
    ),
    responses(
        (status = 200, description = "The field components and angles.", body = FieldView),
        (status = 400, description = "A parameter is missing, not a number or not finite, or `time` is not RFC 3339.", body = ErrorBody),
        (status = 422, description = "The latitude, longitude or height is out of its range, or the instant is outside the validity of IGRF-14.", body = ErrorBody),
    )
)]
async fn get_field(Query(q): Query<HashMap<String, String>>) -> Result<Json<FieldView>, ApiError> {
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
    if !(-360.0..=360.0).contains(&lon) {
        return Err(ApiError::Unprocessable(format!(
            "lon: {lon} deg is outside -360 to 360"
        )));
    }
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
