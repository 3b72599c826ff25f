//! Attitude-independent magnetometer calibration: the centered, TWOSTEP and consistent
//! estimators, their covariance and the diagnostics an operator needs.
//!
//! Model (`docs/estimators.md#model`): `B_k = (I+D)⁻¹(A_k R_k + b + ε_k)`, ε_k ~ N(0, Σ_k); only
//! |R_k| enters. The calibrated sample is `(I+D)B_k − b`. Parameters in the order
//! `b1, b2, b3, D11, D22, D33, D12, D13, D23`; a [`Fit`] estimates the first 3, 6 or 9.
//!
//! Methods ([`Method`]): `centered` (step 1 only), `twostep` (Alonso & Shuster: centered start,
//! then Fisher scoring on the complete cost) and `consistent` (the default: TWOSTEP followed by a
//! corrected-score Newton step that removes TWOSTEP's errors-in-variables bias, `docs/estimators.md#consistent-estimator`).
//!
//! Entry point: [`calibrate`]. Pure computation: no I/O, no threads, no allocation per
//! iteration beyond the sample mask. Units are whatever the caller uses for B, |R| and σ, as
//! long as they agree (nT in the service).
//!
//! Module layout: [`linalg`] (small dense matrices), [`model`] (parameterisations and
//! Jacobians), `problem` (scaling and noise moments), `centered`, `twostep`, `consistent` (the
//! estimators), `robust` (outlier rejection), [`quality`] (residuals and warnings), `pipeline`
//! (how they are combined).

// Index loops read like the formulas of `docs/estimators.md`, and `!(x > 0.0)` deliberately treats
// NaN as a failed test.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use std::fmt;
use std::str::FromStr;

pub mod auto;
pub mod axis_residuals;
pub mod diagnostics;
pub mod flight;
pub mod halves;
pub mod linalg;
pub mod model;
pub mod observability;
pub mod quality;
pub mod residuals;
pub mod significance;
pub mod vector;

mod assemble;
mod centered;
mod consistent;
mod gram;
mod noise;
mod pipeline;
mod problem;
mod repeated;
mod result;
mod robust;
mod solver;
mod twostep;

pub use auto::{FitSelection, FitTrial};
pub use centered::CenteredStatus;
pub use diagnostics::{
    BandwidthRule, CorrelationTarget, CovarianceSource, Diagnostics, Halves, ResidualCorrelation,
};
pub use flight::{FlightCalibration, FlightData, FlightError, ModelOptions, calibrate_flight};
pub use model::{PARAMETER_NAMES, Params};
pub use observability::Observability;
pub use quality::{ChiSquare, Warning, WarningCode};
pub use result::{Calibration, NoiseMethod, NoiseReport, ResidualRms, SampleCounts};
pub use vector::{
    Misalignment, ScalarCheck, VectorCalibration, VectorData, VectorError, VectorOptions,
    VectorSample, calibrate_vector,
};

/// One calibration sample: the raw sensor vector B_k and the reference magnitude |R_k|, in the
/// same units (nT in the service).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Raw magnetometer output B_k, sensor frame.
    pub measured: [f64; 3],
    /// Magnitude of the reference field |R_k| (e.g. IGRF at the spacecraft position).
    pub reference_magnitude: f64,
}

/// The sensor noise ε_k of the model (added before (I+D)⁻¹).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Noise<'a> {
    /// Isotropic white noise: Σ_k = σ² I, σ in the units of the samples.
    Isotropic {
        /// Standard deviation per axis.
        sigma: f64,
    },
    /// A 3×3 covariance per sample (units²), one per sample in order.
    PerSample(&'a [[[f64; 3]; 3]]),
    /// Isotropic noise of unknown level: estimated from the residuals as
    /// `s² = Σ (|a_k| − |R_k| − s²/|R_k|)² / (N − n_p)`, iterated with the fit (a first fit with a
    /// provisional level, then refits until s changes by less than 10⁻⁴ relative; the consistent
    /// step re-estimates it in every pass). The covariance is scaled to the estimate.
    Unknown,
}

