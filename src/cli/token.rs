//! `magcal token`: create, list and revoke API tokens in the database.

use std::path::PathBuf;

use super::CliError;
use crate::store::{Role, Store, StoreError};
use crate::time::Epoch;

/// Arguments of `magcal token`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub action: Action,
    /// The database of the service: a SQLite file or a `postgres://` URL.
    #[arg(
        long,
        env = "MAGCAL_DATABASE",
        default_value = "magcal.db",
        global = true
    )]
    pub database: PathBuf,
}

/// Token actions.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// Create a token and print it (once; only its hash is stored).
    Create {
        /// Unique name of the holder.
        #[arg(long)]
        name: String,
        /// viewer, operator, approver or admin.
        #[arg(long)]
        role: String,
        /// The instant (RFC 3339, in the future) from which the token is refused; without it,
        /// the token never expires.
        #[arg(long)]
        expires: Option<String>,
    },
    /// List the tokens (names, roles, state; never the secrets).
    List,
    /// Revoke a token by name.
    Revoke {
        /// The token's name.
        #[arg(long)]
        name: String,
    },
}

fn store_error(e: StoreError) -> CliError {
    match e {
        StoreError::NotFound(_) | StoreError::Conflict(_) => CliError::BadInput(e.to_string()),
        other => CliError::Failed(other.to_string()),
    }
}

/// The `--expires` instant: RFC 3339 and after now.
fn future_instant(text: &str) -> Result<Epoch, CliError> {
    let at = Epoch::parse_rfc3339(text)
        .map_err(|e| CliError::BadInput(format!("--expires {text:?}: {e}")))?;
    if at <= crate::store::now() {
        return Err(CliError::BadInput(format!(
            "--expires {text:?} is not in the future"
        )));
    }
    Ok(at)
}

/// Runs `magcal token`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Failed(format!("cannot start the runtime: {e}")))?;
    runtime.block_on(async {
        let store = Store::connect(&args.database.to_string_lossy())
            .await
            .map_err(|e| CliError::Failed(format!("{}: {e}", args.database.display())))?;
        let result = match &args.action {
            Action::Create {
                name,
                role,
                expires,
            } => {
                let role: Role = role.parse().map_err(CliError::BadInput)?;
                crate::http::check_id("token", name)
                    .map_err(|e| CliError::BadInput(e.to_string()))?;
                let expires = expires.as_deref().map(future_instant).transpose()?;
                let (token, secret) = store
                    .create_expiring_token(name, role, expires)
                    .await
                    .map_err(store_error)?;
                eprintln!(
                    "magcal: token {:?} with role {} created; it is shown once:",
                    token.name, token.role
                );
                super::print_line(&secret)
            }
            Action::List => {
                let mut out = format!(
                    "{:<24} {:<9} {:<32} {:<32} revoked\n",
                    "name", "role", "created", "expires"
                );
                let or_dash = |e: Option<Epoch>| e.map_or_else(|| "-".into(), Epoch::to_rfc3339);
                for t in store.tokens().await.map_err(store_error)? {
                    out.push_str(&format!(
                        "{:<24} {:<9} {:<32} {:<32} {}\n",
                        t.name,
                        t.role,
                        t.created.to_rfc3339(),
                        or_dash(t.expires),
                        or_dash(t.revoked)
                    ));
                }
                super::write_stdout(out.as_bytes())
            }
            Action::Revoke { name } => {
                let t = store.revoke_token(name).await.map_err(store_error)?;
                eprintln!("magcal: token {:?} revoked", t.name);
                Ok(())
            }
        };
        store.close().await;
        result
    })
}
