//! API tokens: creation (the secret is returned once, only its SHA-256 is stored; optionally
//! with an expiry instant), lookup by secret, listing and revocation. A token is live while it
//! is neither revoked nor expired.

use std::fmt;
use std::str::FromStr;

use super::ephemerides::sha256_hex;
use super::{Lock, query, query_as, query_scalar};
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
    /// The instant from which the token is refused, if it expires.
    pub expires: Option<Epoch>,
}

impl Token {
    /// Whether the token is accepted at `at`: not revoked and not expired.
    pub fn is_live(&self, at: Epoch) -> bool {
        self.revoked.is_none() && self.expires.is_none_or(|e| at < e)
    }
}

/// What a secret presented at some instant is.
#[derive(Debug, Clone, PartialEq)]
pub enum Presented {
    /// No token has this secret.
    Unknown,
    /// The token was revoked at this instant.
    Revoked(Epoch),
    /// The token expired at this instant.
    Expired(Epoch),
    /// A live token.
    Live(Token),
}

/// A `tokens` row (without the hash).
#[derive(sqlx::FromRow)]
struct TokenRow {
    name: String,
    role: String,
    created_ns: i64,
    revoked_ns: Option<i64>,
    expires_ns: Option<i64>,
}

impl TryFrom<TokenRow> for Token {
    type Error = StoreError;
    fn try_from(row: TokenRow) -> Result<Self, StoreError> {
        Ok(Token {
            name: row.name,
            role: decode(&row.role, "role")?,
            created: Epoch::from_unix_ns(row.created_ns),
            revoked: row.revoked_ns.map(Epoch::from_unix_ns),
            expires: row.expires_ns.map(Epoch::from_unix_ns),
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
    /// Creates a token that never expires; returns its record and the secret (shown once,
    /// stored only as a hash).
    pub async fn create_token(
        &self,
        name: &str,
        role: Role,
    ) -> Result<(Token, String), StoreError> {
        self.create_expiring_token(name, role, None).await
    }

    /// Creates a token refused from `expires` on (`None`: never); returns its record and the
    /// secret. The caller checks that `expires` is in the future.
    pub async fn create_expiring_token(
        &self,
        name: &str,
        role: Role,
        expires: Option<Epoch>,
    ) -> Result<(Token, String), StoreError> {
        let secret = new_secret();
        let created = now();
        query(
            "INSERT INTO tokens (name, role, sha256, created_ns, expires_ns) VALUES (?, ?, ?, ?, ?)",
        )
        .bind(name)
        .bind(role.as_str())
        .bind(sha256_hex(secret.as_bytes()))
        .bind(created.unix_ns())
        .bind(expires.map(Epoch::unix_ns))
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
                expires,
            },
            secret,
        ))
    }

    /// What the token with this secret is now: unknown, revoked, expired or live.
    pub async fn authenticate(&self, secret: &str) -> Result<Presented, StoreError> {
        let row: Option<TokenRow> = query_as(
            "SELECT name, role, created_ns, revoked_ns, expires_ns FROM tokens WHERE sha256 = ?",
        )
        .bind(sha256_hex(secret.as_bytes()))
        .fetch_optional(self.pool())
        .await?;
        let Some(token) = row.map(Token::try_from).transpose()? else {
            return Ok(Presented::Unknown);
        };
        Ok(match (token.revoked, token.expires) {
            (Some(at), _) => Presented::Revoked(at),
            (None, Some(at)) if !token.is_live(now()) => Presented::Expired(at),
            _ => Presented::Live(token),
        })
    }

    /// All tokens, oldest first.
    pub async fn tokens(&self) -> Result<Vec<Token>, StoreError> {
        let rows: Vec<TokenRow> = query_as(
            "SELECT name, role, created_ns, revoked_ns, expires_ns FROM tokens ORDER BY created_ns, id",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(Token::try_from).collect()
    }

    /// Number of live tokens (neither revoked nor expired).
    pub async fn live_token_count(&self) -> Result<i64, StoreError> {
        Ok(query_scalar(
            "SELECT COUNT(*) FROM tokens WHERE revoked_ns IS NULL \
             AND (expires_ns IS NULL OR expires_ns > ?)",
        )
        .bind(now().unix_ns())
        .fetch_one(self.pool())
        .await?)
    }

    /// Revokes a token by name; `NotFound` if there is none, `Conflict` if already revoked or
    /// if no other live admin token that never expires would remain (nobody could manage
    /// tokens any more, now or once the expiring ones expire).
    pub async fn revoke_token(&self, name: &str) -> Result<Token, StoreError> {
        let mut tx = self.begin_write(Lock::Named("tokens")).await?;
        let row: TokenRow = query_as(
            "SELECT name, role, created_ns, revoked_ns, expires_ns FROM tokens WHERE name = ?",
        )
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
            let lasting: i64 = query_scalar(
                "SELECT COUNT(*) FROM tokens WHERE role = 'admin' AND revoked_ns IS NULL \
                 AND expires_ns IS NULL AND name <> ?",
            )
            .bind(name)
            .fetch_one(&mut *tx)
            .await?;
            if lasting == 0 {
                return Err(StoreError::Conflict(format!(
                    "token {name:?} is the last live admin token that does not expire: create another admin token without expiry before revoking it"
                )));
            }
        }
        let revoked = now();
        query("UPDATE tokens SET revoked_ns = ? WHERE name = ? AND revoked_ns IS NULL")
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
