//! Split-window consistency (`docs/estimators.md#split-window-check`).
//!
//! No covariance can be honest about parameters that move within the window (a station's
//! field, a temperature step). The check fits the same model (method, fit, noise) on the first
//! and on the second half of the time-ordered samples and compares the two estimates in the
//! halves' own reported σ: `z_i = (p1_i − p2_i) / sqrt(P1_ii + P2_ii)`. On data that satisfy the
//! model |z_i| > 4 has probability 6·10⁻⁵ per parameter; above 4 the result warns
//! `unstable_across_window`, naming the parameter. Halves of more than 16,384 samples are
//! thinned to every k-th sample, which keeps the check's cost near a tenth of the fit on large
//! windows (the z values stay valid; only the halves' σ grow).

use super::diagnostics::Halves;
use super::quality::Warning;
use super::{Calibration, Fit, Noise, Options, PARAMETER_NAMES, Sample, calibrate_fit};

/// At most this many samples enter each half's fit.
pub const HALF_SAMPLES: usize = 16_384;

/// |z| above which the window counts as unstable.
pub const UNSTABLE_Z: f64 = 4.0;

/// Fits the halves with the calibration's own fit and records the check (and the warning)
/// in `calibration`; leaves `diagnostics.halves` empty when a half cannot be fitted.
pub fn attach(
    calibration: &mut Calibration,
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
) {
    let outcome = check(samples, noise, options, calibration.fit);
    apply(calibration, outcome);
}

/// Records the outcome of [`check`] for the calibration's fit in `calibration`: the check (and
/// the warning above [`UNSTABLE_Z`]), the warning of a half that refused the fit, or nothing.
pub fn apply(calibration: &mut Calibration, outcome: Option<Result<Halves, HalfRefused>>) {
    match outcome {
        Some(Ok(halves)) => record(calibration, halves),
        Some(Err(refused)) => {
            let warning = refused.warning(calibration.fit);
            calibration.warnings.push(warning);
        }
        None => {}
    }
}

/// A half of the window that refused the fit the whole window supports.
#[derive(Debug, Clone)]
pub struct HalfRefused {
    /// `first` or `second`.
    pub half: &'static str,
    /// Why the half refused (a property of its data).
    pub reason: String,
}

impl HalfRefused {
    /// The `unstable_across_window` warning for it.
    pub fn warning(&self, fit: Fit) -> Warning {
        Warning::new(
            super::WarningCode::UnstableAcrossWindow,
            format!(
                "the {} half of the window does not support the {fit} fit that the whole window gives ({}): the parameters are not stable across the window; use a shorter window, a smaller fit, or model the drift",
                self.half, self.reason
            ),
        )
    }
}

/// The split-window check of `fit` on `samples`: `None` when a half has fewer than ten samples
/// per parameter or fails for a reason that is not a property of its data; `Err` when a half
/// refuses the fit (`NotPhysical`, singular information).
pub fn check(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
    fit: Fit,
) -> Option<Result<Halves, HalfRefused>> {
    let n_p = fit.parameter_count();
    let mid = samples.len() / 2;
    if mid < 10 * n_p {
        return None;
    }
    let stride = mid.div_ceil(HALF_SAMPLES).max(1);
    let refused = |half: &'static str, e: super::CalibrationError| match e {
        super::CalibrationError::NotPhysical { .. }
        | super::CalibrationError::SingularInformation { .. } => Some(Err(HalfRefused {
            half,
            reason: e.to_string(),
        })),
        _ => None,
    };
    // The two halves are independent fits: one on each core.
    let (first, second) = rayon::join(
        || fit_half(samples, noise, options, fit, 0..mid, stride),
        || fit_half(samples, noise, options, fit, mid..samples.len(), stride),
    );
    let first = match first {
        Ok(c) => c,
        Err(e) => return refused("first", e),
    };
    let second = match second {
        Ok(c) => c,
        Err(e) => return refused("second", e),
    };
    compare(&first, &second, n_p, [mid, samples.len() - mid], stride).map(Ok)
}

/// The comparison of two half-window fits of `n_p` parameters, in the halves' own σ.
pub(crate) fn compare(
    first: &Calibration,
    second: &Calibration,
    n_p: usize,
    samples: [usize; 2],
    stride: usize,
) -> Option<Halves> {
    let (z, at, max_abs_z) = z_between(first, second, n_p)?;
    Some(Halves {
        max_abs_z,
        parameter: PARAMETER_NAMES[at].to_string(),
        z,
        samples,
        stride,
    })
}

/// z of each of the first `n_p` parameters between two fits (their difference over the root
/// sum of their variances; 0 where both σ are 0), with the index and |z| of the largest.
/// `None` when `n_p` is 0.
pub(crate) fn z_between(
    a: &Calibration,
    b: &Calibration,
    n_p: usize,
) -> Option<(Vec<f64>, usize, f64)> {
    let (pa, pb) = (a.parameters(), b.parameters());
    let (sa, sb) = (a.sigma(), b.sigma());
    let z: Vec<f64> = (0..n_p)
        .map(|i| {
            let s = (sa[i] * sa[i] + sb[i] * sb[i]).sqrt();
            if s > 0.0 { (pa[i] - pb[i]) / s } else { 0.0 }
        })
        .collect();
    let (at, max_abs_z) = z
        .iter()
        .map(|v| v.abs())
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(&y.1))?;
    Some((z, at, max_abs_z))
}

/// Records the check in `calibration`, with the warning above [`UNSTABLE_Z`].
pub(crate) fn record(calibration: &mut Calibration, halves: Halves) {
    if halves.max_abs_z > UNSTABLE_Z {
        calibration.warnings.push(Warning::unstable_across_window(
            &halves.parameter,
            halves.max_abs_z,
        ));
    }
    calibration.diagnostics.halves = Some(halves);
}

fn fit_half(
    samples: &[Sample],
    noise: Noise<'_>,
    options: &Options,
    fit: Fit,
    range: std::ops::Range<usize>,
    stride: usize,
) -> Result<Calibration, super::CalibrationError> {
    if stride == 1 {
        let noise = match noise {
            Noise::PerSample(c) => Noise::PerSample(&c[range.clone()]),
            other => other,
        };
        return calibrate_fit(&samples[range], noise, options, fit);
    }
    let picked: Vec<Sample> = samples[range.clone()]
        .iter()
        .step_by(stride)
        .copied()
        .collect();
    match noise {
        Noise::PerSample(c) => {
            let covariances: Vec<[[f64; 3]; 3]> =
                c[range].iter().step_by(stride).copied().collect();
            calibrate_fit(&picked, Noise::PerSample(&covariances), options, fit)
        }
        other => calibrate_fit(&picked, other, options, fit),
    }
}
