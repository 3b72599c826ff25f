//! Simulation: the seed paper's Monte Carlo experiment, and simulated data sets.
//!
//! The paper evaluates the centered and TWOSTEP estimators on simulated data of a LEO
//! magnetometer (`docs/estimators.md#paper-experiment`): an **orbital** profile (IGRF along a 500 km circular orbit, body
//! frame = ECEF) and a **spherical** one (the orbit's maximum field magnitude, directions over
//! the whole sphere), 100 Monte Carlo runs each. This module reproduces it, runs the
//! `consistent` estimator beside the paper's two, and compares the Monte Carlo scatter and bias
//! with the predicted (Fisher) 3σ.
//!
//! | submodule | what it is for |
//! |---|---|
//! | [`orbit`] | a circular two-body orbit and the Earth-rotation-only ECI → ECEF rotation |
//! | [`attitude`] | the body frame along the orbit: ECEF, nadir (LVLH), inertial, tumbling |
//! | [`profiles`] | the orbital and spherical profiles of true body-frame fields |
//! | [`sensor`] | the sensor error model b, D, white noise (default: the paper's Table 1) |
//! | [`montecarlo`] | seeded parallel runs, per-parameter statistics, NEES, failures |
//! | [`report`] | the report: JSON and markdown with the paper's Tables 2 and 3 beside ours |
//! | [`plots`] | SVG figures of the estimates run by run |
//! | [`dataset`] | one simulated pass as service inputs: telemetry CSV, OEM, truth JSON |
//! | [`vector`] | the vector case: misalignment, magnetorquer coupling, an AEM with star-tracker noise |
//!
//! Pure and deterministic for a given seed: no I/O, no clock (the CLI writes the files). Units:
//! nT for fields and b, km, seconds; angles in degrees at the interface.

pub mod attitude;
pub mod dataset;
pub mod flight;
pub mod flight_report;
pub mod montecarlo;
pub mod orbit;
pub mod plots;
pub mod profiles;
pub mod report;
pub mod sensor;
pub mod vector;

use std::fmt;
use std::str::FromStr;

use crate::calibration::linalg::Vec3;
use crate::geomag::FieldError;
use crate::time::Epoch;

pub use attitude::{Attitude, AttitudeKind};
pub use montecarlo::{MonteCarlo, MonteCarloSettings};
pub use orbit::CircularOrbit;
pub use profiles::{Directions, OrbitProfile};
pub use report::Report;
pub use sensor::SensorModel;

/// Why a simulation cannot be run as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulationError {
    /// A setting is out of range.
    #[error("invalid setting {name}: {reason}")]
    Setting {
        /// The setting's name (as in the report's `settings`).
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The reference field cannot be evaluated at a sample (e.g. outside IGRF-14's validity).
    #[error("IGRF-14 at sample {index} ({epoch}): {source}")]
    Field {
        /// 0-based sample index.
        index: usize,
        /// The sample's instant.
        epoch: Epoch,
        /// The field model's error.
        source: FieldError,
    },
}

/// Which profile of the paper's experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ProfileKind {
    /// IGRF-14 along the orbit, in the body frame of the attitude (default ECEF).
    Orbit,
    /// Directions over the sphere at the orbit's maximum field magnitude.
    Spherical,
}

impl ProfileKind {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            ProfileKind::Orbit => "orbit",
            ProfileKind::Spherical => "spherical",
        }
    }
}

impl fmt::Display for ProfileKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ProfileKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "orbit" => Ok(ProfileKind::Orbit),
            "spherical" => Ok(ProfileKind::Spherical),
            other => Err(format!(
                "unknown profile {other:?} (expected orbit or spherical)"
            )),
        }
    }
}

