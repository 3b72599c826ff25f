//! API tokens: `GET /tokens`, `POST /tokens` `{name, role, expires?}` (the token is in the
//! answer, once; with `expires` it is refused from that instant on), `DELETE /tokens/{name}` (revokes), all admin only; and `GET /tokens/me` (any role):
//! the name and role of the token of the request, which is how a client (the console) learns
//! what it may offer. The name `me` is therefore reserved: no token can be created with it.

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::{Extension, Json};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{self, Caller};
use super::error::ErrorBody;
use super::{ApiError, ApiJson, AppState, Gate, check_id, parse_time};
use crate::store::{Role, Token};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Admin, routes!(list_tokens)))
        .routes(auth::role(Role::Admin, routes!(create_token)))
        .routes(auth::role(Role::Admin, routes!(revoke_token)))
        .routes(auth::role(Role::Viewer, routes!(token_me)))
}

/// The token name that `GET /tokens/me` takes: no token may be created with it.
pub const RESERVED_NAME: &str = "me";

/// The answer of `GET /tokens/me`: who the request's token is.
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenIdentity {
    /// The token's name (what the audit trail records as the actor).
    #[schema(example = "alice")]
    pub name: String,
    /// The token's role.
    pub role: Role,
}

/// The name and role of the token of this request (any role; 401 without a live token).
#[utoipa::path(
    get,
    path = "/tokens/me",
    tag = "tokens",
    responses(
        (status = 200, description = "The token of the request.", body = TokenIdentity),
    )
)]
async fn token_me(Extension(caller): Extension<Caller>) -> Json<TokenIdentity> {
    Json(TokenIdentity {
        name: caller.name,
        role: caller.role,
    })
}

/// Request body of `POST /tokens`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewToken {
    /// Unique name of the holder (a slug: 1 to 64 letters, digits, `.`, `_` or `-`, starting
    /// with a letter or digit); recorded as the actor of lifecycle changes.
    #[schema(
        example = "alice",
        pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$",
        min_length = 1,
        max_length = 64
    )]
    pub name: String,
    /// `viewer`, `operator`, `approver` or `admin`.
    #[schema(value_type = Role, example = "operator")]
    pub role: String,
    /// The instant (RFC 3339, in the future) from which the token is refused with 401; absent:
    /// it never expires.
    #[schema(format = DateTime, example = "2027-01-31T00:00:00Z")]
    pub expires: Option<String>,
}

/// A token as listed (never the secret).
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenView {
    /// Holder name.
    pub name: String,
    /// Role.
    pub role: Role,
    /// Creation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// Revocation instant, RFC 3339, if revoked.
    #[schema(format = DateTime)]
    pub revoked: Option<String>,
    /// Expiry instant, RFC 3339, if the token expires (it is refused from then on).
    #[schema(format = DateTime)]
    pub expires: Option<String>,
}

impl From<Token> for TokenView {
    fn from(t: Token) -> Self {
        Self {
            name: t.name,
            role: t.role,
            created: t.created.to_rfc3339(),
            revoked: t.revoked.map(|e| e.to_rfc3339()),
            expires: t.expires.map(|e| e.to_rfc3339()),
        }
    }
}

/// The answer to a creation: the record and the secret, shown once.
#[derive(Debug, Serialize, ToSchema)]
pub struct CreatedToken {
    /// The record.
    #[serde(flatten)]
    pub record: TokenView,
    /// The bearer token; only its hash is stored.
    pub token: String,
}

/// Lists the tokens, revoked ones included (never their secrets).
#[utoipa::path(
    get,
    path = "/tokens",
    tag = "tokens",
    responses(
        (status = 200, description = "The tokens.", body = Vec<TokenView>),
    )
)]
async fn list_tokens(State(state): State<AppState>) -> Result<Json<Vec<TokenView>>, ApiError> {
    Ok(Json(
        state
            .store
            .tokens()
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// Creates a token; the secret is in the answer, once (only its SHA-256 is stored).
#[utoipa::path(
    post,
    path = "/tokens",
    tag = "tokens",
    request_body = NewToken,
    responses(
        (status = 201, description = "Created: the record and the secret.", body = CreatedToken),
        (status = 400, description = "Malformed JSON, or an unknown or mistyped field.", body = ErrorBody),
        (status = 409, description = "A token with this name exists.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 400, description = "`expires` is not RFC 3339.", body = ErrorBody),
        (status = 422, description = "The name is not a valid slug, is the reserved `me`, an unknown role, or `expires` is not in the future.", body = ErrorBody),
    )
)]
async fn create_token(
    State(state): State<AppState>,
    gate: Gate,
    ApiJson(body): ApiJson<NewToken>,
) -> Result<(StatusCode, Json<CreatedToken>), ApiError> {
    check_id("token", &body.name)?;
    if body.name == RESERVED_NAME {
        return Err(ApiError::Unprocessable(format!(
            "token name {RESERVED_NAME:?} is reserved (GET /tokens/me answers the caller's token); choose another name"
        )));
    }
    let role: Role = body.role.parse().map_err(ApiError::Unprocessable)?;
    let expires = body
        .expires
        .as_deref()
        .map(|v| parse_time("expires", v))
        .transpose()?;
    if let Some(at) = expires {
        let now = crate::store::now();
        if at <= now {
            return Err(ApiError::Unprocessable(format!(
                "expires {} is not in the future (now is {})",
                at.to_rfc3339(),
                now.to_rfc3339()
            )));
        }
    }
    gate.commit()?;
    let (token, secret) = state
        .store
        .create_expiring_token(&body.name, role, expires)
        .await?;
    Ok((
        StatusCode::CREATED,
        Json(CreatedToken {
            record: token.into(),
            token: secret,
        }),
    ))
}

/// Revokes a token: it is refused from now on (401).
#[utoipa::path(
    delete,
    path = "/tokens/{name}",
    tag = "tokens",
    params(("name" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Token name.")),
    responses(
        (status = 200, description = "Revoked: the record with `revoked` set.", body = TokenView),
        (status = 404, description = "No such token.", body = ErrorBody),
        (status = 409, description = "The token is already revoked, or it is the last live admin token (create another admin token first).", body = ErrorBody),
    )
)]
async fn revoke_token(
    State(state): State<AppState>,
    gate: Gate,
    Path(name): Path<String>,
) -> Result<Json<TokenView>, ApiError> {
    gate.commit()?;
    Ok(Json(state.store.revoke_token(&name).await?.into()))
}
