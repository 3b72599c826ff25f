//! One simulated pass written as the inputs the service accepts, with the truth beside it.
//!
//! * `telemetry.csv`: `time,bx_nt,by_nt,bz_nt` (RFC 3339 UTC, raw sensor output in nT, body
//!   axes), the telemetry ingest format;
//! * `orbit.oem`: a CCSDS OEM 2.0 KVN ephemeris of the same orbit, `REF_FRAME = ITRF`,
//!   `TIME_SYSTEM = UTC`, a state (km, km/s) every 60 s;
//! * `calibration.csv`: `time,bx_nt,by_nt,bz_nt,r_nt`, the telemetry with IGRF-14's |R| at the
//!   true positions, ready for `magcal calibrate`;
//! * `truth.json`: `{b_nt, d, noise_sigma_nt, …}`, what a calibration should recover.
//!
//! The noise is the Monte Carlo's run 0 of the same seed. Pure: returns the file contents.

use std::fmt::Write as _;

use crate::calibration::linalg;
use crate::time::{Epoch, NANOS_PER_SECOND};
use magcal_core::orbit::{Frame, Method, OemRecord, OemWriter, write_kvn};

use super::montecarlo::stream_rng;
use super::{PreparedProfile, ProfileKind, Settings, SimulationError};

/// Interval between the OEM states, seconds.
pub const OEM_STEP_S: i64 = 60;

/// The contents of a simulated data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// `telemetry.csv`.
    pub telemetry_csv: String,
    /// `orbit.oem`.
    pub oem: String,
    /// `calibration.csv`.
    pub calibration_csv: String,
    /// `truth.json`.
    pub truth_json: String,
    /// Number of telemetry samples.
    pub samples: usize,
    /// Number of OEM states.
    pub states: usize,
}

