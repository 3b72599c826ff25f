//! Earth orientation over the API: `PUT /earth-orientation` (an IERS text) and
//! `GET /earth-orientation` (what is in force).
//!
//! The body is an IERS Bulletin A `finals2000A.*` file or a C04 series (EOP 14 C04 IAU 2000A,
//! or EOP 20 C04), told apart by [`parse_iers`] and parsed in full before anything is stored:
//! a malformed file is a 400 naming its line and leaves the upload in force as it was. Every
//! upload is kept; the newest is the one in force. The table gives UT1 − UTC, polar motion and
//! the celestial-pole offsets for the rotation to ITRF (`docs/architecture.md#earth-orientation`).

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{self, Caller};
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate, blocking, check_content_length, media_type, read_body};
use crate::orbit::eop::parse_iers;
use crate::store::{EarthOrientationRecord, Role};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(get_earth_orientation)))
        .routes(auth::role(Role::Operator, routes!(put_earth_orientation)))
}

/// The path of the resource, for `Location`.
const LOCATION: &str = "/api/v1/earth-orientation";

/// An uploaded Earth-orientation table as returned by the API (without its text).
#[derive(Debug, Serialize, ToSchema)]
pub struct EarthOrientationView {
    /// The IERS format the text was read as: `finals2000a` (Bulletin A) or `c04` (EOP 14 C04
    /// IAU 2000A or EOP 20 C04).
    #[schema(example = "finals2000a")]
    pub format: String,
    /// SHA-256 (hex) of the uploaded text.
    pub sha256: String,
    /// The instant of the first row of the table (0h UTC of its day), RFC 3339.
    #[schema(format = DateTime)]
    pub first: String,
    /// The instant of the last row of the table, RFC 3339.
    #[schema(format = DateTime)]
    pub last: String,
    /// Modified Julian Date (UTC) of the first row.
    pub first_mjd: f64,
    /// Modified Julian Date (UTC) of the last row.
    pub last_mjd: f64,
    /// Number of rows read (header lines and prediction rows without values excluded).
    pub rows: usize,
    /// When it was uploaded, RFC 3339.
    #[schema(format = DateTime)]
    pub uploaded: String,
    /// The name of the token that uploaded it.
    pub uploaded_by: Option<String>,
}

impl From<EarthOrientationRecord> for EarthOrientationView {
    fn from(r: EarthOrientationRecord) -> Self {
        Self {
            format: r.format.to_string(),
            sha256: r.sha256,
            first: r.first.to_rfc3339(),
            last: r.last.to_rfc3339(),
            first_mjd: r.first_mjd,
            last_mjd: r.last_mjd,
            rows: r.rows,
            uploaded: r.created.to_rfc3339(),
            uploaded_by: r.uploaded_by,
        }
    }
}

/// The Earth-orientation table in force: the newest upload.
#[utoipa::path(
    get,
    path = "/earth-orientation",
    tag = "earth-orientation",
    responses(
        (status = 200, description = "The upload in force.", body = EarthOrientationView),
        (status = 404, description = "No Earth-orientation table was uploaded (jobs use the `--eop` file of `magcal serve`, if any, else none).", body = ErrorBody),
    )
)]
async fn get_earth_orientation(
    State(state): State<AppState>,
) -> Result<Json<EarthOrientationView>, ApiError> {
    match state.store.earth_orientation().await? {
        Some(stored) => Ok(Json(stored.record.into())),
        None => Err(ApiError::NotFound(
            "no Earth-orientation table was uploaded (PUT /api/v1/earth-orientation)".into(),
        )),
    }
}

/// Uploads an IERS Earth-orientation table, which becomes the one in force.
///
/// The text is parsed in full first: a malformed file stores nothing, and the upload in force
/// stays. Earlier uploads are kept, so the provenance a calibration version records stays
/// checkable.
#[utoipa::path(
    put,
    path = "/earth-orientation",
    tag = "earth-orientation",
    request_body(
        description = "An IERS Bulletin A `finals2000A.all` (or `.data`, `.daily`) file, or a C04 series: EOP 14 C04 (IAU 2000A, dX/dY) or EOP 20 C04, header included. The IAU 1980 series (dPsi, dEps) is refused.",
        content_type = "text/plain",
        content = String,
    ),
    responses(
        (status = 201, description = "Stored; now in force.", body = EarthOrientationView, headers(
            ("Location" = String, description = "`/api/v1/earth-orientation`."),
        )),
        (status = 400, description = "The text is not UTF-8, is neither format, or a line does not parse (the message names the line), or its days do not increase.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/plain`.", body = ErrorBody),
    )
)]
async fn put_earth_orientation(
    State(state): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, ApiError> {
    match media_type(&headers).as_deref() {
        Some("text/plain") => {}
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an Earth-orientation table is text/plain (finals2000A or C04), not {}",
                other.unwrap_or("(none)")
            )));
        }
    }
    check_content_length(&headers, state.config.max_body_bytes)?;
    let bytes = read_body(body, state.config.max_body_bytes).await?;
    let text = String::from_utf8(bytes).map_err(|e| {
        ApiError::BadRequest(format!(
            "Earth-orientation file is not UTF-8 (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    super::nul::check_text("Earth-orientation file", &text)?;
    let (text, parsed) = blocking(move || {
        let parsed = parse_iers(&text);
        (text, parsed)
    })
    .await?;
    let (format, table) = parsed.map_err(|e| ApiError::BadRequest(e.to_string()))?;
    let store = state.store.gated(&gate.0);
    let record = super::write(async move {
        store
            .insert_earth_orientation(format, &table, &text, Some(&caller.name))
            .await
    })
    .await?;
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, LOCATION)],
        Json(EarthOrientationView::from(record)),
    )
        .into_response())
}
