//! Diagnostics of the time-ordered residuals: serial correlation, the effective sample size
//! and the Newey–West (heteroscedasticity and autocorrelation consistent) covariance.
//!
//! The Fisher covariance of every estimator assumes independent residuals. When the residuals
//! of consecutive samples are correlated (an unmodelled temperature drift, an external field,
//! a reference error), the data carry less information than the Fisher matrix claims. Two
//! figures make that visible:
//!
//! * the lag-1 autocorrelation ρ₁ of the normalised residuals e_k and the effective sample size
//!   `N_eff = N (1 − ρ₁)/(1 + ρ₁)` (the AR(1) approximation);
//! * the sandwich covariance `P_NW = H⁻¹ S H⁻¹`, with H the Fisher information and
//!   `S = Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_k ψ_k ψ_{k−l}ᵀ` the Bartlett-weighted long-run covariance
//!   of the per-sample scores ψ_k (the terms of the estimating equation Σ ψ_k = 0). For white
//!   residuals S ≈ H and P_NW ≈ H⁻¹. The bandwidth L follows Andrews' AR(1) plug-in rule
//!   `L = 1.1447 (α N)^{1/3}`, `α = 4ρ₁²/((1 − ρ₁)²(1 + ρ₁)²)`.
//!
//! S is computed in one streaming pass from window sums: with `W_m = Σ_{k=m−L}^{m} ψ_k`
//! (truncated at both ends, m = 0..N+L−1), `Σ_m W_m W_mᵀ = (L+1) S` exactly, so the cost is
//! O(N n²) whatever L is.

use super::flight::dense::Matrix;
use super::gram::RowGram;
use super::quality::{Warning, WarningCode};

/// Serial-correlation diagnostics of a calibration's time-ordered residuals.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Diagnostics {
    /// Lag-1 autocorrelation of the normalised residuals, in sample order.
    pub residual_lag1: f64,
    /// Effective number of independent samples, N (1 − ρ₁)/(1 + ρ₁).
    pub effective_samples: f64,
    /// The ρ₁ above which the residuals count as correlated (`correlated_residuals`).
    pub correlated_threshold: f64,
    /// Bartlett bandwidth of the Newey–West estimator, in samples.
    pub newey_west_lags: usize,
    /// Which covariance `covariance` and `sigma3` report: `fisher` (independent residuals) or
    /// `newey_west` (correlated residuals: the Newey–West covariance, never tighter than
    /// the Fisher one on any parameter).
    pub covariance_reported: CovarianceSource,
    /// Fisher covariance of (b, D), 9×9, units as `covariance`.
    pub covariance_fisher: [[f64; 9]; 9],
    /// Newey–West covariance of (b, D), 9×9, units as `covariance`.
    pub covariance_newey_west: [[f64; 9]; 9],
    /// Correlation of the normalised residuals with channels, the magnetic latitude and time
    /// (flight calibrations only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correlations: Vec<ResidualCorrelation>,
    /// How `newey_west_lags` was chosen.
    #[serde(default)]
    pub newey_west_rule: BandwidthRule,
    /// Samples left out because they repeat the vector of the sample before them.
    #[serde(default)]
    pub repeated_samples: usize,
    /// The split-window check: the same model fitted on each half of the window; `None` when
    /// the halves could not both be fitted (or the check was not asked for).
    #[serde(default)]
    pub halves: Option<Halves>,
}

/// The rule that chose the Newey–West bandwidth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum BandwidthRule {
    /// Andrews (1991), Bartlett kernel, AR(1) plug-in: `L = ⌈1.1447 (α N)^{1/3}⌉`,
    /// `α = 4ρ₁²/((1 − ρ₁)²(1 + ρ₁)²)`, ρ₁ the lag-1 autocorrelation of the normalised
    /// residuals (taken at most 0.999), L between 1 and N − 1.
    #[default]
    AndrewsAr1Bartlett,
}

