//! API tokens: creation (the secret is returned once, only its SHA-256 is stored), lookup by
//! secret, listing and revocation.

use std::fmt;
use std::str::FromStr;

use super::ephemerides::sha256_hex;
use super::{Store, StoreError, decode, is_unique_violation, now};
use crate::time::Epoch;

/// What a token may do. Each role includes the ones before it: `viewer` reads; `operator` also
/// ingests, creates satellites and sensors, runs jobs and manages schedules; `approver` also
/// approves, rejects, marks uplinked and exports for uplink; `admin` also manages tokens.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Read everything.
    Viewer,
    /// Also ingest telemetry and ephemerides, create satellites and sensors, run jobs, manage schedules.
    Operator,
    /// Also approve, reject, mark uplinked, export for uplink.
    Approver,
    /// Also manage tokens.
    Admin,
}

impl Role {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Approver => "approver",
            Role::Admin => "admin",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "viewer" => Role::Viewer,
            "operator" => Role::Operator,
            "approver" => Role::Approver,
            "admin" => Role::Admin,
            other => {
                return Err(format!(
                    "unknown role {other:?} (expected viewer, operator, approver or admin)"
                ));
            }
        })
    }
}

/// A token's record (never the secret).
#[derive(Debug, Clone, PartialEq)]
pub struct Token {
    /// Unique name (who holds it).
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Creation instant.
    pub created: Epoch,
    /// Revocation instant, if revoked.
    pub revoked: Option<Epoch>,
}

/// A `tokens` row (without the hash).
#[derive(sqlx::FromRow)]
struct TokenRow {
    name: String,
    role: String,
    created_ns: i64,
    revoked_ns: Option<i64>,
}

impl TryFrom<TokenRow> for Token {
    type Error = StoreError;
    fn try_from(row: TokenRow) -> Result<Self, StoreError> {
        Ok(Token {
            name: row.name,
            role: decode(&row.role, "role")?,
            created: Epoch::from_unix_ns(row.created_ns),
            revoked: row.revoked_ns.map(Epoch::from_unix_ns),
        })
    }
}

/// A new secret: `mgc_` and 64 hex digits from the OS random source (244 random bits).
fn new_secret() -> String {
    format!(
        "mgc_{}{}",
        uuid::Uuid::new_v4().simple(),
        uuid::Uuid::new_v4().simple()
    )
}

impl Store {
    /// Creates a token; returns its record and the secret (shown once, stored only as a hash).
    pub async fn create_token(
        &self,
        name: &str,
        role: Role,
    ) -> Result<(Token, String), StoreError> {
        let secret = new_secret();
        let created = now();
        sqlx::query("INSERT INTO tokens (name, role, sha256, created_ns) VALUES (?, ?, ?, ?)")
            .bind(name)
            .bind(role.as_str())
            .bind(sha256_hex(secret.as_bytes()))
            .bind(created.unix_ns())
            .execute(self.pool())
            .await
            .map_err(|e| {
                if is_unique_violation(&e) {
                    StoreError::Conflict(format!("a token named {name:?} exists"))
                } else {
                    e.into()
                }
            })?;
        Ok((
            Token {
                name: name.to_string(),
                role,
                created,
                revoked: None,
            },
            secret,
        ))
    }

    /// The live (not revoked) token with this secret.
    pub async fn authenticate(&self, secret: &str) -> Result<Option<Token>, StoreError> {
        let row: Option<TokenRow> = sqlx::query_as("SELECT name, role, created_ns, revoked_ns FROM tokens WHERE sha256 = ? AND revoked_ns IS NULL")
            .bind(sha256_hex(secret.as_bytes()))
            .fetch_optional(self.pool())
            .await?;
        row.map(Token::try_from).transpose()
    }

    /// All tokens, oldest first.
    pub async fn tokens(&self) -> Result<Vec<Token>, StoreError> {
        let rows: Vec<TokenRow> = sqlx::query_as(
            "SELECT name, role, created_ns, revoked_ns FROM tokens ORDER BY created_ns, id",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(Token::try_from).collect()
    }

    /// Number of live tokens.
    pub async fn live_token_count(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM tokens WHERE revoked_ns IS NULL")
                .fetch_one(self.pool())
                .await?,
        )
    }

    /// Revokes a token by name; `NotFound` if there is none, `Conflict` if already revoked or
    /// if it is the last live admin token (nobody could manage tokens any more).
    pub async fn revoke_token(&self, name: &str) -> Result<Token, StoreError> {
        let mut tx = self.pool().begin_with("BEGIN IMMEDIATE").await?;
        let row: TokenRow =
            sqlx::query_as("SELECT name, role, created_ns, revoked_ns FROM tokens WHERE name = ?")
                .bind(name)
                .fetch_optional(&mut *tx)
                .await?
                .ok_or_else(|| StoreError::NotFound(format!("token {name:?}")))?;
        let token = Token::try_from(row)?;
        if token.revoked.is_some() {
            return Err(StoreError::Conflict(format!(
                "token {name:?} is already revoked"
            )));
        }
        if token.role == Role::Admin {
            let admins: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM tokens WHERE role = 'admin' AND revoked_ns IS NULL",
            )
            .fetch_one(&mut *tx)
            .await?;
            if admins <= 1 {
                return Err(StoreError::Conflict(format!(
                    "token {name:?} is the last live admin token: create another admin token before revoking it"
                )));
            }
        }
        let revoked = now();
        sqlx::query("UPDATE tokens SET revoked_ns = ? WHERE name = ? AND revoked_ns IS NULL")
            .bind(revoked.unix_ns())
            .bind(name)
            .execute(&mut *tx)
            .await?;
        self.begin_commit()?;
        tx.commit().await?;
        Ok(Token {
            revoked: Some(revoked),
            ..token
        })
    }
}
