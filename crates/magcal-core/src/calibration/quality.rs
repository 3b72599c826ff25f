//! Fit quality and the warnings an operator needs.
//!
//! Residual statistics before and after calibration, the chi-square goodness-of-fit test, the
//! spread of field directions, and the rules that turn these and the covariance into
//! [`Warning`]s: a parameter direction the data cannot see, parameters not distinguishable from
//! zero, too few samples, a nearly singular correction, a poor fit, narrow attitude coverage.

use std::fmt;

use super::linalg::{self, Mat, Vec3};
use super::model::{PARAMETER_NAMES, Params};
use super::problem::Problem;

/// Residual sums at a parameter set, over the included samples (scaled units).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResidualSummary {
    /// RMS of |B_k| − |R_k| (no calibration).
    pub before_rms: f64,
    /// RMS of |(I+D)B_k − b| − |R_k|.
    pub after_rms: f64,
    /// Σ (|a_k| − R_k − shift_k)² / (u_kᵀΣ_k u_k) with the given noise.
    pub chi_square: f64,
    /// 95th percentile of the angle between calibrated field directions and their mean, deg.
    pub cone_deg: f64,
    /// Relative standard deviation of |R_k|.
    pub magnitude_spread: f64,
}

/// Computes the residual summary of `params` over the included samples.
pub(crate) fn summarize(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
) -> ResidualSummary {
    let (mut before, mut after, mut chi, mut n) = (0.0, 0.0, 0.0, 0.0);
    let (mut r_sum, mut r2_sum) = (0.0, 0.0);
    let mut mean_dir = [0.0; 3];
    problem.for_each_included(included, |k, b, r| {
        let a = params.apply(&b);
        let rho = linalg::norm3(&a);
        let u = a.map(|v| v / rho);
        let (v, trace) = problem.radial_moments(k, &u);
        let d = rho - r;
        before += (linalg::norm3(&b) - r).powi(2);
        after += d * d;
        chi += (d - (trace - v) / (2.0 * r)).powi(2) / v;
        r_sum += r;
        r2_sum += r * r;
        for i in 0..3 {
            mean_dir[i] += u[i];
        }
        n += 1.0;
    });
    let n = f64::max(n, 1.0);
    let mean_r = r_sum / n;
    ResidualSummary {
        before_rms: (before / n).sqrt(),
        after_rms: (after / n).sqrt(),
        chi_square: chi,
        cone_deg: cone_angle(problem, included, params, &mean_dir),
        magnitude_spread: ((r2_sum / n - mean_r * mean_r).max(0.0)).sqrt() / mean_r,
    }
}

/// The 95th-percentile angle (deg) of calibrated directions from their mean direction;
/// 180 when the directions have no dominant mean (they cover the sphere).
fn cone_angle(problem: &Problem<'_>, included: &[bool], params: &Params, mean_dir: &Vec3) -> f64 {
    let norm = linalg::norm3(mean_dir);
    let count = included.iter().filter(|i| **i).count().max(1) as f64;
    if norm / count < 0.05 {
        return 180.0;
    }
    let axis = mean_dir.map(|v| v / norm);
    let step = included.len().div_ceil(20_000).max(1);
    let mut angles: Vec<f64> = (0..included.len())
        .step_by(step)
        .filter(|&k| included[k])
        .map(|k| {
            let a = params.apply(&problem.sample(k).0);
            (linalg::dot(&a, &axis) / linalg::norm3(&a))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees()
        })
        .collect();
    if angles.is_empty() {
        return 180.0;
    }
    let idx = ((angles.len() as f64 * 0.95) as usize).min(angles.len() - 1);
    let (_, v, _) = angles.select_nth_unstable_by(idx, f64::total_cmp);
    *v
}

