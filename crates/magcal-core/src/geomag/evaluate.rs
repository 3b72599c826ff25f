//! Evaluation of the IGRF at one point: input checks, the geodetic/geocentric/ECEF routes to
//! the synthesis, and the output components (`docs/architecture.md#igrf-inputs-and-outputs`).
//!
//! The synthesis ([`super::synthesis`]) gives geocentric spherical components. From a geodetic
//! (WGS84) position they are rotated to geodetic NED by the exact angle ψ = geodetic −
//! geocentric latitude, taken from the sines and cosines already at hand (no series); the ECEF
//! components use the spherical unit vectors. ECEF input needs no ellipsoid for the ECEF
//! field; its NED components use the exact inverse of [`crate::geodesy`].
//!
//! The coefficients are either a [`CoefficientSet`] (interpolated once, shared by many points)
//! or a linear piece evaluated inside the synthesis (one time per point).

use super::FieldError;
use super::coefficients::{CoefficientSet, Piece};
use super::synthesis::{SphericalPoint, synthesize, synthesize_linear};
use crate::geodesy::{
    GeodesyError, Geodetic, WGS84_A_KM, WGS84_B_KM, check_ecef_finite, meridian_rho_z_km,
};

/// Lowest accepted geodetic height, km.
pub const MIN_ALT_KM: f64 = -1000.0;
/// Highest accepted geodetic height, km.
pub const MAX_ALT_KM: f64 = 100_000.0;
/// Smallest accepted geocentric radius (WGS84 b − 1000 km), km.
pub const MIN_RADIUS_KM: f64 = WGS84_B_KM + MIN_ALT_KM;
/// Largest accepted geocentric radius (WGS84 a + 100 000 km), km.
pub const MAX_RADIUS_KM: f64 = WGS84_A_KM + MAX_ALT_KM;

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
        self.horizontal_nt().hypot(self.down_nt)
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

/// Where the coefficients of one evaluation come from.
#[derive(Clone, Copy)]
pub(crate) enum Coefficients<'a> {
    /// Already at the wanted time.
    Set(&'a CoefficientSet),
    /// A linear piece and the years since its start.
    Linear(&'a Piece, f64),
}

impl Coefficients<'_> {
    #[inline]
    fn synthesize(self, point: &SphericalPoint) -> [f64; 3] {
        match self {
            Coefficients::Set(set) => synthesize(&set.gauss, point),
            Coefficients::Linear(piece, dt) => {
                synthesize_linear(&piece.value, &piece.slope, dt, point)
            }
        }
    }
}

pub(crate) fn check_geodetic(p: &Geodetic) -> Result<(), FieldError> {
    p.validate()?;
    if !(MIN_ALT_KM..=MAX_ALT_KM).contains(&p.alt_km) {
        return Err(FieldError::AltitudeOutOfRange {
            alt_km: p.alt_km,
            min_km: MIN_ALT_KM,
            max_km: MAX_ALT_KM,
        });
    }
    Ok(())
}

fn check_radius(r_km: f64) -> Result<(), FieldError> {
    if !(MIN_RADIUS_KM..=MAX_RADIUS_KM).contains(&r_km) {
        return Err(FieldError::RadiusOutOfRange {
            r_km,
            min_km: MIN_RADIUS_KM,
            max_km: MAX_RADIUS_KM,
        });
    }
    Ok(())
}

/// Checks an ECEF position (finite, radius in range) and returns its radius, km.
pub(crate) fn check_ecef(p: [f64; 3]) -> Result<f64, FieldError> {
    check_ecef_finite(p)?;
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
    // ψ = geodetic − geocentric latitude φ′, with cos φ′ = sin θ and sin φ′ = cos θ.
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

/// The field at a geodetic position (checked here).
#[inline]
pub(crate) fn at_geodetic(
    coefficients: Coefficients<'_>,
    position: &Geodetic,
) -> Result<FieldComponents, FieldError> {
    check_geodetic(position)?;
    let lat = position.lat_sin_cos();
    let (sin_lon, cos_lon) = position.lon_sin_cos();
    let (rho, z) = meridian_rho_z_km(lat, position.alt_km);
    let r_km = (rho * rho + z * z).sqrt();
    let point = SphericalPoint {
        r_km,
        cos_theta: z / r_km,
        sin_theta: rho / r_km,
        cos_phi: cos_lon,
        sin_phi: sin_lon,
    };
    Ok(components(&point, lat, coefficients.synthesize(&point)))
}

/// The spherical components at a geocentric position (checked here).
pub(crate) fn at_geocentric(
    coefficients: Coefficients<'_>,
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
    let [r_nt, theta_nt, phi_nt] = coefficients.synthesize(&point);
    Ok(GeocentricField {
        r_nt,
        theta_nt,
        phi_nt,
    })
}

/// All components at an ECEF position (checked here); NED at its geodetic coordinates.
pub(crate) fn at_ecef(
    coefficients: Coefficients<'_>,
    position_ecef_km: [f64; 3],
) -> Result<FieldComponents, FieldError> {
    let r_km = check_ecef(position_ecef_km)?;
    let geodetic = Geodetic::from_ecef_km(position_ecef_km)?;
    let point = ecef_point(position_ecef_km, r_km);
    Ok(components(
        &point,
        geodetic.lat_sin_cos(),
        coefficients.synthesize(&point),
    ))
}

/// The ECEF field at an ECEF position (checked here): the geocentric route.
#[inline]
pub(crate) fn at_ecef_nt(
    coefficients: Coefficients<'_>,
    position_ecef_km: [f64; 3],
) -> Result<[f64; 3], FieldError> {
    let r_km = check_ecef(position_ecef_km)?;
    let point = ecef_point(position_ecef_km, r_km);
    Ok(spherical_to_ecef(&point, coefficients.synthesize(&point)))
}

impl CoefficientSet {
    /// The field at a geodetic (WGS84) position.
    pub fn field_geodetic(&self, position: &Geodetic) -> Result<FieldComponents, FieldError> {
        at_geodetic(Coefficients::Set(self), position)
    }

    /// The field at a geocentric position: radius (km), colatitude θ in [0, π] and east
    /// longitude φ (radians).
    pub fn field_geocentric(
        &self,
        r_km: f64,
        colat_rad: f64,
        lon_rad: f64,
    ) -> Result<GeocentricField, FieldError> {
        at_geocentric(Coefficients::Set(self), r_km, colat_rad, lon_rad)
    }

    /// The field at an ECEF (ITRF/WGS84 axes) position in km, with the NED components at the
    /// point's geodetic coordinates (on the polar axis, North is taken along longitude 0).
    pub fn field_ecef(&self, position_ecef_km: [f64; 3]) -> Result<FieldComponents, FieldError> {
        at_ecef(Coefficients::Set(self), position_ecef_km)
    }

    /// The field in ECEF axes (nT) at an ECEF position in km: the geocentric route, no
    /// ellipsoid involved.
    pub fn field_ecef_nt(&self, position_ecef_km: [f64; 3]) -> Result<[f64; 3], FieldError> {
        at_ecef_nt(Coefficients::Set(self), position_ecef_km)
    }
}