/// Which parameters are estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Fit {
    /// Bias only (3 parameters, D = 0).
    Bias,
    /// Bias and the diagonal of D (6 parameters).
    Diagonal,
    /// Bias and the full symmetric D (9 parameters).
    Symmetric,
    /// The largest of bias ⊂ diagonal ⊂ symmetric that converges, is physical and whose
    /// added parameters are significant ([`auto`]); a result names the fit it chose.
    Auto,
}

impl Fit {
    /// Number of estimated parameters; for `auto`, that of the smallest fit it may choose (3).
    pub fn parameter_count(self) -> usize {
        match self {
            Fit::Bias | Fit::Auto => 3,
            Fit::Diagonal => 6,
            Fit::Symmetric => 9,
        }
    }

    /// Lower-case name as used on the command line and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Fit::Bias => "bias",
            Fit::Diagonal => "diagonal",
            Fit::Symmetric => "symmetric",
            Fit::Auto => "auto",
        }
    }
}

/// The estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The centered linear estimator (step 1 of TWOSTEP); degenerate when |R| is constant.
    Centered,
    /// TWOSTEP (Alonso & Shuster 2002): centered start, Fisher scoring on the complete cost.
    #[serde(rename = "twostep")]
    TwoStep,
    /// TWOSTEP followed by the corrected-score step (consistent; the default).
    Consistent,
    /// The attitude-aided vector fit ([`vector::calibrate_vector`]): the sensor model of
    /// `consistent` plus the misalignment to the body frame, fitted on the three components
    /// of the body-frame reference. [`calibrate`] refuses it (it needs the body reference).
    Vector,
}

impl Method {
    /// Lower-case name as used on the command line and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Centered => "centered",
            Method::TwoStep => "twostep",
            Method::Consistent => "consistent",
            Method::Vector => "vector",
        }
    }
}

impl fmt::Display for Fit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Fit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bias" => Ok(Fit::Bias),
            "diagonal" => Ok(Fit::Diagonal),
            "symmetric" => Ok(Fit::Symmetric),
            "auto" => Ok(Fit::Auto),
            other => Err(format!(
                "unknown fit {other:?} (expected bias, diagonal, symmetric or auto)"
            )),
        }
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "centered" => Ok(Method::Centered),
            "twostep" => Ok(Method::TwoStep),
            "consistent" => Ok(Method::Consistent),
            "vector" => Ok(Method::Vector),
            other => Err(format!(
                "unknown method {other:?} (expected consistent, twostep, centered or vector)"
            )),
        }
    }
}

/// Weights of the centered and TWOSTEP steps for isotropic noise (`docs/estimators.md#noise-terms`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weighting {
    /// `σ_k² = 4s²|R_k|² + 6s⁴`: parameter-free, exact to first order (recommended).
    ReferenceMagnitude,
    /// `σ_k² = 4s²|B_k|² + 6s⁴`: weights at b = 0, D = 0, as in public implementations.
    ZeroPrior,
}

/// Outlier rejection settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robust {
    /// Rejection threshold on the normalised residual, in σ (default 5).
    pub threshold_sigma: f64,
    /// Maximum number of reject-and-refit rounds (default 10).
    pub max_rounds: usize,
}

impl Default for Robust {
    fn default() -> Self {
        Self {
            threshold_sigma: 5.0,
            max_rounds: 10,
        }
    }
}

/// Settings of a calibration run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The estimator (default `consistent`).
    pub method: Method,
    /// The parameters to estimate (default `symmetric`).
    pub fit: Fit,
    /// Convergence tolerance on η = ΔᵀFΔ (default 1e-10: a step of 10⁻⁵ σ).
    pub tolerance: f64,
    /// Iteration cap of each iterative step (default 50).
    pub max_iterations: usize,
    /// Outlier rejection, on by default; `None` turns it off.
    pub robust: Option<Robust>,
    /// Weights of the centered and TWOSTEP steps (default: reference magnitude).
    pub weighting: Weighting,
    /// Fit the same model on each half of the window and report the largest difference in σ
    /// (`diagnostics.halves`, warning `unstable_across_window` above 4σ; default on).
    pub split_window: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            method: Method::Consistent,
            fit: Fit::Symmetric,
            tolerance: 1e-10,
            max_iterations: 50,
            robust: Some(Robust::default()),
            weighting: Weighting::ReferenceMagnitude,
            split_window: true,
        }
    }
}

