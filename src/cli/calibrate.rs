//! `magcal calibrate`: calibrate from a CSV of sensor vectors and reference magnitudes.
//!
//! Input: a headed CSV (a file, or standard input with `--input -`) with columns
//! `bx_nt,by_nt,bz_nt` and the reference field: its magnitude `r_nt` (as `magcal reference`
//! writes it) or `total_nt` (as `magcal field` writes it), or the ECEF vector `rx_nt,ry_nt,rz_nt`
//! or `x_ecef_nt,y_ecef_nt,z_ecef_nt`. So the output of either command is calibration input
//! as it is. With `consistent` (the default) the flight model reads `time`, a position and
//! every other column as an auxiliary channel (see `flight`), except the reference field and
//! position columns ([`NOT_CHANNELS`]); `twostep` and `centered` ignore other columns; `vector`
//! reads the body-frame reference `rbx_nt,rby_nt,rbz_nt`, the `--aux` channels and, with
//! `--time-shift`, `time` (see `vector`). Units are whatever
//! the file uses, as long as they agree with `--sigma-nt`. Output: a text report, or the JSON of `docs/formats.md#calibration-json` with `--format json`.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::calibration::flight::{AuxTerm, ExternalModel, ModelOptions};
use crate::calibration::{
    self, Calibration, CalibrationError, Fit, Method, Noise, Options, Robust, Sample,
};
use crate::tabular::{CsvError, Header};

use super::columns::{self, Selection};
use super::{CliError, TextOrJson, input_name, read_text};

mod flight;
mod vector;

/// Arguments of `magcal calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// CSV input (`-`: standard input): bx_nt,by_nt,bz_nt and the reference field, r_nt or
    /// total_nt (or the ECEF vector rx_nt,ry_nt,rz_nt or x_ecef_nt,y_ecef_nt,z_ecef_nt).
    #[arg(long)]
    pub input: PathBuf,
    /// Estimator: consistent (default), twostep, centered, or vector (attitude-aided: needs
    /// the body-frame reference rbx_nt,rby_nt,rbz_nt of `magcal reference --attitude`).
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
    /// With --method vector: estimate the time shift of the magnetometer's time tags (needs
    /// the `time` column).
    #[arg(long)]
    pub time_shift: bool,
}

/// Runs `magcal calibrate`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let (model, index_file) = model_options(args)?;
    if args.method == Method::Vector {
        return vector::run(args, &model);
    }
    if args.time_shift {
        return Err(CliError::BadInput(
            "--time-shift needs --method vector".into(),
        ));
    }
    if args.method == Method::Consistent {
        return flight::run(args, &model, index_file.as_deref());
    }
    if !model.is_plain() {
        return Err(CliError::BadInput(
            "--aux, --aux-scale, --external, --max-magnetic-latitude-deg and --mask-channel need --method consistent".into(),
        ));
    }
    let file = input_name(&args.input);
    let text = read_text(&args.input)?;
    let (samples, lines) = read_samples_in(&text.segments())
        .map_err(|e| CliError::BadInput(format!("{file}: {e}")))?;
    check_enough(&file, samples.len(), args.fit)?;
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
    super::print_line(&out)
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

/// The column of the reference magnitude, in order of preference: `r_nt` (as
/// `magcal reference` writes it) or `total_nt` (as `magcal field` writes it).
pub const MAGNITUDE_COLUMNS: [&str; 2] = ["r_nt", "total_nt"];

/// The columns of the reference vector (ECEF), in order of preference: `rx_nt,ry_nt,rz_nt`
/// (`magcal reference`) or `x_ecef_nt,y_ecef_nt,z_ecef_nt` (`magcal field`).
pub const VECTOR_COLUMNS: [[&str; 3]; 2] = [
    ["rx_nt", "ry_nt", "rz_nt"],
    ["x_ecef_nt", "y_ecef_nt", "z_ecef_nt"],
];

/// The columns that are never auxiliary channels: the time, the measured field, the
/// reference field in every form `magcal field` and `magcal reference` write it (magnitude,
/// ECEF vector, NED components, body-frame vector) and the position (ECEF, geodetic, velocity).
pub const NOT_CHANNELS: [&str; 27] = [
    "time",
    "bx_nt",
    "by_nt",
    "bz_nt",
    "r_nt",
    "rx_nt",
    "ry_nt",
    "rz_nt",
    "total_nt",
    "x_ecef_nt",
    "y_ecef_nt",
    "z_ecef_nt",
    "north_nt",
    "east_nt",
    "down_nt",
    "x_km",
    "y_km",
    "z_km",
    "lat_deg",
    "lon_deg",
    "alt_km",
    "vx_km_s",
    "vy_km_s",
    "vz_km_s",
    "rbx_nt",
    "rby_nt",
    "rbz_nt",
];

