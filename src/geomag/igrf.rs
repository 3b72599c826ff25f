//! IGRF-14, the 14th-generation International Geomagnetic Reference Field (degree 13).
//!
//! [`Igrf14`] holds the official coefficient table (embedded from `data/igrf14coeffs.txt`,
//! parsed once; [`Igrf14::get`]). A time is a decimal year by the UTC rule of `igrf-notes.md`
//! §2 ([`ModelTime`], from an [`Epoch`] or given directly); the model is valid from 1900.0 to
//! 2030.0 inclusive: linear in each 5-year interval up to 2025.0, then extrapolated with the
//! secular variation. [`Igrf14::coefficients_at`] gives the [`CoefficientSet`] at one time,
//! whose methods evaluate the field at any number of points; the batch methods share that
//! interpolation between consecutive points with the same time.
//!
//! Inputs: WGS84 geodetic positions ([`Geodetic`], exact WGS84), ECEF (ITRF/WGS84 axes)
//! positions in km, or geocentric spherical coordinates. Outputs ([`FieldComponents`]): the
//! field in geodetic North-East-Down, geocentric spherical (B_r up, B_θ south, B_φ east) and
//! ECEF components, all nT, and the elements F, H, D, I. At a geographic pole, North and East
//! are the limit along the meridian of the given longitude (`igrf-notes.md` §4); the ECEF
//! vector does not depend on it.
//!
//! Domain checks (errors, never panics): time within [1900.0, 2030.0]; finite coordinates;
//! latitude within [−90°, 90°]; geodetic height within [−1000, 100 000] km; geocentric radius
//! within [b − 1000 km, a + 100 000 km] for geocentric and ECEF input (every point of the
//! geodetic height range lies inside it).

use std::sync::OnceLock;

use super::coefficients::{
    CoefficientError, CoefficientSet, CoefficientTable, Piece, VALID_TO_YEAR, piece_index, pieces,
};
use super::synthesis::{SphericalPoint, synthesize};
use super::{FieldError, FieldModel};
use crate::geodesy::{
    GeodesyError, Geodetic, WGS84_A_KM, WGS84_B_KM, WGS84_E2, prime_vertical_radius_km,
};
use crate::time::Epoch;

/// The official IGRF-14 coefficient table, as published (see `data/README.md`).
pub const IGRF14_COEFFICIENTS_TXT: &str = include_str!("../../data/igrf14coeffs.txt");

/// A time at which to evaluate the model: a decimal year, and the instant it came from if any
/// (for error messages).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelTime {
    decimal_year: f64,
    epoch: Option<Epoch>,
}

impl ModelTime {
    /// The decimal year (UTC rule of `igrf-notes.md` §2).
    pub fn decimal_year(&self) -> f64 {
        self.decimal_year
    }

    /// The UTC instant, when the time was given as one.
    pub fn epoch(&self) -> Option<Epoch> {
        self.epoch
    }
}

impl From<Epoch> for ModelTime {
    /// Converts with [`Epoch::decimal_year`]: year + elapsed fraction of its 365 or 366 days.
    fn from(epoch: Epoch) -> Self {
        Self {
            decimal_year: epoch.decimal_year(),
            epoch: Some(epoch),
        }
    }
}

impl From<f64> for ModelTime {
    /// A decimal year given directly.
    fn from(decimal_year: f64) -> Self {
        Self {
            decimal_year,
            epoch: None,
        }
    }
}

/// The field at one point, in the three component sets magcal uses; all in nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldComponents {
    /// Towards geodetic (WGS84) north, nT.
    pub north_nt: f64,
    /// Towards east, nT.
    pub east_nt: f64,
    /// Along the downward WGS84 ellipsoid normal, nT.
    pub down_nt: f64,
    /// Geocentric radial component B_r, positive up (away from the centre), nT.
    pub r_nt: f64,
    /// Geocentric colatitude component B_θ, positive towards the south, nT.
    pub theta_nt: f64,
    /// Geocentric longitude component B_φ, positive towards the east, nT.
    pub phi_nt: f64,
    /// The field in ECEF (ITRF/WGS84) axes, [x, y, z], nT.
    pub ecef_nt: [f64; 3],
}

impl FieldComponents {
    /// [north, east, down] in the geodetic NED frame, nT.
    pub fn ned_nt(&self) -> [f64; 3] {
        [self.north_nt, self.east_nt, self.down_nt]
    }

