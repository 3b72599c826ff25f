//! WGS84 geodesy: geodetic <-> ECEF <-> geocentric spherical coordinates and the local NED basis.
//!
//! The IGRF is a series in geocentric spherical coordinates, while users give geodetic
//! positions (WGS84 latitude, longitude, height) and ephemerides give ECEF (ITRF ≈ WGS84 axes)
//! positions. This module does the conversions between the three, with the exact WGS84
//! constants (`docs/architecture.md#geodetic-coordinates`), and provides the geodetic North-East-Down basis in ECEF
//! axes, including its limit at the geographic poles (`docs/architecture.md#poles`).
//!
//! Conventions: angles in degrees at the interface ([`Geodetic`]), radians inside; lengths in
//! km; ECEF axes are WGS84 (x towards 0° longitude on the equator, z towards the north pole).
//! At a pole, the local North and East axes are the limit along the meridian of the given
//! longitude λ: at the north pole North points along the meridian λ + 180°.
//!
//! Pure math: no I/O.

use std::f64::consts::FRAC_PI_2;

/// WGS84 semi-major axis (equatorial radius), km.
pub const WGS84_A_KM: f64 = 6378.137;
/// WGS84 flattening f (dimensionless).
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 semi-minor axis (polar radius) b = a (1 − f), km (exact, not the rounded 6356.752).
pub const WGS84_B_KM: f64 = WGS84_A_KM * (1.0 - WGS84_F);
/// WGS84 first eccentricity squared e² = f (2 − f) (dimensionless).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// WGS84 second eccentricity squared e′² = e² / (1 − e²) (dimensionless).
pub const WGS84_EP2: f64 = WGS84_E2 / (1.0 - WGS84_E2);

/// A geodetic position on the WGS84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude, degrees, in [−90, 90].
    pub lat_deg: f64,
    /// East longitude, degrees (any finite value; −180 and 180 are the same meridian).
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, km.
    pub alt_km: f64,
}

/// Why a geodetic or ECEF position is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeodesyError {
    /// A coordinate is NaN or infinite.
    #[error("{quantity} is not finite ({value})")]
    NotFinite {
        /// Which coordinate: `"latitude"`, `"longitude"`, `"altitude"`, `"ECEF x"`, ...
        quantity: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The geodetic latitude is outside [−90°, 90°].
    #[error("geodetic latitude {lat_deg} deg is outside [-90, 90]")]
    LatitudeOutOfRange {
        /// The offending latitude, degrees.
        lat_deg: f64,
    },
    /// The ECEF position is the centre of the Earth, where no direction is defined.
    #[error("ECEF position is the centre of the Earth")]
    AtCentre,
}

impl Geodetic {
    /// A validated geodetic position: finite values, latitude in [−90°, 90°].
    pub fn new(lat_deg: f64, lon_deg: f64, alt_km: f64) -> Result<Self, GeodesyError> {
        let p = Self {
            lat_deg,
            lon_deg,
            alt_km,
        };
        p.validate()?;
        Ok(p)
    }

    /// Checks that every coordinate is finite and the latitude is within [−90°, 90°].
    pub fn validate(&self) -> Result<(), GeodesyError> {
        for (quantity, value) in [
            ("latitude", self.lat_deg),
            ("longitude", self.lon_deg),
            ("altitude", self.alt_km),
        ] {
            if !value.is_finite() {
                return Err(GeodesyError::NotFinite { quantity, value });
            }
        }
        if !(-90.0..=90.0).contains(&self.lat_deg) {
            return Err(GeodesyError::LatitudeOutOfRange {
                lat_deg: self.lat_deg,
            });
        }
        Ok(())
    }

    /// (sin, cos) of the geodetic latitude, exactly (±1, 0) at ±90° so that the poles are
    /// bit-exact (`docs/architecture.md#poles`).
    pub fn lat_sin_cos(&self) -> (f64, f64) {
        if self.lat_deg == 90.0 {
            (1.0, 0.0)
        } else if self.lat_deg == -90.0 {
            (-1.0, 0.0)
        } else {
            self.lat_deg.to_radians().sin_cos()
        }
    }

