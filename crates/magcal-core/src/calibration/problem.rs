//! The estimation problem in nondimensional units (`docs/estimators.md#scaling`).
//!
//! Every estimator works on B_k/h0 and |R_k|/h0 with `h0 = sqrt(mean |R_k|²)`, which takes the
//! condition number of the normal equations from ~10⁹ (mG) to ~10⁵ without changing the
//! estimate. This module owns the scaling, the input validation and the per-sample noise
//! moments the estimators need.

use super::linalg::{self, Mat3, Vec3};
use super::model::Params;
use super::{CalibrationError, Noise, Sample};

/// Mean μ_k = −3s² and variance σ_k² = 4s²·m² + 6s⁴ of the scalar noise for isotropic noise
/// s², where m² is |R_k|² (reference-magnitude weights) or |B_k|² (zero-prior weights).
#[inline(always)]
pub(crate) fn isotropic_z_moments(s2: f64, mag2: f64) -> (f64, f64) {
    (-3.0 * s2, 4.0 * s2 * mag2 + 6.0 * s2 * s2)
}

/// Per-sample noise of the scaled problem.
#[derive(Debug, Clone, Copy)]
pub(crate) enum ScaledNoise<'a> {
    /// Σ_k = s² I, with s² in scaled units.
    Isotropic { s2: f64 },
    /// Σ_k given per sample in input units; multiplied by `scale` (= 1/h0²) on use.
    PerSample { covariances: &'a [Mat3], scale: f64 },
}

/// The scaled problem: samples, the scale h0 and the noise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Problem<'a> {
    pub samples: &'a [Sample],
    pub h0: f64,
    pub inv_h0: f64,
    pub noise: ScaledNoise<'a>,
}

/// A provisional noise level (scaled units) for the first fit when the noise is unknown:
/// 0.1 % of the field. Only the centre pseudo-measurement depends on it, at O(s²).
pub(crate) const PROVISIONAL_SIGMA: f64 = 1e-3;

impl<'a> Problem<'a> {
    /// Validates the input and builds the scaled problem.
    pub fn new(samples: &'a [Sample], noise: &Noise<'a>) -> Result<Self, CalibrationError> {
        validate_samples(samples)?;
        let mean_r2 = samples
            .iter()
            .map(|s| s.reference_magnitude.powi(2))
            .sum::<f64>()
            / samples.len().max(1) as f64;
        let h0 = mean_r2.sqrt();
        if !(h0 > 0.0 && h0.is_finite()) {
            return Err(CalibrationError::InvalidInput("no samples".into()));
        }
        let inv_h0 = 1.0 / h0;
        let noise = match *noise {
            Noise::Isotropic { sigma } => {
                if !(sigma > 0.0 && sigma.is_finite()) {
                    return Err(CalibrationError::InvalidNoise(format!(
                        "noise sigma must be positive and finite, got {sigma}"
                    )));
                }
                ScaledNoise::Isotropic {
                    s2: (sigma * inv_h0).powi(2),
                }
            }
            Noise::PerSample(covariances) => {
                validate_covariances(covariances, samples.len())?;
                ScaledNoise::PerSample {
                    covariances,
                    scale: inv_h0 * inv_h0,
                }
            }
            Noise::Unknown => ScaledNoise::Isotropic {
                s2: PROVISIONAL_SIGMA * PROVISIONAL_SIGMA,
            },
        };
        Ok(Self {
            samples,
            h0,
            inv_h0,
            noise,
        })
    }

    /// The same problem with isotropic noise `s2` (scaled units).
    pub fn with_isotropic(&self, s2: f64) -> Self {
        Self {
            noise: ScaledNoise::Isotropic { s2 },
            ..*self
        }
    }

    /// Scaled B_k and |R_k|.
    #[inline(always)]
    pub fn sample(&self, k: usize) -> (Vec3, f64) {
        let s = &self.samples[k];
        let b = s.measured;
        (
            [b[0] * self.inv_h0, b[1] * self.inv_h0, b[2] * self.inv_h0],
            s.reference_magnitude * self.inv_h0,
        )
    }

