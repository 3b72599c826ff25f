//! The OpenAPI 3.1 contract of the HTTP API, generated from the code.
//!
//! Every handler carries a `#[utoipa::path]` annotation (method, path, parameters, request body,
//! responses) and every resource module returns a [`utoipa_axum::router::OpenApiRouter`], so the
//! document is collected from the same route table that serves the requests
//! ([`super::openapi()`]); a route cannot be mounted without being described. This module holds
//! the document's frame ([`ApiDoc`]: info, servers, tags, the bearer security scheme), the
//! access pass [`document_access`] that derives each operation's security and its 401/403
//! responses from the access its router declares ([`super::auth::AccessTable`], the table the
//! authorization middleware enforces), the
//! responses that the layers can give on any route, the canonical serialisation
//! ([`to_json`]), and the `GET /openapi.json` route. The committed `openapi/openapi.json` is
//! `magcal openapi` output; `tests/it/openapi.rs` fails when it differs from what the code
//! generates.

use std::sync::OnceLock;

use axum::http::{Method, header};
use axum::response::{IntoResponse, Response};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::openapi::{
    ContentBuilder, HeaderBuilder, ObjectBuilder, PathItem, Ref, RefOr, ResponseBuilder,
    SecurityRequirement, Type,
};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouter};
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Access, AccessTable};
use super::error::{ErrorBody, ErrorDetail};
use crate::store::Role;

/// The name of the bearer security scheme in `components/securitySchemes`.
pub const BEARER: &str = "bearer";

/// The frame of the document: info, servers, tags, shared schemas and the security scheme. The
/// paths come from the routers.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "magcal",
        version = env!("CARGO_PKG_VERSION"),
        description = "Magnetometer calibration service: satellites and their magnetometers, \
telemetry and ephemeris ingest, index series for the external field, Earth-orientation tables, the IGRF-14 reference field, calibration jobs (TWOSTEP, \
consistent, centered), versioned calibrations with an audited lifecycle and uplink export, \
and periodic recalibration schedules.\n\n\
All API paths carry the `/api/v1` prefix; `/healthz`, `/metrics` and `/openapi.json` are \
also served at the root. Bodies are JSON unless an operation states another media type. \
Every route but `/healthz` needs `Authorization: Bearer <token>`; roles are ordered \
viewer < operator < approver < admin, each including the ones before it, and each operation \
states the role it needs. Every error is `{\"error\": {\"code\", \"message\"}}` (`ErrorBody`).",
    ),
    servers((
        url = "/",
        description = "The service root (paths include the /api/v1 prefix)"
    )),
    tags(
        (name = "satellites", description = "Satellites and their magnetometers (sensors); ids are client-chosen slugs."),
        (name = "telemetry", description = "Magnetometer samples of a sensor: ingest (CSV, JSON, NDJSON, MCAP) and read-back."),
        (name = "ephemerides", description = "Orbits of a satellite: CCSDS OEM, TLE or state-vector CSV."),
        (name = "attitude", description = "Attitude histories of a satellite for vector jobs: CCSDS AEM (KVN), the attitude CSV, or an attitude topic of an MCAP recording."),
        (name = "indices", description = "Index series (Dst, a ring-current index; nT) for the external-field model of jobs: CSV upload and read-back."),
        (name = "earth-orientation", description = "Earth-orientation parameters (UT1 - UTC, polar motion, celestial-pole offsets) for the rotation to ITRF: IERS finals2000A or C04 upload, the newest in force."),
        (name = "field", description = "The IGRF-14 reference field at a point."),
        (name = "jobs", description = "Calibration jobs: queued, run by the workers, producing a calibration version."),
        (name = "calibrations", description = "Calibration versions of a sensor, their lifecycle (candidate, approved, rejected, uplinked, superseded) and the uplink export."),
        (name = "schedules", description = "Periodic recalibration: a cron expression in UTC queues a job for the preceding window."),
        (name = "tokens", description = "API tokens and their roles (admin only)."),
        (name = "operations", description = "Health, Prometheus metrics and this document."),
    ),
    components(schemas(ErrorBody, ErrorDetail)),
    modifiers(&Frame),
)]
pub struct ApiDoc;

/// Adds the bearer security scheme and the responses the layers give on any route.
struct Frame;

impl utoipa::Modify for Frame {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let components = doc
            .components
            .get_or_insert_with(utoipa::openapi::Components::new);
        let mut bearer = Http::new(HttpAuthScheme::Bearer);
        bearer.description = Some(
            "An API token created with `magcal token create` or `POST /api/v1/tokens`; only its \
             SHA-256 is stored."
                .into(),
        );
        components.add_security_scheme(BEARER, SecurityScheme::Http(bearer));
        for (name, description) in SHARED_RESPONSES {
            let mut response = ResponseBuilder::new().description(*description).content(
                "application/json",
                ContentBuilder::new()
                    .schema(Some(Ref::from_schema_name("ErrorBody")))
                    .build(),
            );
            if *name == "Unauthorized" {
                let string = ObjectBuilder::new().schema_type(Type::String).build();
                response = response.header(
                    "WWW-Authenticate",
                    HeaderBuilder::new()
                        .schema(Some(string))
                        .description(Some("`Bearer`"))
                        .build(),
                );
            }
            components
                .responses
                .insert(name.to_string(), RefOr::T(response.build()));
        }
    }
}

