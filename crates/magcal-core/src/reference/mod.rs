//! The reference field along the orbit: R_k at each telemetry instant.
//!
//! For each instant t_k: the spacecraft's ITRF (= ECEF) position from an
//! [`Ephemeris`](crate::orbit::Ephemeris), its WGS84 geodetic coordinates
//! ([`crate::geodesy`]), and the field of a [`FieldModel`] (IGRF-14 in the product) in ECEF
//! and in the local geodetic North-East-Down frame, with its magnitude |R_k| — the quantity
//! the attitude-independent estimators use (`docs/architecture.md#one-sample-end-to-end`).
//!
//! Large batches (at least [`PARALLEL_MIN`] instants) are split into chunks of consecutive
//! instants evaluated in parallel on rayon's pool; the result is in input order and identical
//! to a sequential evaluation. The first failing instant (in input order) is reported with its
//! index. Pure: no I/O.

pub mod track;

use rayon::prelude::*;

use crate::geodesy::{self, GeodesyError, Geodetic};
use crate::geomag::{FieldError, FieldModel};
use crate::orbit::{Ephemeris, OrbitError};
use crate::time::Epoch;

/// Batches at least this long are evaluated in parallel.
pub const PARALLEL_MIN: usize = 8_192;

/// The reference field at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSample {
    /// The instant (UTC).
    pub time: Epoch,
    /// Spacecraft position, ITRF (= ECEF), km.
    pub position_itrf_km: [f64; 3],
    /// The same position as WGS84 geodetic latitude, longitude (degrees) and height (km).
    pub geodetic: Geodetic,
    /// Model field in ECEF axes, nT.
    pub field_ecef_nt: [f64; 3],
    /// Model field in the local geodetic North-East-Down axes, nT.
    pub field_ned_nt: [f64; 3],
    /// |R_k|, nT.
    pub magnitude_nt: f64,
}

/// Why the reference field cannot be computed at an instant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The ephemeris has no position for the instant.
    #[error("{source}")]
    Orbit {
        /// 0-based index of the instant in the input.
        index: usize,
        /// What the ephemeris said.
        source: OrbitError,
    },
    /// The position cannot be converted to geodetic coordinates.
    #[error("{instant}: {source}")]
    Geodesy {
        /// 0-based index of the instant in the input.
        index: usize,
        /// The instant.
        instant: Epoch,
        /// What is wrong with the position.
        source: GeodesyError,
    },
    /// The field model cannot be evaluated there.
    #[error("{instant}: {model}: {source}")]
    Field {
        /// 0-based index of the instant in the input.
        index: usize,
        /// The instant.
        instant: Epoch,
        /// The model's name.
        model: &'static str,
        /// What the model said.
        source: FieldError,
    },
}

impl ReferenceError {
    /// 0-based index of the failing instant in the input.
    pub fn index(&self) -> usize {
        match self {
            Self::Orbit { index, .. } | Self::Geodesy { index, .. } | Self::Field { index, .. } => {
                *index
            }
        }
    }

    /// The same error with its index moved by `offset`: an error of a slice of the input
    /// starting at `offset`, made an error of the whole input.
    pub fn offset(mut self, offset: usize) -> Self {
        match &mut self {
            Self::Orbit { index, .. } | Self::Geodesy { index, .. } | Self::Field { index, .. } => {
                *index += offset;
            }
        }
        self
    }
}

/// The reference field at every instant of `times` (any order; sorted is fastest).
pub fn reference_field(
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    times: &[Epoch],
) -> Result<Vec<ReferenceSample>, ReferenceError> {
    if times.len() < PARALLEL_MIN {
        return chunk(ephemeris, model, times, 0);
    }
    // A few chunks per thread balance the load; each chunk tabulates its own frame-rotation
    // grid nodes, so chunks are kept long.
    let per_chunk = times
        .len()
        .div_ceil(4 * rayon::current_num_threads())
        .max(PARALLEL_MIN / 2);
    let parts: Vec<Result<Vec<ReferenceSample>, ReferenceError>> = times
        .par_chunks(per_chunk)
        .enumerate()
        .map(|(c, ts)| chunk(ephemeris, model, ts, c * per_chunk))
        .collect();
    let mut out = Vec::with_capacity(times.len());
    for part in parts {
        out.extend(part?);
    }
    Ok(out)
}