/// The chi-square goodness-of-fit test: Σ r_k²/v_k ≈ dof ± 3·sqrt(2·dof).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChiSquare {
    /// Σ r_k² / v_k over the samples used.
    pub value: f64,
    /// Degrees of freedom: samples used minus parameters estimated.
    pub dof: usize,
    /// Lower end of the expected range, dof − 3·sqrt(2·dof).
    pub expected_low: f64,
    /// Upper end of the expected range, dof + 3·sqrt(2·dof).
    pub expected_high: f64,
    /// Whether the value lies in the expected range (the noise model fits the data).
    pub consistent: bool,
}

impl ChiSquare {
    /// The test for `value` with `dof` degrees of freedom.
    pub fn new(value: f64, dof: usize) -> Self {
        let half_width = 3.0 * (2.0 * dof as f64).sqrt();
        let (low, high) = (dof as f64 - half_width, dof as f64 + half_width);
        Self {
            value,
            dof,
            expected_low: low.max(0.0),
            expected_high: high,
            consistent: value >= low && value <= high,
        }
    }
}

/// The stable machine-readable code of a [`Warning`] (serialised in snake_case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum WarningCode {
    /// The information matrix is ill-conditioned: some parameter combination is poorly seen.
    IllConditioned,
    /// A parameter's 3σ exceeds its own magnitude.
    NotSignificant,
    /// Fewer than 10 samples per estimated parameter.
    FewSamples,
    /// I + D has an eigenvalue close to zero.
    NearlySingularCorrection,
    /// The centered step cannot fix the overall scale (|R| nearly constant).
    CenteredDegenerate,
    /// The chi-square test fails.
    PoorFit,
    /// The field directions cover only a narrow cone.
    NarrowCoverage,
    /// A large share of the samples was rejected as outliers.
    ManyRejected,
    /// The outlier rejection did not settle.
    RejectionUnsettled,
    /// The time-ordered residuals are correlated: the Fisher covariance is too optimistic.
    CorrelatedResiduals,
    /// The residuals correlate with a channel, the magnetic latitude or time (an unmodelled
    /// effect); the message names it and the option that would model it.
    ResidualsCorrelateWith,
    /// A model term is barely identifiable from the data (e.g. a nearly constant channel).
    WeaklyIdentified,
    /// The iteration cap was reached: the last iterate is reported.
    NotConverged,
    /// The residuals are far larger than the sensor's white noise: the model misses a slow
    /// field (platform, external, reference error).
    MisfitDominates,
    /// The parameters fitted on the two halves of the window differ by more than 4σ.
    UnstableAcrossWindow,
    /// The field turns mostly in one plane of the sensor frame.
    PlanarField,
    /// Identical consecutive vectors make up more than 10 % of the samples.
    RepeatedSamples,
    /// The symmetric fit's off-diagonal terms are not significant.
    Overparameterized,
    /// The vector fit's bias or D differs from the scalar fit's on the same samples by more
    /// than 4σ: the attitude, the time tags or the frames are suspect.
    VectorScalarDisagree,
}

impl WarningCode {
    /// The snake_case code as serialised.
    pub fn as_str(self) -> &'static str {
        match self {
            WarningCode::IllConditioned => "ill_conditioned",
            WarningCode::NotSignificant => "not_significant",
            WarningCode::FewSamples => "few_samples",
            WarningCode::NearlySingularCorrection => "nearly_singular_correction",
            WarningCode::CenteredDegenerate => "centered_degenerate",
            WarningCode::PoorFit => "poor_fit",
            WarningCode::NarrowCoverage => "narrow_coverage",
            WarningCode::ManyRejected => "many_rejected",
            WarningCode::RejectionUnsettled => "rejection_unsettled",
            WarningCode::CorrelatedResiduals => "correlated_residuals",
            WarningCode::ResidualsCorrelateWith => "residuals_correlate_with",
            WarningCode::WeaklyIdentified => "weakly_identified",
            WarningCode::NotConverged => "not_converged",
            WarningCode::MisfitDominates => "misfit_dominates",
            WarningCode::UnstableAcrossWindow => "unstable_across_window",
            WarningCode::PlanarField => "planar_field",
            WarningCode::RepeatedSamples => "repeated_samples",
            WarningCode::Overparameterized => "overparameterized",
            WarningCode::VectorScalarDisagree => "vector_scalar_disagree",
        }
    }
}

