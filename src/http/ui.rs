//! The operator console: a small single-page application served by the service itself, with
//! no network access needed.
//!
//! - `GET /` redirects to `/ui/` (303), as does `GET /ui`.
//! - `GET /ui/` and every deep link under it (`/ui/satellites/{sat}/sensors/{sensor}`,
//!   `…/calibrations/{version}`, `/ui/jobs`, `/ui/schedules`, `/ui/api`) serve the same
//!   `index.html` shell; the page's script reads the path and renders the page.
//! - `GET /ui/assets/{file}` serves the script modules and the style sheet.
//!
//! The files live in `src/http/ui/` and are embedded in the binary ([`ASSETS`], with
//! `include_bytes!`): no CDN, no build chain, no vendored code. Every answer of these routes
//! carries a strict `Content-Security-Policy` ([`CSP`]: scripts and styles only from the
//! service, no inline code), `X-Content-Type-Options: nosniff`, `Referrer-Policy: no-referrer`
//! and `Cache-Control: no-cache` with an `ETag` (a strong validator from the content's
//! SHA-256), so a browser revalidates and gets a 304 while the binary is unchanged.
//!
//! The routes are public: the page holds no secret (the token is typed in by the operator and
//! kept in the tab's `sessionStorage`), and every API call it makes carries the bearer token and
//! is authorized as any other. They are declared public to [`super::auth`] with
//! [`declare_public`] and are not in the OpenAPI document, which describes the JSON API (a
//! catch-all path is not expressible in it, and schemathesis would fuzz HTML pages).

use std::sync::LazyLock;

use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::get;
use sha2::{Digest, Sha256};

use super::auth::{Access, AccessTable};
use super::{ApiError, AppState};

/// The policy sent with every console answer: nothing but the service's own scripts, styles,
/// API calls and (for downloads and SVG) `data:` images; no inline script or style, no
/// framing, no `<base>`, forms only to the service.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
    img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'self'; \
    frame-ancestors 'none'";

/// The route patterns of the console (all `GET`, hence also `HEAD`).
pub const ROUTES: [&str; 5] = ["/", "/ui", "/ui/", "/ui/assets/{file}", "/ui/{*path}"];

/// One embedded file: name under `/ui/assets/`, media type and content.
pub struct Asset {
    /// File name (as in the URL).
    pub name: &'static str,
    /// `Content-Type` it is served with.
    pub media_type: &'static str,
    /// The bytes.
    pub bytes: &'static [u8],
}

macro_rules! asset {
    ($name:literal, $media:expr) => {
        Asset {
            name: $name,
            media_type: $media,
            bytes: include_bytes!(concat!("ui/", $name)),
        }
    };
}

/// The media type of the script modules.
const JS: &str = "text/javascript; charset=utf-8";

/// The files served under `/ui/assets/`.
pub const ASSETS: &[Asset] = &[
    asset!("app.js", JS),
    asset!("api.js", JS),
    asset!("dom.js", JS),
    asset!("plot.js", JS),
    asset!("params.js", JS),
    asset!("residuals.js", JS),
    asset!("fleet.js", JS),
    asset!("sensor.js", JS),
    asset!("version.js", JS),
    asset!("jobs.js", JS),
    asset!("schedules.js", JS),
    asset!("apidoc.js", JS),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("favicon.svg", "image/svg+xml"),
];

/// The page shell every console path answers with.
const INDEX: &[u8] = include_bytes!("ui/index.html");

/// The `ETag` of `bytes`: the first 16 bytes of its SHA-256 in hex, quoted.
fn etag(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let hex: String = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
    format!("\"{hex}\"")
}

/// The ETags of [`INDEX`] and of each of [`ASSETS`] (same order), computed once.
static ETAGS: LazyLock<(String, Vec<String>)> =
    LazyLock::new(|| (etag(INDEX), ASSETS.iter().map(|a| etag(a.bytes)).collect()));