/// Everything an experiment depends on. [`Settings::default`] is the paper's setup with the
/// defaults magcal chose where the paper is silent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The orbit and its sampled span (default: [`CircularOrbit::paper_default`]).
    pub orbit: CircularOrbit,
    /// The body attitude along the orbit (default ECEF, as in the paper).
    pub attitude: AttitudeKind,
    /// Rotation rate of the `tumbling` attitude, deg/s (default 1).
    pub tumble_rate_deg_s: f64,
    /// Samples of the spherical profile (default: as many as the orbit has).
    pub sphere_samples: Option<usize>,
    /// Directions of the spherical profile (default Fibonacci lattice).
    pub directions: Directions,
    /// Field magnitude of the spherical profile, nT (default: the orbit's maximum).
    pub sphere_magnitude_nt: Option<f64>,
    /// The sensor (default: the paper's Table 1).
    pub sensor: SensorModel,
    /// Runs, seed and estimator settings.
    pub monte_carlo: MonteCarloSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            orbit: CircularOrbit::paper_default(),
            attitude: AttitudeKind::Ecef,
            tumble_rate_deg_s: 1.0,
            sphere_samples: None,
            directions: Directions::Fibonacci,
            sphere_magnitude_nt: None,
            sensor: SensorModel::paper_table1(),
            monte_carlo: MonteCarloSettings::default(),
        }
    }
}

impl Settings {
    /// The attitude, with the tumbling axis drawn from the seed.
    pub fn attitude(&self) -> Attitude {
        match self.attitude {
            AttitudeKind::Ecef => Attitude::Ecef,
            AttitudeKind::Nadir => Attitude::Nadir,
            AttitudeKind::Inertial => Attitude::Inertial,
            AttitudeKind::Tumbling => {
                let mut rng =
                    montecarlo::stream_rng(self.monte_carlo.seed, montecarlo::ATTITUDE_STREAM);
                Attitude::Tumbling {
                    rate_deg_s: self.tumble_rate_deg_s,
                    axis_eci: profiles::unit_vector(&mut rng),
                }
            }
        }
    }
}

/// The true body-frame fields of one profile, with what the report says about them.
#[derive(Debug, Clone)]
pub struct PreparedProfile {
    /// Which profile.
    pub kind: ProfileKind,
    /// The orbit profile (for the spherical profile: the orbit its magnitude comes from).
    pub orbit: OrbitProfile,
    /// The true field h_k in body axes, nT.
    pub fields_body_nt: Vec<Vec3>,
    /// The constant |R| of the spherical profile, nT (`None` for the orbit profile).
    pub sphere_magnitude_nt: Option<f64>,
}

impl PreparedProfile {
    /// Builds the profile of `kind` from `settings`.
    pub fn build(kind: ProfileKind, settings: &Settings) -> Result<Self, SimulationError> {
        let orbit = OrbitProfile::build(&settings.orbit, settings.attitude())?;
        let (fields_body_nt, sphere_magnitude_nt) = match kind {
            ProfileKind::Orbit => (orbit.field_body_nt.clone(), None),
            ProfileKind::Spherical => {
                let mut rng =
                    montecarlo::stream_rng(settings.monte_carlo.seed, montecarlo::PROFILE_STREAM);
                let magnitude = settings
                    .sphere_magnitude_nt
                    .unwrap_or_else(|| orbit.max_magnitude_nt());
                let count = settings.sphere_samples.unwrap_or(orbit.field_body_nt.len());
                let fields =
                    profiles::spherical_fields(count, magnitude, settings.directions, &mut rng)?;
                (fields, Some(magnitude))
            }
        };
        Ok(Self {
            kind,
            orbit,
            fields_body_nt,
            sphere_magnitude_nt,
        })
    }
}

/// Runs the experiment on one profile: builds it, runs the Monte Carlo (parallel, calling
/// `progress` with the number of completed runs) and summarises it.
pub fn simulate(
    kind: ProfileKind,
    settings: &Settings,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Report, MonteCarlo), SimulationError> {
    let profile = PreparedProfile::build(kind, settings)?;
    let mc = montecarlo::run(
        &profile.fields_body_nt,
        &settings.sensor,
        &settings.monte_carlo,
        progress,
    )?;
    Ok((Report::new(&profile, settings, &mc), mc))
}
