//! `magcal compare`: a calibration (a version from the API, or `magcal calibrate --format
//! json` output) against a reference parameter set (a simulation's `truth.json`, or another
//! calibration), parameter by parameter in units of the calibration's sigma.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::Value;

use super::{CliError, read_input};
use crate::calibration::PARAMETER_NAMES;

/// Arguments of `magcal compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The calibration JSON (with `bias`, `d` and `sigma3`).
    #[arg(long)]
    pub calibration: PathBuf,
    /// The reference JSON: `b_nt` and `d` (a simulation truth) or `bias` and `d`.
    #[arg(long)]
    pub truth: PathBuf,
}

/// The nine parameters of a JSON with `bias` or `b_nt`, and `d` (3×3).
fn parameters(v: &Value, what: &str) -> Result<[f64; 9], CliError> {
    let bad =
        |field: &str| CliError::BadInput(format!("{what}: field {field:?} missing or not numbers"));
    let b = v
        .get("bias")
        .or_else(|| v.get("b_nt"))
        .and_then(Value::as_array)
        .ok_or_else(|| bad("bias"))?;
    let b: Vec<f64> = b
        .iter()
        .map(Value::as_f64)
        .collect::<Option<_>>()
        .ok_or_else(|| bad("bias"))?;
    let d = |i: usize, j: usize| {
        v.get("d")
            .and_then(|d| d.get(i))
            .and_then(|r| r.get(j))
            .and_then(Value::as_f64)
    };
    let get = |i, j| d(i, j).ok_or_else(|| bad("d"));
    if b.len() != 3 {
        return Err(bad("bias"));
    }
    Ok([
        b[0],
        b[1],
        b[2],
        get(0, 0)?,
        get(1, 1)?,
        get(2, 2)?,
        get(0, 1)?,
        get(0, 2)?,
        get(1, 2)?,
    ])
}

fn read_json(path: &std::path::Path) -> Result<Value, CliError> {
    let text = read_input(path)?;
    serde_json::from_str(&text).map_err(|e| CliError::BadInput(format!("{}: {e}", path.display())))
}

/// Runs `magcal compare`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let cal = read_json(&args.calibration)?;
    let truth = read_json(&args.truth)?;
    let estimate = parameters(&cal, &args.calibration.display().to_string())?;
    let reference = parameters(&truth, &args.truth.display().to_string())?;
    let sigma3: Vec<f64> = cal
        .get("sigma3")
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<6} {:>16} {:>16} {:>12} {:>10}",
        "param", "estimate", "truth", "3-sigma", "error/sigma"
    );
    let mut worst = 0.0_f64;
    for i in 0..9 {
        let s3 = sigma3.get(i).copied().unwrap_or(0.0);
        let units = if s3 > 0.0 {
            3.0 * (estimate[i] - reference[i]) / s3
        } else {
            f64::NAN
        };
        if units.is_finite() {
            worst = worst.max(units.abs());
        }
        let _ = writeln!(
            out,
            "{:<6} {:>16.6} {:>16.6} {:>12.4e} {:>10.2}",
            PARAMETER_NAMES[i], estimate[i], reference[i], s3, units
        );
    }
    let verdict = if worst <= 3.0 {
        "every estimated parameter within 3 sigma of the truth"
    } else {
        "SOME PARAMETERS ARE MORE THAN 3 SIGMA FROM THE TRUTH"
    };
    let _ = writeln!(out, "largest |error| {worst:.2} sigma: {verdict}");
    super::write_stdout(out.as_bytes())
}
