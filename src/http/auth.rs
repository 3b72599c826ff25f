//! Authentication and authorization: `Authorization: Bearer <token>` on every route except
//! `/healthz`, and the role each route needs.
//!
//! Roles are ordered, each including the ones before it: `viewer` reads; `operator` also
//! creates satellites and sensors, ingests, runs and cancels jobs and manages schedules;
//! `approver` also approves, rejects, marks uplinked and exports for uplink; `admin` also
//! manages tokens. No or an unknown (or revoked) token is 401; too weak a role is 403. The
//! caller's token name is what the audit trail records as the actor.
//!
//! # Declaring the access of a route
//!
//! The access of a route is declared where the route is mounted, in its resource's
//! `router()`, by wrapping each handler's `routes!(…)` in [`role`] or [`public`], one handler
//! per call when the handlers of a path need different roles:
//!
//! ```ignore
//! use crate::store::Role;
//! use super::auth;
//!
//! pub fn router() -> OpenApiRouter<AppState> {
//!     OpenApiRouter::default()
//!         .routes(auth::role(Role::Viewer, routes!(list_widgets)))
//!         .routes(auth::role(Role::Operator, routes!(create_widget)))
//! }
//! ```
//!
//! The declaration travels with the route's OpenAPI operations; [`AccessTable::take`] collects
//! it from the whole route table when [`super::router`] is built (and when
//! [`super::openapi()`] documents each operation's access). Nothing is derived from the path:
//!
//! - a documented route without a declaration makes [`AccessTable::take`] fail, so
//!   [`super::router`] panics at start-up, naming the route (every test that builds the router
//!   catches it);
//! - a route that is served but not in the table (mounted with a plain `.route(…)`) is refused
//!   by [`authorize`] with a 500 before its handler runs;
//! - a method that a known path does not declare is answered 405 (after the token check,
//!   unless every method of the path is public), without calling the router.

use std::collections::BTreeMap;
use std::sync::Arc;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use utoipa_axum::router::UtoipaMethodRouter;

use super::openapi::operations_mut;
use super::{ApiError, AppState};
use crate::store::{Presented, Role, Token};

/// Who is calling: the name and role of the token presented.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The token's name.
    pub name: String,
    /// The token's role.
    pub role: Role,
}

/// Who may call a route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Everyone, without a token.
    Public,
    /// A token of this role or a higher one.
    Role(Role),
}

impl Access {
    /// The name written in the declaration: `public` or the role's name.
    fn as_str(self) -> &'static str {
        match self {
            Access::Public => "public",
            Access::Role(role) => role.as_str(),
        }
    }

    /// The inverse of [`Access::as_str`].
    fn parse(name: &str) -> Option<Self> {
        match name {
            "public" => Some(Access::Public),
            other => other.parse().ok().map(Access::Role),
        }
    }
}

/// The OpenAPI operation extension that carries a declaration from [`role`] or [`public`] to
/// [`AccessTable::take`], which removes it (it never reaches the served document).
const DECLARATION: &str = "x-magcal-access";

/// Declares that the routes of `routes` (one `routes!(…)`) need a token of `role` or higher.
pub fn role(role: Role, routes: UtoipaMethodRouter<AppState>) -> UtoipaMethodRouter<AppState> {
    declare(Access::Role(role), routes)
}

/// Declares that the routes of `routes` (one `routes!(…)`) need no token.
pub fn public(routes: UtoipaMethodRouter<AppState>) -> UtoipaMethodRouter<AppState> {
    declare(Access::Public, routes)
}

/// Marks every operation of `routes` with `access`.
fn declare(
    access: Access,
    mut routes: UtoipaMethodRouter<AppState>,
) -> UtoipaMethodRouter<AppState> {
    for item in routes.1.paths.values_mut() {
        for (_, op) in operations_mut(item) {
            op.extensions
                .get_or_insert_with(Default::default)
                .insert(DECLARATION.to_string(), access.as_str().into());
        }
    }
    routes
}

/// The declared access of every route, by route pattern (as axum's [`MatchedPath`] gives it,
/// with the `/api/v1` prefix where the route has one) and method.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AccessTable {
    routes: BTreeMap<String, Vec<(Method, Access)>>,
}

/// What [`AccessTable::lookup`] finds for a request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Lookup {
    /// The route and its method are declared.
    Declared(Access),
    /// The path is declared, but not for this method (the methods it has are listed).
    OtherMethods(Vec<Method>),
    /// Nothing is declared for this path.
    Undeclared,
}

