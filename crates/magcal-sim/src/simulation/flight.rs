//! The flight profile: a pass with the effects that break the ideal model, with known truth.
//!
//! On top of the orbital profile (IGRF-14 along a circular orbit, a body attitude):
//! * a temperature channel `temp_c` along the orbit, `T = T0 + A sin(2π t/P + φ) + A/5
//!   sin(2π t/12 h)` (P the orbital period), and a bias linear in it:
//!   `b(T) = b0 + c_T (T − T_ref)`;
//! * a ring-current field along the dipole axis driven by a written index series (Dst-like,
//!   nT, one value every 10 minutes): `e_ring = q I(t) ẑ_dip` with q = 1, I going from
//!   `dst_start_nt` to `dst_min_nt` over a day (a cosine) with a 5-hour ripple of 3 nT;
//! * auroral disturbances above `aurora_latitude_deg` of dipole latitude: a field perpendicular
//!   to R and to the radial direction, growing over 20° to `aurora_max_nt` and modulated with a
//!   3-hour period.
//!
//! The sensor sees `B = (I + D)⁻¹ (A (R + e) + b(T) + ε)`; the reference is IGRF-14 alone.
//! The index used for the truth is the linear interpolation of the written series, so a
//! calibration reading the same series sees the same I(t).

use std::f64::consts::TAU;
use std::fmt::Write as _;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::calibration::flight::{Channel, FlightData, IndexSeries};
use crate::calibration::linalg::{self, Vec3};
use crate::calibration::{Params, Sample};
use crate::time::{Epoch, NANOS_PER_SECOND};

use super::{PreparedProfile, ProfileKind, Settings, SimulationError};

/// Interval of the written index series, s.
pub const INDEX_STEP_S: i64 = 600;

/// The flight effects and their truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FlightEffects {
    /// Mean temperature, °C.
    pub temperature_mean_c: f64,
    /// Orbit-periodic amplitude, °C.
    pub temperature_amplitude_c: f64,
    /// Reference temperature of b0, °C.
    pub temperature_reference_c: f64,
    /// Bias temperature coefficient c_T, nT/°C, sensor axes.
    pub bias_nt_per_c: [f64; 3],
    /// Index at the start of the pass, nT.
    pub dst_start_nt: f64,
    /// Index after 12 hours (the day's minimum), nT.
    pub dst_min_nt: f64,
    /// The scale q of the ring-current field (e = q I ẑ_dip).
    pub ring_scale: f64,
    /// Peak auroral disturbance, nT.
    pub aurora_max_nt: f64,
    /// Dipole latitude above which the aurora appears, deg.
    pub aurora_latitude_deg: f64,
}

impl Default for FlightEffects {
    fn default() -> Self {
        Self {
            temperature_mean_c: 20.0,
            temperature_amplitude_c: 10.0,
            temperature_reference_c: 20.0,
            bias_nt_per_c: [6.0, -4.0, 8.0],
            dst_start_nt: -10.0,
            dst_min_nt: -35.0,
            ring_scale: 1.0,
            aurora_max_nt: 150.0,
            aurora_latitude_deg: 60.0,
        }
    }
}

/// The flight sensor: a CubeSat-class fluxgate, b = [800, −1200, 500] nT, D6 = [0.05, −0.03,
/// 0.04, 0.01, −0.02, 0.015], 15 nT white noise.
pub fn flight_sensor() -> super::SensorModel {
    super::SensorModel {
        truth: Params::from_p(&[800.0, -1200.0, 500.0, 0.05, -0.03, 0.04, 0.01, -0.02, 0.015]),
        noise_sigma_nt: 15.0,
    }
}

/// One flight pass: the orbit, the fields and the channels, without sensor noise.
#[derive(Debug, Clone)]
pub struct FlightPass {
    /// The sample instants.
    pub epochs: Vec<Epoch>,
    /// Positions, ECEF km.
    pub positions_ecef_km: Vec<Vec3>,
    /// IGRF-14 R_k, ECEF nT (the reference).
    pub reference_ecef_nt: Vec<Vec3>,
    /// The true external field (ring current + aurora), ECEF nT.
    pub external_ecef_nt: Vec<Vec3>,
    /// The true total field in body axes, A (R + e), nT.
    pub field_body_nt: Vec<Vec3>,
    /// Dipole latitude, deg.
    pub magnetic_latitude_deg: Vec<f64>,
    /// Temperature, °C.
    pub temperature_c: Vec<f64>,
    /// The written index series.
    pub index: IndexSeries,
    /// The index at the samples (interpolated), nT.
    pub index_at_samples_nt: Vec<f64>,
    /// The dipole axis, ECEF unit vector.
    pub dipole_axis: Vec3,
    /// The effects.
    pub effects: FlightEffects,
}