/// Why a calibration could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer usable samples than parameters.
    #[error("too few samples: {samples} usable for the {parameters} parameters of the fit")]
    TooFewSamples {
        /// Samples available (after rejection).
        samples: usize,
        /// Parameters of the fit.
        parameters: usize,
    },
    /// A sample is unusable.
    #[error("sample {index}: {reason}")]
    InvalidSample {
        /// 0-based index of the sample.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The noise description is unusable.
    #[error("invalid noise model: {0}")]
    InvalidNoise(String),
    /// Other unusable input.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// An information matrix is singular: some parameter direction is not observed at all.
    #[error("singular information: {what}")]
    SingularInformation {
        /// Which matrix.
        what: String,
    },
    /// The centered estimator cannot be used on these data.
    #[error("centered estimator degenerate: {reason}")]
    Degenerate {
        /// Why.
        reason: String,
    },
    /// No admissible (I + D positive definite) solution was found.
    #[error("no physical calibration: I+D is not positive definite at the {stage}")]
    NotPositiveDefinite {
        /// Where it happened.
        stage: &'static str,
    },
    /// The best fit of the model is not physical: the iteration ends on the boundary of
    /// positive definiteness of I + D, so the data do not determine D along one axis.
    #[error(
        "no physical calibration: the {fit} fit runs into the boundary of positive definiteness (smallest eigenvalue of I+D {min_eigenvalue:.2e} along the sensor direction ({:.3}, {:.3}, {:.3})): the data do not determine the scale along that direction (the field barely varies along it); the {supported} fit is supported",
        axis[0], axis[1], axis[2]
    )]
    NotPhysical {
        /// The fit refused.
        fit: Fit,
        /// Smallest eigenvalue of I + D at the end of the iteration.
        min_eigenvalue: f64,
        /// Its eigenvector (sensor axes).
        axis: [f64; 3],
        /// The largest smaller fit to try.
        supported: Fit,
    },
    /// The iteration did not converge. [`calibrate`] no longer returns it (a cap reached is a
    /// result with `converged: false` and the warning `not_converged`); kept for callers that
    /// match on it.
    #[error(
        "fit did not converge after {iterations} iterations (last eta {eta:.3e}, limit {max_iterations})"
    )]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// The last η.
        eta: f64,
        /// The iteration cap.
        max_iterations: usize,
    },
}

/// Calibrates a magnetometer from samples of (B_k, |R_k|), in time order.
///
/// Runs the method and fit of `options` with the given noise model; returns the estimate,
/// its covariance in the parameter order, and diagnostics (with `split_window`, the check of
/// the two halves of the window). Errors only when the data cannot support the fit (too few
/// samples, singular information, a best fit that is not physical, the centered method on
/// degenerate data); an iteration that reaches its cap is a result with `converged: false`.
/// Weaker problems are reported as [`Warning`]s in the result.
pub fn calibrate(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
) -> Result<Calibration, CalibrationError> {
    if options.method == Method::Vector {
        return Err(CalibrationError::InvalidInput(
            "the vector method needs the body-frame reference: use calibrate_vector".into(),
        ));
    }
    match options.fit {
        Fit::Auto => {
            let mut calibration = auto::select(samples, noise, options)?;
            if options.split_window {
                halves::attach(&mut calibration, samples, noise, options);
            }
            Ok(calibration)
        }
        // The fit is known: the split-window check runs beside the fit of the whole window.
        fit if options.split_window => {
            let (whole, outcome) = rayon::join(
                || calibrate_fit(samples, noise, options, fit),
                || halves::check(samples, noise, options, fit),
            );
            let mut calibration = whole?;
            halves::apply(&mut calibration, outcome);
            Ok(calibration)
        }
        fit => calibrate_fit(samples, noise, options, fit),
    }
}

/// One fixed fit, without the split-window check.
pub(crate) fn calibrate_fit(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
    fit: Fit,
) -> Result<Calibration, CalibrationError> {
    let options = Options {
        fit,
        split_window: false,
        ..*options
    };
    match fit {
        Fit::Bias | Fit::Auto => pipeline::run::<3>(samples, noise, &options),
        Fit::Diagonal => pipeline::run::<6>(samples, noise, &options),
        Fit::Symmetric => pipeline::run::<9>(samples, noise, &options),
    }
}
