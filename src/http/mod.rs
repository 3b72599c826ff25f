//! The HTTP API (axum): one module per resource, each with its own `router()`.
//!
//! Contract: `docs/architecture.md#http-api` (shapes: `openapi/openapi.json`), prefix `/api/v1`, JSON unless stated; errors are
//! `{"error": {"code", "message"}}` ([`error`]). Cross-cutting layers: a request id
//! (`x-request-id`, generated when absent and echoed back), a tracing span per request that
//! carries it, a request timeout that never answers 408 for committed work ([`deadline`]), a
//! catch-all for panics (a JSON 500, logged with the request id), a body limit, the JSON rewriting of layer errors, and the
//! bearer-token check of [`auth`] on every route but `/healthz` and the console's ([`ui`]), against the role each
//! resource's `router()` declares for each route (a route without one is refused, see [`auth`]).
//!
//! Each resource's `router()` is a [`utoipa_axum::router::OpenApiRouter`] whose routes are
//! annotated handlers, so [`router`] (what serves) and [`openapi()`] (the OpenAPI 3.1 document,
//! see [`openapi`](mod@openapi)) come from one route table.
//!
//! Handlers do I/O through the [`Store`](crate::store::Store) and hand CPU work (parsing
//! ephemerides, the field model) to blocking threads.

pub mod attitude;
pub mod auth;
pub mod calibrations;
pub mod cron_preview;
pub mod earth_orientation;
pub mod ephemerides;
pub mod error;
pub mod field;
pub mod fleet;
pub mod indices;
pub mod jobs;
pub mod mcap;
pub mod nul;
pub mod openapi;
pub mod ops;
pub mod residuals;
pub mod retention;
pub mod satellites;
pub mod schedules;
pub mod telemetry;
pub mod telemetry_read;
pub mod tokens;
pub mod ui;

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRequest, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderName, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use serde::Deserialize as _;
use serde::de::DeserializeOwned;
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;
use utoipa::OpenApi as _;
use utoipa_axum::router::OpenApiRouter;

/// The service's one blocking-pool helper, for the handlers (`?` maps its error to 500).
pub(crate) use crate::task::blocking;
pub use error::ApiError;

use crate::calibration::{Fit, Method};
use crate::jobs::{JobQueue, SchedulerWake};
use crate::metrics::Metrics;
use crate::store::{RetentionConfig, Store, StoreError, WriteGate};
use crate::time::Epoch;

/// Settings of the HTTP layer.
#[derive(Debug, Clone)]
pub struct HttpConfig {
    /// Largest accepted request body, bytes.
    pub max_body_bytes: u64,
    /// Time limit of a request, from its start to its response (see [`deadline`]).
    pub request_timeout: Duration,
    /// Most samples one telemetry read-back answers (the default and the maximum of its
    /// `limit`).
    pub max_readback_samples: u64,
}

/// Default of [`HttpConfig::max_readback_samples`].
pub const DEFAULT_MAX_READBACK_SAMPLES: u64 = 100_000;

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            max_body_bytes: 512 * 1024 * 1024,
            request_timeout: Duration::from_secs(300),
            max_readback_samples: DEFAULT_MAX_READBACK_SAMPLES,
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
    /// The service's telemetry retention (its default days).
    pub retention: RetentionConfig,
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
        .merge(retention::router())
        .merge(fleet::router())
        .merge(telemetry::router())
        .merge(telemetry_read::router())
        .merge(mcap::router())
        .merge(ephemerides::router())
        .merge(attitude::router())
        .merge(field::router())
        .merge(indices::router())
        .merge(earth_orientation::router())
        .merge(jobs::router())
        .merge(calibrations::router())
        .merge(residuals::router())
        .merge(schedules::router())
        .merge(cron_preview::router())
        .merge(tokens::router())
        .merge(ops::api_router())
        .merge(openapi::api_router());
    OpenApiRouter::with_openapi(openapi::ApiDoc::openapi())
        .nest("/api/v1", api)
        .merge(ops::router())
        .merge(openapi::router())
}

/// The OpenAPI 3.1 document of the API, from the same route table as [`router`], with the
/// access of every operation documented from its declaration (see [`auth`]). Needs no running
/// server.
///
/// # Panics
///
/// If a route declares no role (as [`router`]).
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut doc = routes().into_openapi();
    let table = auth::AccessTable::take(&mut doc).unwrap_or_else(|e| panic!("{e}"));
    openapi::document_access(&mut doc, &table);
    doc
}

