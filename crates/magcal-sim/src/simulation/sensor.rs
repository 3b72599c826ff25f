//! The simulated magnetometer: bias b, symmetric D and isotropic white noise, the error model
//! the estimators assume (`docs/estimators.md#model`):
//!
//! `B_k = (I + D)⁻¹ (h_k + b + ε_k)`,  ε_k ~ N(0, σ² I),
//!
//! with h_k the true field in body axes. The default is the sensor of the paper's Table 1.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::calibration::linalg::{self, Vec3};
use crate::calibration::{Params, Sample};

use super::SimulationError;

/// The sensor's errors: the truth the Monte Carlo compares the estimates with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Bias b (nT) and D (dimensionless, symmetric).
    pub truth: Params,
    /// Standard deviation of the white noise ε_k per axis, nT.
    pub noise_sigma_nt: f64,
}

impl SensorModel {
    /// The paper's Table 1: b = [7, 5, 9] µT, D = diag(0.8, 0.2, 0.5) with D12 = 0.07,
    /// D13 = 0.08, D23 = 0.05, white noise 0.3 µT (all in nT here).
    pub fn paper_table1() -> Self {
        Self {
            truth: Params::from_p(&[7000.0, 5000.0, 9000.0, 0.8, 0.2, 0.5, 0.07, 0.08, 0.05]),
            noise_sigma_nt: 300.0,
        }
    }

    /// Checks the model: finite values, σ > 0, I + D positive definite.
    pub fn validate(&self) -> Result<(), SimulationError> {
        if !self.truth.to_p9().iter().all(|x| x.is_finite()) {
            return Err(SimulationError::Setting {
                name: "sensor",
                reason: "b and D must be finite".into(),
            });
        }
        if !self.truth.is_admissible() {
            return Err(SimulationError::Setting {
                name: "d",
                reason: "I + D must be positive definite".into(),
            });
        }
        if !(self.noise_sigma_nt > 0.0 && self.noise_sigma_nt.is_finite()) {
            return Err(SimulationError::Setting {
                name: "noise_sigma_nt",
                reason: format!("must be positive and finite, got {}", self.noise_sigma_nt),
            });
        }
        Ok(())
    }

    /// The raw sensor output for the true body-frame fields `fields_body_nt`, with fresh noise
    /// from `rng` (three standard normal draws per sample, in sample order). Each sample
    /// carries |h_k| as its reference magnitude.
    pub fn measure<R: Rng + ?Sized>(&self, fields_body_nt: &[Vec3], rng: &mut R) -> Vec<Sample> {
        // validate() guarantees I + D is positive definite, hence invertible.
        let inverse = linalg::invert(&self.truth.correction()).unwrap_or(linalg::IDENTITY3);
        let sigma = self.noise_sigma_nt;
        fields_body_nt
            .iter()
            .map(|h| {
                let v: Vec3 = std::array::from_fn(|i| {
                    let e: f64 = StandardNormal.sample(rng);
                    h[i] + self.truth.b[i] + sigma * e
                });
                Sample {
                    measured: linalg::mat_vec(&inverse, &v),
                    reference_magnitude: linalg::norm3(h),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn calibrating_a_measurement_gives_back_the_field_plus_noise() {
        let sensor = SensorModel::paper_table1();
        sensor.validate().unwrap();
        let fields = [[30_000.0, -12_000.0, 25_000.0], [-1_000.0, 40_000.0, 3.0]];
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let samples = sensor.measure(&fields, &mut rng);
        for (s, h) in samples.iter().zip(&fields) {
            let a = sensor.truth.apply(&s.measured);
            for i in 0..3 {
                // (I+D)B − b = h + ε with |ε_i| < 6σ.
                assert!((a[i] - h[i]).abs() < 6.0 * sensor.noise_sigma_nt);
            }
            assert_eq!(s.reference_magnitude, linalg::norm3(h));
        }
        let noiseless = SensorModel {
            noise_sigma_nt: 1e-12,
            ..sensor
        };
        let exact = noiseless.measure(&fields, &mut rng);
        let a = sensor.truth.apply(&exact[0].measured);
        assert!((0..3).all(|i| (a[i] - fields[0][i]).abs() < 1e-6));
        let bad = SensorModel {
            truth: Params::from_p(&[0.0, 0.0, 0.0, -1.5, 0.0, 0.0]),
            ..sensor
        };
        assert!(bad.validate().is_err());
        assert!(
            SensorModel {
                noise_sigma_nt: 0.0,
                ..sensor
            }
            .validate()
            .is_err()
        );
    }
}