/// Split-window consistency: the largest difference between the parameters fitted on the
/// first and on the second half of the window, in units of the halves' own reported σ.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Halves {
    /// max_i |p1_i − p2_i| / sqrt(P1_ii + P2_ii) over the estimated parameters.
    pub max_abs_z: f64,
    /// The parameter where it is reached.
    pub parameter: String,
    /// The difference in σ of every estimated parameter, in the parameter order.
    pub z: Vec<f64>,
    /// Samples in the first and in the second half (before any subsampling).
    pub samples: [usize; 2],
    /// Every k-th sample of each half entered its fit (1: all; large windows are thinned to at
    /// most 16,384 samples per half).
    pub stride: usize,
}

/// Which covariance a calibration reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum CovarianceSource {
    /// The inverse Fisher information.
    Fisher,
    /// The Newey–West (sandwich) covariance.
    NeweyWest,
}

/// What the residuals were correlated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum CorrelationTarget {
    /// An auxiliary channel not in the model.
    Channel,
    /// |dipole latitude|.
    MagneticLatitude,
    /// Time.
    Time,
}

/// The correlation of the normalised residuals with one quantity.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ResidualCorrelation {
    /// What: a channel name, `magnetic_latitude` or `time`.
    pub with: String,
    /// The kind of quantity.
    pub target: CorrelationTarget,
    /// Pearson correlation of the residuals with the quantity.
    pub coefficient: f64,
    /// For a channel: the largest |correlation| of the residuals with u_i·x (the
    /// signature a bias linear in the channel leaves); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias_signature: Option<f64>,
    /// The |correlation| above which it is reported as a warning.
    pub threshold: f64,
}

/// Threshold on the lag-1 autocorrelation of the normalised residuals above which the
/// residuals count as correlated: 0.2, or 4/√N for small N (white noise gives ρ₁ ~ N(0, 1/N)).
pub fn correlated_threshold(samples: usize) -> f64 {
    f64::max(0.2, 4.0 / (samples.max(1) as f64).sqrt())
}

/// Lag-1 autocorrelation of a series (mean removed); 0 for fewer than 3 values or a
/// constant series.
pub fn lag1_autocorrelation(e: &[f64]) -> f64 {
    if e.len() < 3 {
        return 0.0;
    }
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let var: f64 = e.iter().map(|v| (v - mean).powi(2)).sum();
    if !(var > 0.0) {
        return 0.0;
    }
    let cov: f64 = e.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
    (cov / var).clamp(-1.0, 1.0)
}

/// Effective sample size N (1 − ρ₁)/(1 + ρ₁), at most N and at least 1.
pub fn effective_samples(samples: usize, lag1: f64) -> f64 {
    let n = samples as f64;
    let rho = lag1.clamp(-0.999, 0.999);
    (n * (1.0 - rho) / (1.0 + rho)).clamp(1.0_f64.min(n), n)
}

/// The Bartlett bandwidth (lags) of the Newey–West estimator for N samples with lag-1
/// autocorrelation ρ₁ (Andrews' AR(1) rule, [`BandwidthRule::AndrewsAr1Bartlett`]), between 1
/// and N − 1; |ρ₁| is taken at most 0.999.
pub fn newey_west_lags(samples: usize, lag1: f64) -> usize {
    let rho = lag1.clamp(-0.999, 0.999);
    let alpha = 4.0 * rho * rho / ((1.0 - rho).powi(2) * (1.0 + rho).powi(2));
    let lags = (1.1447 * (alpha * samples as f64).cbrt()).ceil() as usize;
    lags.clamp(1, samples.saturating_sub(1).max(1))
}

/// Streaming accumulator of the Bartlett-weighted long-run covariance S of score vectors.
pub(crate) struct NeweyWest {
    dim: usize,
    lags: usize,
    /// The last L+1 scores, as a ring.
    ring: Vec<f64>,
    /// Σ of the scores in the ring.
    window: Vec<f64>,
    pushed: usize,
    /// Σ W Wᵀ (upper triangle), blocked.
    sum: RowGram,
}

impl NeweyWest {
    /// An accumulator for scores of length `dim` with bandwidth `lags`.
    pub fn new(dim: usize, lags: usize) -> Self {
        Self {
            dim,
            lags,
            ring: vec![0.0; dim * (lags + 1)],
            window: vec![0.0; dim],
            pushed: 0,
            sum: RowGram::new(dim),
        }
    }

    fn add_window(&mut self) {
        self.sum.push(&self.window);
    }

    /// Adds the score of the next sample in time order.
    pub fn push(&mut self, psi: &[f64]) {
        self.prime(psi);
        self.add_window();
    }