/// The reference field for consecutive instants starting at input index `offset`.
fn chunk(
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    times: &[Epoch],
    offset: usize,
) -> Result<Vec<ReferenceSample>, ReferenceError> {
    let positions = ephemeris.positions_itrf_km(times).map_err(|source| {
        let index = source
            .instant()
            .and_then(|t| times.iter().position(|&x| x == t))
            .unwrap_or(0);
        ReferenceError::Orbit {
            index: offset + index,
            source,
        }
    })?;
    times
        .iter()
        .zip(positions)
        .enumerate()
        .map(|(i, (&time, position_itrf_km))| {
            let index = offset + i;
            let geodetic = geodesy::ecef_to_geodetic(position_itrf_km).map_err(|source| {
                ReferenceError::Geodesy {
                    index,
                    instant: time,
                    source,
                }
            })?;
            let field_ecef_nt = model
                .field_ecef_nt(time, position_itrf_km)
                .map_err(|source| ReferenceError::Field {
                    index,
                    instant: time,
                    model: model.name(),
                    source,
                })?;
            let field_ned_nt = geodetic.ned_basis().ecef_to_ned(field_ecef_nt);
            let [x, y, z] = field_ecef_nt;
            Ok(ReferenceSample {
                time,
                position_itrf_km,
                geodetic,
                field_ecef_nt,
                field_ned_nt,
                magnitude_nt: (x * x + y * y + z * z).sqrt(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::orbit::Frame;

    /// A centred dipole along −z with 30 000 nT at the equator on a 6371.2 km sphere.
    struct Dipole;

    impl FieldModel for Dipole {
        fn name(&self) -> &'static str {
            "dipole"
        }

        fn field_ecef_nt(&self, _: Epoch, p: [f64; 3]) -> Result<[f64; 3], FieldError> {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if r < 6000.0 {
                return Err(FieldError::InvalidPosition {
                    reason: format!("radius {r} km is below 6000 km"),
                });
            }
            // B = B0 (a/r)^3 [3 (m̂·r̂) r̂ − m̂] with m̂ = −ẑ.
            let b0 = 30_000.0 * (6371.2 / r).powi(3);
            let u = [p[0] / r, p[1] / r, p[2] / r];
            let mr = -u[2];
            Ok([0, 1, 2].map(|i| b0 * (3.0 * mr * u[i] + if i == 2 { 1.0 } else { 0.0 })))
        }
    }

    fn t(s: &str) -> Epoch {
        Epoch::parse_rfc3339(s).unwrap()
    }

    /// Positions given directly in ITRF on a 7000 km polar circle in the x-z plane, 15° a
    /// minute from over the equator at 0° E (00:00) to over the north pole (00:06) and on.
    fn ephemeris() -> Ephemeris {
        let mut csv = String::from("time,x_km,y_km,z_km\n");
        for k in 0..=12 {
            let (s, c) = (15.0 * f64::from(k)).to_radians().sin_cos();
            let time = t("2026-01-01T00:00:00Z")
                .checked_add_ns(i64::from(k) * 60_000_000_000)
                .unwrap();
            let (x, z) = if k == 6 {
                (0.0, 7000.0)
            } else {
                (7000.0 * c, 7000.0 * s)
            };
            csv.push_str(&format!("{time},{x},0,{z}\n"));
        }
        Ephemeris::from_state_vectors_csv(&csv, Frame::Itrf).unwrap()
    }

    #[test]
    fn equator_and_pole_in_ecef_and_ned() {
        let eph = ephemeris();
        let out = reference_field(&eph, &Dipole, &[t("2026-01-01T00:00:00Z")]).unwrap();
        let s = out[0];
        assert_eq!(s.position_itrf_km, [7000.0, 0.0, 0.0]);
        assert!(s.geodetic.lat_deg.abs() < 1e-9 && s.geodetic.lon_deg.abs() < 1e-9);
        assert!((s.geodetic.alt_km - (7000.0 - 6378.137)).abs() < 1e-9);
        // At the equator a −z dipole points north (+z), magnitude B0 (a/r)^3.
        let b0 = 30_000.0 * (6371.2f64 / 7000.0).powi(3);
        assert!((s.field_ecef_nt[2] - b0).abs() < 1e-9);
        assert!(
            (s.field_ned_nt[0] - b0).abs() < 1e-9,
            "{:?}",
            s.field_ned_nt
        );
        assert!(s.field_ned_nt[1].abs() < 1e-9 && s.field_ned_nt[2].abs() < 1e-9);
        assert!((s.magnitude_nt - b0).abs() < 1e-9);
        // Over the north pole the field points down with twice the magnitude.
        let s = reference_field(&eph, &Dipole, &[t("2026-01-01T00:06:00Z")]).unwrap()[0];
        assert!((s.geodetic.lat_deg - 90.0).abs() < 1e-9);
        assert!(
            (s.field_ned_nt[2] - 2.0 * b0).abs() < 1e-6,
            "{:?}",
            s.field_ned_nt
        );
        assert!((s.magnitude_nt - 2.0 * b0).abs() < 1e-6);
    }

    #[test]
    fn large_batches_match_sequential_and_report_the_first_failure() {
        let eph = ephemeris();
        let start = t("2026-01-01T00:00:00Z");
        let times: Vec<Epoch> = (0..3 * PARALLEL_MIN as i64)
            .map(|k| start.checked_add_ns(k * 5_000_000).unwrap())
            .collect();
        let parallel = reference_field(&eph, &Dipole, &times).unwrap();
        let sequential: Vec<ReferenceSample> = times
            .chunks(1000)
            .flat_map(|c| reference_field(&eph, &Dipole, c).unwrap())
            .collect();
        assert_eq!(parallel, sequential);

        let mut late = times.clone();
        late[20_000] = t("2026-01-01T00:20:00Z");
        late[21_000] = t("2026-01-02T00:00:00Z");
        let e = reference_field(&eph, &Dipole, &late).unwrap_err();
        assert_eq!(e.index(), 20_000);
        assert!(
            e.to_string()
                .starts_with("no ephemeris covers 2026-01-01T00:20:00Z"),
            "{e}"
        );

        // A field-model failure names the instant and the model.
        let low =
            "time,x_km,y_km,z_km\n2026-01-01T00:00:00Z,5000,0,0\n2026-01-01T00:01:00Z,5000,0,0\n";
        let eph = Ephemeris::from_state_vectors_csv(low, Frame::Itrf).unwrap();
        let e = reference_field(&eph, &Dipole, &[start]).unwrap_err();
        assert!(
            e.to_string().starts_with("2026-01-01T00:00:00Z: dipole: "),
            "{e}"
        );
    }
}
