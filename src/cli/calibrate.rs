//! `magcal calibrate`: calibrate from a CSV of sensor vectors and reference magnitudes.
//!
//! Input: a headed CSV with columns `bx_nt,by_nt,bz_nt` and either `r_nt` (the reference
//! magnitude) or `rx_nt,ry_nt,rz_nt` (the reference vector, ECEF). With `consistent` (the
//! default) the flight model reads `time`, a position and every other column as an auxiliary
//! channel (see `flight`); `twostep` and `centered` ignore other columns. Units are whatever
//! the file uses, as long as they agree with `--sigma-nt`. Output: a text report, or the JSON of `docs/formats.md#calibration-json` with `--format json`.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::calibration::flight::{AuxTerm, ExternalModel, ModelOptions};
use crate::calibration::{
    self, Calibration, CalibrationError, Fit, Method, Noise, Options, Robust, Sample,
};
use crate::tabular::{CsvError, Table};

use super::{CliError, TextOrJson, read_input};

mod flight;

/// Arguments of `magcal calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// CSV input: bx_nt,by_nt,bz_nt and r_nt (or rx_nt,ry_nt,rz_nt); other columns ignored.
    #[arg(long)]
    pub input: PathBuf,
    /// Estimator: consistent (default), twostep or centered.
    #[arg(long, default_value = "consistent")]
    pub method: Method,
    /// Parameters to estimate: symmetric (default, 9), diagonal (6), bias (3) or auto (the
    /// largest that converges, is physical and whose added parameters are significant).
    #[arg(long, default_value = "symmetric")]
    pub fit: Fit,
    /// Isotropic sensor noise sigma, in the units of the file; estimated from the residuals
    /// when absent.
    #[arg(long)]
    pub sigma_nt: Option<f64>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: TextOrJson,
    /// Turn outlier rejection off.
    #[arg(long)]
    pub no_robust: bool,
    /// Outlier threshold on the normalised residual, in sigma.
    #[arg(long, default_value_t = 5.0)]
    pub reject_sigma: f64,
    /// Convergence tolerance on eta (the squared step in units of the estimation sigma).
    #[arg(long, default_value_t = 1e-10)]
    pub tolerance: f64,
    /// Iteration cap.
    #[arg(long, default_value_t = 50)]
    pub max_iterations: usize,
    /// Bias linear in a channel: NAME or NAME=REF (REF, the channel value at which the bias
    /// holds, defaults to 0). Repeatable.
    #[arg(long = "aux", value_name = "NAME[=REF]")]
    pub aux: Vec<String>,
    /// Diagonal scale linear in a channel. Repeatable.
    #[arg(long = "aux-scale", value_name = "NAME")]
    pub aux_scale: Vec<String>,
    /// External field: none, constant (ECEF vector) or index:FILE (an index CSV time,VALUE_NT
    /// scaled along the dipole axis).
    #[arg(long, default_value = "none")]
    pub external: String,
    /// Keep only samples with |dipole latitude| at most this, deg.
    #[arg(long)]
    pub max_magnetic_latitude_deg: Option<f64>,
    /// Exclude samples where this channel is non-zero.
    #[arg(long)]
    pub mask_channel: Option<String>,
}

/// Runs `magcal calibrate`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let (model, index_file) = model_options(args)?;
    if args.method == Method::Consistent {
        return flight::run(args, &model, index_file.as_deref());
    }
    if !model.is_plain() {
        return Err(CliError::BadInput(
            "--aux, --aux-scale, --external, --max-magnetic-latitude-deg and --mask-channel need --method consistent".into(),
        ));
    }
    let file = args.input.display().to_string();
    let text = read_input(&args.input)?;
    let (samples, lines) =
        read_samples(&text).map_err(|e| CliError::BadInput(format!("{file}: {e}")))?;
    let options = options(args)?;
    let noise = match args.sigma_nt {
        Some(sigma) => Noise::Isotropic { sigma },
        None => Noise::Unknown,
    };
    let result = calibration::calibrate(&samples, noise, &options)
        .map_err(|e| map_error(&file, &lines, e))?;
    let out = match args.format {
        TextOrJson::Json => {
            serde_json::to_string_pretty(&result).map_err(|e| CliError::Failed(e.to_string()))?
        }
        TextOrJson::Text => report(&result),
    };
    println!("{out}");
    Ok(())
}