    /// (sin, cos) of the longitude.
    pub fn lon_sin_cos(&self) -> (f64, f64) {
        self.lon_deg.to_radians().sin_cos()
    }

    /// The ECEF (WGS84 axes) position, km.
    pub fn to_ecef_km(&self) -> [f64; 3] {
        ecef_from_sin_cos(self.lat_sin_cos(), self.lon_sin_cos(), self.alt_km)
    }

    /// The exact inverse of [`Geodetic::to_ecef_km`]; at ρ = 0 (on the polar axis) the
    /// longitude is 0.
    pub fn from_ecef_km(position_ecef_km: [f64; 3]) -> Result<Self, GeodesyError> {
        ecef_to_geodetic(position_ecef_km)
    }

    /// The geodetic North-East-Down basis at this position, in ECEF axes.
    pub fn ned_basis(&self) -> NedBasis {
        NedBasis::from_sin_cos(self.lat_sin_cos(), self.lon_sin_cos())
    }
}

/// ECEF position (km) from (sin, cos) of the geodetic latitude and longitude and the height
/// above the ellipsoid (km): x = (N+h) cos φ cos λ, y = (N+h) cos φ sin λ, z = (N(1−e²)+h) sin φ.
#[inline]
pub(crate) fn ecef_from_sin_cos(
    lat: (f64, f64),
    (sin_lon, cos_lon): (f64, f64),
    alt_km: f64,
) -> [f64; 3] {
    let (rho, z) = meridian_rho_z_km(lat, alt_km);
    [rho * cos_lon, rho * sin_lon, z]
}

/// Distance from the polar axis ρ = (N+h) cos φ and height above the equatorial plane
/// z = (N(1−e²)+h) sin φ, km, from (sin, cos) of the geodetic latitude and the height (km).
#[inline]
pub fn meridian_rho_z_km((sin_lat, cos_lat): (f64, f64), alt_km: f64) -> (f64, f64) {
    let n = prime_vertical_radius_km(sin_lat);
    (
        (n + alt_km) * cos_lat,
        (n * (1.0 - WGS84_E2) + alt_km) * sin_lat,
    )
}

/// Prime-vertical radius of curvature N = a / √(1 − e² sin²φ), km, from sin of the geodetic
/// latitude.
#[inline]
pub fn prime_vertical_radius_km(sin_lat: f64) -> f64 {
    WGS84_A_KM / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt()
}

/// Geodetic coordinates of an ECEF (WGS84 axes) position in km.
///
/// Bowring's parametric-latitude iteration, repeated until the latitude stops changing (two or
/// three rounds for any point above −1000 km), so the result is exact to rounding; the angles
/// are carried as (sin, cos) pairs, so the iteration needs no trigonometric call. The height
/// uses the form h = ρ cos φ + z sin φ − a √(1 − e² sin²φ), which is well conditioned at every
/// latitude. On the polar axis (ρ = 0) the latitude is ±90° and the longitude 0. Meant for
/// points outside the ellipsoid's evolute (more than about 50 km from the centre of the Earth).
pub fn ecef_to_geodetic(position_ecef_km: [f64; 3]) -> Result<Geodetic, GeodesyError> {
    let mut bowring = match Bowring::start(position_ecef_km)? {
        Ok(bowring) => bowring,
        Err(on_axis) => return Ok(on_axis),
    };
    for _ in 0..Bowring::MAX_ROUNDS {
        if bowring.round() {
            break;
        }
    }
    Ok(bowring.finish())
}