fn dst(effects: &FlightEffects, t: f64) -> f64 {
    let mid = 0.5 * (effects.dst_start_nt + effects.dst_min_nt);
    let half = 0.5 * (effects.dst_start_nt - effects.dst_min_nt);
    mid + half * (TAU * t / 86_400.0).cos() + 3.0 * (TAU * t / 18_000.0).sin()
}

/// Builds the pass of `settings` (orbit, attitude) with `effects`.
pub fn flight_pass(
    settings: &Settings,
    effects: &FlightEffects,
) -> Result<FlightPass, SimulationError> {
    let profile = PreparedProfile::build(ProfileKind::Orbit, settings)?;
    let orbit = &profile.orbit;
    let start = settings.orbit.start;
    let epochs: Vec<Epoch> = orbit.states.iter().map(|s| s.epoch).collect();
    let last = epochs.last().copied().unwrap_or(start);
    let mut points = Vec::new();
    for k in 0.. {
        let Some(t) = start.checked_add_ns(k * INDEX_STEP_S * NANOS_PER_SECOND) else {
            break;
        };
        points.push((
            t,
            (dst(effects, t.seconds_since(start)) * 100.0).round() / 100.0,
        ));
        if t >= last {
            break;
        }
    }
    let index = IndexSeries {
        name: "dst_nt".into(),
        points,
    };
    let index_at_samples_nt = index
        .values_at(&epochs)
        .map_err(|e| SimulationError::Setting {
            name: "duration_s",
            reason: e.to_string(),
        })?;
    let axis = crate::calibration::flight::dipole_axis_ecef(start).map_err(|source| {
        SimulationError::Field {
            index: 0,
            epoch: start,
            source,
        }
    })?;
    let period = settings.orbit.period_s();
    let mut pass = FlightPass {
        epochs: epochs.clone(),
        positions_ecef_km: Vec::with_capacity(epochs.len()),
        reference_ecef_nt: orbit.field_ecef_nt.clone(),
        external_ecef_nt: Vec::with_capacity(epochs.len()),
        field_body_nt: Vec::with_capacity(epochs.len()),
        magnetic_latitude_deg: Vec::with_capacity(epochs.len()),
        temperature_c: Vec::with_capacity(epochs.len()),
        index,
        index_at_samples_nt,
        dipole_axis: axis,
        effects: *effects,
    };
    let attitude = orbit.attitude;
    for (k, state) in orbit.states.iter().enumerate() {
        let t = state.epoch.seconds_since(start);
        let r = state.position_ecef_km;
        let lat = crate::calibration::flight::magnetic_latitude_deg(&r, &axis);
        let field = orbit.field_ecef_nt[k];
        let ring = axis.map(|z| effects.ring_scale * pass.index_at_samples_nt[k] * z);
        let excess = (lat.abs() - effects.aurora_latitude_deg) / 20.0;
        let aurora = if excess > 0.0 && effects.aurora_max_nt > 0.0 {
            let radial = r.map(|v| v / linalg::norm3(&r));
            let dir = cross(&field, &radial);
            let norm = linalg::norm3(&dir).max(f64::MIN_POSITIVE);
            let activity = 0.5 + 0.5 * (TAU * t / 10_800.0).sin();
            let amp = effects.aurora_max_nt * excess.min(1.0) * activity;
            dir.map(|v| amp * v / norm)
        } else {
            [0.0; 3]
        };
        let external: Vec3 = std::array::from_fn(|i| ring[i] + aurora[i]);
        let total: Vec3 = std::array::from_fn(|i| field[i] + external[i]);
        pass.positions_ecef_km.push(r);
        pass.external_ecef_nt.push(external);
        pass.field_body_nt.push(attitude.to_body(
            state,
            state.epoch.seconds_since(settings.orbit.start),
            &total,
        ));
        pass.magnetic_latitude_deg.push(lat);
        pass.temperature_c.push(
            effects.temperature_mean_c
                + effects.temperature_amplitude_c * (TAU * t / period + 0.7).sin()
                + 0.2 * effects.temperature_amplitude_c * (TAU * t / 43_200.0).sin(),
        );
    }
    Ok(pass)
}

fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The sensor output along the pass with fresh noise (three normal draws per sample); each
/// sample's reference magnitude is IGRF-14's |R_k| (without the external field).
pub fn measure<R: Rng + ?Sized>(
    pass: &FlightPass,
    sensor: &super::SensorModel,
    rng: &mut R,
) -> Vec<Sample> {
    let inverse = linalg::invert(&sensor.truth.correction()).unwrap_or(linalg::IDENTITY3);
    let e = &pass.effects;
    pass.field_body_nt
        .iter()
        .zip(&pass.temperature_c)
        .zip(&pass.reference_ecef_nt)
        .map(|((h, temp), r)| {
            let v: Vec3 = std::array::from_fn(|i| {
                let noise: f64 = StandardNormal.sample(rng);
                h[i] + sensor.truth.b[i]
                    + e.bias_nt_per_c[i] * (temp - e.temperature_reference_c)
                    + sensor.noise_sigma_nt * noise
            });
            Sample {
                measured: linalg::mat_vec(&inverse, &v),
                reference_magnitude: linalg::norm3(r),
            }
        })
        .collect()
}

/// The calibration input of the pass: samples, time, R̂, dipole latitude, the `temp_c`
/// channel, the index at the samples and the dipole axis.
pub fn flight_data(pass: &FlightPass, samples: Vec<Sample>) -> FlightData {
    let start = pass.epochs.first().copied();
    FlightData {
        samples,
        time_s: pass
            .epochs
            .iter()
            .map(|e| start.map_or(0.0, |s| e.seconds_since(s)))
            .collect(),
        reference_direction: Some(
            pass.reference_ecef_nt
                .iter()
                .map(|r| r.map(|v| v / linalg::norm3(r)))
                .collect(),
        ),
        magnetic_latitude_deg: Some(pass.magnetic_latitude_deg.clone()),
        channels: vec![Channel {
            name: "temp_c".into(),
            values: pass.temperature_c.clone(),
        }],
        index_nt: Some(pass.index_at_samples_nt.clone()),
        dipole_axis: Some(pass.dipole_axis),
    }
}

/// The files of a flight data set: `calibration.csv` (time, B, the IGRF-14 reference vector,
/// the ECEF position and `temp_c`), `index.csv` (`time,dst_nt`) and the truth JSON members.
pub fn files(
    pass: &FlightPass,
    samples: &[Sample],
    sensor: &super::SensorModel,
) -> (String, String, serde_json::Value) {
    let mut csv = String::from("time,bx_nt,by_nt,bz_nt,rx_nt,ry_nt,rz_nt,x_km,y_km,z_km,temp_c\n");
    for (k, sample) in samples.iter().enumerate().take(pass.epochs.len()) {
        let [bx, by, bz] = sample.measured;
        let [rx, ry, rz] = pass.reference_ecef_nt[k];
        let [x, y, z] = pass.positions_ecef_km[k];
        let _ = writeln!(
            csv,
            "{},{bx:.4},{by:.4},{bz:.4},{rx:.4},{ry:.4},{rz:.4},{x:.6},{y:.6},{z:.6},{:.4}",
            pass.epochs[k].to_rfc3339(),
            pass.temperature_c[k]
        );
    }
    let mut index = String::from("time,dst_nt\n");
    for (t, v) in &pass.index.points {
        let _ = writeln!(index, "{},{v}", t.to_rfc3339());
    }
    let truth = serde_json::json!({
        "b_nt": sensor.truth.b,
        "d": sensor.truth.d,
        "noise_sigma_nt": sensor.noise_sigma_nt,
        "aux": [{"name": "temp_c", "reference": pass.effects.temperature_reference_c,
                 "bias_nt_per_unit": pass.effects.bias_nt_per_c}],
        "external": {"model": "index", "scale": pass.effects.ring_scale},
        "effects": pass.effects,
        "dipole_axis_ecef": pass.dipole_axis,
    });
    (csv, index, truth)
}