/// The model options of the command line, and the index file of `--external index:FILE`.
fn model_options(args: &Args) -> Result<(ModelOptions, Option<PathBuf>), CliError> {
    let mut model = ModelOptions::default();
    for spec in &args.aux {
        let (name, reference) = match spec.split_once('=') {
            Some((name, r)) => {
                let value: f64 = r.trim().parse().map_err(|_| {
                    CliError::BadInput(format!("--aux {spec}: reference {r:?} is not a number"))
                })?;
                (name.trim(), value)
            }
            None => (spec.trim(), 0.0),
        };
        if name.is_empty() || !reference.is_finite() {
            return Err(CliError::BadInput(format!(
                "--aux {spec}: expected NAME or NAME=REF with a finite REF"
            )));
        }
        model.aux.push(AuxTerm {
            name: name.to_string(),
            reference,
        });
    }
    model.aux_scale = args.aux_scale.clone();
    let mut index = None;
    model.external = match args.external.as_str() {
        "none" => ExternalModel::None,
        "constant" => ExternalModel::Constant,
        other => match other.strip_prefix("index:") {
            Some(path) if !path.is_empty() => {
                index = Some(PathBuf::from(path));
                ExternalModel::Index
            }
            _ => {
                return Err(CliError::BadInput(format!(
                    "--external {other:?}: expected none, constant or index:FILE"
                )));
            }
        },
    };
    model.max_magnetic_latitude_deg = args.max_magnetic_latitude_deg;
    model.mask_channel = args.mask_channel.clone();
    Ok((model, index))
}

pub(super) fn options(args: &Args) -> Result<Options, CliError> {
    if let Some(s) = args.sigma_nt.filter(|s| !(*s > 0.0 && s.is_finite())) {
        return Err(CliError::BadInput(format!(
            "--sigma-nt must be positive and finite, got {s}"
        )));
    }
    let positive = |x: f64| x > 0.0 && x.is_finite();
    if !positive(args.reject_sigma) || !positive(args.tolerance) || args.max_iterations == 0 {
        return Err(CliError::BadInput(
            "--reject-sigma, --tolerance and --max-iterations must be positive".into(),
        ));
    }
    let robust = (!args.no_robust).then_some(Robust {
        threshold_sigma: args.reject_sigma,
        ..Robust::default()
    });
    Ok(Options {
        method: args.method,
        fit: args.fit,
        tolerance: args.tolerance,
        max_iterations: args.max_iterations,
        robust,
        ..Options::default()
    })
}

/// Reads the samples and the line number of each.
pub fn read_samples(text: &str) -> Result<(Vec<Sample>, Vec<usize>), CsvError> {
    let table = Table::parse(text)?;
    let header = table.header();
    let b = [
        header.require("bx_nt")?,
        header.require("by_nt")?,
        header.require("bz_nt")?,
    ];
    let reference = match header.position("r_nt") {
        Some(r) => Reference::Magnitude(r),
        None => Reference::Vector([
            header.require("rx_nt").map_err(|e| CsvError {
                message: "need r_nt, or rx_nt,ry_nt,rz_nt".into(),
                ..e
            })?,
            header.require("ry_nt")?,
            header.require("rz_nt")?,
        ]),
    };
    let mut samples = Vec::with_capacity(table.len());
    let mut lines = Vec::with_capacity(table.len());
    for record in table.records() {
        let record = record?;
        let measured = [
            record.finite(b[0])?,
            record.finite(b[1])?,
            record.finite(b[2])?,
        ];
        let reference_magnitude = match reference {
            Reference::Magnitude(r) => {
                let v = record.finite(r)?;
                if v <= 0.0 {
                    return Err(CsvError::at_cell(
                        record.line(),
                        "r_nt",
                        "reference magnitude must be positive",
                    ));
                }
                v
            }
            Reference::Vector(r) => {
                let v = [
                    record.finite(r[0])?,
                    record.finite(r[1])?,
                    record.finite(r[2])?,
                ];
                let m = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if m <= 0.0 {
                    return Err(CsvError::at_line(record.line(), "reference vector is zero"));
                }
                m
            }
        };
        samples.push(Sample {
            measured,
            reference_magnitude,
        });
        lines.push(record.line());
    }
    if samples.is_empty() {
        return Err(CsvError::at_line(0, "no data rows after the header"));
    }
    Ok((samples, lines))
}

