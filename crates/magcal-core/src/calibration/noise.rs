//! The noise level estimated from the residuals (`docs/estimators.md#unknown-noise`).
//!
//! Real residuals hold more than sensor noise: the platform's own field, external currents and
//! the reference model's error add a slow misfit many times larger than the white noise. Two
//! levels are therefore estimated from the time-ordered residuals d_k = |a_k| − R_k:
//!
//! * the **white** level from first differences, `s_w² = Σ (d_k − d_{k−1})² / (2 (N − 1))`:
//!   for white noise var(e_k − e_{k−1}) = 2σ², while a slow misfit nearly cancels. It sets the
//!   noise *terms* of the estimators (the mean shift s²/R and the corrected score), which are
//!   about the sensor's own noise;
//! * the **total** level, `s_t² = Σ (d_k − s_w²/R_k)² / (N − n_p)`: the scale of the residuals
//!   the estimate is fitted to. It sets the weights, hence the Fisher information, so that the
//!   covariance is never scaled to the white part alone.
//!
//! On white data both estimate σ (the difference estimator with about 1.5 times the variance
//! of the other); the estimate itself depends on s_w only.

/// Smallest s² (scaled units) an estimate may take: 1e-9 of the field, quieter than any
/// magnetometer.
pub(crate) const MIN_S2: f64 = 1e-18;

/// Residual sums of one pass, in scaled units, for the noise estimates.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ResidualSums {
    /// Σ d_k².
    pub d2: f64,
    /// Σ d_k / R_k.
    pub dq: f64,
    /// Σ 1 / R_k².
    pub q2: f64,
    /// Samples summed.
    pub count: usize,
    /// Σ (d_k − d_{k−1})² over consecutive samples of the pass.
    pub dd2: f64,
    /// Number of consecutive pairs in `dd2`.
    pub pairs: usize,
}

impl ResidualSums {
    /// Adds the residual `d` of a sample with reference magnitude `r`; `previous` is the
    /// residual of the sample before it in time order (if any).
    #[inline(always)]
    pub fn push(&mut self, d: f64, r: f64, previous: Option<f64>) {
        let q = 1.0 / r;
        self.d2 += d * d;
        self.dq += d * q;
        self.q2 += q * q;
        self.count += 1;
        if let Some(p) = previous {
            self.dd2 += (d - p) * (d - p);
            self.pairs += 1;
        }
    }
}

/// The two estimated levels (scaled units, variances).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Levels {
    /// White (sensor) noise variance s_w².
    pub white: f64,
    /// Total residual variance s_t² (at least `white`).
    pub total: f64,
}

impl Levels {
    /// Both levels equal to a known variance.
    pub fn known(s2: f64) -> Self {
        Self {
            white: s2,
            total: s2,
        }
    }
}

/// Estimates both levels from the sums of a fit with `parameters` estimated parameters.
pub(crate) fn estimate(sums: &ResidualSums, parameters: usize) -> Levels {
    let dof = sums.count.saturating_sub(parameters).max(1) as f64;
    let white = if sums.pairs > 0 {
        sums.dd2 / (2.0 * sums.pairs as f64)
    } else {
        sums.d2 / dof
    }
    .max(MIN_S2);
    let total = ((sums.d2 - 2.0 * white * sums.dq + white * white * sums.q2) / dof).max(MIN_S2);
    Levels {
        white,
        total: total.max(white),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow sinusoid plus white noise: the difference estimator sees the white part, the
    /// total level both.
    #[test]
    fn white_part_is_separated_from_a_slow_misfit() {
        let mut sums = ResidualSums::default();
        let mut previous = None;
        let mut state = 12345u64;
        let mut gauss = || {
            // Box–Muller from a small LCG: deterministic, good enough for a variance check.
            let mut u = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        let n = 20_000;
        for k in 0..n {
            let slow = 20.0 * (k as f64 * 1e-3).sin();
            let d = slow + gauss();
            sums.push(d, 1e6, previous);
            previous = Some(d);
        }
        let levels = estimate(&sums, 3);
        assert!((levels.white.sqrt() - 1.0).abs() < 0.03, "{levels:?}");
        let expected_total = (1.0 + 200.0_f64).sqrt();
        assert!(
            (levels.total.sqrt() / expected_total - 1.0).abs() < 0.1,
            "{levels:?}"
        );
    }
}