    /// Enters the score of the next sample into the window without counting the window: how a
    /// chunk of a parallel pass starts from the L scores before its first sample.
    pub fn prime(&mut self, psi: &[f64]) {
        let n = self.dim;
        let slot = self.pushed % (self.lags + 1);
        let old = &mut self.ring[slot * n..(slot + 1) * n];
        for ((w, o), p) in self.window.iter_mut().zip(old.iter_mut()).zip(psi) {
            *w += p - *o;
            *o = *p;
        }
        self.pushed += 1;
    }

    /// Counts the trailing windows after the last sample (each losing its oldest score).
    pub fn drain(&mut self) {
        let n = self.dim;
        for _ in 0..self.lags.min(self.pushed) {
            let slot = self.pushed % (self.lags + 1);
            let old = &mut self.ring[slot * n..(slot + 1) * n];
            for i in 0..n {
                self.window[i] -= old[i];
                old[i] = 0.0;
            }
            self.pushed += 1;
            self.add_window();
        }
    }

    /// The raw Σ W Wᵀ (upper triangle) of the windows counted so far.
    pub fn into_sum(self) -> Matrix {
        Matrix {
            n: self.dim,
            data: self.sum.finish(),
        }
    }

    /// S = Σ W Wᵀ / (L+1) from raw sums (of [`NeweyWest::into_sum`], added over chunks).
    pub fn scale_sum(mut sum: Matrix, lags: usize) -> Matrix {
        sum.mirror_upper();
        let w = 1.0 / (lags + 1) as f64;
        sum.data.iter_mut().for_each(|v| *v *= w);
        sum
    }

    /// S = Σ W Wᵀ / (L+1), after draining the trailing windows: the one serial pass that the
    /// chunked passes are tested against.
    #[cfg(test)]
    pub fn finish(mut self) -> Matrix {
        self.drain();
        let lags = self.lags;
        Self::scale_sum(self.into_sum(), lags)
    }
}

/// The Newey–West long-run covariance S (bandwidth `lags`, scores of length `dim`) of the
/// included samples in time order, in parallel chunks of
/// [`CHUNK`](super::flight::model::CHUNK) samples: each chunk primes its window with the `lags`
/// included samples before it (so the windows are those of one serial pass), the last one
/// drains the trailing windows, and the raw sums are added in chunk order (the result does not
/// depend on the number of threads).
///
/// `score(scratch, k, f)` calls `f` with the score of sample k (or not at all, to leave the
/// sample out); `scratch()` makes the per-chunk buffers it may need.
pub(crate) fn chunked_newey_west<S>(
    included: &[bool],
    dim: usize,
    lags: usize,
    scratch: impl Fn() -> S + Sync,
    score: impl Fn(&mut S, usize, &mut dyn FnMut(&[f64])) + Sync,
) -> Matrix {
    use super::flight::model::{CHUNK, chunks};
    use rayon::prelude::*;
    let len = included.len();
    let last = len.div_ceil(CHUNK).saturating_sub(1);
    let parts: Vec<Matrix> = chunks(len)
        .enumerate()
        .map(|(c, range)| {
            let mut nw = NeweyWest::new(dim, lags);
            let mut buffers = scratch();
            let before: Vec<usize> = (0..range.start)
                .rev()
                .filter(|&k| included[k])
                .take(lags)
                .collect();
            for &k in before.iter().rev() {
                score(&mut buffers, k, &mut |psi| nw.prime(psi));
            }
            for k in range.filter(|&k| included[k]) {
                score(&mut buffers, k, &mut |psi| nw.push(psi));
            }
            if c == last {
                nw.drain();
            }
            nw.into_sum()
        })
        .collect();
    let mut sum = Matrix::zeros(dim);
    for part in &parts {
        sum.data
            .iter_mut()
            .zip(&part.data)
            .for_each(|(s, p)| *s += p);
    }
    NeweyWest::scale_sum(sum, lags)
}

