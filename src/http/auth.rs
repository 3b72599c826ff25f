//! Authentication and authorization: `Authorization: Bearer <token>` on every route except
//! `/healthz`, and the role each route needs.
//!
//! Roles are ordered, each including the ones before it: `viewer` reads; `operator` also
//! creates satellites and sensors, ingests, runs and cancels jobs and manages schedules;
//! `approver` also approves, rejects, marks uplinked and exports for uplink; `admin` also
//! manages tokens. No or an unknown (or revoked) token is 401; too weak a role is 403. The
//! caller's token name is what the audit trail records as the actor.

use axum::extract::{MatchedPath, Request, State};
use axum::http::{Method, header};
use axum::middleware::Next;
use axum::response::Response;

use super::{ApiError, AppState};
use crate::store::Role;

/// Who is calling: the name and role of the token presented.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The token's name.
    pub name: String,
    /// The token's role.
    pub role: Role,
}

/// The role a route needs, `None` for public routes. `route` is the matched path pattern,
/// with or without the `/api/v1` prefix.
pub fn required_role(method: &Method, route: &str) -> Option<Role> {
    let path = route.strip_prefix("/api/v1").unwrap_or(route);
    if path == "/healthz" {
        return None;
    }
    if path == "/tokens" || path.starts_with("/tokens/") {
        return Some(Role::Admin);
    }
    let last = path.rsplit('/').next().unwrap_or("");
    if path.contains("/calibrations/")
        && matches!(last, "approve" | "reject" | "uplinked" | "uplink")
    {
        return Some(Role::Approver);
    }
    if method == Method::GET || method == Method::HEAD {
        return Some(Role::Viewer);
    }
    Some(Role::Operator)
}

/// Middleware (a route layer, so the matched path is known): checks the token and the role,
/// and records the [`Caller`] for the handlers.
pub async fn authorize(
    State(state): State<AppState>,
    mut request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let Some(route) = request
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_string())
    else {
        return Ok(next.run(request).await);
    };
    let Some(required) = required_role(request.method(), &route) else {
        return Ok(next.run(request).await);
    };
    let header = request
        .headers()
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
    let token = state
        .store
        .authenticate(secret)
        .await?
        .ok_or_else(|| ApiError::Unauthorized("unknown or revoked token".into()))?;
    if token.role < required {
        return Err(ApiError::Forbidden(format!(
            "token {:?} has role {}; {} {route} needs {required}",
            token.name,
            token.role,
            request.method()
        )));
    }
    request.extensions_mut().insert(Caller {
        name: token.name,
        role: token.role,
    });
    Ok(next.run(request).await)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_by_route() {
        let get = Method::GET;
        let post = Method::POST;
        assert_eq!(required_role(&get, "/healthz"), None);
        assert_eq!(required_role(&get, "/api/v1/healthz"), None);
        assert_eq!(
            required_role(&get, "/api/v1/satellites"),
            Some(Role::Viewer)
        );
        assert_eq!(required_role(&get, "/metrics"), Some(Role::Viewer));
        assert_eq!(required_role(&post, "/api/v1/jobs"), Some(Role::Operator));
        assert_eq!(
            required_role(&Method::DELETE, "/api/v1/schedules/{id}"),
            Some(Role::Operator)
        );
        let approve = "/api/v1/satellites/{sat}/sensors/{sensor}/calibrations/{version}/approve";
        assert_eq!(required_role(&post, approve), Some(Role::Approver));
        let uplink = "/api/v1/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplink";
        assert_eq!(required_role(&get, uplink), Some(Role::Approver));
        assert_eq!(required_role(&get, "/api/v1/tokens"), Some(Role::Admin));
        assert!(
            Role::Viewer < Role::Operator
                && Role::Operator < Role::Approver
                && Role::Approver < Role::Admin
        );
    }
}
