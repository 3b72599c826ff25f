//! A circular Keplerian orbit for the simulation, and the simple Earth rotation that takes it
//! to ECEF.
//!
//! This is **not** the ephemeris path of the service (that is `orbit/` with OEM/TLE input and
//! the full frame chain). For a simulated data set only a self-consistent trajectory is needed:
//!
//! * the orbit is a two-body circle in an Earth-centred inertial frame, here called ECI: the
//!   frame whose z axis is the Earth's rotation axis and whose x axis is the direction the
//!   ECEF x axis had at the Earth rotation angle 0 (the Celestial Intermediate frame, with
//!   precession, nutation and polar motion ignored);
//! * ECEF (= ITRF axes) follows from ECI by one rotation about z by the Earth rotation angle
//!   (IERS 2010 ERA formula, UT1 taken equal to UTC);
//! * radius `a = WGS84 a + altitude`, so the geodetic height of the "500 km" orbit varies
//!   between 500 km at the equator and about 521 km over the poles.
//!
//! Units: km, km/s, seconds, radians inside; angles in degrees at the interface.

use std::f64::consts::TAU;

use crate::calibration::linalg::{Mat3, Vec3};
use crate::geodesy::WGS84_A_KM;
use crate::time::{Epoch, NANOS_PER_SECOND};

use super::SimulationError;

/// The Earth's gravitational parameter GM (WGS84), km³/s².
pub const EARTH_GM_KM3_S2: f64 = 398_600.441_8;

/// Rate of the Earth rotation angle: 2π · 1.00273781191135448 per UT1 day, rad/s.
pub const EARTH_ROTATION_RATE_RAD_S: f64 = TAU * 1.002_737_811_911_354_5 / 86_400.0;

/// Unix time of J2000.0 (2000-01-01T12:00:00), seconds.
const J2000_UNIX_S: i64 = 946_728_000;

/// A circular orbit: its shape, orientation and the sampled time span.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CircularOrbit {
    /// Altitude above the WGS84 equatorial radius, km (the orbit radius is 6378.137 km plus
    /// this).
    pub altitude_km: f64,
    /// Inclination to the equator, degrees, in [0, 180].
    pub inclination_deg: f64,
    /// Right ascension of the ascending node in the simulation's ECI frame, degrees.
    pub raan_deg: f64,
    /// Argument of latitude at the start epoch, degrees (0: at the ascending node).
    pub start_argument_of_latitude_deg: f64,
    /// First sample instant (UTC).
    #[serde(serialize_with = "serialize_epoch")]
    pub start: Epoch,
    /// Length of the sampled span, seconds.
    pub duration_s: f64,
    /// Interval between samples, seconds.
    pub step_s: f64,
}

fn serialize_epoch<S: serde::Serializer>(epoch: &Epoch, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&epoch.to_rfc3339())
}

impl CircularOrbit {
    /// The default of `magcal simulate`: 500 km, inclination 51.6°, RAAN 0, from the ascending
    /// node at 2026-06-01T00:00:00Z for 6 h (3.8 orbits) at 2 s: 10 801 samples. The paper
    /// states none of these; with body = ECEF this span leaves the centered problem weakly
    /// conditioned, as in the paper's Table 2 (TWOSTEP's centre term visibly sharpens b).
    pub fn paper_default() -> Self {
        Self {
            altitude_km: 500.0,
            inclination_deg: 51.6,
            raan_deg: 0.0,
            start_argument_of_latitude_deg: 0.0,
            // 2026-06-01T00:00:00Z
            start: Epoch::from_unix_ns(1_780_272_000 * NANOS_PER_SECOND),
            duration_s: 21_600.0,
            step_s: 2.0,
        }
    }