    /// Total intensity F = |B|, nT.
    pub fn total_nt(&self) -> f64 {
        let h = self.horizontal_nt();
        h.hypot(self.down_nt)
    }

    /// Horizontal intensity H = √(N² + E²) in the geodetic frame, nT.
    pub fn horizontal_nt(&self) -> f64 {
        self.north_nt.hypot(self.east_nt)
    }

    /// Declination D = atan2(E, N), degrees east of geodetic north (relative to the given
    /// meridian at a pole).
    pub fn declination_deg(&self) -> f64 {
        self.east_nt.atan2(self.north_nt).to_degrees()
    }

    /// Inclination I = atan2(Down, H), degrees, positive downwards.
    pub fn inclination_deg(&self) -> f64 {
        self.down_nt.atan2(self.horizontal_nt()).to_degrees()
    }
}

/// The field in geocentric spherical components at a point given geocentrically; nT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeocentricField {
    /// Radial component B_r, positive up, nT.
    pub r_nt: f64,
    /// Colatitude component B_θ, positive towards the south, nT.
    pub theta_nt: f64,
    /// Longitude component B_φ, positive towards the east, nT.
    pub phi_nt: f64,
}

impl GeocentricField {
    /// [X, Y, Z] = [north (−B_θ), east (B_φ), down (−B_r)] in the local geocentric frame, nT:
    /// the components of the official IGRF check values.
    pub fn geocentric_ned_nt(&self) -> [f64; 3] {
        [-self.theta_nt, self.phi_nt, -self.r_nt]
    }

    /// Total intensity F = |B|, nT.
    pub fn total_nt(&self) -> f64 {
        self.r_nt.hypot(self.theta_nt).hypot(self.phi_nt)
    }
}

/// The IGRF-14 model: the parsed coefficient table and its linear pieces in time.
#[derive(Debug, Clone)]
pub struct Igrf14 {
    table: CoefficientTable,
    pieces: Vec<Piece>,
}

impl Igrf14 {
    /// Name recorded with results: `"IGRF-14"`.
    pub const NAME: &'static str = "IGRF-14";
    /// First valid decimal year (inclusive).
    pub const VALID_FROM_YEAR: f64 = super::coefficients::FIRST_EPOCH_YEAR;
    /// Last valid decimal year (inclusive): 2030-01-01T00:00:00Z.
    pub const VALID_TO_YEAR: f64 = VALID_TO_YEAR;
    /// First valid instant: 1900-01-01T00:00:00Z.
    pub const VALID_FROM_EPOCH: Epoch = Epoch::from_unix_ns(-2_208_988_800 * 1_000_000_000);
    /// Last valid instant (inclusive): 2030-01-01T00:00:00Z.
    pub const VALID_TO_EPOCH: Epoch = Epoch::from_unix_ns(1_893_456_000 * 1_000_000_000);
    /// Lowest accepted geodetic height, km.
    pub const MIN_ALT_KM: f64 = -1000.0;
    /// Highest accepted geodetic height, km.
    pub const MAX_ALT_KM: f64 = 100_000.0;
    /// Smallest accepted geocentric radius (WGS84 b − 1000 km), km.
    pub const MIN_RADIUS_KM: f64 = WGS84_B_KM + Self::MIN_ALT_KM;
    /// Largest accepted geocentric radius (WGS84 a + 100 000 km), km.
    pub const MAX_RADIUS_KM: f64 = WGS84_A_KM + Self::MAX_ALT_KM;

    /// The model from a coefficient table in the `igrfNNcoeffs.txt` layout (IGRF-14 columns).
    pub fn from_table_text(text: &str) -> Result<Self, CoefficientError> {
        let table = CoefficientTable::parse(text)?;
        let pieces = pieces(&table);
        Ok(Self { table, pieces })
    }

