//! The result of a calibration, in the caller's units, and its JSON form.

use super::auto::FitSelection;
use super::centered::CenteredStatus;
use super::diagnostics::Diagnostics;
use super::model::PARAMETER_NAMES;
use super::observability::Observability;
use super::quality::{ChiSquare, Warning};
use super::{Fit, Method};

/// A calibration: estimate, covariance and diagnostics. Field units are the caller's (nT in
/// the service); D is dimensionless. Serialises to the JSON of `docs/formats.md#calibration-json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Calibration {
    /// The estimator used.
    pub method: Method,
    /// The fit kind.
    pub fit: Fit,
    /// Names of the estimated parameters (a prefix of the parameter order).
    pub estimated: Vec<&'static str>,
    /// Bias b, in the units of the samples.
    pub bias: [f64; 3],
    /// Symmetric D (dimensionless).
    pub d: [[f64; 3]; 3],
    /// The correction matrix I + D: calibrated = (I + D)·B − b.
    pub correction: [[f64; 3]; 3],
    /// Covariance of p = [b1, b2, b3, D11, D22, D33, D12, D13, D23], zeros for parameters not
    /// estimated; units: field² for b×b, field for b×D, 1 for D×D.
    pub covariance: [[f64; 9]; 9],
    /// 3σ bounds of p (zeros where not estimated).
    pub sigma3: [f64; 9],
    /// Iterations of the final iterative step (0 for `centered`).
    pub iterations: usize,
    /// η = ΔᵀFΔ of each step of the final iteration.
    pub eta_history: Vec<f64>,
    /// Whether the final iteration met its stopping rule within the iteration cap; when
    /// false the last iterate is reported with the warning `not_converged`.
    pub converged: bool,
    /// Equilibrated condition number of the Fisher information of p at the estimate.
    pub condition_number: f64,
    /// The noise level used.
    pub noise: NoiseReport,
    /// RMS of |(I+D)B_k − b| − |R_k| before (I+D = I, b = 0) and after calibration.
    pub residual_rms: ResidualRms,
    /// Goodness of fit; `None` when the noise level was estimated from the same residuals.
    pub chi_square: Option<ChiSquare>,
    /// Samples given, used and rejected.
    pub samples: SampleCounts,
    /// 0-based indices of the rejected samples, ascending.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub rejected_indices: Vec<usize>,
    /// What the centered step could see: `ok`, `ill_conditioned` or `degenerate`.
    pub centered_step: CenteredStatus,
    /// 95th-percentile angle of the calibrated field directions from their mean, deg (180:
    /// no dominant direction).
    pub direction_spread_deg: f64,
    /// The weakest-determined bias direction and the spread of the field direction.
    pub observability: Observability,
    /// With `fit: auto`: which fits were tried and why this one was chosen.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_selection: Option<FitSelection>,
    /// Serial correlation of the time-ordered residuals and the Newey–West covariance.
    pub diagnostics: Diagnostics,
    /// What an operator must know before trusting the numbers.
    pub warnings: Vec<Warning>,
}

/// The noise level a calibration used.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct NoiseReport {
    /// Isotropic σ of the sensor noise in the units of the samples (the white part of the
    /// residuals when estimated); `None` for per-sample covariances.
    pub sigma: Option<f64>,
    /// Whether σ was estimated from the residuals.
    pub estimated: bool,
    /// How σ was obtained (absent in versions stored before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<NoiseMethod>,
    /// RMS of the residuals |a_k| − |R_k| after calibration, units of the samples: the sensor
    /// noise plus every misfit the model does not hold (absent in versions stored before it
    /// was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_rms: Option<f64>,
}

/// How the noise σ of a calibration was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum NoiseMethod {
    /// Given by the caller (the sensor's `noise_sigma_nt`, `--sigma-nt`).
    Given,
    /// Per-sample covariances given by the caller.
    PerSample,
    /// Estimated from the first differences of the time-ordered residuals (their white part).
    FirstDifferences,
}

/// Residual RMS of |(I+D)B_k − b| − |R_k| over the samples used, in the units of the samples.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ResidualRms {
    /// Before calibration (|B_k| − |R_k|).
    pub before: f64,
    /// After calibration.
    pub after: f64,
}

/// Sample counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SampleCounts {
    /// Samples given.
    pub total: usize,
    /// Samples the final fit used.
    pub used: usize,
    /// Samples rejected as outliers.
    pub rejected: usize,
}

impl Calibration {
    /// The nine parameters in order (zeros where not estimated).
    pub fn parameters(&self) -> [f64; 9] {
        let d = &self.d;
        [
            self.bias[0],
            self.bias[1],
            self.bias[2],
            d[0][0],
            d[1][1],
            d[2][2],
            d[0][1],
            d[0][2],
            d[1][2],
        ]
    }

    /// 1σ of the nine parameters.
    pub fn sigma(&self) -> [f64; 9] {
        self.sigma3.map(|s| s / 3.0)
    }

    /// Names of all nine parameters in order.
    pub fn parameter_names() -> [&'static str; 9] {
        PARAMETER_NAMES
    }
}