/// The whole application: API routes under `/api/v1`, operations routes also at the root.
///
/// # Panics
///
/// If a route declares no role (see [`auth`]): a programming error, caught at start-up and by
/// every test that builds the router.
pub fn router(state: AppState) -> Router {
    serve(routes(), state)
}

/// [`router`] for a given route table.
fn serve(routes: OpenApiRouter<AppState>, state: AppState) -> Router {
    let (routes, mut doc) = routes.split_for_parts();
    let mut table = auth::AccessTable::take(&mut doc).unwrap_or_else(|e| panic!("{e}"));
    ui::declare_public(&mut table);
    let routes = routes.merge(ui::router());
    let authorizer = auth::Authorizer {
        state: state.clone(),
        table: Arc::new(table),
    };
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
        .layer(CatchPanicLayer::custom(error::panic_response))
        .layer(middleware::from_fn_with_state(
            state.config.request_timeout,
            deadline,
        ))
        .layer(DefaultBodyLimit::max(body_limit));
    routes
        .route_layer(middleware::from_fn(nul::reject_nul_in_url))
        .route_layer(middleware::from_fn_with_state(authorizer, auth::authorize))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            ops::count_requests,
        ))
        .fallback(|| async { ApiError::NotFound("no such route".into()) })
        .layer(layers)
        .with_state(state)
}

/// Middleware: the request time limit. Each request gets a [`WriteGate`] (in its extensions,
/// see [`Gate`]); when the limit passes, the gate is closed and the request answered 408, unless
/// a write under the gate has begun committing: then its outcome is awaited and answered. So a
/// 408 always means that nothing was stored.
pub async fn deadline(State(limit): State<Duration>, mut request: Request, next: Next) -> Response {
    let gate = WriteGate::new();
    request.extensions_mut().insert(gate.clone());
    let response = next.run(request);
    tokio::pin!(response);
    tokio::select! {
        r = &mut response => r,
        () = tokio::time::sleep(limit) => {
            if gate.close() {
                ApiError::Timeout(format!(
                    "the request did not complete within {} s; nothing was stored",
                    limit.as_secs_f64()
                ))
                .into_response()
            } else {
                response.await
            }
        }
    }
}

/// The request's [`WriteGate`] (from [`deadline`]; an open gate when the router runs without
/// it).
#[derive(Debug, Clone)]
pub struct Gate(pub WriteGate);

impl<S: Send + Sync> FromRequestParts<S> for Gate {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(Gate(
            parts
                .extensions
                .get::<WriteGate>()
                .cloned()
                .unwrap_or_default(),
        ))
    }
}

impl Gate {
    /// Claims the commit for a single-statement write that follows (408 if the deadline
    /// passed first): after this the deadline waits for the write and its answer.
    pub fn commit(&self) -> Result<(), ApiError> {
        if self.0.begin_commit() {
            Ok(())
        } else {
            Err(StoreError::DeadlinePassed.into())
        }
    }
}

/// Runs a store write in a task of its own, so that a request cut by its deadline (or by
/// shutdown) never drops it halfway: the write ends by committing or by rolling back at its
/// gate.
pub async fn write<T: Send + 'static>(
    work: impl Future<Output = Result<T, StoreError>> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::spawn(work)
        .await
        .map_err(|e| ApiError::Internal(format!("write task failed: {e}")))?
        .map_err(ApiError::from)
}

