//! Operations routes: `GET /healthz` (public; checks that the database takes writes) and `GET /metrics`
//! (Prometheus text format), mounted at the root ([`router`]) and under `/api/v1`
//! ([`api_router`]); and the middleware that counts requests for the metrics.

use axum::Json;
use axum::extract::{MatchedPath, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::openapi::with_operation_id_suffix;
use super::{ApiError, AppState};
use crate::store::Role;

/// The routes of this resource, at the root.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::public(routes!(healthz)))
        .routes(auth::role(Role::Viewer, routes!(metrics)))
}

/// The same routes for mounting under `/api/v1` (operation ids `healthz_api`, `metrics_api`).
pub fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::public(with_operation_id_suffix(
            routes!(healthz),
            "_api",
        )))
        .routes(auth::role(
            Role::Viewer,
            with_operation_id_suffix(routes!(metrics), "_api"),
        ))
}

/// The answer of a health check.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Health {
    /// Always `ok` (a failing check is a 503 error instead).
    #[schema(example = "ok")]
    pub status: &'static str,
    /// The service version (Cargo package version).
    pub version: &'static str,
    /// The database backend: `sqlite` or `postgres`.
    #[schema(example = "sqlite")]
    pub backend: &'static str,
    /// Whether the database took the check's write (always true in a 200 answer).
    pub writable: bool,
}

/// The metrics in the Prometheus text exposition format 0.0.4: counters
/// `magcal_http_requests_total{route,method,status}` and `magcal_samples_ingested_total`, the
/// gauges `magcal_jobs{status}`, `magcal_telemetry_stored_bytes{satellite,sensor}` and
/// `magcal_telemetry_stored_samples{satellite,sensor}`, the histogram
/// `magcal_job_duration_seconds{outcome}`.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(utoipa::ToSchema)]
#[schema(value_type = String)]
pub struct MetricsText(pub String);

/// Health check: the service runs and its database can be written.
///
/// The check rewrites one row of the database and, on SQLite, looks at the free space of its
/// file system (at least 1 MiB), so a full disk, a read-only file, a database locked for too
/// long or a lost connection to PostgreSQL is reported here (503, with the backend and the
/// reason) before an ingest fails. The store reconnects by itself once the database answers
/// again.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "operations",
    responses(
        (status = 200, description = "Healthy: the database answers and takes writes.", body = Health),
        (status = 503, description = "The database does not answer or cannot be written now; the message says why (for example the free space left).", body = ErrorBody),
    )
)]
async fn healthz(State(state): State<AppState>) -> Result<Json<Health>, ApiError> {
    let backend = state.store.backend().as_str();
    state.store.check_writable().await.map_err(|e| {
        let reason = if e.is_storage_full() {
            format!("the {backend} database cannot be written: storage full ({e})")
        } else {
            format!("the {backend} database cannot be written: {e}")
        };
        tracing::warn!(%reason, "health check failed");
        ApiError::Unavailable(reason)
    })?;
    Ok(Json(Health {
        status: "ok",
        version: env!("CARGO_PKG_VERSION"),
        backend,
        writable: true,
    }))
}

/// Prometheus metrics.
///
/// HTTP requests by route, method and status, samples ingested, jobs by status, job
/// durations and the telemetry stored per sensor (bytes and samples).
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses(
        (status = 200, description = "The metrics.", body = MetricsText,
            content_type = "text/plain; version=0.0.4"),
    )
)]
async fn metrics(State(state): State<AppState>) -> Result<Response, ApiError> {
    let jobs = state.store.job_counts().await?;
    let stored = state.store.stored_telemetry().await?;
    let text = state.metrics.render(&jobs, &stored);
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
        .into_response())
}

/// Middleware (a route layer, so it sees the requests to existing routes only; unmatched paths
/// answer 404 uncounted): counts requests by matched route, method and status.
pub async fn count_requests(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
        .unwrap_or_else(|| "unmatched".into());
    let method = request.method().to_string();
    let response = next.run(request).await;
    state
        .metrics
        .record_http(&route, &method, response.status().as_u16());
    response
}