enum Reference {
    Magnitude(usize),
    Vector([usize; 3]),
}

pub(super) fn map_error(file: &str, lines: &[usize], e: CalibrationError) -> CliError {
    match e {
        CalibrationError::TooFewSamples {
            samples,
            parameters,
        } => CliError::BadInput(format!(
            "{file}: {samples} samples is fewer than the {parameters} parameters of the fit"
        )),
        CalibrationError::InvalidSample { index, reason } => {
            let line = lines.get(index).copied().unwrap_or(0);
            CliError::BadInput(format!("{file}: line {line}: {reason}"))
        }
        CalibrationError::InvalidNoise(_) | CalibrationError::InvalidInput(_) => {
            CliError::BadInput(format!("{file}: {e}"))
        }
        other => CliError::Failed(format!("{file}: {other}")),
    }
}

/// The human-readable report.
pub fn report(c: &Calibration) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "magcal calibrate: method {}, fit {}, {} samples used ({} rejected), {} iterations{}",
        c.method,
        c.fit,
        c.samples.used,
        c.samples.rejected,
        c.iterations,
        if c.converged {
            ""
        } else {
            " (NOT converged: the last iterate)"
        }
    );
    if let Some(selection) = &c.fit_selection {
        for t in &selection.tried {
            let _ = writeln!(s, "fit auto: {}: {}", t.fit, t.reason);
        }
    }
    let _ = writeln!(
        s,
        "\n{:<10} {:>18} {:>14}",
        "parameter", "estimate", "3-sigma"
    );
    let values = c.parameters();
    for (i, name) in c.estimated.iter().enumerate() {
        let _ = writeln!(s, "{name:<10} {:>18.9} {:>14.3e}", values[i], c.sigma3[i]);
    }
    let _ = writeln!(s, "\ncorrection I+D (calibrated = (I+D)·B − b):");
    for row in &c.correction {
        let _ = writeln!(s, "  [{:>14.9} {:>14.9} {:>14.9}]", row[0], row[1], row[2]);
    }
    let _ = writeln!(
        s,
        "\nresidual rms: before {:.6}, after {:.6}",
        c.residual_rms.before, c.residual_rms.after
    );
    match (c.noise.sigma, c.noise.estimated) {
        (Some(sigma), true) => {
            let _ = writeln!(
                s,
                "noise sigma: {sigma:.6} (estimated from the residuals' first differences; residual rms {:.6})",
                c.noise.total_rms
            );
        }
        (Some(sigma), false) => {
            let _ = writeln!(s, "noise sigma: {sigma:.6}");
        }
        (None, _) => {
            let _ = writeln!(s, "noise: per-sample covariance");
        }
    }
    if let Some(chi) = c.chi_square {
        let verdict = if chi.consistent {
            "consistent"
        } else {
            "NOT consistent"
        };
        let _ = writeln!(
            s,
            "chi-square: {:.1} for {} dof, expected [{:.1}, {:.1}]: {verdict}",
            chi.value, chi.dof, chi.expected_low, chi.expected_high
        );
    }
    let _ = writeln!(
        s,
        "condition number (equilibrated): {:.3e}",
        c.condition_number
    );
    let _ = writeln!(s, "centered step: {}", c.centered_step.as_str());
    if let Some(h) = &c.diagnostics.halves {
        let _ = writeln!(
            s,
            "split-window check: the halves differ by at most {:.2} sigma ({})",
            h.max_abs_z, h.parameter
        );
    }
    if c.warnings.is_empty() {
        let _ = writeln!(s, "warnings: none");
    } else {
        let _ = writeln!(s, "warnings:");
        for w in &c.warnings {
            let _ = writeln!(s, "  - {w}");
        }
    }
    s.trim_end().to_string()
}