/// The responses in `components/responses`, by name: what the authorization check and the
/// layers (timeout, store access, internal faults) can answer on any route.
const SHARED_RESPONSES: &[(&str, &str)] = &[
    (
        "Unauthorized",
        "No `Authorization: Bearer <token>` header, or an unknown, revoked or expired token.",
    ),
    (
        "Forbidden",
        "The token's role is below the role this operation needs.",
    ),
    (
        "RequestTimeout",
        "The request did not complete within the configured time limit; nothing of it was \
         stored (a write that began committing is always awaited and answered).",
    ),
    (
        "StorageFull",
        "The database cannot be written (disk full, or an I/O error on write); nothing of the \
         request was stored.",
    ),
    (
        "Internal",
        "A fault of the service; the details are logged, not returned.",
    ),
    (
        "Unavailable",
        "The database is unreachable, restarting or busy (the message says which); what the \
         request had not committed is not stored. Retry later (`Retry-After`).",
    ),
    (
        "NulInText",
        "A text of the request (a path or query parameter, a string of the JSON body, a line \
         of an uploaded text) holds a NUL character (U+0000), which no stored text may hold; \
         nothing was stored.",
    ),
];

/// What an operation's own 422 description gains: the NUL refusal every route gives.
const NUL_SENTENCE: &str = " Or a text of the request holds a NUL character (U+0000).";

/// The operations of a path item with their methods.
pub(crate) fn operations_mut(
    item: &mut PathItem,
) -> impl Iterator<Item = (Method, &mut utoipa::openapi::path::Operation)> {
    [
        (Method::GET, item.get.as_mut()),
        (Method::PUT, item.put.as_mut()),
        (Method::POST, item.post.as_mut()),
        (Method::DELETE, item.delete.as_mut()),
        (Method::PATCH, item.patch.as_mut()),
        (Method::HEAD, item.head.as_mut()),
        (Method::OPTIONS, item.options.as_mut()),
        (Method::TRACE, item.trace.as_mut()),
    ]
    .into_iter()
    .filter_map(|(m, op)| Some((m, op?)))
}

/// Documents access on every operation from `table` (taken from `doc` by
/// [`AccessTable::take`]), the table the authorization middleware enforces: the bearer security requirement, the role in the description and the
/// 401 (and, above `viewer`, 403) responses; and the responses every route can give (408, 422
/// for a NUL in a text, 500, 503; 507 for the writing methods), unless the operation
/// describes them itself (an own 422 gains the NUL sentence).
pub fn document_access(doc: &mut utoipa::openapi::OpenApi, table: &AccessTable) {
    for (path, item) in doc.paths.paths.iter_mut() {
        for (method, op) in operations_mut(item) {
            // Every operation is in the table (`AccessTable::take` fails otherwise).
            let Some(access) = table.access(&method, path) else {
                continue;
            };
            let role = match access {
                Access::Role(role) => Some(role),
                Access::Public => None,
            };
            match op.responses.responses.get_mut("422") {
                Some(RefOr::T(own)) if !own.description.ends_with(NUL_SENTENCE) => {
                    own.description.push_str(NUL_SENTENCE);
                }
                _ => {}
            }
            let mut shared = vec![
                ("408", "RequestTimeout"),
                ("422", "NulInText"),
                ("500", "Internal"),
                ("503", "Unavailable"),
            ];
            if method != Method::GET {
                shared.push(("507", "StorageFull"));
            }
            let access = match role {
                None => "Public: no token needed.".to_string(),
                Some(role) => {
                    op.security = Some(vec![SecurityRequirement::new::<_, [&str; 0], &str>(
                        BEARER,
                        [],
                    )]);
                    shared.push(("401", "Unauthorized"));
                    if role > Role::Viewer {
                        shared.push(("403", "Forbidden"));
                    }
                    format!("Requires a token with role `{role}` or higher.")
                }
            };
            op.description = Some(match op.description.take() {
                Some(d) if !d.is_empty() => format!("{d}\n\n{access}"),
                _ => access,
            });
            for (status, name) in shared {
                op.responses
                    .responses
                    .entry(status.to_string())
                    .or_insert_with(|| RefOr::Ref(Ref::from_response_name(name)));
            }
        }
    }
}

/// Appends `suffix` to every operation id of `routes` (for routes mounted a second time, at
/// another prefix, so that operation ids stay unique).
pub fn with_operation_id_suffix(
    mut routes: UtoipaMethodRouter<AppState>,
    suffix: &str,
) -> UtoipaMethodRouter<AppState> {
    for item in routes.1.paths.values_mut() {
        for (_, op) in operations_mut(item) {
            if let Some(id) = op.operation_id.as_mut() {
                id.push_str(suffix);
            }
        }
    }
    routes
}

/// The canonical serialisation of the document: pretty-printed JSON with a trailing newline
/// (the form of the committed `openapi/openapi.json`).
pub fn to_json(doc: &utoipa::openapi::OpenApi) -> String {
    let mut text = doc
        .to_pretty_json()
        .unwrap_or_else(|e| serde_json::json!({ "error": e.to_string() }).to_string());
    text.push('\n');
    text
}

/// The document as served, generated once.
fn served() -> &'static str {
    static DOCUMENT: OnceLock<String> = OnceLock::new();
    DOCUMENT.get_or_init(|| to_json(&super::openapi()))
}

/// This OpenAPI document.
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "operations",
    responses(
        (status = 200, description = "The OpenAPI 3.1 document of this service (the committed \
            `openapi/openapi.json`).", body = Object, content_type = "application/json"),
    )
)]
async fn openapi_json() -> Response {
    ([(header::CONTENT_TYPE, "application/json")], served()).into_response()
}

/// `GET /openapi.json` at the root.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(super::auth::role(Role::Viewer, routes!(openapi_json)))
}

/// `GET /openapi.json` under `/api/v1` (operation id `openapi_json_api`).
pub fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(super::auth::role(
        Role::Viewer,
        with_operation_id_suffix(routes!(openapi_json), "_api"),
    ))
}