impl AccessTable {
    /// Collects the declarations of [`role`] and [`public`] from a route table's document,
    /// removing them from it; an error names every operation without one (or with a malformed
    /// one).
    pub fn take(doc: &mut utoipa::openapi::OpenApi) -> Result<Self, String> {
        let mut table = AccessTable::default();
        let mut missing = Vec::new();
        for (path, item) in doc.paths.paths.iter_mut() {
            for (method, op) in operations_mut(item) {
                let declared = op.extensions.as_mut().and_then(|e| e.remove(DECLARATION));
                if op.extensions.as_ref().is_some_and(|e| e.is_empty()) {
                    op.extensions = None;
                }
                match declared
                    .as_ref()
                    .and_then(|v| v.as_str())
                    .and_then(Access::parse)
                {
                    Some(access) => table
                        .routes
                        .entry(path.clone())
                        .or_default()
                        .push((method, access)),
                    None => missing.push(format!("{method} {path}")),
                }
            }
        }
        if missing.is_empty() {
            Ok(table)
        } else {
            Err(format!(
                "routes without a declared role: {}; mount each with auth::role(Role::…, \
                 routes!(…)) or auth::public(routes!(…)) (see http::auth)",
                missing.join(", ")
            ))
        }
    }

    /// The access declared for `method` on the route pattern `route` (`HEAD` is served by
    /// the `GET` handler and has its access).
    pub fn lookup(&self, method: &Method, route: &str) -> Lookup {
        let Some(methods) = self.routes.get(route) else {
            return Lookup::Undeclared;
        };
        let method = if method == Method::HEAD {
            &Method::GET
        } else {
            method
        };
        match methods.iter().find(|(m, _)| m == method) {
            Some((_, access)) => Lookup::Declared(*access),
            None => Lookup::OtherMethods(methods.iter().map(|(m, _)| m.clone()).collect()),
        }
    }

    /// Declares `access` for `method` on the route pattern `route`: for routes served outside
    /// the OpenAPI route table (the console's, see [`super::ui`]).
    pub fn declare(&mut self, route: &str, method: Method, access: Access) {
        self.routes
            .entry(route.to_string())
            .or_default()
            .push((method, access));
    }

    /// The declared access of `method` on `route`, `None` when not declared.
    pub fn access(&self, method: &Method, route: &str) -> Option<Access> {
        match self.lookup(method, route) {
            Lookup::Declared(access) => Some(access),
            _ => None,
        }
    }
}

/// The state of [`authorize`]: the application's and the access table of its routes.
#[derive(Clone)]
pub struct Authorizer {
    /// The application state (for the token store).
    pub state: AppState,
    /// The declared access of every route.
    pub table: Arc<AccessTable>,
}

/// Middleware (a route layer, so the matched path is known): checks the token against the
/// route's declared role, and records the [`Caller`] for the handlers. A route without a
/// declaration is refused (500) and a method its path does not declare is answered 405, in
/// both cases without calling the handler.
pub async fn authorize(
    State(auth): State<Authorizer>,
    mut request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let Some(route) = request
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
    else {
        tracing::error!(uri = %request.uri(), "request to a route without a matched path refused");
        return Err(ApiError::Internal("route without a matched path".into()));
    };
    let method = request.method().clone();
    let required = match auth.table.lookup(&method, &route) {
        Lookup::Declared(Access::Public) => return Ok(next.run(request).await),
        Lookup::Declared(Access::Role(role)) => role,
        Lookup::OtherMethods(methods) => {
            // A path whose every method is public (the console's) needs no token to learn that.
            let public = methods
                .iter()
                .all(|m| auth.table.access(m, &route) == Some(Access::Public));
            if !public {
                authenticate(&auth.state, request.headers()).await?;
            }
            return Ok(method_not_allowed(&methods));
        }
        Lookup::Undeclared => {
            tracing::error!(%method, %route, "route without a declared role refused");
            return Err(ApiError::Internal(format!(
                "{method} {route} declares no role"
            )));
        }
    };
    let token = authenticate(&auth.state, request.headers()).await?;
    if token.role < required {
        return Err(ApiError::Forbidden(format!(
            "token {:?} has role {}; {method} {route} needs {required}",
            token.name, token.role,
        )));
    }
    request.extensions_mut().insert(Caller {
        name: token.name,
        role: token.role,
    });
    Ok(next.run(request).await)
}