    /// Checks the settings: finite, altitude in (0, 100 000] km, inclination in [0, 180] deg,
    /// positive step and duration, at most 10 million samples.
    pub fn validate(&self) -> Result<(), SimulationError> {
        let bad =
            |name: &'static str, reason: String| Err(SimulationError::Setting { name, reason });
        if !(self.altitude_km > 0.0 && self.altitude_km <= 100_000.0) {
            return bad(
                "altitude_km",
                format!("must be in (0, 100000], got {}", self.altitude_km),
            );
        }
        if !(0.0..=180.0).contains(&self.inclination_deg) {
            return bad(
                "inclination_deg",
                format!("must be in [0, 180], got {}", self.inclination_deg),
            );
        }
        if !self.raan_deg.is_finite() {
            return bad("raan_deg", format!("must be finite, got {}", self.raan_deg));
        }
        if !self.start_argument_of_latitude_deg.is_finite() {
            return bad(
                "start_argument_of_latitude_deg",
                format!(
                    "must be finite, got {}",
                    self.start_argument_of_latitude_deg
                ),
            );
        }
        if !(self.step_s > 0.0 && self.step_s.is_finite()) {
            return bad("step_s", format!("must be positive, got {}", self.step_s));
        }
        if !(self.duration_s > 0.0 && self.duration_s.is_finite()) {
            return bad(
                "duration_s",
                format!("must be positive, got {}", self.duration_s),
            );
        }
        if self.duration_s / self.step_s > 1e7 {
            return bad(
                "duration_s",
                format!(
                    "{} s at {} s steps is more than 10 million samples",
                    self.duration_s, self.step_s
                ),
            );
        }
        Ok(())
    }

    /// Orbit radius, km.
    pub fn radius_km(&self) -> f64 {
        WGS84_A_KM + self.altitude_km
    }

    /// Mean motion n = sqrt(GM / a³), rad/s.
    pub fn mean_motion_rad_s(&self) -> f64 {
        (EARTH_GM_KM3_S2 / self.radius_km().powi(3)).sqrt()
    }

    /// Orbital period, seconds.
    pub fn period_s(&self) -> f64 {
        TAU / self.mean_motion_rad_s()
    }

    /// Number of samples: every `step_s` from the start up to and including the end of the span.
    pub fn sample_count(&self) -> usize {
        (self.duration_s / self.step_s + 1e-9).floor() as usize + 1
    }

    /// The sample instants (UTC), `sample_count()` of them.
    pub fn sample_epochs(&self) -> Result<Vec<Epoch>, SimulationError> {
        let step_ns = (self.step_s * 1e9).round() as i64;
        (0..self.sample_count() as i64)
            .map(|k| {
                k.checked_mul(step_ns)
                    .and_then(|ns| self.start.checked_add_ns(ns))
                    .ok_or(SimulationError::Setting {
                        name: "duration_s",
                        reason: "the span runs past the representable time range".into(),
                    })
            })
            .collect()
    }

    /// The state at `epoch`: ECI and ECEF position and velocity.
    pub fn state_at(&self, epoch: Epoch) -> OrbitState {
        let t = epoch.seconds_since(self.start);
        let a = self.radius_km();
        let n = self.mean_motion_rad_s();
        let (si, ci) = self.inclination_deg.to_radians().sin_cos();
        let (so, co) = self.raan_deg.to_radians().sin_cos();
        // Unit vectors of the orbit plane: p towards the ascending node, q 90° ahead.
        let p = [co, so, 0.0];
        let q = [-ci * so, ci * co, si];
        let u = self.start_argument_of_latitude_deg.to_radians() + n * t;
        let (su, cu) = u.sin_cos();
        let position_eci_km: Vec3 = std::array::from_fn(|i| a * (cu * p[i] + su * q[i]));
        let velocity_eci_km_s: Vec3 = std::array::from_fn(|i| a * n * (-su * p[i] + cu * q[i]));
        let rot = eci_to_ecef(epoch);
        let position_ecef_km = rotate(&rot, &position_eci_km);
        // v_ecef = R (v_eci − ω × r_eci)
        let w = EARTH_ROTATION_RATE_RAD_S;
        let relative = [
            velocity_eci_km_s[0] + w * position_eci_km[1],
            velocity_eci_km_s[1] - w * position_eci_km[0],
            velocity_eci_km_s[2],
        ];
        OrbitState {
            epoch,
            position_eci_km,
            velocity_eci_km_s,
            position_ecef_km,
            velocity_ecef_km_s: rotate(&rot, &relative),
        }
    }
}

/// One point of the orbit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitState {
    /// The instant (UTC).
    pub epoch: Epoch,
    /// Position in the simulation's ECI frame, km.
    pub position_eci_km: Vec3,
    /// Velocity in the simulation's ECI frame, km/s.
    pub velocity_eci_km_s: Vec3,
    /// Position in ECEF (ITRF axes), km.
    pub position_ecef_km: Vec3,
    /// Velocity relative to the rotating Earth, in ECEF axes, km/s.
    pub velocity_ecef_km_s: Vec3,
}