    /// The model built from the embedded official table, parsed on first use.
    ///
    /// The embedded table is a compile-time constant checked by the unit tests, so parsing
    /// it cannot fail at run time.
    pub fn get() -> &'static Self {
        static MODEL: OnceLock<Igrf14> = OnceLock::new();
        MODEL.get_or_init(|| {
            Self::from_table_text(IGRF14_COEFFICIENTS_TXT)
                .expect("the embedded IGRF-14 table is valid (checked by unit tests)")
        })
    }

    /// The parsed coefficient table.
    pub fn table(&self) -> &CoefficientTable {
        &self.table
    }

    /// The coefficients at `time`, or an error outside [1900.0, 2030.0] (NaN included). An
    /// instant is checked exactly, to the nanosecond, against the two ends.
    pub fn coefficients_at(
        &self,
        time: impl Into<ModelTime>,
    ) -> Result<CoefficientSet, FieldError> {
        let time = time.into();
        let year = time.decimal_year;
        let epoch_outside = time
            .epoch
            .is_some_and(|e| !(Self::VALID_FROM_EPOCH..=Self::VALID_TO_EPOCH).contains(&e));
        if epoch_outside || !(Self::VALID_FROM_YEAR..=Self::VALID_TO_YEAR).contains(&year) {
            return Err(outside_validity(time));
        }
        let piece = self
            .pieces
            .get(piece_index(year))
            .ok_or_else(|| outside_validity(time))?;
        Ok(CoefficientSet::from_piece(piece, year))
    }

    /// The field at a geodetic (WGS84) position at `time`.
    pub fn field_geodetic(
        &self,
        time: impl Into<ModelTime>,
        position: &Geodetic,
    ) -> Result<FieldComponents, FieldError> {
        check_geodetic(position)?;
        self.coefficients_at(time)?.field_geodetic(position)
    }

    /// The field at a geocentric position: radius (km), colatitude θ and east longitude φ
    /// (radians).
    pub fn field_geocentric(
        &self,
        time: impl Into<ModelTime>,
        r_km: f64,
        colat_rad: f64,
        lon_rad: f64,
    ) -> Result<GeocentricField, FieldError> {
        self.coefficients_at(time)?
            .field_geocentric(r_km, colat_rad, lon_rad)
    }

    /// The field at an ECEF (ITRF/WGS84 axes) position in km, with NED components at the
    /// point's geodetic coordinates (longitude 0 on the polar axis).
    pub fn field_ecef(
        &self,
        time: impl Into<ModelTime>,
        position_ecef_km: [f64; 3],
    ) -> Result<FieldComponents, FieldError> {
        check_ecef(position_ecef_km)?;
        self.coefficients_at(time)?.field_ecef(position_ecef_km)
    }

    /// The field at many (time, geodetic position) pairs, one result per pair, in order. The
    /// coefficient interpolation is shared by consecutive pairs with the same decimal year.
    pub fn field_geodetic_batch<T: Copy + Into<ModelTime>>(
        &self,
        points: &[(T, Geodetic)],
    ) -> Vec<Result<FieldComponents, FieldError>> {
        self.batch(points, |set, p| set.field_geodetic(p))
    }

    /// The ECEF field (nT) at many (time, ECEF position in km) pairs, one result per pair, in
    /// order; shares the interpolation like [`Igrf14::field_geodetic_batch`].
    pub fn field_ecef_nt_batch<T: Copy + Into<ModelTime>>(
        &self,
        points: &[(T, [f64; 3])],
    ) -> Vec<Result<[f64; 3], FieldError>> {
        self.batch(points, |set, p| set.field_ecef_nt(*p))
    }

    fn batch<T: Copy + Into<ModelTime>, P, R>(
        &self,
        points: &[(T, P)],
        eval: impl Fn(&CoefficientSet, &P) -> Result<R, FieldError>,
    ) -> Vec<Result<R, FieldError>> {
        let mut cached: Option<CoefficientSet> = None;
        points
            .iter()
            .map(|(time, position)| {
                let time: ModelTime = (*time).into();
                let reuse = cached
                    .as_ref()
                    .is_some_and(|c| c.decimal_year().to_bits() == time.decimal_year.to_bits());
                if !reuse {
                    cached = Some(self.coefficients_at(time)?);
                }
                match &cached {
                    Some(set) => eval(set, position),
                    None => Err(outside_validity(time)),
                }
            })
            .collect()
    }
}

impl FieldModel for Igrf14 {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn field_ecef_nt(
        &self,
        epoch: Epoch,
        position_ecef_km: [f64; 3],
    ) -> Result<[f64; 3], FieldError> {
        check_ecef(position_ecef_km)?;
        self.coefficients_at(epoch)?.field_ecef_nt(position_ecef_km)
    }

    fn field_ecef_nt_batch(
        &self,
        points: &[(Epoch, [f64; 3])],
    ) -> Vec<Result<[f64; 3], FieldError>> {
        Igrf14::field_ecef_nt_batch(self, points)
    }
}

