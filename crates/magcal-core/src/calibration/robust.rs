//! Outlier rejection (robust mode).
//!
//! Two stages, both on by default:
//! 1. **Gross outliers** before any fit: a sample whose ratio |B_k|/|R_k| is more than ten
//!    robust spreads (1.4826·MAD) from the median cannot belong to any admissible calibration
//!    of the rest; such spikes would otherwise wreck the first least-squares fit.
//! 2. **Residual test** after each fit: a sample is rejected when its normalised residual
//!    `t_k = (|a_k| − R_k − shift_k)/sqrt(u_kᵀΣ_k u_k)` exceeds the threshold (default 5) times
//!    `max(1, 1.4826·MAD(t))`; the fit is repeated on the kept samples, and rejected samples
//!    are tested again each round (a sample can come back), until the set no longer changes.
//!    With unknown noise, t_k uses the robust scale 1.4826·MAD(|a_k| − R_k) instead.
//!
//! On clean Gaussian data stage 1 rejects nothing (the ratios are bounded) and stage 2 rejects at
//! the Gaussian tail rate, 5.7·10⁻⁷ per sample at 5σ.

use super::linalg;
use super::model::Params;
use super::problem::Problem;

/// Scale factor from the median absolute deviation to σ for Gaussian data.
const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;
/// Gross-outlier limit, in robust spreads of |B|/|R|.
const GROSS_LIMIT: f64 = 10.0;
/// At most this many values enter a median (a strided subsample of larger sets).
const MEDIAN_SAMPLE: usize = 20_000;

/// Marks gross outliers as excluded; returns how many were excluded.
pub(crate) fn prescreen(problem: &Problem<'_>, included: &mut [bool]) -> usize {
    let ratio = |k: usize| {
        let (b, r) = problem.sample(k);
        linalg::norm3(&b) / r
    };
    let values: Vec<f64> = strided(included.len(), |k| included[k])
        .map(ratio)
        .collect();
    let Some((median, mad)) = median_and_mad(values) else {
        return 0;
    };
    let spread = (MAD_TO_SIGMA * mad).max(1e-3 * median);
    let mut rejected = 0;
    for (k, inc) in included.iter_mut().enumerate() {
        if *inc && (ratio(k) - median).abs() > GROSS_LIMIT * spread {
            *inc = false;
            rejected += 1;
        }
    }
    rejected
}

/// The samples to keep after a fit at `params`: `eligible` ones whose normalised residual is
/// within `threshold` robust units. `current` is the set the fit used (it sets the spread).
pub(crate) fn select(
    problem: &Problem<'_>,
    params: &Params,
    eligible: &[bool],
    current: &[bool],
    threshold: f64,
    noise_known: bool,
) -> Vec<bool> {
    let residual = |k: usize| -> f64 {
        let (b, r) = problem.sample(k);
        let a = params.apply(&b);
        let rho = linalg::norm3(&a);
        let u = a.map(|v| v / rho);
        let (v, trace) = problem.radial_moments(k, &u);
        if noise_known {
            (rho - r - (trace - v) / (2.0 * r)) / v.sqrt()
        } else {
            rho - r
        }
    };
    let values: Vec<f64> = strided(current.len(), |k| current[k])
        .map(residual)
        .collect();
    let spread = match median_and_mad(values) {
        Some((_, mad)) if noise_known => (MAD_TO_SIGMA * mad).max(1.0),
        Some((_, mad)) => (MAD_TO_SIGMA * mad).max(1e-12),
        None => return eligible.to_vec(),
    };
    let limit = threshold * spread;
    eligible
        .iter()
        .enumerate()
        .map(|(k, &ok)| ok && residual(k).abs() <= limit)
        .collect()
}

/// Indices of the marked samples, strided so that at most `MEDIAN_SAMPLE` are returned.
fn strided(len: usize, keep: impl Fn(usize) -> bool) -> impl Iterator<Item = usize> {
    let step = len.div_ceil(MEDIAN_SAMPLE).max(1);
    (0..len).step_by(step).filter(move |&k| keep(k))
}

/// Median and median absolute deviation; `None` for an empty set.
pub(crate) fn median_and_mad(mut values: Vec<f64>) -> Option<(f64, f64)> {
    values.retain(|v| v.is_finite());
    let median = median(&mut values)?;
    let mut deviations: Vec<f64> = values.iter().map(|v| (v - median).abs()).collect();
    Some((median, self::median(&mut deviations)?))
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_mad_of_a_small_set() {
        let (m, mad) = median_and_mad(vec![1.0, 2.0, 3.0, 4.0, 100.0]).unwrap();
        assert_eq!(m, 3.0);
        assert_eq!(mad, 1.0);
        assert!(median_and_mad(vec![]).is_none());
    }
}