/// The Earth rotation angle at `epoch`, radians in [0, 2π), with UT1 taken as UTC:
/// `2π (0.7790572732640 + 1.00273781191135448 · (JD − 2451545.0))`.
pub fn earth_rotation_angle_rad(epoch: Epoch) -> f64 {
    let ns = epoch.unix_ns() as i128 - J2000_UNIX_S as i128 * NANOS_PER_SECOND as i128;
    let day_ns = 86_400 * NANOS_PER_SECOND as i128;
    let whole_days = ns.div_euclid(day_ns);
    let fraction = ns.rem_euclid(day_ns) as f64 / day_ns as f64;
    let days = whole_days as f64 + fraction;
    let turns = 0.779_057_273_264_0 + fraction + 0.002_737_811_911_354_48 * days;
    turns.rem_euclid(1.0) * TAU
}

/// The rotation that takes ECI components to ECEF components at `epoch` (about z by the Earth
/// rotation angle).
pub fn eci_to_ecef(epoch: Epoch) -> Mat3 {
    let (s, c) = earth_rotation_angle_rad(epoch).sin_cos();
    [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// `m · v` for a 3×3 rotation.
pub(crate) fn rotate(m: &Mat3, v: &Vec3) -> Vec3 {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// `mᵀ · v` for a 3×3 rotation.
pub(crate) fn rotate_back(m: &Mat3, v: &Vec3) -> Vec3 {
    std::array::from_fn(|i| m[0][i] * v[0] + m[1][i] * v[1] + m[2][i] * v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn norm(v: &Vec3) -> f64 {
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    #[test]
    fn era_at_j2000_and_its_rate() {
        let j2000 = Epoch::from_unix_ns(J2000_UNIX_S * NANOS_PER_SECOND);
        assert!((earth_rotation_angle_rad(j2000) - TAU * 0.779_057_273_264).abs() < 1e-12);
        let later = j2000.checked_add_ns(3600 * NANOS_PER_SECOND).unwrap();
        let rate = (earth_rotation_angle_rad(later) - earth_rotation_angle_rad(j2000)) / 3600.0;
        assert!((rate - EARTH_ROTATION_RATE_RAD_S).abs() < 1e-15);
        assert!((EARTH_ROTATION_RATE_RAD_S - 7.292_115_146_706_979e-5).abs() < 1e-18);
    }

    #[test]
    fn circular_orbit_geometry() {
        let orbit = CircularOrbit::paper_default();
        assert_eq!(orbit.sample_count(), 10_801);
        let period = orbit.period_s();
        assert!((period - 5677.0).abs() < 2.0, "period {period}");
        let s0 = orbit.state_at(orbit.start);
        // Starts at the ascending node: on the equator, moving north.
        assert!(s0.position_eci_km[2].abs() < 1e-9 && s0.velocity_eci_km_s[2] > 0.0);
        let quarter = orbit
            .start
            .checked_add_ns((period / 4.0 * 1e9) as i64)
            .unwrap();
        let s1 = orbit.state_at(quarter);
        let max_z = orbit.radius_km() * orbit.inclination_deg.to_radians().sin();
        assert!((s1.position_eci_km[2] - max_z).abs() < 1e-3);
        for s in [s0, s1] {
            assert!((norm(&s.position_ecef_km) - orbit.radius_km()).abs() < 1e-9);
            let v = (EARTH_GM_KM3_S2 / orbit.radius_km()).sqrt();
            assert!((norm(&s.velocity_eci_km_s) - v).abs() < 1e-12);
        }
        // The ECEF velocity is the derivative of the ECEF position.
        let h = 1_000_000; // 1 ms
        let a = orbit.state_at(quarter.checked_add_ns(-h).unwrap());
        let b = orbit.state_at(quarter.checked_add_ns(h).unwrap());
        for i in 0..3 {
            let numeric = (b.position_ecef_km[i] - a.position_ecef_km[i]) / 2e-3;
            assert!((numeric - s1.velocity_ecef_km_s[i]).abs() < 1e-6);
        }
    }

    #[test]
    fn bad_settings_are_rejected() {
        let good = CircularOrbit::paper_default();
        for bad in [
            CircularOrbit {
                altitude_km: -1.0,
                ..good
            },
            CircularOrbit {
                inclination_deg: 181.0,
                ..good
            },
            CircularOrbit {
                step_s: 0.0,
                ..good
            },
            CircularOrbit {
                duration_s: f64::NAN,
                ..good
            },
            CircularOrbit {
                duration_s: 1e9,
                step_s: 1.0,
                ..good
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        assert!(good.validate().is_ok());
    }
}