/// A JSON body whose rejections are mapped to [`ApiError`]: wrong content type 415, too large
/// 413, malformed 400.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ApiError> {
        use axum::extract::rejection::JsonRejection;
        let (parts, body) = req.into_parts();
        let bytes =
            match axum::body::Bytes::from_request(Request::from_parts(parts.clone(), body), state)
                .await
            {
                Ok(bytes) => bytes,
                Err(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                    return Err(ApiError::PayloadTooLarge(
                        "request body exceeds the configured limit".into(),
                    ));
                }
                Err(e) => return Err(ApiError::BadRequest(e.body_text())),
            };
        let req = Request::from_parts(parts, axum::body::Body::from(bytes.clone()));
        match axum::Json::<T>::from_request(req, state).await {
            Ok(axum::Json(v)) => {
                nul::check_json(&bytes)?;
                Ok(ApiJson(v))
            }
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

/// Parses an RFC 3339 query or body field, naming it in the error: 400 when malformed, 422 when
/// well-formed but outside the range of an instant (years 1678 to 2261).
pub fn parse_time(name: &str, value: &str) -> Result<Epoch, ApiError> {
    Epoch::parse_rfc3339(value).map_err(|e| match e {
        crate::time::TimeError::OutOfRange { .. } => {
            ApiError::Unprocessable(format!("{name}: {e}"))
        }
        e => ApiError::BadRequest(format!("{name}: {e}")),
    })
}

/// Deserializes an integer that JSON may write as `80714` or `80714.0` (JSON Schema's
/// `integer`): a number with a fractional part, or outside the range of `i64`, is refused.
pub fn integer<'de, D: serde::Deserializer<'de>>(d: D) -> Result<i64, D::Error> {
    let n = serde_json::Number::deserialize(d)?;
    if let Some(i) = n.as_i64() {
        return Ok(i);
    }
    match n.as_f64() {
        // 2^63 is exactly representable: the range check is exact.
        Some(f)
            if f.fract() == 0.0
                && (-9.223_372_036_854_776e18..9.223_372_036_854_776e18).contains(&f) =>
        {
            Ok(f as i64)
        }
        _ => Err(serde::de::Error::custom(format!(
            "expected an integer (i64), got {n}"
        ))),
    }
}

/// [`integer`] for an optional member (`null` or absent: `None`).
pub fn optional_integer<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<i64>, D::Error> {
    let n: Option<serde_json::Number> = Option::deserialize(d)?;
    n.map(|n| integer(n).map_err(serde::de::Error::custom))
        .transpose()
}

/// The estimator names of the API (the schema of `method` fields; parsed by
/// [`method_and_fit`]).
// Documentation type (never built): `method` travels as a string.
#[derive(utoipa::ToSchema)]
#[schema(rename_all = "lowercase")]
pub enum MethodName {
    /// TWOSTEP then a corrected-score Newton step (the default).
    Consistent,
    /// Alonso & Shuster's TWOSTEP.
    Twostep,
    /// The centered linear estimator alone.
    Centered,
    /// The attitude-aided vector fit: the sensor model of `consistent` plus the misalignment
    /// of the sensor to the body frame, fitted on the three components of the reference field
    /// rotated into the body frame by the satellite's attitude histories
    /// (`POST /satellites/{sat}/attitude`); `model` may name `aux` channels only.
    Vector,
}

/// The fit kinds of the API (the schema of `fit` fields; parsed by [`method_and_fit`]).
// Documentation type (never built): `fit` travels as a string.
#[derive(utoipa::ToSchema)]
#[schema(rename_all = "lowercase")]
pub enum FitName {
    /// Bias and symmetric D, 9 parameters (the default).
    Symmetric,
    /// Bias and the diagonal of D, 6 parameters.
    Diagonal,
    /// Bias only, 3 parameters.
    Bias,
    /// The largest of bias, diagonal, symmetric that converges, is physical and whose added
    /// parameters are significant; the version's `fit` names the one chosen and
    /// `fit_selection` says why.
    Auto,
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

/// The longest satellite name, characters.
pub const MAX_NAME_CHARS: usize = 256;

/// Checks a human-readable name: at most [`MAX_NAME_CHARS`] characters (422 otherwise).
pub fn check_name(kind: &str, name: &str) -> Result<(), ApiError> {
    let n = name.chars().count();
    if n > MAX_NAME_CHARS {
        return Err(ApiError::Unprocessable(format!(
            "{kind} name: {n} characters, at most {MAX_NAME_CHARS}"
        )));
    }
    Ok(())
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

/// Reads and drops what is left of a request body, at most `budget` bytes (then it stops: the
/// connection is closed anyway), so that an early error answer reaches the client instead of
/// being lost to a connection reset. The request timeout bounds how long this takes.
pub async fn discard_rest<S, E>(stream: &mut S, budget: u64)
where
    S: futures_util::Stream<Item = Result<axum::body::Bytes, E>> + Unpin,
{
    use futures_util::StreamExt;
    let mut left = budget;
    while let Some(Ok(chunk)) = stream.next().await {
        match left.checked_sub(chunk.len() as u64) {
            Some(rest) => left = rest,
            None => return,
        }
    }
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
