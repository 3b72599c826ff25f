//! Index series for the external-field model: `POST /indices/{name}` (CSV), `GET /indices`,
//! `GET /indices/{name}`.
//!
//! An index (Dst, a ring-current index) is a CSV with a `time` column (RFC 3339 UTC, strictly
//! increasing) and one value column in nT, whatever its name (`time,dst_nt`). A job whose model
//! says `"external": "index:NAME"` interpolates the series NAME linearly to its samples when
//! it runs, and fails when the series does not cover its samples. Posting a name again
//! **replaces** the series (200 instead of 201): indices are published provisionally and
//! revised, and a version records the SHA-256 and span of the series it was computed with.

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{
    ApiError, AppState, Gate, blocking, check_content_length, check_id, media_type, read_body,
};
use crate::calibration::flight::parse_index_csv;
use crate::store::{IndexRecord, Role};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_indices)))
        .routes(auth::role(Role::Viewer, routes!(get_index)))
        .routes(auth::role(Role::Operator, routes!(put_index)))
}

/// An index series as returned by the API (without its points).
#[derive(Debug, Serialize, ToSchema)]
pub struct IndexView {
    /// The name it is stored under.
    pub name: String,
    /// The header of the value column in the uploaded CSV (e.g. `dst_nt`); values are nT.
    pub value_column: String,
    /// First instant, RFC 3339.
    #[schema(format = DateTime)]
    pub start: String,
    /// Last instant, RFC 3339.
    #[schema(format = DateTime)]
    pub end: String,
    /// Number of points.
    pub points: usize,
    /// SHA-256 (hex) of the uploaded CSV text.
    pub sha256: String,
    /// When the name was first stored, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// When the series was last stored (replaced), RFC 3339.
    #[schema(format = DateTime)]
    pub updated: String,
}

impl From<IndexRecord> for IndexView {
    fn from(r: IndexRecord) -> Self {
        Self {
            name: r.name,
            value_column: r.value_column,
            start: r.start.to_rfc3339(),
            end: r.end.to_rfc3339(),
            points: r.points,
            sha256: r.sha256,
            created: r.created.to_rfc3339(),
            updated: r.updated.to_rfc3339(),
        }
    }
}

/// One point of an index series.
#[derive(Debug, Serialize, ToSchema)]
pub struct IndexPoint {
    /// The instant, RFC 3339.
    #[schema(format = DateTime)]
    pub time: String,
    /// The value, nT.
    pub value_nt: f64,
}

/// An index series with its points.
#[derive(Debug, Serialize, ToSchema)]
pub struct IndexSeriesView {
    /// The series' record.
    #[serde(flatten)]
    pub index: IndexView,
    /// The points in time order.
    pub values: Vec<IndexPoint>,
}

/// Lists the stored index series by name (without their points).
#[utoipa::path(
    get,
    path = "/indices",
    tag = "indices",
    responses(
        (status = 200, description = "The index series, by name.", body = Vec<IndexView>),
    )
)]
async fn list_indices(State(state): State<AppState>) -> Result<Json<Vec<IndexView>>, ApiError> {
    Ok(Json(
        state
            .store
            .indices()
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// One index series with its points.
#[utoipa::path(
    get,
    path = "/indices/{name}",
    tag = "indices",
    params(("name" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Index name.")),
    responses(
        (status = 200, description = "The series and its points.", body = IndexSeriesView),
        (status = 404, description = "No index of that name.", body = ErrorBody),
    )
)]
async fn get_index(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<IndexSeriesView>, ApiError> {
    let (record, series) = state.store.index_series(&name).await?;
    Ok(Json(IndexSeriesView {
        index: record.into(),
        values: series
            .points
            .iter()
            .map(|(t, v)| IndexPoint {
                time: t.to_rfc3339(),
                value_nt: *v,
            })
            .collect(),
    }))
}

/// Stores an index series under a name, replacing any series of that name.
///
/// The CSV is parsed in full first: a malformed file stores nothing.
#[utoipa::path(
    post,
    path = "/indices/{name}",
    tag = "indices",
    params(("name" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Index name (what a job's `model.external` names as `index:NAME`).")),
    request_body(
        description = "CSV: a header `time,<value column>` (the value column in nT, any name), then one row per instant, RFC 3339 UTC, strictly increasing.",
        content_type = "text/csv",
        content = String,
        example = "time,dst_nt\n2026-06-01T00:00:00Z,-10\n2026-06-01T00:10:00Z,-10.4\n",
    ),
    responses(
        (status = 200, description = "Replaced the series of that name.", body = IndexView),
        (status = 201, description = "Stored a new series.", body = IndexView, headers(
            ("Location" = String, description = "The series' URL, `/api/v1/indices/{name}`."),
        )),
        (status = 400, description = "The CSV does not parse (the message names the line and column), is not UTF-8, has other than two columns or no rows, or its instants do not increase.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/csv`.", body = ErrorBody),
        (status = 422, description = "The name is not 1 to 64 letters, digits, `.`, `_` or `-` starting with a letter or digit.", body = ErrorBody),
    )
)]
async fn put_index(
    State(state): State<AppState>,
    gate: Gate,
    Path(name): Path<String>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, ApiError> {
    check_id("index", &name)?;
    match media_type(&headers).as_deref() {
        Some("text/csv") => {}
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an index series is text/csv (time,<value column in nT>), not {}",
                other.unwrap_or("(none)")
            )));
        }
    }
    check_content_length(&headers, state.config.max_body_bytes)?;
    let bytes = read_body(body, state.config.max_body_bytes).await?;
    let text = String::from_utf8(bytes).map_err(|e| {
        ApiError::BadRequest(format!(
            "index CSV is not UTF-8 (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    super::nul::check_text("index CSV", &text)?;
    let (text, parsed) = blocking(move || {
        let parsed = parse_index_csv(&text);
        (text, parsed)
    })
    .await?;
    let series = parsed.map_err(|e| ApiError::BadRequest(format!("index CSV: {e}")))?;
    let store = state.store.gated(&gate.0);
    let (record, replaced) =
        super::write(async move { store.put_index(&name, &series, &text).await }).await?;
    let location = format!("/api/v1/indices/{}", record.name);
    let view = Json(IndexView::from(record));
    Ok(if replaced {
        (StatusCode::OK, view).into_response()
    } else {
        (StatusCode::CREATED, [(header::LOCATION, location)], view).into_response()
    })
}
