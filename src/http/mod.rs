//! The HTTP API (axum): one module per resource, each with its own `router()`.
//!
//! Contract: DESIGN.md §5, prefix `/api/v1`, JSON unless stated; errors are
//! `{"error": {"code", "message"}}` ([`error`]). Cross-cutting layers: a request id
//! (`x-request-id`, generated when absent and echoed back), a tracing span per request that
//! carries it, a request timeout, a body limit, the JSON rewriting of layer errors, and the
//! bearer-token check of [`auth`] on every route but `/healthz`.
//!
//! Each resource's `router()` is a [`utoipa_axum::router::OpenApiRouter`] whose routes are
//! annotated handlers, so [`router`] (what serves) and [`openapi()`] (the OpenAPI 3.1 document,
//! see [`openapi`](mod@openapi)) come from one route table.
//!
//! Handlers do I/O through the [`Store`](crate::store::Store) and hand CPU work (parsing
//! ephemerides, the field model) to blocking threads.

pub mod auth;
pub mod calibrations;
pub mod ephemerides;
pub mod error;
pub mod field;
pub mod jobs;
pub mod mcap;
pub mod openapi;
pub mod ops;
pub mod satellites;
pub mod schedules;
pub mod telemetry;
pub mod tokens;

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRequest, Request};
use axum::http::{HeaderName, StatusCode};
use axum::middleware;
use serde::de::DeserializeOwned;
use tower::ServiceBuilder;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi as _;
use utoipa_axum::router::OpenApiRouter;

pub use error::ApiError;

use crate::calibration::{Fit, Method};
use crate::jobs::{JobQueue, SchedulerWake};
use crate::metrics::Metrics;
use crate::store::Store;
use crate::time::Epoch;

/// Settings of the HTTP layer.
#[derive(Debug, Clone)]
pub struct HttpConfig {
    /// Largest accepted request body, bytes.
    pub max_body_bytes: u64,
    /// Time limit of a request, from its start to its response.
    pub request_timeout: Duration,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            max_body_bytes: 512 * 1024 * 1024,
            request_timeout: Duration::from_secs(300),
        }
    }
}

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    /// The store.
    pub store: Store,
    /// The job queue (to wake the workers).
    pub jobs: JobQueue,
    /// Wakes the scheduler when schedules change.
    pub schedules: SchedulerWake,
    /// Counters and histograms for `/metrics`.
    pub metrics: Arc<Metrics>,
    /// Settings.
    pub config: Arc<HttpConfig>,
}

/// The route table with its documentation: API routes under `/api/v1`, the operations routes
/// (`/healthz`, `/metrics`, `/openapi.json`) also at the root.
fn routes() -> OpenApiRouter<AppState> {
    let api = OpenApiRouter::default()
        .merge(satellites::router())
        .merge(telemetry::router())
        .merge(mcap::router())
        .merge(ephemerides::router())
        .merge(field::router())
        .merge(jobs::router())
        .merge(calibrations::router())
        .merge(schedules::router())
        .merge(tokens::router())
        .merge(ops::api_router())
        .merge(openapi::api_router());
    OpenApiRouter::with_openapi(openapi::ApiDoc::openapi())
        .nest("/api/v1", api)
        .merge(ops::router())
        .merge(openapi::router())
}

/// The OpenAPI 3.1 document of the API, from the same route table as [`router`], with the
/// access of every operation documented from [`auth::required_role`]. Needs no running server.
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut doc = routes().into_openapi();
    openapi::document_access(&mut doc);
    doc
}

/// The whole application: API routes under `/api/v1`, operations routes also at the root.
pub fn router(state: AppState) -> Router {
    let (routes, _) = routes().split_for_parts();
    let request_id = HeaderName::from_static("x-request-id");
    let body_limit = usize::try_from(state.config.max_body_bytes).unwrap_or(usize::MAX);
    let layers = ServiceBuilder::new()
        .layer(middleware::from_fn(error::json_errors))
        .layer(SetRequestIdLayer::new(request_id.clone(), MakeRequestUuid))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            let id = req.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
            tracing::info_span!("request", method = %req.method(), uri = %req.uri(), request_id = %id)
        }))
        .layer(PropagateRequestIdLayer::new(request_id))
        .layer(TimeoutLayer::with_status_code(StatusCode::REQUEST_TIMEOUT, state.config.request_timeout))
        .layer(DefaultBodyLimit::max(body_limit));
    routes
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::authorize,
        ))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            ops::count_requests,
        ))
        .fallback(|| async { ApiError::NotFound("no such route".into()) })
        .layer(layers)
        .with_state(state)
}