impl fmt::Display for WarningCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Something an operator must know before trusting a calibration: a stable code and a
/// human-readable message. Serialises as `{"code": "...", "message": "..."}`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Warning {
    /// The machine-readable code.
    pub code: WarningCode,
    /// What happened and what to do, for an operator.
    pub message: String,
}

impl Warning {
    /// A warning with `code` and `message`.
    pub fn new(code: WarningCode, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }

    /// The code as its snake_case string.
    pub fn code(&self) -> &'static str {
        self.code.as_str()
    }

    /// The information matrix is ill-conditioned; `weakest` names the parameters dominating
    /// its weakest direction.
    pub fn ill_conditioned(condition_number: f64, weakest: &[&str]) -> Self {
        Self::new(
            WarningCode::IllConditioned,
            format!(
                "ill-conditioned information matrix (equilibrated condition number {condition_number:.3e}): the data barely observe the combination of {}",
                weakest.join(", ")
            ),
        )
    }

    /// A parameter's 3σ bound exceeds its magnitude.
    pub fn not_significant(parameter: &str, value: f64, sigma3: f64) -> Self {
        Self::new(
            WarningCode::NotSignificant,
            format!(
                "{parameter} = {value:.6e} is not significant: its 3-sigma bound {sigma3:.3e} exceeds its magnitude"
            ),
        )
    }

    /// Fewer than 10 samples per parameter.
    pub fn few_samples(samples: usize, parameters: usize) -> Self {
        Self::new(
            WarningCode::FewSamples,
            format!(
                "only {samples} samples for {parameters} parameters (fewer than 10 per parameter): bounds are unreliable"
            ),
        )
    }

    /// I + D nearly singular.
    pub fn nearly_singular_correction(min_eigenvalue: f64) -> Self {
        Self::new(
            WarningCode::NearlySingularCorrection,
            format!(
                "I+D is close to singular (smallest eigenvalue {min_eigenvalue:.4}): the sensor is nearly blind along one axis, check the data"
            ),
        )
    }

    /// The centered step was degenerate.
    pub fn centered_degenerate() -> Self {
        Self::new(
            WarningCode::CenteredDegenerate,
            "centered step degenerate: |R| is (nearly) constant, so only TWOSTEP's centre term fixes the overall scale",
        )
    }

    /// The vector and scalar fits disagree on `parameter` by `z` σ.
    pub fn vector_scalar_disagree(parameter: &str, z: f64) -> Self {
        Self::new(
            WarningCode::VectorScalarDisagree,
            format!(
                "the vector fit and the scalar fit of the same samples differ by {z:.1} sigma in {parameter}: the attitude (its convention or interpolation), the time tags or the frames are suspect"
            ),
        )
    }

    /// The chi-square test failed.
    pub fn poor_fit(c: &ChiSquare) -> Self {
        Self::new(
            WarningCode::PoorFit,
            format!(
                "poor fit: chi-square {:.1} outside the expected range [{:.1}, {:.1}] for {} degrees of freedom (outliers, an unmodelled effect, or the noise sigma does not match the data)",
                c.value, c.expected_low, c.expected_high, c.dof
            ),
        )
    }

    /// Narrow attitude coverage.
    pub fn narrow_coverage(cone_deg: f64, constant_magnitude: bool) -> Self {
        let message = if constant_magnitude {
            format!(
                "field directions confined to a {cone_deg:.1} degree cone with nearly constant |R|: the estimate can be biased by many sigma; add attitude coverage"
            )
        } else {
            format!(
                "field directions confined to a {cone_deg:.1} degree cone: some parameters are weakly observed; add attitude coverage"
            )
        };
        Self::new(WarningCode::NarrowCoverage, message)
    }

    /// Many samples rejected.
    pub fn many_rejected(rejected: usize, total: usize) -> Self {
        Self::new(
            WarningCode::ManyRejected,
            format!(
                "{rejected} of {total} samples rejected as outliers: check the telemetry and the reference field"
            ),
        )
    }

    /// Outlier rejection unsettled.
    pub fn rejection_unsettled(rounds: usize) -> Self {
        Self::new(
            WarningCode::RejectionUnsettled,
            format!("outlier rejection did not settle after {rounds} rounds"),
        )
    }

    /// The iteration cap was reached.
    pub fn not_converged(max_iterations: usize, last_eta: f64) -> Self {
        Self::new(
            WarningCode::NotConverged,
            format!(
                "the fit did not converge within {max_iterations} iterations (last step {:.2e} sigma): the last iterate is reported; raise --max-iterations or use a smaller fit",
                last_eta.max(0.0).sqrt()
            ),
        )
    }

    /// The residual rms is more than 3 times the white noise.
    pub fn misfit_dominates(sigma: f64, total_rms: f64) -> Self {
        Self::new(
            WarningCode::MisfitDominates,
            format!(
                "the residual rms {total_rms:.4} is {:.1} times the white noise sigma {sigma:.4} estimated from first differences: a slow field the model does not hold (the platform, external currents, the reference model) dominates the residuals; the noise terms use the white part and the covariance the residuals' own correlation (Newey-West)",
                total_rms / sigma
            ),
        )
    }

    /// The two halves of the window disagree.
    pub fn unstable_across_window(parameter: &str, z: f64) -> Self {
        Self::new(
            WarningCode::UnstableAcrossWindow,
            format!(
                "{parameter} fitted on the first and on the second half of the window differs by {z:.1} sigma (above 4): the parameters change within the window, so no covariance of one fit is honest about it; use a shorter window or model the drift (an aux channel such as temperature, or the external-field options)"
            ),
        )
    }

    /// Many repeated samples.
    pub fn repeated_samples(repeated: usize, total: usize) -> Self {
        Self::new(
            WarningCode::RepeatedSamples,
            format!(
                "{repeated} of {total} samples repeat the vector of the sample before them (read faster than the sensor updates, or a stuck sensor): they are left out as no new information; check the sampling rate and the sensor"
            ),
        )
    }

    /// The symmetric fit's off-diagonal terms are not significant.
    pub fn overparameterized(wald: &crate::calibration::significance::Wald) -> Self {
        Self::new(
            WarningCode::Overparameterized,
            format!(
                "the off-diagonal terms {} are not significant (Wald statistic {:.1} below {:.1}, the 99.9 % point of chi-square with 3 degrees of freedom): the diagonal fit describes these data as well; use --fit diagonal or --fit auto",
                wald.parameters.join(", "),
                wald.statistic,
                wald.threshold
            ),
        )
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// Condition number above which the information matrix is reported as ill-conditioned.
pub(crate) const ILL_CONDITIONED: f64 = 1e6;
/// Relative spread of |R| below which the magnitude counts as constant.
pub(crate) const CONSTANT_MAGNITUDE: f64 = 0.01;

/// The parameters dominating the weakest direction of an equilibrated information matrix.
pub(crate) fn weakest_direction<const N: usize>(vectors: &Mat<N>) -> Vec<&'static str> {
    let mut names: Vec<(f64, &'static str)> = (0..N)
        .map(|i| (vectors[i][0].abs(), PARAMETER_NAMES[i]))
        .filter(|(w, _)| *w >= 0.3)
        .collect();
    names.sort_by(|a, b| b.0.total_cmp(&a.0));
    names.into_iter().map(|(_, n)| n).collect()
}