    /// Calls `f(k, B_k, R_k)` (scaled) for every included sample, in order.
    #[inline(always)]
    pub fn for_each_included(&self, included: &[bool], mut f: impl FnMut(usize, Vec3, f64)) {
        let h = self.inv_h0;
        for (k, (s, &inc)) in self.samples.iter().zip(included).enumerate() {
            if inc {
                let b = s.measured;
                f(k, [b[0] * h, b[1] * h, b[2] * h], s.reference_magnitude * h);
            }
        }
    }

    /// Σ_k in scaled units.
    #[inline(always)]
    pub fn covariance(&self, k: usize) -> Mat3 {
        match self.noise {
            ScaledNoise::Isotropic { s2 } => [[s2, 0.0, 0.0], [0.0, s2, 0.0], [0.0, 0.0, s2]],
            ScaledNoise::PerSample { covariances, scale } => {
                let c = &covariances[k];
                std::array::from_fn(|i| std::array::from_fn(|j| c[i][j] * scale))
            }
        }
    }

    /// Mean μ_k and variance σ_k² of the scalar noise v_k (`docs/estimators.md#noise-terms`) of a sample with its
    /// own covariance Σ_k, with a_k = (I+D)B_k − b taken at `prior`. (Isotropic noise uses
    /// [`isotropic_z_moments`].)
    #[inline(always)]
    pub fn per_sample_z_moments(&self, k: usize, b: &Vec3, prior: &Params) -> (f64, f64) {
        let cov = self.covariance(k);
        let a = prior.apply(b);
        let trace = cov[0][0] + cov[1][1] + cov[2][2];
        let cov_a = linalg::mat_vec(&cov, &a);
        let tr_sq: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| cov[i][j] * cov[j][i])
            .sum();
        (-trace, 4.0 * linalg::dot(&a, &cov_a) + 2.0 * tr_sq)
    }

    /// Variance of the radial noise `u_kᵀΣ_k u_k` and `tr Σ_k` for a unit direction `u`.
    #[inline(always)]
    pub fn radial_moments(&self, k: usize, u: &Vec3) -> (f64, f64) {
        match self.noise {
            ScaledNoise::Isotropic { s2 } => (s2, 3.0 * s2),
            ScaledNoise::PerSample { .. } => {
                let cov = self.covariance(k);
                (
                    linalg::dot(u, &linalg::mat_vec(&cov, u)),
                    cov[0][0] + cov[1][1] + cov[2][2],
                )
            }
        }
    }

    /// The isotropic s² (scaled), if the noise is isotropic.
    pub fn isotropic_s2(&self) -> Option<f64> {
        match self.noise {
            ScaledNoise::Isotropic { s2 } => Some(s2),
            ScaledNoise::PerSample { .. } => None,
        }
    }
}

fn validate_samples(samples: &[Sample]) -> Result<(), CalibrationError> {
    for (index, s) in samples.iter().enumerate() {
        if s.measured.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::InvalidSample {
                index,
                reason: "measured vector is not finite".into(),
            });
        }
        if !(s.reference_magnitude > 0.0 && s.reference_magnitude.is_finite()) {
            return Err(CalibrationError::InvalidSample {
                index,
                reason: format!(
                    "reference magnitude must be positive and finite, got {}",
                    s.reference_magnitude
                ),
            });
        }
    }
    Ok(())
}

fn validate_covariances(covariances: &[Mat3], n: usize) -> Result<(), CalibrationError> {
    if covariances.len() != n {
        return Err(CalibrationError::InvalidNoise(format!(
            "{} covariance matrices for {n} samples",
            covariances.len()
        )));
    }
    for (k, c) in covariances.iter().enumerate() {
        let finite = c.iter().flatten().all(|v| v.is_finite());
        let symmetric = (0..3).all(|i| {
            (0..3).all(|j| (c[i][j] - c[j][i]).abs() <= 1e-12 * (c[i][i].abs() + c[j][j].abs()))
        });
        if !finite || !symmetric || !linalg::is_positive_definite3(c) {
            return Err(CalibrationError::InvalidNoise(format!(
                "covariance of sample {k} must be finite, symmetric and positive definite"
            )));
        }
    }
    Ok(())
}
