//! The dipole axis of the main-field model and the dipole (magnetic) latitude.

use crate::geomag::FieldError;
use crate::geomag::igrf::Igrf14;
use crate::time::Epoch;

/// Unit dipole axis of IGRF-14 at `epoch`, ECEF, pointing to the northern geomagnetic pole:
/// `−(g₁¹, h₁¹, g₁⁰)/|…|` from the degree-1 Gauss coefficients.
pub fn dipole_axis_ecef(epoch: Epoch) -> Result<[f64; 3], FieldError> {
    let set = Igrf14::get().coefficients_at(epoch)?;
    let g10 = set.g_nt(1, 0).unwrap_or(0.0);
    let g11 = set.g_nt(1, 1).unwrap_or(0.0);
    let h11 = set.h_nt(1, 1).unwrap_or(0.0);
    let v = [-g11, -h11, -g10];
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    Ok(if norm > 0.0 {
        v.map(|x| x / norm)
    } else {
        [0.0, 0.0, 1.0]
    })
}

/// Dipole latitude (deg) of an ECEF position (km) for the unit dipole axis `axis`:
/// `asin(r̂·ẑ_dip)`; 0 at the Earth's centre.
pub fn magnetic_latitude_deg(position_ecef_km: &[f64; 3], axis: &[f64; 3]) -> f64 {
    let r = position_ecef_km;
    let norm = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if !(norm > 0.0) {
        return 0.0;
    }
    let s = (r[0] * axis[0] + r[1] * axis[1] + r[2] * axis[2]) / norm;
    s.clamp(-1.0, 1.0).asin().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dipole_axis_points_to_the_northern_geomagnetic_pole() {
        let epoch = Epoch::parse_rfc3339("2026-06-01T00:00:00Z").unwrap();
        let z = dipole_axis_ecef(epoch).unwrap();
        // The 2025 geomagnetic north pole is near 80.8° N, 72.6° W.
        let lat = z[2].asin().to_degrees();
        let lon = z[1].atan2(z[0]).to_degrees();
        assert!((lat - 80.8).abs() < 0.5, "{lat}");
        assert!((lon + 72.6).abs() < 1.5, "{lon}");
        assert!((magnetic_latitude_deg(&[0.0, 0.0, 7000.0], &z) - lat).abs() < 1e-9);
    }
}