/// The token of the request's `Authorization: Bearer` header (401 when absent, malformed,
/// unknown, revoked or expired).
async fn authenticate(state: &AppState, headers: &HeaderMap) -> Result<Token, ApiError> {
    let header = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    let secret = match header.map(str::trim) {
        None => {
            return Err(ApiError::Unauthorized(
                "missing Authorization: Bearer <token>".into(),
            ));
        }
        Some(h) => h
            .strip_prefix("Bearer ")
            .or_else(|| h.strip_prefix("bearer "))
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or_else(|| {
                ApiError::Unauthorized("the Authorization header must be Bearer <token>".into())
            })?,
    };
    match state.store.authenticate(secret).await? {
        Presented::Live(token) => Ok(token),
        Presented::Unknown => Err(ApiError::Unauthorized("unknown token".into())),
        Presented::Revoked(at) => Err(ApiError::Unauthorized(format!(
            "this token was revoked at {}",
            at.to_rfc3339()
        ))),
        Presented::Expired(at) => Err(ApiError::Unauthorized(format!(
            "this token expired at {}",
            at.to_rfc3339()
        ))),
    }
}

/// A bare 405 with the `Allow` header, as axum's method router answers it (the JSON body is
/// added by [`super::error::json_errors`]).
fn method_not_allowed(methods: &[Method]) -> Response {
    let mut allow: Vec<&str> = Vec::new();
    for m in methods {
        allow.push(m.as_str());
        if m == Method::GET {
            allow.push(Method::HEAD.as_str());
        }
    }
    let mut response = StatusCode::METHOD_NOT_ALLOWED.into_response();
    if let Ok(value) = HeaderValue::from_str(&allow.join(",")) {
        response.headers_mut().insert(header::ALLOW, value);
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use tower::ServiceExt;
    use utoipa_axum::router::OpenApiRouter;
    use utoipa_axum::routes;

    /// A documented handler for the tests.
    #[utoipa::path(get, path = "/widgets", responses((status = 200, description = "ok")))]
    async fn list_widgets() -> &'static str {
        "widgets"
    }

    /// A second documented handler, on the same path.
    #[utoipa::path(post, path = "/widgets", responses((status = 200, description = "ok")))]
    async fn create_widget() -> &'static str {
        "created"
    }

    #[test]
    fn the_service_routes_keep_their_roles() {
        let mut doc = super::super::routes().into_openapi();
        let table = AccessTable::take(&mut doc).expect("every route declares its access");
        let get = Method::GET;
        let post = Method::POST;
        let viewer = Some(Access::Role(Role::Viewer));
        let operator = Some(Access::Role(Role::Operator));
        let approver = Some(Access::Role(Role::Approver));
        let admin = Some(Access::Role(Role::Admin));
        assert_eq!(table.access(&get, "/healthz"), Some(Access::Public));
        assert_eq!(table.access(&get, "/api/v1/healthz"), Some(Access::Public));
        assert_eq!(
            table.access(&Method::HEAD, "/healthz"),
            Some(Access::Public)
        );
        assert_eq!(table.access(&get, "/metrics"), viewer);
        assert_eq!(table.access(&get, "/api/v1/metrics"), viewer);
        assert_eq!(table.access(&get, "/openapi.json"), viewer);
        assert_eq!(table.access(&get, "/api/v1/openapi.json"), viewer);
        assert_eq!(table.access(&get, "/api/v1/satellites"), viewer);
        assert_eq!(table.access(&get, "/api/v1/fleet"), viewer);
        assert_eq!(table.access(&post, "/api/v1/satellites"), operator);
        assert_eq!(
            table.access(&get, "/api/v1/satellites/{sat}/ephemerides"),
            viewer
        );
        assert_eq!(
            table.access(&post, "/api/v1/satellites/{sat}/ephemerides"),
            operator
        );
        let telemetry = "/api/v1/satellites/{sat}/sensors/{sensor}/telemetry";
        assert_eq!(table.access(&get, telemetry), viewer);
        assert_eq!(table.access(&post, telemetry), operator);
        assert_eq!(table.access(&post, "/api/v1/jobs"), operator);
        assert_eq!(table.access(&post, "/api/v1/jobs/{id}/cancel"), operator);
        assert_eq!(table.access(&get, "/api/v1/jobs/{id}"), viewer);
        assert_eq!(
            table.access(&Method::DELETE, "/api/v1/schedules/{id}"),
            operator
        );
        assert_eq!(table.access(&get, "/api/v1/field"), viewer);
        assert_eq!(table.access(&get, "/api/v1/earth-orientation"), viewer);
        assert_eq!(
            table.access(&Method::PUT, "/api/v1/earth-orientation"),
            operator
        );
        let calibration = "/api/v1/satellites/{sat}/sensors/{sensor}/calibrations/{version}";
        assert_eq!(table.access(&get, calibration), viewer);
        for action in ["approve", "reject", "uplinked"] {
            let route = format!("{calibration}/{action}");
            assert_eq!(table.access(&post, &route), approver, "{route}");
        }
        assert_eq!(
            table.access(&get, &format!("{calibration}/uplink")),
            approver
        );
        assert_eq!(table.access(&get, "/api/v1/tokens"), admin);
        assert_eq!(table.access(&get, "/api/v1/tokens/me"), viewer);
        assert_eq!(table.access(&post, "/api/v1/tokens"), admin);
        assert_eq!(
            table.access(&Method::DELETE, "/api/v1/tokens/{name}"),
            admin
        );
        assert_eq!(
            table.lookup(&Method::DELETE, "/api/v1/satellites"),
            Lookup::OtherMethods(vec![Method::GET, Method::POST])
        );
        assert_eq!(table.lookup(&get, "/api/v1/nothing"), Lookup::Undeclared);
        // The declarations never reach the served document.
        assert!(!crate::http::openapi::to_json(&crate::http::openapi()).contains(DECLARATION));
        assert!(
            Role::Viewer < Role::Operator
                && Role::Operator < Role::Approver
                && Role::Approver < Role::Admin
        );
    }

    #[test]
    fn a_documented_route_without_a_role_is_refused_at_start_up() {
        let routes = OpenApiRouter::<AppState>::default()
            .routes(role(Role::Viewer, routes!(list_widgets)))
            .routes(routes!(create_widget));
        let (_, mut doc) = routes.split_for_parts();
        let e = AccessTable::take(&mut doc).unwrap_err();
        assert!(e.contains("POST /widgets"), "{e}");
        assert!(!e.contains("GET /widgets"), "{e}");
    }

    #[test]
    #[should_panic(expected = "routes without a declared role: GET /api/v1/widgets")]
    fn the_router_does_not_build_with_an_undeclared_route() {
        let routes = OpenApiRouter::<AppState>::default().nest(
            "/api/v1",
            OpenApiRouter::default().routes(routes!(list_widgets)),
        );
        let (_, mut doc) = routes.split_for_parts();
        // What `http::router` does with the route table.
        if let Err(e) = AccessTable::take(&mut doc) {
            panic!("{e}");
        }
    }

    #[tokio::test]
    async fn an_undocumented_route_is_refused_before_its_handler_runs() {
        let dir = tempfile::tempdir().unwrap();
        let store = crate::store::Store::open(&dir.path().join("db.sqlite"))
            .await
            .unwrap();
        let state = AppState {
            store,
            jobs: crate::jobs::JobQueue::new(),
            schedules: crate::jobs::SchedulerWake::new(),
            retention: crate::store::RetentionConfig::default(),
            metrics: Arc::new(crate::metrics::Metrics::new()),
            config: Arc::new(super::super::HttpConfig::default()),
        };
        let ran = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = ran.clone();
        let routes = OpenApiRouter::default()
            .routes(public(routes!(list_widgets)))
            .route(
                "/secret",
                axum::routing::get(move || async move {
                    flag.store(true, std::sync::atomic::Ordering::SeqCst);
                    "secret"
                }),
            );
        let app = super::super::serve(routes, state);
        let get = |uri: &str| Request::get(uri).body(Body::empty()).unwrap();
        let response = app.clone().oneshot(get("/secret")).await.unwrap();
        assert_eq!(response.status(), StatusCode::INTERNAL_SERVER_ERROR);
        assert!(!ran.load(std::sync::atomic::Ordering::SeqCst));
        let response = app.clone().oneshot(get("/widgets")).await.unwrap();
        assert_eq!(response.status(), StatusCode::OK);
        let response = app
            .oneshot(
                Request::post("/widgets")
                    .header(header::AUTHORIZATION, "Bearer nope")
                    .body(Body::empty())
                    .unwrap(),
            )
            .await
            .unwrap();
        // Every method of the path is public: another one is 405 whatever the token.
        assert_eq!(response.status(), StatusCode::METHOD_NOT_ALLOWED);
    }
}
