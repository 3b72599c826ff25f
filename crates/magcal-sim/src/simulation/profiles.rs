//! The two field profiles of the paper's experiment: the true field h_k in body axes that the
//! sensor sees.
//!
//! * **orbit**: IGRF-14 along a [`CircularOrbit`], rotated into body axes by an [`Attitude`];
//!   |R_k| varies along the orbit, the directions cover what the attitude lets them.
//! * **spherical**: directions covering the whole sphere (a Fibonacci lattice or uniform random
//!   directions) at a constant magnitude, by default the maximum of the orbit's field. With
//!   |R| constant the centered estimator is degenerate (`docs/estimators.md#constant-magnitude`).
//!
//! A profile is built once; the Monte Carlo runs differ only in the sensor noise.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::calibration::linalg::{self, Vec3};
use crate::geomag::Igrf14;

use super::SimulationError;
use super::attitude::Attitude;
use super::orbit::{CircularOrbit, OrbitState};

/// The orbital profile: states, the IGRF-14 field along them and the same field in body axes.
#[derive(Debug, Clone)]
pub struct OrbitProfile {
    /// The orbit and its sampled span.
    pub orbit: CircularOrbit,
    /// The body attitude.
    pub attitude: Attitude,
    /// The orbit state at each sample instant.
    pub states: Vec<OrbitState>,
    /// IGRF-14 at each state, ECEF axes, nT.
    pub field_ecef_nt: Vec<Vec3>,
    /// The same field in body axes, nT: what a perfect sensor would measure.
    pub field_body_nt: Vec<Vec3>,
}

impl OrbitProfile {
    /// Propagates the orbit, evaluates IGRF-14 at every sample and rotates it into body axes.
    pub fn build(orbit: &CircularOrbit, attitude: Attitude) -> Result<Self, SimulationError> {
        orbit.validate()?;
        if let Attitude::Tumbling { rate_deg_s, .. } = attitude
            && !rate_deg_s.is_finite()
        {
            return Err(SimulationError::Setting {
                name: "tumble_rate_deg_s",
                reason: format!("must be finite, got {rate_deg_s}"),
            });
        }
        let epochs = orbit.sample_epochs()?;
        let states: Vec<OrbitState> = epochs.iter().map(|&e| orbit.state_at(e)).collect();
        let points: Vec<_> = states
            .iter()
            .map(|s| (s.epoch, s.position_ecef_km))
            .collect();
        let field_ecef_nt = Igrf14::get()
            .field_ecef_nt_batch(&points)
            .into_iter()
            .enumerate()
            .map(|(index, r)| {
                r.map_err(|source| SimulationError::Field {
                    index,
                    epoch: epochs[index],
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let field_body_nt = states
            .iter()
            .zip(&field_ecef_nt)
            .map(|(s, f)| attitude.to_body(s, s.epoch.seconds_since(orbit.start), f))
            .collect();
        Ok(Self {
            orbit: *orbit,
            attitude,
            states,
            field_ecef_nt,
            field_body_nt,
        })
    }

    /// The largest |R_k| along the profile, nT.
    pub fn max_magnitude_nt(&self) -> f64 {
        self.field_ecef_nt
            .iter()
            .map(linalg::norm3)
            .fold(0.0, f64::max)
    }

    /// The smallest |R_k| along the profile, nT.
    pub fn min_magnitude_nt(&self) -> f64 {
        self.field_ecef_nt
            .iter()
            .map(linalg::norm3)
            .fold(f64::INFINITY, f64::min)
    }
}

/// How the spherical profile spreads its directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Directions {
    /// A Fibonacci (golden-angle) lattice: N nearly evenly spaced points, no randomness.
    Fibonacci,
    /// Independent uniformly random directions, drawn from the seed.
    Random,
}

impl Directions {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Directions::Fibonacci => "fibonacci",
            Directions::Random => "random",
        }
    }
}

impl fmt::Display for Directions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Directions {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fibonacci" => Ok(Directions::Fibonacci),
            "random" => Ok(Directions::Random),
            other => Err(format!(
                "unknown directions {other:?} (expected fibonacci or random)"
            )),
        }
    }
}

