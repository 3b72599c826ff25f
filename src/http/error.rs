//! The one error type of the HTTP layer and its mapping to status codes.
//!
//! Every error response is JSON: `{"error": {"code": "...", "message": "..."}}`. Library and
//! store errors are mapped here, once: malformed input 400, unknown resource 404, conflict 409,
//! too large 413, unsupported media type 415, valid syntax but unusable 422. Responses produced
//! by layers below the handlers (unmatched routes, wrong methods, timeouts) are rewritten to
//! the same shape by [`json_errors`].

use axum::Json;
use axum::body::Body;
use axum::extract::Request;
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::store::StoreError;
use crate::task::BlockingError;

/// An HTTP error: a status and a message.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 400: the request is malformed (syntax, missing or mistyped fields).
    #[error("{0}")]
    BadRequest(String),
    /// 401: no or bad credentials.
    #[error("{0}")]
    Unauthorized(String),
    /// 403: credentials too weak for the route.
    #[error("{0}")]
    Forbidden(String),
    /// 404: the resource does not exist.
    #[error("{0}")]
    NotFound(String),
    /// 409: conflicts with the stored state.
    #[error("{0}")]
    Conflict(String),
    /// 413: the body exceeds the configured limit.
    #[error("{0}")]
    PayloadTooLarge(String),
    /// 415: the content type is not accepted by this route.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 422: well-formed but unusable (out of range, inconsistent).
    #[error("{0}")]
    Unprocessable(String),
    /// 408: the request's deadline passed before its work was committed; nothing was stored.
    #[error("{0}")]
    Timeout(String),
    /// 507: the database cannot be written (disk full or an I/O error on write); nothing of
    /// the request was stored.
    #[error("{0}")]
    StorageFull(String),
    /// 500: a fault of the service; details are logged, not returned.
    #[error("{0}")]
    Internal(String),
    /// 503: the service cannot answer now (database unavailable).
    #[error("{0}")]
    Unavailable(String),
}

impl ApiError {
    /// The status code.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::StorageFull(_) => StatusCode::INSUFFICIENT_STORAGE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
        }
    }

    /// The machine-readable code.
    pub fn code(&self) -> &'static str {
        code_for(self.status())
    }
}

/// The error code used for a status.
pub fn code_for(status: StatusCode) -> &'static str {
    match status.as_u16() {
        400 => "bad_request",
        401 => "unauthorized",
        403 => "forbidden",
        404 => "not_found",
        405 => "method_not_allowed",
        408 => "request_timeout",
        409 => "conflict",
        413 => "payload_too_large",
        415 => "unsupported_media_type",
        422 => "unprocessable",
        503 => "unavailable",
        507 => "storage_full",
        s if s >= 500 => "internal",
        _ => "error",
    }
}

/// The JSON body of every error response: `{"error": {"code", "message"}}`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// The content of an `ErrorBody`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// Machine-readable code, one per status: `bad_request` (400), `unauthorized` (401),
    /// `forbidden` (403), `not_found` (404), `method_not_allowed` (405), `request_timeout` (408),
    /// `conflict` (409), `payload_too_large` (413), `unsupported_media_type` (415),
    /// `unprocessable` (422), `internal` (500), `unavailable` (503), `storage_full` (507).
    #[schema(example = "not_found")]
    pub code: String,
    /// Human-readable explanation naming the offending field, line or resource.
    #[schema(example = "satellite \"sat-1\" not found")]
    pub message: String,
}

