//! The vector case: one simulated pass for the attitude-aided vector fit, written as the
//! inputs `magcal reference --attitude` and `magcal calibrate --method vector` read.
//!
//! The sensor of `settings` (b, D, white noise) is mounted with a misalignment Q (about 1°
//! about an oblique axis) to the body frame and sees two magnetorquer currents:
//!
//! ```text
//! B_k = (I + D)⁻¹ (Qᵀ h_k + b + c_x a_x,k + c_y a_y,k + ε_k)
//! ```
//!
//! with h_k the true field in body axes. The currents are piecewise constant, a new value
//! every 30 s drawn from a normal distribution of σ 50 mA clipped to ±100 mA. The attitude file is what a star tracker reports:
//! the true ITRF → body attitude perturbed by a small random rotation per record.
//!
//! * `telemetry.csv`: `time,bx_nt,by_nt,bz_nt,mtq_x_ma,mtq_y_ma` (raw sensor output, nT,
//!   sensor axes; currents in mA);
//! * `orbit.oem`: the ephemeris, as for the scalar data set;
//! * `attitude.aem`: a CCSDS AEM 2.0 KVN, `REF_FRAME_A = ITRF`, `REF_FRAME_B = SC_BODY_1`,
//!   `ATTITUDE_DIR = A2B`, a quaternion `Q1 Q2 Q3 QC` at every sample instant;
//! * `truth.json`: b, D, the misalignment, the coupling, the noise levels.

use std::fmt::Write as _;

use rand_distr::{Distribution, StandardNormal};

use crate::calibration::linalg::{self, Mat3, Vec3};
use crate::calibration::vector::rotation;
use magcal_core::attitude::Quaternion;

use super::dataset;
use super::montecarlo::stream_rng;
use super::{PreparedProfile, ProfileKind, Settings, SimulationError};

/// Random stream of the currents and the star-tracker noise.
const VECTOR_STREAM: u64 = u64::MAX - 2;

/// Seconds between changes of the magnetorquer currents.
pub const CURRENT_STEP_S: f64 = 30.0;

/// Largest magnetorquer current, mA.
pub const CURRENT_MAX_MA: f64 = 100.0;

/// The names of the two current channels in the telemetry.
pub const CURRENT_CHANNELS: [&str; 2] = ["mtq_x_ma", "mtq_y_ma"];

/// What the vector case adds to the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VectorCase {
    /// The misalignment θ (rotation vector, rad): Q = exp([θ]×) maps sensor to body axes.
    pub misalignment_rad: Vec3,
    /// Coupling of each current channel into the sensor, nT per mA, sensor axes.
    pub coupling_nt_per_ma: [Vec3; 2],
    /// Star-tracker noise: σ of the attitude error per axis, arcsec.
    pub star_tracker_sigma_arcsec: f64,
}

impl Default for VectorCase {
    /// 1° about the axis (0.48, −0.6, 0.64); couplings of about 1 nT/mA; 5 arcsec.
    fn default() -> Self {
        let axis = [0.48, -0.6, 0.64];
        let norm = linalg::norm3(&axis);
        Self {
            misalignment_rad: axis.map(|v| v / norm * 1.0_f64.to_radians()),
            coupling_nt_per_ma: [[0.8, -0.3, 0.5], [-0.2, 0.6, 0.4]],
            star_tracker_sigma_arcsec: 5.0,
        }
    }
}

/// The contents of a simulated vector data set.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorDataset {
    /// `telemetry.csv`.
    pub telemetry_csv: String,
    /// `orbit.oem`.
    pub oem: String,
    /// `attitude.aem`.
    pub attitude_aem: String,
    /// `truth.json`.
    pub truth_json: String,
    /// Number of samples.
    pub samples: usize,
}