/// The console routes, to merge into the application router (see [`declare_public`]).
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/", get(|| async { Redirect::to("/ui/") }))
        .route("/ui", get(|| async { Redirect::to("/ui/") }))
        .route("/ui/", get(index))
        .route("/ui/assets/{file}", get(asset))
        .route("/ui/{*path}", get(index))
}

/// Declares the console routes public in `table` (the token check lets them through).
pub fn declare_public(table: &mut AccessTable) {
    for route in ROUTES {
        table.declare(route, Method::GET, Access::Public);
    }
}

/// The headers every console answer carries.
fn security_headers(headers: &mut HeaderMap) {
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
}

/// Answers `bytes` as `media_type`, or 304 when the request's `If-None-Match` has its ETag.
fn cached(
    request: &HeaderMap,
    media_type: &'static str,
    tag: &str,
    bytes: &'static [u8],
) -> Response {
    let matches = request
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == tag || t.trim() == "*"));
    let mut response = if matches {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        ([(header::CONTENT_TYPE, media_type)], bytes).into_response()
    };
    let headers = response.headers_mut();
    security_headers(headers);
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Ok(tag) = HeaderValue::from_str(tag) {
        headers.insert(header::ETAG, tag);
    }
    response
}

/// `GET /ui/` and every deep link: the page shell.
async fn index(headers: HeaderMap) -> Response {
    cached(&headers, "text/html; charset=utf-8", &ETAGS.0, INDEX)
}

/// `GET /ui/assets/{file}`: an embedded file, 404 for an unknown name.
async fn asset(Path(file): Path<String>, headers: HeaderMap) -> Response {
    match ASSETS.iter().position(|a| a.name == file) {
        Some(i) => {
            let a = &ASSETS[i];
            cached(&headers, a.media_type, &ETAGS.1[i], a.bytes)
        }
        None => {
            let mut response =
                ApiError::NotFound(format!("no console asset named {file:?}")).into_response();
            security_headers(response.headers_mut());
            response
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_has_a_distinct_name_and_a_known_media_type() {
        let mut names: Vec<&str> = ASSETS.iter().map(|a| a.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), ASSETS.len());
        for a in ASSETS {
            let expected = match a.name.rsplit('.').next() {
                Some("js") => JS,
                Some("css") => "text/css; charset=utf-8",
                Some("svg") => "image/svg+xml",
                other => panic!("{}: unexpected extension {other:?}", a.name),
            };
            assert_eq!(a.media_type, expected, "{}", a.name);
            assert!(!a.bytes.is_empty(), "{} is empty", a.name);
        }
    }

    #[test]
    fn the_shell_loads_only_its_own_assets_without_inline_code() {
        let html = std::str::from_utf8(INDEX).unwrap();
        assert!(!html.contains("<style"), "inline style in index.html");
        assert!(
            !html.contains("style="),
            "inline style attribute in index.html"
        );
        assert!(!html.contains("http://") && !html.contains("https://"));
        for tag in html.split("<script").skip(1) {
            let head = tag.split('>').next().unwrap_or("");
            assert!(head.contains("src=\"/ui/assets/"), "inline script: {head}");
        }
        for a in ASSETS.iter().filter(|a| a.name.ends_with(".js")) {
            let text = std::str::from_utf8(a.bytes).unwrap();
            assert!(
                !text.contains("innerHTML") && !text.contains("eval("),
                "{} builds markup from strings",
                a.name
            );
            for line in text
                .lines()
                .filter(|l| l.trim_start().starts_with("import"))
            {
                assert!(
                    line.contains("\"./"),
                    "{}: import from elsewhere: {line}",
                    a.name
                );
            }
        }
    }

    #[test]
    fn etags_differ_with_content() {
        assert_ne!(etag(b"a"), etag(b"b"));
        assert_eq!(etag(b"a"), etag(b"a"));
        assert_eq!(etag(b"a").len(), 34);
    }
}