/// A JSON body whose rejections are mapped to [`ApiError`]: wrong content type 415, too large
/// 413, malformed 400.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        use axum::extract::rejection::JsonRejection;
        match axum::Json::<T>::from_request(req, state).await {
            Ok(axum::Json(v)) => Ok(ApiJson(v)),
            Err(JsonRejection::MissingJsonContentType(_)) => Err(ApiError::UnsupportedMediaType(
                "expected Content-Type: application/json".into(),
            )),
            Err(JsonRejection::BytesRejection(e))
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE =>
            {
                Err(ApiError::PayloadTooLarge(
                    "request body exceeds the configured limit".into(),
                ))
            }
            Err(e) => Err(ApiError::BadRequest(e.body_text())),
        }
    }
}

/// Parses an RFC 3339 query or body field, naming it in the error (400).
pub fn parse_time(name: &str, value: &str) -> Result<Epoch, ApiError> {
    Epoch::parse_rfc3339(value).map_err(|e| ApiError::BadRequest(format!("{name}: {e}")))
}

/// The estimator and fit kind of a request: the service defaults (`consistent`, `symmetric`)
/// when absent, 422 for an unknown name.
pub fn method_and_fit(method: Option<&str>, fit: Option<&str>) -> Result<(Method, Fit), ApiError> {
    let method = method
        .unwrap_or(Method::Consistent.as_str())
        .parse()
        .map_err(ApiError::Unprocessable)?;
    let fit = fit
        .unwrap_or(Fit::Symmetric.as_str())
        .parse()
        .map_err(ApiError::Unprocessable)?;
    Ok((method, fit))
}

/// Checks a client-chosen id: 1 to 64 characters of letters, digits, `.`, `_`, `-`, starting with
/// a letter or digit (422 otherwise).
pub fn check_id(kind: &str, id: &str) -> Result<(), ApiError> {
    let ok = !id.is_empty()
        && id.len() <= 64
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
        && id.as_bytes()[0].is_ascii_alphanumeric();
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unprocessable(format!(
            "{kind} id {id:?}: use 1 to 64 letters, digits, '.', '_' or '-', starting with a letter or digit"
        )))
    }
}

/// The media type of a request (lower case, without parameters), if any.
pub fn media_type(headers: &axum::http::HeaderMap) -> Option<String> {
    headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
}

/// Rejects a declared Content-Length above the limit before reading (413).
pub fn check_content_length(headers: &axum::http::HeaderMap, limit: u64) -> Result<(), ApiError> {
    let declared = headers
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    match declared {
        Some(n) if n > limit => Err(ApiError::PayloadTooLarge(format!(
            "request body of {n} bytes exceeds the limit of {limit} bytes"
        ))),
        _ => Ok(()),
    }
}

/// The 413 error of a body over `limit` bytes.
pub fn too_large(limit: u64) -> ApiError {
    ApiError::PayloadTooLarge(format!("request body exceeds the limit of {limit} bytes"))
}

/// Collects a request body of at most `limit` bytes (413 beyond it).
pub async fn read_body(body: axum::body::Body, limit: u64) -> Result<Vec<u8>, ApiError> {
    use futures_util::StreamExt;
    let mut stream = body.into_data_stream();
    let mut out = Vec::new();
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        if (out.len() + chunk.len()) as u64 > limit {
            return Err(too_large(limit));
        }
        out.extend_from_slice(&chunk);
    }
    Ok(out)
}

/// Runs CPU-bound work on the blocking pool.
pub async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::Internal(format!("worker thread failed: {e}")))
}