/// The sandwich covariance H⁻¹ S H⁻¹ from the Fisher covariance `p = H⁻¹`.
pub(crate) fn sandwich(p: &Matrix, s: &Matrix) -> Matrix {
    let mut out = p.mul(s).mul(p);
    let n = out.n;
    for i in 0..n {
        for j in 0..i {
            let v = 0.5 * (out.at(i, j) + out.at(j, i));
            *out.at_mut(i, j) = v;
            *out.at_mut(j, i) = v;
        }
    }
    out
}

/// A covariance never tighter than either input along any parameter:
/// `P_NW + diag(max(0, P_F,ii − P_NW,ii))` (positive semidefinite, diagonal = the larger).
pub(crate) fn conservative(fisher: &Matrix, newey_west: &Matrix) -> Matrix {
    let mut out = newey_west.clone();
    for i in 0..out.n {
        let extra = (fisher.at(i, i) - newey_west.at(i, i)).max(0.0);
        *out.at_mut(i, i) += extra;
    }
    out
}

/// The `correlated_residuals` warning for lag-1 autocorrelation `lag1` over `samples`.
pub(crate) fn correlated_warning(lag1: f64, samples: usize, threshold: f64) -> Warning {
    Warning::new(
        WarningCode::CorrelatedResiduals,
        format!(
            "residuals are serially correlated (lag-1 autocorrelation {lag1:.3} > {threshold:.3}; about {:.0} effective samples of {samples}): an effect is not modelled, so covariance and sigma3 report the Newey-West figure instead of the Fisher one; check diagnostics.correlations and consider the aux, external and latitude options",
            effective_samples(samples, lag1)
        ),
    )
}

/// Pearson correlation of two equally long series; 0 when either is constant.
pub fn correlation(x: &[f64], y: &[f64]) -> f64 {
    correlation_by(x, y.len(), |i| y[i])
}

/// [`correlation`] of `x` with the series of `len_y` values `y(0), y(1), …` (read in place),
/// with the same sums in the same order.
pub fn correlation_by(x: &[f64], len_y: usize, y: impl Fn(usize) -> f64) -> f64 {
    let n = x.len().min(len_y);
    if n < 3 {
        return 0.0;
    }
    let mx = x[..n].iter().sum::<f64>() / n as f64;
    let my = (0..n).map(&y).sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (i, a) in x[..n].iter().enumerate() {
        let (dx, dy) = (a - mx, y(i) - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if !(sxx > 0.0 && syy > 0.0) {
        return 0.0;
    }
    (sxy / (sxx * syy).sqrt()).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_sums_give_the_bartlett_estimator() {
        let psi: Vec<[f64; 2]> = (0..50)
            .map(|k| {
                let t = k as f64;
                [(0.37 * t).sin() + 0.1, (0.11 * t * t).cos()]
            })
            .collect();
        for lags in [1usize, 3, 7] {
            let mut nw = NeweyWest::new(2, lags);
            psi.iter().for_each(|p| nw.push(p));
            let s = nw.finish();
            for i in 0..2 {
                for j in 0..2 {
                    let mut want = 0.0;
                    for l in -(lags as i64)..=(lags as i64) {
                        let w = 1.0 - l.unsigned_abs() as f64 / (lags + 1) as f64;
                        for k in 0..psi.len() as i64 {
                            let m = k - l;
                            if (0..psi.len() as i64).contains(&m) {
                                want += w * psi[k as usize][i] * psi[m as usize][j];
                            }
                        }
                    }
                    assert!((s.at(i, j) - want).abs() < 1e-9 * want.abs().max(1.0));
                }
            }
        }
    }

    #[test]
    fn serial_statistics() {
        // splitmix64: independent uniform values.
        let mut state = 5u64;
        let white: Vec<f64> = (0..1000)
            .map(|_| {
                state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31)) as f64 / u64::MAX as f64
            })
            .collect();
        assert!(lag1_autocorrelation(&white).abs() < 0.2);
        let smooth: Vec<f64> = (0..1000).map(|k| (k as f64 / 50.0).sin()).collect();
        assert!(lag1_autocorrelation(&smooth) > 0.99);
        assert!(effective_samples(1000, 0.9) < 60.0);
        assert_eq!(effective_samples(1000, 0.0), 1000.0);
        assert!(newey_west_lags(1000, 0.95) > newey_west_lags(1000, 0.1));
        assert!((correlation(&smooth, &smooth) - 1.0).abs() < 1e-12);
    }
}
