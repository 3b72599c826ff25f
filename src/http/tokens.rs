//! API tokens (admin only): `GET /tokens`, `POST /tokens` `{name, role}` (the token is in the
//! answer, once), `DELETE /tokens/{name}` (revokes).

use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::routing::{delete, get};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

use super::{ApiError, ApiJson, AppState, check_id};
use crate::store::{Role, Token};

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/tokens", get(list).post(create))
        .route("/tokens/{name}", delete(revoke))
}

/// Request body of `POST /tokens`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewToken {
    /// Unique name of the holder.
    pub name: String,
    /// `viewer`, `operator`, `approver` or `admin`.
    pub role: String,
}

/// A token as listed (never the secret).
#[derive(Debug, Serialize)]
pub struct TokenView {
    /// Holder name.
    pub name: String,
    /// Role.
    pub role: Role,
    /// Creation instant.
    pub created: String,
    /// Revocation instant, if revoked.
    pub revoked: Option<String>,
}

impl From<Token> for TokenView {
    fn from(t: Token) -> Self {
        Self {
            name: t.name,
            role: t.role,
            created: t.created.to_rfc3339(),
            revoked: t.revoked.map(|e| e.to_rfc3339()),
        }
    }
}

/// The answer to a creation: the record and the secret, shown once.
#[derive(Debug, Serialize)]
pub struct CreatedToken {
    /// The record.
    #[serde(flatten)]
    pub record: TokenView,
    /// The bearer token; only its hash is stored.
    pub token: String,
}

async fn list(State(state): State<AppState>) -> Result<Json<Vec<TokenView>>, ApiError> {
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

async fn create(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewToken>,
) -> Result<(StatusCode, Json<CreatedToken>), ApiError> {
    check_id("token", &body.name)?;
    let role: Role = body.role.parse().map_err(ApiError::Unprocessable)?;
    let (token, secret) = state.store.create_token(&body.name, role).await?;
    Ok((
        StatusCode::CREATED,
        Json(CreatedToken {
            record: token.into(),
            token: secret,
        }),
    ))
}

async fn revoke(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<TokenView>, ApiError> {
    Ok(Json(state.store.revoke_token(&name).await?.into()))
}