/// The JSON error body.
pub fn error_body(code: &str, message: &str) -> ErrorBody {
    ErrorBody {
        error: ErrorDetail {
            code: code.to_string(),
            message: message.to_string(),
        },
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let message = match &self {
            ApiError::Internal(detail) => {
                tracing::error!(%detail, "internal error");
                "internal error (logged)".to_string()
            }
            other => other.to_string(),
        };
        let mut response = (status, Json(error_body(self.code(), &message))).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        }
        if status == StatusCode::UNAUTHORIZED {
            response
                .headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

impl From<BlockingError> for ApiError {
    fn from(e: BlockingError) -> Self {
        ApiError::Internal(e.to_string())
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        if e.is_storage_full() {
            tracing::error!(error = %e, "the database cannot be written");
            return ApiError::StorageFull(
                "the database cannot be written (storage full or an I/O error on write); nothing was stored"
                    .into(),
            );
        }
        match e {
            StoreError::DeadlinePassed => ApiError::Timeout(
                "the request timed out before its write committed; nothing was stored".into(),
            ),
            StoreError::NotFound(what) => ApiError::NotFound(format!("{what} not found")),
            StoreError::Conflict(msg) => ApiError::Conflict(msg),
            e if e.is_nul_in_text() => {
                ApiError::Unprocessable(crate::http::nul::NUL_REFUSED.to_string())
            }
            StoreError::Database(sqlx::Error::PoolTimedOut) => {
                tracing::warn!("no database connection in time");
                ApiError::Unavailable(
                    "no database connection in time: the database is unreachable, restarting \
                     or overloaded; nothing was stored, retry"
                        .into(),
                )
            }
            e if e.is_connection_lost() => {
                tracing::warn!(error = %e, "the database connection was lost");
                ApiError::Unavailable(format!(
                    "the database connection was lost ({e}); the request's uncommitted work \
                     was not stored, retry"
                ))
            }
            other => ApiError::Internal(other.to_string()),
        }
    }
}

/// Middleware: rewrites error responses that are not JSON (from the router or from layers
/// such as the timeout) into the JSON error shape, keeping the status.
pub async fn json_errors(request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (mut parts, _) = response.into_parts();
    let message = status.canonical_reason().unwrap_or("error").to_lowercase();
    let body = serde_json::to_string(&error_body(code_for(status), &message))
        .unwrap_or_else(|_| String::from("{}"));
    parts.headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    parts.headers.remove(header::CONTENT_LENGTH);
    Response::from_parts(parts, Body::from(body))
}

/// The answer to a panic in a handler (the [`tower_http::catch_panic`] layer): a JSON 500.
/// The panic message is logged, inside the request's span, so with its request id.
pub fn panic_response(panic: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let detail = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into());
    tracing::error!(panic = %detail, "a handler panicked");
    (
        StatusCode::INTERNAL_SERVER_ERROR,
        Json(error_body("internal", "internal error (logged)")),
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::routing::get;
    use tower::ServiceExt;
    use tower_http::catch_panic::CatchPanicLayer;

    #[tokio::test]
    async fn a_panicking_handler_answers_a_json_500() {
        let app = axum::Router::new()
            .route(
                "/boom",
                get(|| async {
                    let text = "é12345";
                    // A byte-position slice inside a multi-byte character, as in a parser bug.
                    let n = text.len() - 6;
                    text[n..].to_string()
                }),
            )
            .layer(CatchPanicLayer::custom(panic_response));
        let response = app
            .oneshot(Request::get("/boom").body(Body::empty()).unwrap())
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::INTERNAL_SERVER_ERROR);
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 16)
            .await
            .unwrap();
        let body: ErrorBody = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(body, error_body("internal", "internal error (logged)"));
    }

    #[test]
    fn store_errors_map_to_their_statuses() {
        assert_eq!(
            ApiError::from(StoreError::DeadlinePassed).status(),
            StatusCode::REQUEST_TIMEOUT
        );
        let full = StoreError::Database(sqlx::Error::Io(std::io::Error::new(
            std::io::ErrorKind::StorageFull,
            "no space",
        )));
        assert!(full.is_storage_full());
        let e = ApiError::from(full);
        assert_eq!((e.status().as_u16(), e.code()), (507, "storage_full"));
        assert_eq!(
            ApiError::from(StoreError::Conflict("x".into())).status(),
            StatusCode::CONFLICT
        );
    }
}
