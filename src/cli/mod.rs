//! The command-line interface: argument parsing (clap) and one module per subcommand.
//!
//! Contract (`docs/formats.md#command-line`): human-readable text by default, machine-readable output with
//! `--format json` (or CSV where stated); exit code 0 on success, 2 on bad input with a
//! one-line message naming the file, line and field, 1 when valid input cannot be processed
//! (for example a fit that does not converge).

use std::io::Write as _;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod calibrate;
pub mod columns;
pub mod compare;
pub mod field;
pub mod fixed;
pub mod import;
mod input;
mod mapped;
pub mod openapi;
pub mod reference;
pub mod serve;
pub mod simulate;
pub mod token;

pub use input::{
    BLOCK_BYTES, STDIN_NAME, STDIN_PATH, SpareBuffers, StdinBlocks, Text, input_name, is_stdin,
    read_input, read_text, widen_pipe,
};

/// magcal: magnetometer calibration against the IGRF-14 reference field.
#[derive(Debug, Parser)]
#[command(name = "magcal", version, about, long_about = None)]
pub struct Cli {
    /// The subcommand to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `magcal`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Calibrate from a CSV of sensor vectors and reference magnitudes.
    Calibrate(calibrate::Args),
    /// Compare a calibration JSON with a reference (truth) parameter set.
    Compare(compare::Args),
    /// The IGRF-14 field at the points of a CSV file (time, WGS84 geodetic position).
    Field(field::FieldArgs),
    /// The IGRF-14 reference field along an orbit (OEM, TLE or state-vector CSV) at given times.
    Reference(reference::Args),
    /// Run the HTTP service (SQLite store, calibration workers).
    Serve(serve::Args),
    /// The paper's Monte Carlo experiment (orbital and spherical profiles), or a simulated data
    /// set with --write-dataset.
    Simulate(simulate::SimulateArgs),
    /// Create, list and revoke API tokens.
    Token(token::Args),
    /// Import recorded telemetry (MCAP) into the database.
    Import(import::Args),
    /// Print the OpenAPI 3.1 document of the HTTP API (openapi/openapi.json).
    Openapi(openapi::Args),
}

/// Why a subcommand failed; decides the exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input is malformed or unusable as given (exit code 2).
    #[error("{0}")]
    BadInput(String),
    /// The input is valid but the work failed (exit code 1).
    #[error("{0}")]
    Failed(String),
    /// The reader of standard output closed it (`magcal … | head -1`): the command stops
    /// quietly with exit code 0, as there is no one left to tell.
    #[error("standard output closed")]
    OutputClosed,
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::Failed(_) => 1,
            CliError::OutputClosed => 0,
        }
    }
}

/// Parses the command line, runs the subcommand and maps the outcome to an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome: Result<(), CliError> = match cli.command {
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Compare(args) => compare::run(&args),
        Command::Field(args) => field::run(&args),
        Command::Reference(args) => reference::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Token(args) => token::run(&args),
        Command::Import(args) => import::run(&args),
        Command::Openapi(args) => openapi::run(&args),
    };
    match outcome {
        Ok(()) | Err(CliError::OutputClosed) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("magcal: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Output format shared by the subcommands that print a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TextOrJson {
    /// Human-readable text.
    Text,
    /// JSON.
    Json,
}

/// Writes `bytes` to standard output and flushes; a closed pipe is [`CliError::OutputClosed`]
/// (a quiet exit), any other failure [`CliError::Failed`].
pub fn write_stdout(bytes: &[u8]) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(output_error)
}

/// Writes `text` and a newline to standard output, as `println!` does but without its panic
/// on a closed pipe.
pub fn print_line(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(output_error)
}

/// The error of a failed write to standard output.
pub fn output_error(e: std::io::Error) -> CliError {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        CliError::OutputClosed
    } else {
        CliError::Failed(format!("cannot write the output: {e}"))
    }
}
