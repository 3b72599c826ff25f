//! `fit: auto` (`docs/estimators.md#fit-selection`): the largest of bias ⊂ diagonal ⊂
//! symmetric that converges, is physical and whose added parameters are significant.
//!
//! Each fit is run in turn. The bias fit is the floor: it is chosen even when a larger one
//! fails. A larger fit replaces it when it converged, its best estimate has I + D positive
//! definite (else it is refused with the data property that stops it), and the three
//! parameters it adds to the next smaller fit (D11, D22, D33 for diagonal; D12, D13, D23 for
//! symmetric) pass the Wald test of [`significance`](super::significance) under the reported
//! covariance. The result lists every fit tried with the reason it was or was not chosen.

use super::significance::{self, Wald};
use super::{Calibration, CalibrationError, Fit, Noise, Options, Sample, calibrate_fit};

/// Which fits `auto` tried and the one it chose.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FitSelection {
    /// The fit reported.
    pub chosen: Fit,
    /// Every fit tried, smallest first.
    pub tried: Vec<FitTrial>,
}

/// One fit tried by `auto`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FitTrial {
    /// The fit.
    pub fit: Fit,
    /// Whether its iteration converged (false also when it was refused).
    pub converged: bool,
    /// Whether its estimate is physical (I + D positive definite).
    pub physical: bool,
    /// Why it was or was not chosen.
    pub reason: String,
    /// The Wald test of the parameters it adds (absent for the bias fit and a refused fit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub added: Option<Wald>,
}

/// Runs the selection; an error only when the bias fit itself cannot be computed.
pub(crate) fn select(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
) -> Result<Calibration, CalibrationError> {
    let mut chosen = calibrate_fit(samples, noise, options, Fit::Bias)?;
    let mut tried = vec![FitTrial {
        fit: Fit::Bias,
        converged: chosen.converged,
        physical: true,
        reason: if chosen.converged {
            "the floor: always a candidate".into()
        } else {
            "the floor, although its iteration reached the cap".into()
        },
        added: None,
    }];
    for (fit, added) in [(Fit::Diagonal, 3..6), (Fit::Symmetric, 6..9)] {
        let trial = match calibrate_fit(samples, noise, options, fit) {
            Err(
                e @ (CalibrationError::NotPhysical { .. }
                | CalibrationError::NotPositiveDefinite { .. }),
            ) => FitTrial {
                fit,
                converged: false,
                physical: false,
                reason: e.to_string(),
                added: None,
            },
            Err(e) => FitTrial {
                fit,
                converged: false,
                physical: true,
                reason: e.to_string(),
                added: None,
            },
            Ok(result) => {
                let wald = significance::wald(&result.parameters(), &result.covariance, added);
                let (accept, reason) = if !result.converged {
                    (false, "its iteration reached the cap".to_string())
                } else if !wald.significant() {
                    (
                        false,
                        format!(
                            "the parameters it adds ({}) are not significant: Wald statistic {:.1} below {:.1}",
                            wald.parameters.join(", "),
                            wald.statistic,
                            wald.threshold
                        ),
                    )
                } else {
                    (
                        true,
                        format!(
                            "converged, physical, and the parameters it adds ({}) are significant: Wald statistic {:.1} above {:.1}",
                            wald.parameters.join(", "),
                            wald.statistic,
                            wald.threshold
                        ),
                    )
                };
                let trial = FitTrial {
                    fit,
                    converged: result.converged,
                    physical: true,
                    reason,
                    added: Some(wald),
                };
                if accept {
                    chosen = result;
                }
                trial
            }
        };
        tried.push(trial);
    }
    chosen.fit_selection = Some(FitSelection {
        chosen: chosen.fit,
        tried,
    });
    Ok(chosen)
}
