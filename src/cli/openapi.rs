//! `magcal openapi`: prints the OpenAPI 3.1 document of the HTTP API (the committed
//! `openapi/openapi.json`), generated from the code without starting a server.
//!
//! Regenerate the committed file with `cargo run --release -- openapi > openapi/openapi.json`
//! or write it directly with `--output`; `tests/it/openapi.rs` fails when the two differ.

use std::path::PathBuf;

use super::CliError;
use crate::http;

/// Arguments of `magcal openapi`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Write the document to this file instead of standard output.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
}

/// Prints (or writes) the document: pretty-printed JSON with a trailing newline.
pub fn run(args: &Args) -> Result<(), CliError> {
    let text = http::openapi::to_json(&http::openapi());
    match &args.output {
        Some(path) => std::fs::write(path, text)
            .map_err(|e| CliError::Failed(format!("{}: cannot write: {e}", path.display()))),
        None => super::write_stdout(text.as_bytes()),
    }
}