/// `count` field vectors of magnitude `magnitude_nt` covering the sphere. `rng` is used only by
/// [`Directions::Random`].
pub fn spherical_fields<R: Rng + ?Sized>(
    count: usize,
    magnitude_nt: f64,
    directions: Directions,
    rng: &mut R,
) -> Result<Vec<Vec3>, SimulationError> {
    if !(10..=10_000_000).contains(&count) {
        return Err(SimulationError::Setting {
            name: "samples",
            reason: format!("must be in [10, 10000000], got {count}"),
        });
    }
    if !(magnitude_nt > 0.0 && magnitude_nt.is_finite()) {
        return Err(SimulationError::Setting {
            name: "sphere_magnitude_nt",
            reason: format!("must be positive and finite, got {magnitude_nt}"),
        });
    }
    let golden_angle = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    Ok((0..count)
        .map(|k| {
            let u = match directions {
                Directions::Fibonacci => {
                    let z = 1.0 - (2 * k + 1) as f64 / count as f64;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let (s, c) = (golden_angle * k as f64).sin_cos();
                    [r * c, r * s, z]
                }
                Directions::Random => unit_vector(rng),
            };
            u.map(|x| x * magnitude_nt)
        })
        .collect())
}

/// A uniformly random unit vector (normalised Gaussian triple).
pub(crate) fn unit_vector<R: Rng + ?Sized>(rng: &mut R) -> Vec3 {
    loop {
        let g: Vec3 = std::array::from_fn(|_| StandardNormal.sample(rng));
        let n = linalg::norm3(&g);
        if n > 1e-6 {
            return g.map(|x| x / n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn fibonacci_lattice_covers_the_sphere_evenly() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let fields = spherical_fields(5000, 50_000.0, Directions::Fibonacci, &mut rng).unwrap();
        let mut mean = [0.0; 3];
        let mut second = [[0.0; 3]; 3];
        for f in &fields {
            assert!((linalg::norm3(f) - 50_000.0).abs() < 1e-6);
            let u = f.map(|x| x / 50_000.0);
            for i in 0..3 {
                mean[i] += u[i] / 5000.0;
                for j in 0..3 {
                    second[i][j] += u[i] * u[j] / 5000.0;
                }
            }
        }
        // Isotropic: zero mean, second moment I/3.
        for i in 0..3 {
            assert!(mean[i].abs() < 1e-3, "{mean:?}");
            for j in 0..3 {
                let want = if i == j { 1.0 / 3.0 } else { 0.0 };
                assert!((second[i][j] - want).abs() < 1e-3, "{second:?}");
            }
        }
        assert!(spherical_fields(5, 1.0, Directions::Fibonacci, &mut rng).is_err());
        assert!(spherical_fields(50, -1.0, Directions::Random, &mut rng).is_err());
    }

    #[test]
    fn orbit_profile_field_is_leo_like() {
        let orbit = CircularOrbit {
            duration_s: 6000.0,
            step_s: 60.0,
            ..CircularOrbit::paper_default()
        };
        let profile = OrbitProfile::build(&orbit, Attitude::Ecef).unwrap();
        assert_eq!(profile.field_body_nt.len(), 101);
        // At 500 km: about 18 µT near the South Atlantic anomaly to about 50 µT near the poles.
        let (lo, hi) = (profile.min_magnitude_nt(), profile.max_magnitude_nt());
        assert!((15_000.0..25_000.0).contains(&lo), "{lo}");
        assert!((35_000.0..56_000.0).contains(&hi), "{hi}");
        // Body = ECEF: the body field is the ECEF field.
        assert_eq!(profile.field_body_nt, profile.field_ecef_nt);
        // Outside the IGRF validity: an error naming the sample.
        let late = CircularOrbit {
            start: crate::time::Epoch::parse_rfc3339("2029-12-31T23:00:00Z").unwrap(),
            duration_s: 7200.0,
            ..orbit
        };
        match OrbitProfile::build(&late, Attitude::Ecef) {
            Err(SimulationError::Field { index, .. }) => assert_eq!(index, 61),
            other => panic!("{other:?}"),
        }
    }
}