fn outside_validity(time: ModelTime) -> FieldError {
    match time.epoch {
        Some(epoch) => FieldError::OutsideValidity {
            model: Igrf14::NAME,
            epoch,
            decimal_year: time.decimal_year,
            valid_from: Igrf14::VALID_FROM_YEAR,
            valid_to: Igrf14::VALID_TO_YEAR,
        },
        None => FieldError::DecimalYearOutsideValidity {
            model: Igrf14::NAME,
            decimal_year: time.decimal_year,
            valid_from: Igrf14::VALID_FROM_YEAR,
            valid_to: Igrf14::VALID_TO_YEAR,
        },
    }
}

fn check_geodetic(p: &Geodetic) -> Result<(), FieldError> {
    p.validate()?;
    if !(Igrf14::MIN_ALT_KM..=Igrf14::MAX_ALT_KM).contains(&p.alt_km) {
        return Err(FieldError::AltitudeOutOfRange {
            alt_km: p.alt_km,
            min_km: Igrf14::MIN_ALT_KM,
            max_km: Igrf14::MAX_ALT_KM,
        });
    }
    Ok(())
}

fn check_radius(r_km: f64) -> Result<(), FieldError> {
    if !(Igrf14::MIN_RADIUS_KM..=Igrf14::MAX_RADIUS_KM).contains(&r_km) {
        return Err(FieldError::RadiusOutOfRange {
            r_km,
            min_km: Igrf14::MIN_RADIUS_KM,
            max_km: Igrf14::MAX_RADIUS_KM,
        });
    }
    Ok(())
}

fn check_ecef(p: [f64; 3]) -> Result<f64, FieldError> {
    for (quantity, value) in [("ECEF x", p[0]), ("ECEF y", p[1]), ("ECEF z", p[2])] {
        if !value.is_finite() {
            return Err(GeodesyError::NotFinite { quantity, value }.into());
        }
    }
    let r_km = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    check_radius(r_km)?;
    Ok(r_km)
}

/// A geocentric point from ECEF; φ = 0 on the polar axis.
#[inline]
fn ecef_point([x, y, z]: [f64; 3], r_km: f64) -> SphericalPoint {
    let rho = (x * x + y * y).sqrt();
    let (cos_phi, sin_phi) = if rho > 0.0 {
        (x / rho, y / rho)
    } else {
        (1.0, 0.0)
    };
    SphericalPoint {
        r_km,
        cos_theta: z / r_km,
        sin_theta: rho / r_km,
        cos_phi,
        sin_phi,
    }
}

/// The ECEF field from the spherical components, with the spherical unit vectors.
#[inline]
fn spherical_to_ecef(point: &SphericalPoint, [b_r, b_theta, b_phi]: [f64; 3]) -> [f64; 3] {
    let b_rho = b_r * point.sin_theta + b_theta * point.cos_theta;
    [
        b_rho * point.cos_phi - b_phi * point.sin_phi,
        b_rho * point.sin_phi + b_phi * point.cos_phi,
        b_r * point.cos_theta - b_theta * point.sin_theta,
    ]
}

/// All components from the spherical ones, given (sin, cos) of the geodetic latitude.
#[inline]
fn components(
    point: &SphericalPoint,
    (sin_lat, cos_lat): (f64, f64),
    spherical: [f64; 3],
) -> FieldComponents {
    let [b_r, b_theta, b_phi] = spherical;
    // ψ = geodetic − geocentric latitude; cos φ′ = sin θ, sin φ′ = cos θ.
    let cos_psi = cos_lat * point.sin_theta + sin_lat * point.cos_theta;
    let sin_psi = sin_lat * point.sin_theta - cos_lat * point.cos_theta;
    FieldComponents {
        north_nt: -b_theta * cos_psi - b_r * sin_psi,
        east_nt: b_phi,
        down_nt: b_theta * sin_psi - b_r * cos_psi,
        r_nt: b_r,
        theta_nt: b_theta,
        phi_nt: b_phi,
        ecef_nt: spherical_to_ecef(point, spherical),
    }
}