/// Geodetic coordinates of many ECEF (WGS84 axes) positions in km, each bit for bit what
/// [`ecef_to_geodetic`] gives it: the iterations of [`GEODETIC_LANES`] positions run side by
/// side (each stopping at its own last round), so that the processor overlaps their chains of
/// square roots and divisions, which one position alone leaves waiting on each other.
pub fn ecef_to_geodetic_many(
    positions_ecef_km: &[[f64; 3]],
) -> Vec<Result<Geodetic, GeodesyError>> {
    let mut out = Vec::with_capacity(positions_ecef_km.len());
    let (lanes, rest) = positions_ecef_km.as_chunks::<GEODETIC_LANES>();
    for group in lanes {
        out.extend(geodetic_lanes(group));
    }
    out.extend(rest.iter().map(|&p| ecef_to_geodetic(p)));
    out
}

/// Positions whose iterations [`ecef_to_geodetic_many`] runs side by side.
pub const GEODETIC_LANES: usize = 4;

/// The geodetic coordinates of one group of positions, as [`ecef_to_geodetic_many`] gives them.
fn geodetic_lanes(
    positions_ecef_km: &[[f64; 3]; GEODETIC_LANES],
) -> [Result<Geodetic, GeodesyError>; GEODETIC_LANES] {
    let mut lanes = [Bowring::default(); GEODETIC_LANES];
    for (lane, &position) in lanes.iter_mut().zip(positions_ecef_km) {
        match Bowring::start(position) {
            Ok(Ok(start)) => *lane = start,
            // A position off the iteration (not finite, on the axis) takes the whole group
            // the plain way.
            _ => return positions_ecef_km.map(ecef_to_geodetic),
        }
    }
    let mut done = [false; GEODETIC_LANES];
    for _ in 0..Bowring::MAX_ROUNDS {
        for (lane, done) in lanes.iter_mut().zip(&mut done) {
            if !*done {
                *done = lane.round();
            }
        }
        if done.iter().all(|&d| d) {
            break;
        }
    }
    lanes.map(|lane| Ok(lane.finish()))
}

/// The state of Bowring's iteration for one position ([`ecef_to_geodetic`]).
#[derive(Clone, Copy, Default)]
struct Bowring {
    rho: f64,
    z: f64,
    lon: f64,
    /// (sin, cos) of the parametric latitude β.
    sb: f64,
    cb: f64,
    /// The numerator and denominator of tan φ of the last round.
    num: f64,
    den: f64,
}

impl Bowring {
    /// The most rounds made (the iteration stops earlier at any point it is meant for).
    const MAX_ROUNDS: usize = 16;

    /// The iteration's start at a position; `Ok(Err(g))` on the polar axis, where the answer
    /// `g` needs no iteration.
    fn start(position_ecef_km: [f64; 3]) -> Result<Result<Self, Geodetic>, GeodesyError> {
        check_ecef_finite(position_ecef_km)?;
        let [x, y, z] = position_ecef_km;
        let rho = norm2(x, y);
        if rho == 0.0 {
            if z == 0.0 {
                return Err(GeodesyError::AtCentre);
            }
            return Ok(Err(Geodetic {
                lat_deg: 90.0_f64.copysign(z),
                lon_deg: 0.0,
                alt_km: z.abs() - WGS84_B_KM,
            }));
        }
        let (sb, cb) = unit(z, (1.0 - WGS84_F) * rho);
        Ok(Ok(Self {
            rho,
            z,
            lon: y.atan2(x),
            sb,
            cb,
            num: z,
            den: rho,
        }))
    }

    /// One round; whether the latitude has stopped changing.
    #[inline]
    fn round(&mut self) -> bool {
        let (sb, cb) = (self.sb, self.cb);
        self.num = self.z + WGS84_EP2 * WGS84_B_KM * sb * sb * sb;
        self.den = self.rho - WGS84_E2 * WGS84_A_KM * cb * cb * cb;
        let (sl, cl) = unit(self.num, self.den.max(0.0));
        let (nsb, ncb) = unit((1.0 - WGS84_F) * sl, cl);
        let converged = (nsb * cb - ncb * sb).abs() <= 1e-15;
        (self.sb, self.cb) = (nsb, ncb);
        converged
    }