impl VectorDataset {
    /// The files as (name, contents), in a fixed order.
    pub fn files(&self) -> [(&'static str, &str); 4] {
        [
            ("telemetry.csv", &self.telemetry_csv),
            ("orbit.oem", &self.oem),
            ("attitude.aem", &self.attitude_aem),
            ("truth.json", &self.truth_json),
        ]
    }
}

/// The ITRF → body attitude matrix of sample k (`v_body = A v_itrf`), from the profile's
/// attitude (linear in the field, so its columns are the images of the unit vectors).
fn attitude_matrix(profile: &PreparedProfile, k: usize) -> Mat3 {
    let o = &profile.orbit;
    let state = &o.states[k];
    let elapsed = state.epoch.seconds_since(o.orbit.start);
    let cols: [Vec3; 3] = std::array::from_fn(|j| {
        let mut e = [0.0; 3];
        e[j] = 1.0;
        o.attitude.to_body(state, elapsed, &e)
    });
    std::array::from_fn(|i| std::array::from_fn(|j| cols[j][i]))
}

/// Simulates one pass of the vector case on the orbit, attitude and sensor of `settings`.
pub fn pass(settings: &Settings, case: &VectorCase) -> Result<VectorDataset, SimulationError> {
    settings.sensor.validate()?;
    if !(case.star_tracker_sigma_arcsec >= 0.0 && case.star_tracker_sigma_arcsec.is_finite()) {
        return Err(SimulationError::Setting {
            name: "star_tracker_sigma_arcsec",
            reason: format!(
                "must be finite and not negative, got {}",
                case.star_tracker_sigma_arcsec
            ),
        });
    }
    let profile = PreparedProfile::build(ProfileKind::Orbit, settings)?;
    let mut noise = stream_rng(settings.monte_carlo.seed, 0);
    let mut rng = stream_rng(settings.monte_carlo.seed, VECTOR_STREAM);
    let truth = &settings.sensor.truth;
    let inverse = linalg::invert(&truth.correction()).unwrap_or(linalg::IDENTITY3);
    let q = rotation::exp(&case.misalignment_rad);
    let qt = linalg::transpose(&q);
    let sigma = settings.sensor.noise_sigma_nt;
    let st_sigma = case.star_tracker_sigma_arcsec.to_radians() / 3600.0;
    let start = settings.orbit.start;
    let mut telemetry = format!(
        "time,bx_nt,by_nt,bz_nt,{},{}\n",
        CURRENT_CHANNELS[0], CURRENT_CHANNELS[1]
    );
    let mut records = String::new();
    let mut currents = [0.0; 2];
    let mut step = None;
    for (k, (state, h)) in profile
        .orbit
        .states
        .iter()
        .zip(&profile.fields_body_nt)
        .enumerate()
    {
        let now = (state.epoch.seconds_since(start) / CURRENT_STEP_S).floor() as i64;
        if step != Some(now) {
            step = Some(now);
            currents = std::array::from_fn(|_| {
                let e: f64 = StandardNormal.sample(&mut rng);
                (0.5 * CURRENT_MAX_MA * e).clamp(-CURRENT_MAX_MA, CURRENT_MAX_MA)
            });
        }
        let sensor_field = linalg::mat_vec(&qt, h);
        let raw: Vec3 = std::array::from_fn(|i| {
            let e: f64 = StandardNormal.sample(&mut noise);
            sensor_field[i]
                + truth.b[i]
                + case.coupling_nt_per_ma[0][i] * currents[0]
                + case.coupling_nt_per_ma[1][i] * currents[1]
                + sigma * e
        });
        let [x, y, z] = linalg::mat_vec(&inverse, &raw);
        let time = state.epoch.to_rfc3339();
        let _ = writeln!(
            telemetry,
            "{time},{x:.3},{y:.3},{z:.3},{:.3},{:.3}",
            currents[0], currents[1]
        );
        let error: Vec3 = std::array::from_fn(|_| {
            let e: f64 = StandardNormal.sample(&mut rng);
            st_sigma * e
        });
        let measured = linalg::mat_mul(&rotation::exp(&error), &attitude_matrix(&profile, k));
        let qa = Quaternion::from_frame_matrix(&measured);
        let _ = writeln!(
            records,
            "{} {:.12} {:.12} {:.12} {:.12}",
            aem_epoch(&time),
            qa.x,
            qa.y,
            qa.z,
            qa.w
        );
    }
    let first = profile.orbit.states.first().map(|s| s.epoch.to_rfc3339());
    let last = profile.orbit.states.last().map(|s| s.epoch.to_rfc3339());
    let (Some(first), Some(last)) = (first, last) else {
        return Err(SimulationError::Setting {
            name: "duration_s",
            reason: "the pass has no samples".into(),
        });
    };
    let mut aem = String::new();
    let _ = write!(
        aem,
        "CCSDS_AEM_VERS = 2.0\nCOMMENT Simulated by magcal: the true ITRF to body attitude with {} arcsec (1 sigma per axis) of star-tracker noise\nCREATION_DATE = {}\nORIGINATOR = MAGCAL-SIMULATION\nMETA_START\nOBJECT_NAME = MAGCAL-SIM\nOBJECT_ID = 2026-999A\nREF_FRAME_A = ITRF\nREF_FRAME_B = SC_BODY_1\nATTITUDE_DIR = A2B\nTIME_SYSTEM = UTC\nSTART_TIME = {}\nSTOP_TIME = {}\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n{records}DATA_STOP\n",
        case.star_tracker_sigma_arcsec,
        aem_epoch(&first),
        aem_epoch(&first),
        aem_epoch(&last),
    );
    let (oem, _) = dataset::oem(settings)?;
    let samples = profile.orbit.states.len();
    Ok(VectorDataset {
        telemetry_csv: telemetry,
        oem,
        attitude_aem: aem,
        truth_json: truth_json(settings, case, samples),
        samples,
    })
}

/// An RFC 3339 UTC instant as a CCSDS epoch (no zone letter).
fn aem_epoch(rfc3339: &str) -> &str {
    rfc3339.strip_suffix('Z').unwrap_or(rfc3339)
}

fn truth_json(settings: &Settings, case: &VectorCase, samples: usize) -> String {
    let truth = &settings.sensor.truth;
    let theta_deg = case.misalignment_rad.map(f64::to_degrees);
    let value = serde_json::json!({
        "b_nt": truth.b,
        "d": truth.d,
        "noise_sigma_nt": settings.sensor.noise_sigma_nt,
        "misalignment": {
            "rotation_vector_deg": theta_deg,
            "angle_deg": linalg::norm3(&theta_deg),
        },
        "correction": linalg::mat_mul(&rotation::exp(&case.misalignment_rad), &truth.correction()),
        "aux": [
            {"name": CURRENT_CHANNELS[0], "reference": 0.0, "bias_nt_per_unit": case.coupling_nt_per_ma[0]},
            {"name": CURRENT_CHANNELS[1], "reference": 0.0, "bias_nt_per_unit": case.coupling_nt_per_ma[1]},
        ],
        "star_tracker_sigma_arcsec": case.star_tracker_sigma_arcsec,
        "model": "B = (I+D)^-1 (Q^T h + b + sum_j c_j a_j + e), Q = exp([theta]x) sensor to body, h the true field in body axes",
        "samples": samples,
        "orbit": settings.orbit,
        "attitude": settings.attitude().name(),
        "seed": settings.monte_carlo.seed,
        "files": {
            "telemetry.csv": "time,bx_nt,by_nt,bz_nt,mtq_x_ma,mtq_y_ma: raw sensor output (sensor axes, nT) and the magnetorquer currents (mA)",
            "orbit.oem": "CCSDS OEM 2.0 KVN, REF_FRAME ITRF, TIME_SYSTEM UTC, a state every 60 s",
            "attitude.aem": "CCSDS AEM 2.0 KVN, ITRF to SC_BODY_1 (A2B), a quaternion Q1 Q2 Q3 QC per sample, with star-tracker noise",
        },
    });
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use magcal_core::attitude::{BodyOptions, aem, reference_to_body};
    use magcal_core::orbit::EarthOrientation;
    use magcal_core::time::Epoch;

    /// The AEM's attitude, applied to the true ITRF field, gives the profile's body field (to
    /// the star-tracker noise), and the telemetry carries both current channels.
    #[test]
    fn the_attitude_file_rotates_the_field_into_the_body_frame() {
        let mut settings = Settings::default();
        settings.orbit.duration_s = 600.0;
        settings.orbit.step_s = 10.0;
        settings.attitude = super::super::AttitudeKind::Tumbling;
        let case = VectorCase::default();
        let d = pass(&settings, &case).unwrap();
        assert_eq!(d.samples, 61);
        let header = d.telemetry_csv.lines().next().unwrap();
        assert_eq!(header, "time,bx_nt,by_nt,bz_nt,mtq_x_ma,mtq_y_ma");
        let history = aem::parse(&d.attitude_aem).unwrap().history;
        let profile = PreparedProfile::build(ProfileKind::Orbit, &settings).unwrap();
        let times: Vec<Epoch> = profile.orbit.states.iter().map(|s| s.epoch).collect();
        let body = reference_to_body(
            &history,
            &EarthOrientation::none(),
            &times,
            &profile.orbit.field_ecef_nt,
            &BodyOptions::default(),
        )
        .unwrap();
        assert_eq!(body.used, 61);
        for (got, want) in body.field_body_nt.iter().zip(&profile.fields_body_nt) {
            let got = got.unwrap();
            let err = (0..3)
                .map(|i| (got[i] - want[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            // 5 arcsec of noise on a field below 60 µT: well under 10 nT.
            assert!(err < 10.0, "{got:?} vs {want:?}");
        }
        let angle: f64 = serde_json::from_str::<serde_json::Value>(&d.truth_json).unwrap()
            ["misalignment"]["angle_deg"]
            .as_f64()
            .unwrap();
        assert!((angle - 1.0).abs() < 1e-12);
    }
}