/// Where the reference field is in a header.
#[derive(Debug, Clone, Copy)]
pub(super) enum Reference {
    /// A magnitude column: its index and name.
    Magnitude(usize, &'static str),
    /// An ECEF vector: the three indices.
    Vector([usize; 3]),
}

/// The reference vector columns of `header`, if it has a full set of one of the namings.
pub(super) fn vector_columns(header: &Header) -> Option<[usize; 3]> {
    VECTOR_COLUMNS.iter().find_map(|names| {
        Some([
            header.position(names[0])?,
            header.position(names[1])?,
            header.position(names[2])?,
        ])
    })
}

/// The reference magnitude column of `header`, if any.
pub(super) fn magnitude_column(header: &Header) -> Option<(usize, &'static str)> {
    MAGNITUDE_COLUMNS
        .iter()
        .find_map(|&name| header.position(name).map(|i| (i, name)))
}

/// The message when a header has no reference field.
pub(super) const NO_REFERENCE: &str = "missing the reference field: need r_nt (or total_nt), or rx_nt,ry_nt,rz_nt (or x_ecef_nt,y_ecef_nt,z_ecef_nt)";

/// Reads the samples and the line number of each.
pub fn read_samples(text: &str) -> Result<(Vec<Sample>, Vec<usize>), CsvError> {
    read_samples_in(&[text])
}

/// [`read_samples`] of a text in consecutive segments of whole lines (see [`columns::read`]).
pub fn read_samples_in(segments: &[&str]) -> Result<(Vec<Sample>, Vec<usize>), CsvError> {
    let (header, body) = columns::header(segments.first().copied().unwrap_or_default())?;
    let b = [
        header.require("bx_nt")?,
        header.require("by_nt")?,
        header.require("bz_nt")?,
    ];
    let reference = match (magnitude_column(&header), vector_columns(&header)) {
        (Some((r, name)), _) => Reference::Magnitude(r, name),
        (None, Some(v)) => Reference::Vector(v),
        (None, None) => {
            return Err(CsvError::at_line(0, NO_REFERENCE));
        }
    };
    let mut numbers = b.to_vec();
    match reference {
        Reference::Magnitude(r, _) => numbers.push(r),
        Reference::Vector(v) => numbers.extend(v),
    }
    let selection = Selection {
        numbers: &numbers,
        time: None,
        keep_rows: false,
    };
    let c = columns::read(segments, &header, body, selection)?;
    let n = c.len();
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let at = |i: usize| c.numbers[i][k];
        let measured = [at(0), at(1), at(2)];
        let reference_magnitude = match reference {
            Reference::Magnitude(_, name) => {
                let v = at(3);
                if v <= 0.0 {
                    return Err(CsvError::at_cell(
                        c.lines[k],
                        name,
                        "reference magnitude must be positive",
                    ));
                }
                v
            }
            Reference::Vector(_) => {
                let m = (at(3) * at(3) + at(4) * at(4) + at(5) * at(5)).sqrt();
                if m <= 0.0 {
                    return Err(CsvError::at_line(c.lines[k], "reference vector is zero"));
                }
                m
            }
        };
        samples.push(Sample {
            measured,
            reference_magnitude,
        });
    }
    if samples.is_empty() {
        return Err(CsvError::at_line(0, "no data rows after the header"));
    }
    Ok((samples, c.lines))
}

/// An error when `samples` rows cannot determine the parameters of `fit`: a file cut short
/// (a pipeline whose first command stopped, or only the start-up rows of a log).
pub(super) fn check_enough(file: &str, samples: usize, fit: Fit) -> Result<(), CliError> {
    let parameters = fit.parameter_count();
    if samples <= parameters {
        return Err(CliError::BadInput(format!(
            "{file}: {samples} samples (data rows) is too few for the {parameters} parameters of the {} fit: more samples than parameters are needed",
            fit.as_str()
        )));
    }
    Ok(())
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
    if c.method == Method::Vector {
        let _ = writeln!(
            s,
            "\ncorrection C = Q(I+D) (body-frame field = C·B − Q·b − Σ Q·c_j·Δx_j):"
        );
    } else {
        let _ = writeln!(s, "\ncorrection I+D (calibrated = (I+D)·B − b):");
    }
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
                c.noise.total_rms.unwrap_or(f64::NAN)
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