    /// The coordinates from the last round's latitude.
    fn finish(self) -> Geodetic {
        let den = self.den.max(0.0);
        let lat = self.num.atan2(den).clamp(-FRAC_PI_2, FRAC_PI_2);
        let (sl, cl) = unit(self.num, den);
        let alt_km = self.rho * cl + self.z * sl - WGS84_A_KM * (1.0 - WGS84_E2 * sl * sl).sqrt();
        Geodetic {
            lat_deg: lat.to_degrees(),
            lon_deg: self.lon.to_degrees(),
            alt_km,
        }
    }
}

/// The (sin, cos) pair of the angle of the vector (c, s): (s, c) / √(s² + c²).
#[inline]
fn unit(s: f64, c: f64) -> (f64, f64) {
    let n = norm2(s, c);
    (s / n, c / n)
}

/// √(a² + b²) by the plain formula, which is within an ulp of `f64::hypot` and several times
/// faster (no call into libm); `hypot` takes over where the squares would overflow or lose
/// precision to underflow (|a|, |b| outside about 1e-150..1e150).
#[inline]
fn norm2(a: f64, b: f64) -> f64 {
    let n = (a * a + b * b).sqrt();
    if n.is_finite() && n > 1e-150 {
        n
    } else {
        a.hypot(b)
    }
}

/// Checks that every component of an ECEF position is finite.
pub fn check_ecef_finite(position_ecef_km: [f64; 3]) -> Result<(), GeodesyError> {
    let [x, y, z] = position_ecef_km;
    for (quantity, value) in [("ECEF x", x), ("ECEF y", y), ("ECEF z", z)] {
        if !value.is_finite() {
            return Err(GeodesyError::NotFinite { quantity, value });
        }
    }
    Ok(())
}

/// A position in geocentric spherical coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spherical {
    /// Distance from the centre of the Earth, km.
    pub r_km: f64,
    /// Geocentric colatitude θ (0 at the north pole, π at the south pole), radians.
    pub colat_rad: f64,
    /// East longitude φ, radians, in (−π, π] (0 on the polar axis).
    pub lon_rad: f64,
}

impl Spherical {
    /// Geocentric spherical coordinates of an ECEF position (km): r = |p|, θ = atan2(ρ, z),
    /// φ = atan2(y, x), with φ = 0 on the polar axis.
    pub fn from_ecef_km(position_ecef_km: [f64; 3]) -> Self {
        let [x, y, z] = position_ecef_km;
        let rho = x.hypot(y);
        Self {
            r_km: rho.hypot(z),
            colat_rad: rho.atan2(z),
            lon_rad: if rho == 0.0 { 0.0 } else { y.atan2(x) },
        }
    }

    /// The ECEF position, km.
    pub fn to_ecef_km(&self) -> [f64; 3] {
        let (st, ct) = self.colat_rad.sin_cos();
        let (sp, cp) = self.lon_rad.sin_cos();
        [self.r_km * st * cp, self.r_km * st * sp, self.r_km * ct]
    }

    /// Geocentric colatitude in degrees.
    pub fn colat_deg(&self) -> f64 {
        self.colat_rad.to_degrees()
    }
}

/// The local geodetic North-East-Down basis: three unit vectors in ECEF axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NedBasis {
    /// Unit vector towards geodetic north, ECEF axes: (−sin φ cos λ, −sin φ sin λ, cos φ).
    pub north: [f64; 3],
    /// Unit vector towards east, ECEF axes: (−sin λ, cos λ, 0).
    pub east: [f64; 3],
    /// Unit vector along the downward ellipsoid normal, ECEF axes:
    /// (−cos φ cos λ, −cos φ sin λ, −sin φ).
    pub down: [f64; 3],
}

impl NedBasis {
    /// The basis from (sin, cos) of the geodetic latitude φ and the longitude λ.
    pub fn from_sin_cos((sin_lat, cos_lat): (f64, f64), (sin_lon, cos_lon): (f64, f64)) -> Self {
        Self {
            north: [-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat],
            east: [-sin_lon, cos_lon, 0.0],
            down: [-cos_lat * cos_lon, -cos_lat * sin_lon, -sin_lat],
        }
    }