impl Dataset {
    /// The files as (name, contents), in a fixed order.
    pub fn files(&self) -> [(&'static str, &str); 4] {
        [
            ("telemetry.csv", &self.telemetry_csv),
            ("orbit.oem", &self.oem),
            ("calibration.csv", &self.calibration_csv),
            ("truth.json", &self.truth_json),
        ]
    }
}

/// Simulates one pass of the orbital profile of `settings` (attitude included).
pub fn pass(settings: &Settings) -> Result<Dataset, SimulationError> {
    settings.sensor.validate()?;
    let profile = PreparedProfile::build(ProfileKind::Orbit, settings)?;
    let mut rng = stream_rng(settings.monte_carlo.seed, 0);
    let samples = settings.sensor.measure(&profile.fields_body_nt, &mut rng);
    let mut telemetry = String::from("time,bx_nt,by_nt,bz_nt\n");
    let mut calibration = String::from("time,bx_nt,by_nt,bz_nt,r_nt\n");
    for (state, s) in profile.orbit.states.iter().zip(&samples) {
        let [x, y, z] = s.measured;
        let time = state.epoch.to_rfc3339();
        let _ = writeln!(telemetry, "{time},{x:.3},{y:.3},{z:.3}");
        let _ = writeln!(
            calibration,
            "{time},{x:.3},{y:.3},{z:.3},{:.3}",
            s.reference_magnitude
        );
    }
    let (oem, states) = oem(settings)?;
    let truth = truth_json(settings, &profile, samples.len());
    Ok(Dataset {
        telemetry_csv: telemetry,
        oem,
        calibration_csv: calibration,
        truth_json: truth,
        samples: samples.len(),
        states,
    })
}

/// The OEM text of the pass of `settings` (a state every 60 s) and its number of states.
pub fn oem(settings: &Settings) -> Result<(String, usize), SimulationError> {
    let orbit = &settings.orbit;
    let start = orbit.start;
    let span_ns = (orbit.duration_s * 1e9).round() as i64;
    let stop = start
        .checked_add_ns(span_ns)
        .ok_or(SimulationError::Setting {
            name: "duration_s",
            reason: "the span runs past the representable time range".into(),
        })?;
    let mut epochs: Vec<Epoch> = (0..)
        .map(|k: i64| start.checked_add_ns(k * OEM_STEP_S * NANOS_PER_SECOND))
        .map_while(|e| e.filter(|e| *e <= stop))
        .collect();
    if epochs.last() != Some(&stop) {
        epochs.push(stop);
    }
    let degree = (epochs.len() - 1).min(7);
    let comment = format!(
        "Simulated by magcal: circular two-body orbit, altitude {} km above the WGS84 equatorial radius, inclination {} deg",
        orbit.altitude_km, orbit.inclination_deg
    );
    let states: Vec<OemRecord> = epochs
        .iter()
        .map(|&epoch| {
            let s = orbit.state_at(epoch);
            OemRecord {
                epoch,
                position_km: s.position_ecef_km,
                velocity_km_s: s.velocity_ecef_km_s,
            }
        })
        .collect();
    let out = write_kvn(&OemWriter {
        comments: &[
            &comment,
            "ITRF by the Earth rotation angle only (UT1 = UTC; no precession, nutation or polar motion)",
        ],
        creation_date: start,
        originator: "MAGCAL-SIMULATION",
        object_name: "MAGCAL-SIM",
        object_id: "2026-999A",
        frame: Frame::Itrf,
        interpolation: Method::Lagrange { degree },
        states: &states,
        time_decimals: 3,
        position_decimals: 6,
        velocity_decimals: 9,
    })
    .map_err(|e| SimulationError::Setting {
        name: "duration_s",
        reason: e.to_string(),
    })?;
    Ok((out, states.len()))
}

fn truth_json(settings: &Settings, profile: &PreparedProfile, samples: usize) -> String {
    let truth = &settings.sensor.truth;
    let magnitudes: Vec<f64> = profile.fields_body_nt.iter().map(linalg::norm3).collect();
    let lo = magnitudes.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = magnitudes.iter().copied().fold(0.0, f64::max);
    let attitude = match profile.orbit.attitude {
        super::Attitude::Tumbling {
            rate_deg_s,
            axis_eci,
        } => {
            serde_json::json!({"kind": "tumbling", "rate_deg_s": rate_deg_s, "axis_eci": axis_eci})
        }
        a => serde_json::json!({"kind": a.name()}),
    };
    let value = serde_json::json!({
        "b_nt": truth.b,
        "d": truth.d,
        "noise_sigma_nt": settings.sensor.noise_sigma_nt,
        "parameters": {
            "names": crate::calibration::PARAMETER_NAMES,
            "values": truth.to_p9(),
        },
        "model": "B = (I+D)^-1 (h + b + e), e ~ N(0, sigma^2 I), h the true field in body axes; calibrated = (I+D) B - b",
        "samples": samples,
        "field_model": "IGRF-14",
        "field_magnitude_nt": [lo, hi],
        "orbit": settings.orbit,
        "attitude": attitude,
        "seed": settings.monte_carlo.seed,
        "noise_run": 0,
        "files": {
            "telemetry.csv": "time,bx_nt,by_nt,bz_nt: raw sensor output, body axes, nT",
            "orbit.oem": "CCSDS OEM 2.0 KVN, REF_FRAME ITRF, TIME_SYSTEM UTC, a state every 60 s",
            "calibration.csv": "time,bx_nt,by_nt,bz_nt,r_nt: the telemetry with IGRF-14 |R| at the true positions",
        },
    });
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oem_layout_and_span() {
        let mut settings = Settings::default();
        settings.orbit.duration_s = 150.0;
        settings.orbit.step_s = 10.0;
        let d = pass(&settings).unwrap();
        assert_eq!(d.samples, 16);
        assert_eq!(d.states, 4); // 0, 60, 120 and the end at 150 s
        let lines: Vec<&str> = d.oem.lines().collect();
        assert_eq!(lines[0], "CCSDS_OEM_VERS = 2.0");
        assert!(lines.contains(&"REF_FRAME = ITRF"));
        assert!(lines.contains(&"START_TIME = 2026-06-01T00:00:00.000"));
        assert!(lines.contains(&"STOP_TIME = 2026-06-01T00:02:30.000"));
        assert!(lines.contains(&"INTERPOLATION_DEGREE = 3"));
        let last = lines.last().unwrap();
        assert!(last.starts_with("2026-06-01T00:02:30.000 "));
        assert_eq!(last.split_whitespace().count(), 7);
        assert_eq!(
            d.telemetry_csv.lines().nth(1).unwrap().split(',').next(),
            Some("2026-06-01T00:00:00Z")
        );
    }
}