impl CoefficientSet {
    /// The field at a geodetic (WGS84) position.
    pub fn field_geodetic(&self, position: &Geodetic) -> Result<FieldComponents, FieldError> {
        check_geodetic(position)?;
        let lat = position.lat_sin_cos();
        let (sin_lon, cos_lon) = position.lon_sin_cos();
        let (sin_lat, cos_lat) = lat;
        let n = prime_vertical_radius_km(sin_lat);
        let rho = (n + position.alt_km) * cos_lat;
        let z = (n * (1.0 - WGS84_E2) + position.alt_km) * sin_lat;
        let r_km = (rho * rho + z * z).sqrt();
        let point = SphericalPoint {
            r_km,
            cos_theta: z / r_km,
            sin_theta: rho / r_km,
            cos_phi: cos_lon,
            sin_phi: sin_lon,
        };
        Ok(components(&point, lat, synthesize(&self.gauss, &point)))
    }

    /// The field at a geocentric position: radius (km), colatitude θ in [0, π] and east
    /// longitude φ (radians).
    pub fn field_geocentric(
        &self,
        r_km: f64,
        colat_rad: f64,
        lon_rad: f64,
    ) -> Result<GeocentricField, FieldError> {
        for (quantity, value) in [
            ("radius", r_km),
            ("colatitude", colat_rad),
            ("longitude", lon_rad),
        ] {
            if !value.is_finite() {
                return Err(GeodesyError::NotFinite { quantity, value }.into());
            }
        }
        check_radius(r_km)?;
        if !(0.0..=std::f64::consts::PI).contains(&colat_rad) {
            return Err(FieldError::ColatitudeOutOfRange {
                colat_deg: colat_rad.to_degrees(),
            });
        }
        let (sin_theta, cos_theta) = colat_rad.sin_cos();
        let (sin_phi, cos_phi) = lon_rad.sin_cos();
        let point = SphericalPoint {
            r_km,
            cos_theta,
            sin_theta: sin_theta.max(0.0),
            cos_phi,
            sin_phi,
        };
        let [r_nt, theta_nt, phi_nt] = synthesize(&self.gauss, &point);
        Ok(GeocentricField {
            r_nt,
            theta_nt,
            phi_nt,
        })
    }

    /// The field at an ECEF (ITRF/WGS84 axes) position in km, with the NED components at the
    /// point's geodetic coordinates (on the polar axis, North is taken along longitude 0).
    pub fn field_ecef(&self, position_ecef_km: [f64; 3]) -> Result<FieldComponents, FieldError> {
        let r_km = check_ecef(position_ecef_km)?;
        let geodetic = Geodetic::from_ecef_km(position_ecef_km)?;
        let point = ecef_point(position_ecef_km, r_km);
        Ok(components(
            &point,
            geodetic.lat_sin_cos(),
            synthesize(&self.gauss, &point),
        ))
    }

    /// The field in ECEF axes (nT) at an ECEF position in km: the geocentric route, no
    /// ellipsoid involved.
    pub fn field_ecef_nt(&self, position_ecef_km: [f64; 3]) -> Result<[f64; 3], FieldError> {
        let r_km = check_ecef(position_ecef_km)?;
        let point = ecef_point(position_ecef_km, r_km);
        Ok(spherical_to_ecef(&point, synthesize(&self.gauss, &point)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_table_parses() {
        assert!(Igrf14::from_table_text(IGRF14_COEFFICIENTS_TXT).is_ok());
        assert_eq!(Igrf14::get().table().epochs.len(), 26);
    }

    #[test]
    fn validity_instants_are_the_decimal_year_limits() {
        let from = Epoch::parse_rfc3339("1900-01-01T00:00:00Z").unwrap();
        let to = Epoch::parse_rfc3339("2030-01-01T00:00:00Z").unwrap();
        assert_eq!(
            (Igrf14::VALID_FROM_EPOCH, Igrf14::VALID_TO_EPOCH),
            (from, to)
        );
        assert_eq!(from.decimal_year(), Igrf14::VALID_FROM_YEAR);
        assert_eq!(to.decimal_year(), Igrf14::VALID_TO_YEAR);
    }

    #[test]
    fn radius_range_contains_the_height_range() {
        let igrf = Igrf14::get();
        for lat in [-90.0, -45.0, 0.0, 45.0, 90.0] {
            for alt in [Igrf14::MIN_ALT_KM, Igrf14::MAX_ALT_KM] {
                let p = Geodetic::new(lat, 10.0, alt).unwrap();
                assert!(igrf.field_ecef(2020.0, p.to_ecef_km()).is_ok(), "{p:?}");
            }
        }
    }
}