    /// ECEF components of a vector given in NED components (same unit).
    pub fn ned_to_ecef(&self, ned: [f64; 3]) -> [f64; 3] {
        let [n, e, d] = ned;
        std::array::from_fn(|i| n * self.north[i] + e * self.east[i] + d * self.down[i])
    }

    /// NED components of a vector given in ECEF components (same unit).
    pub fn ecef_to_ned(&self, ecef: [f64; 3]) -> [f64; 3] {
        [
            dot(self.north, ecef),
            dot(self.east, ecef),
            dot(self.down, ecef),
        ]
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norm2_agrees_with_hypot_to_an_ulp_from_tiny_to_huge() {
        for exp in (-320..=307).step_by(7) {
            for (a, b) in [(1.0, 0.0), (3.0, 4.0), (-0.7, 1e-9), (6378.137, -6356.75)] {
                let scale = 10f64.powi(exp);
                let (a, b) = (a * scale, b * scale);
                let (fast, exact) = (norm2(a, b), a.hypot(b));
                assert!(
                    (fast - exact).abs() <= 2.0 * f64::EPSILON * exact,
                    "{a} {b}: {fast} vs {exact}"
                );
            }
        }
        assert_eq!(norm2(0.0, 0.0), 0.0);
        assert_eq!(norm2(f64::MAX, f64::MAX), f64::MAX.hypot(f64::MAX));
    }

    #[test]
    fn constants_are_exact_wgs84() {
        assert!((WGS84_B_KM - 6_356.752_314_245).abs() < 1e-9);
        assert!((WGS84_E2 - 6.694_379_990_14e-3).abs() < 1e-14);
    }

    #[test]
    fn geodetic_ecef_round_trip() {
        let mut worst = (0.0_f64, 0.0_f64);
        for lat in (-90..=90).step_by(5) {
            for lon in [-180.0, -97.5, 0.0, 33.3, 179.9] {
                for alt in [-1000.0, -0.5, 0.0, 500.0, 35_786.0, 100_000.0] {
                    let lat = f64::from(lat) + 0.123 * f64::from(lat % 2);
                    let p = Geodetic::new(lat, lon, alt).unwrap();
                    let q = Geodetic::from_ecef_km(p.to_ecef_km()).unwrap();
                    worst.0 = worst.0.max((q.lat_deg - p.lat_deg).abs());
                    worst.1 = worst.1.max((q.alt_km - p.alt_km).abs());
                    if lat.abs() < 90.0 {
                        let dlon = (q.lon_deg - p.lon_deg).rem_euclid(360.0);
                        assert!(dlon.min(360.0 - dlon) < 1e-9, "{p:?} -> {q:?}");
                    }
                }
            }
        }
        assert!(worst.0 < 1e-11 && worst.1 < 1e-8, "{worst:?}");
    }

    #[test]
    fn many_positions_are_each_converted_bit_for_bit_as_one_alone() {
        // Heights from inside the Earth to beyond GEO (lanes of one group stop at different
        // rounds), groups holding an axis point, the centre or a NaN, and a remainder.
        let mut positions = Vec::new();
        for lat in (-90..=90).step_by(3) {
            for lon in [-179.0, -45.5, 0.0, 12.25, 180.0] {
                for alt in [-1000.0, 0.0, 0.3, 420.0, 20_200.0, 400_000.0] {
                    positions.push(
                        Geodetic::new(f64::from(lat), lon, alt)
                            .unwrap()
                            .to_ecef_km(),
                    );
                }
            }
        }
        positions.extend([
            [0.0, 0.0, 7000.0],
            [0.0, 0.0, 0.0],
            [f64::NAN, 1.0, 2.0],
            [1.0, f64::INFINITY, 2.0],
            [6878.0, 1.0, -3.0],
        ]);
        let many = ecef_to_geodetic_many(&positions);
        assert_eq!(many.len(), positions.len());
        for (p, got) in positions.iter().zip(&many) {
            let alone = ecef_to_geodetic(*p);
            match (got, &alone) {
                (Ok(g), Ok(a)) => {
                    let bits = |g: &Geodetic| [g.lat_deg, g.lon_deg, g.alt_km].map(f64::to_bits);
                    assert_eq!(bits(g), bits(a), "{p:?}");
                }
                // The errors carry the value, which may be NaN: compared as text.
                _ => assert_eq!(format!("{got:?}"), format!("{alone:?}"), "{p:?}"),
            }
        }
        assert!(many.iter().filter(|g| g.is_err()).count() == 3);
    }

    #[test]
    fn poles_and_centre() {
        let np = Geodetic::new(90.0, 37.0, 0.0).unwrap();
        let p = np.to_ecef_km();
        assert_eq!((p[0], p[1]), (0.0, 0.0));
        assert!((p[2] - WGS84_B_KM).abs() < 1e-9);
        let back = Geodetic::from_ecef_km([0.0, 0.0, -7000.0]).unwrap();
        assert_eq!((back.lat_deg, back.lon_deg), (-90.0, 0.0));
        assert!((back.alt_km - (7000.0 - WGS84_B_KM)).abs() < 1e-9);
        assert_eq!(
            Geodetic::from_ecef_km([0.0; 3]),
            Err(GeodesyError::AtCentre)
        );
        // The pole convention: North along the meridian λ + 180° at the north pole.
        let b = np.ned_basis();
        let (s, c) = 37.0_f64.to_radians().sin_cos();
        assert_eq!(b.north, [-c, -s, 0.0]);
        assert_eq!(b.east, [-s, c, 0.0]);
        assert_eq!(b.down, [-0.0, -0.0, -1.0]);
        let sb = Geodetic::new(-90.0, 37.0, 0.0).unwrap().ned_basis();
        assert_eq!(sb.north, [c, s, 0.0]);
    }

    #[test]
    fn ned_basis_is_orthonormal_and_right_handed() {
        let b = Geodetic::new(41.3, -122.7, 3.0).unwrap().ned_basis();
        for (u, v) in [(b.north, b.east), (b.east, b.down), (b.down, b.north)] {
            assert!(dot(u, v).abs() < 1e-15);
            assert!((dot(u, u) - 1.0).abs() < 1e-15);
        }
        // north × east = down
        let n = b.north;
        let e = b.east;
        let cross = [
            n[1] * e[2] - n[2] * e[1],
            n[2] * e[0] - n[0] * e[2],
            n[0] * e[1] - n[1] * e[0],
        ];
        for (c, d) in cross.iter().zip(b.down) {
            assert!((c - d).abs() < 1e-15);
        }
        let v = [1.0, -2.0, 3.5];
        let back = b.ned_to_ecef(b.ecef_to_ned(v));
        for i in 0..3 {
            assert!((back[i] - v[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn spherical_round_trip() {
        let p = [1234.5, -5678.25, 3210.0];
        let s = Spherical::from_ecef_km(p);
        let q = s.to_ecef_km();
        for i in 0..3 {
            assert!((p[i] - q[i]).abs() < 1e-9);
        }
        let axis = Spherical::from_ecef_km([0.0, 0.0, -10.0]);
        assert_eq!((axis.colat_rad, axis.lon_rad), (std::f64::consts::PI, 0.0));
    }

    #[test]
    fn invalid_geodetic_positions_are_errors() {
        assert!(matches!(
            Geodetic::new(90.000001, 0.0, 0.0),
            Err(GeodesyError::LatitudeOutOfRange { .. })
        ));
        assert!(Geodetic::new(-91.0, 0.0, 0.0).is_err());
        assert!(Geodetic::new(f64::NAN, 0.0, 0.0).is_err());
        assert!(Geodetic::new(0.0, f64::INFINITY, 0.0).is_err());
        assert!(Geodetic::new(0.0, 0.0, f64::NAN).is_err());
        assert!(Geodetic::from_ecef_km([f64::NAN, 0.0, 0.0]).is_err());
    }
}
