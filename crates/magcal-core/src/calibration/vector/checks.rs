//! The checks of a vector fit against other fits: the consistent scalar fit of the same
//! samples (`scalar_check`) and the split-window check.

use std::ops::Range;

use crate::calibration::{Calibration, CalibrationError, Options, PARAMETER_NAMES, halves};

use super::fit::{Context, Prepared, fit_window};
use super::types::{ScalarCheck, VectorCalibration};

/// The full parameter vector of a result in scaled units.
pub(crate) fn scaled_theta(result: &VectorCalibration, prep: &Prepared) -> Vec<f64> {
    let layout = prep.layout;
    let full = result.parameters_full();
    // parameters_full: 9 of (b, D), θ, c, δt; the iteration's θ has only `base` of the nine.
    let mut theta = Vec::with_capacity(layout.dim());
    theta.extend_from_slice(&full[..layout.base]);
    theta.extend_from_slice(&full[9..]);
    for (i, v) in theta.iter_mut().enumerate() {
        if layout.is_field(i) {
            *v /= prep.h0;
        }
    }
    theta
}

/// z of each estimated (b, D) entry between the vector and the scalar fit.
pub(crate) fn scalar_check(
    vector: &VectorCalibration,
    scalar: &Calibration,
    n_p: usize,
) -> Option<ScalarCheck> {
    let (z, at, max_abs_z) = halves::z_between(&vector.calibration, scalar, n_p)?;
    Some(ScalarCheck {
        max_abs_z,
        parameter: PARAMETER_NAMES[at].to_string(),
        z,
    })
}

/// The split-window check of the vector fit: each half (thinned like the scalar check)
/// fitted from the whole window's estimate, compared in the halves' σ of (b, D).
pub(crate) fn attach_halves(
    result: &mut VectorCalibration,
    prep: &Prepared,
    theta: &[f64],
    ctx: &Context<'_>,
) {
    let n = prep.layout.dim();
    let mid = prep.len() / 2;
    if mid < 10 * n {
        return;
    }
    let stride = mid.div_ceil(halves::HALF_SAMPLES).max(1);
    let half_ctx = Context {
        options: &Options {
            split_window: false,
            ..*ctx.options
        },
        ..*ctx
    };
    let fit = |range: Range<usize>| fit_window(&prep.slice(range, stride), theta, None, &half_ctx);
    let refused = |half: &'static str, e: CalibrationError| match e {
        e @ (CalibrationError::NotPhysical { .. }
        | CalibrationError::SingularInformation { .. }) => Some(halves::HalfRefused {
            half,
            reason: e.to_string(),
        }),
        _ => None,
    };
    let fit_kind = result.calibration.fit;
    let (first, second) = match (fit(0..mid), fit(mid..prep.len())) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) => {
            if let Some(r) = refused("first", e) {
                result.calibration.warnings.push(r.warning(fit_kind));
            }
            return;
        }
        (_, Err(e)) => {
            if let Some(r) = refused("second", e) {
                result.calibration.warnings.push(r.warning(fit_kind));
            }
            return;
        }
    };
    if let Some(h) = halves::compare(
        &first.calibration,
        &second.calibration,
        prep.layout.base,
        [mid, prep.len() - mid],
        stride,
    ) {
        halves::record(&mut result.calibration, h);
    }
}
