//! The body attitude along the simulated orbit: which frame the magnetometer's axes are.
//!
//! The sensor measures the field in body axes, `h_k = A_k R_k`. The paper's orbital profile
//! takes the body frame to be ECEF; the other choices give the geometries a real spacecraft
//! sees (Earth pointing, inertially fixed, tumbling), whose observability differs a lot
//! (`docs/estimators.md#orbit-geometry`).

use std::fmt;
use std::str::FromStr;

use nalgebra::{Rotation3, Unit, Vector3};

use crate::calibration::linalg::Vec3;

use super::orbit::{self, OrbitState};

/// How the body axes are oriented along the orbit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Attitude {
    /// Body axes = ECEF (ITRF) axes, as in the paper.
    Ecef,
    /// Earth pointing, body = LVLH: z towards nadir (−r̂), y along the negative orbit normal
    /// (−(r × v)/|r × v|), x = y × z (along the velocity for a circular orbit). Built from the
    /// ECI position and velocity.
    Nadir,
    /// Body axes = the simulation's ECI axes (inertially fixed).
    Inertial,
    /// Rotating at a constant rate about an axis fixed in ECI, starting aligned with ECI.
    Tumbling {
        /// Rotation rate, degrees per second.
        rate_deg_s: f64,
        /// Unit rotation axis in ECI (drawn at random from the seed by the profile builder).
        axis_eci: Vec3,
    },
}

impl Attitude {
    /// The name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Attitude::Ecef => "ecef",
            Attitude::Nadir => "nadir",
            Attitude::Inertial => "inertial",
            Attitude::Tumbling { .. } => "tumbling",
        }
    }

    /// The field `field_ecef_nt` (ECEF axes) in body axes at `state`, `elapsed_s` after the
    /// start of the profile.
    pub fn to_body(&self, state: &OrbitState, elapsed_s: f64, field_ecef_nt: &Vec3) -> Vec3 {
        if let Attitude::Ecef = self {
            return *field_ecef_nt;
        }
        let eci = orbit::rotate_back(&orbit::eci_to_ecef(state.epoch), field_ecef_nt);
        match self {
            Attitude::Ecef | Attitude::Inertial => eci,
            Attitude::Nadir => (lvlh_from_eci(state) * Vector3::from(eci)).into(),
            Attitude::Tumbling {
                rate_deg_s,
                axis_eci,
            } => {
                // The body turns by +ωt about the axis; an inertial vector turns by −ωt in it.
                let angle = -(rate_deg_s.to_radians() * elapsed_s);
                let axis = Unit::new_unchecked(Vector3::from(*axis_eci));
                (Rotation3::from_axis_angle(&axis, angle) * Vector3::from(eci)).into()
            }
        }
    }
}

/// The rotation from ECI to LVLH axes (rows: the LVLH axes in ECI).
fn lvlh_from_eci(state: &OrbitState) -> Rotation3<f64> {
    let r = Vector3::from(state.position_eci_km);
    let v = Vector3::from(state.velocity_eci_km_s);
    let z = -r.normalize();
    let y = -r.cross(&v).normalize();
    let x = y.cross(&z);
    Rotation3::from_basis_unchecked(&[x, y, z]).inverse()
}

/// The attitude kinds, as named on the command line (the tumbling axis comes from the seed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AttitudeKind {
    /// See [`Attitude::Ecef`].
    Ecef,
    /// See [`Attitude::Nadir`].
    Nadir,
    /// See [`Attitude::Inertial`].
    Inertial,
    /// See [`Attitude::Tumbling`].
    Tumbling,
}

impl AttitudeKind {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            AttitudeKind::Ecef => "ecef",
            AttitudeKind::Nadir => "nadir",
            AttitudeKind::Inertial => "inertial",
            AttitudeKind::Tumbling => "tumbling",
        }
    }
}

impl fmt::Display for AttitudeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for AttitudeKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ecef" => Ok(AttitudeKind::Ecef),
            "nadir" => Ok(AttitudeKind::Nadir),
            "inertial" => Ok(AttitudeKind::Inertial),
            "tumbling" => Ok(AttitudeKind::Tumbling),
            other => Err(format!(
                "unknown attitude {other:?} (expected ecef, nadir, inertial or tumbling)"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::orbit::CircularOrbit;
    use super::*;

    fn norm(v: &Vec3) -> f64 {
        Vector3::from(*v).norm()
    }

    #[test]
    fn attitudes_preserve_the_magnitude_and_lvlh_points_down() {
        let orbit = CircularOrbit::paper_default();
        let state = orbit.state_at(orbit.start.checked_add_ns(1_234_000_000_000).unwrap());
        let field = [21_000.0, -3_000.0, -40_000.0];
        let axis: Vec3 = Vector3::new(1.0, 2.0, 3.0).normalize().into();
        for attitude in [
            Attitude::Ecef,
            Attitude::Nadir,
            Attitude::Inertial,
            Attitude::Tumbling {
                rate_deg_s: 2.0,
                axis_eci: axis,
            },
        ] {
            let body = attitude.to_body(&state, 1234.0, &field);
            assert!((norm(&body) - norm(&field)).abs() < 1e-8, "{attitude:?}");
        }
        // In LVLH, the position vector itself is straight up: (0, 0, −|r|).
        let r_ecef = state.position_ecef_km;
        let up = Attitude::Nadir.to_body(&state, 0.0, &r_ecef);
        assert!(up[0].abs() < 1e-9 && up[1].abs() < 1e-9);
        assert!((up[2] + orbit.radius_km()).abs() < 1e-9);
        // The tumbling body is aligned with ECI at t = 0, and its rotation axis stays fixed.
        let tumbling = Attitude::Tumbling {
            rate_deg_s: 5.0,
            axis_eci: axis,
        };
        let eci = Attitude::Inertial.to_body(&state, 0.0, &field);
        let at0 = tumbling.to_body(&state, 0.0, &field);
        assert!((0..3).all(|i| (eci[i] - at0[i]).abs() < 1e-9));
        let axis_ecef = orbit::rotate(&orbit::eci_to_ecef(state.epoch), &axis);
        let later = tumbling.to_body(&state, 77.0, &axis_ecef);
        assert!((0..3).all(|i| (later[i] - axis[i]).abs() < 1e-12));
    }
}
