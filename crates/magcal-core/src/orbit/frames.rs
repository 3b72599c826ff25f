//! Rotations from the frames ephemerides are written in to ITRF (= ECEF), through satkit.
//!
//! The chain (`docs/architecture.md#frames`):
//!
//! * **TEME** (SGP4 output): GMST82(UT1) about z to PEF, then polar motion to ITRF — satkit's
//!   `qteme2itrf` (Vallado eq. 3-90).
//! * **GCRF / ICRF**: the full IERS 2010 reduction, as satkit's `qgcrf2itrf`: IAU 2006/2000A
//!   precession-nutation (with the EOP pole offsets dX, dY) to CIRS, the Earth rotation angle
//!   (UT1) to TIRS, polar motion to ITRF. ICRF axes are GCRF axes for an Earth-centred orbit.
//! * **EME2000**: the IERS frame bias (dα₀ = −14.6 mas, ξ₀ = −16.617 mas, η₀ = −6.819 mas;
//!   23 mas in all, under 1 m at LEO) to GCRF, then as GCRF.
//! * **ITRF** (any realization, ITRF93 … ITRF2020; they differ by centimetres): no rotation.
//!
//! Earth orientation comes from an explicit [`EarthOrientation`] value; satkit's own EOP
//! table, its data-directory search and its stderr warnings are never touched. satkit reads
//! time through the [`satkit::TimeLike`] trait, which this module implements with the UT1
//! and TT of the instant computed here.
//!
//! **Error without EOP** (UT1 = UTC, no polar motion, no dX/dY): |UT1 − UTC| ≤ 0.9 s turns the
//! Earth by up to 13.5″, below 0.5 km at LEO (≈ 0.45 km worst case; 0.26 km for the 2004
//! Vallado case in the tests, where UT1 − UTC = −0.44 s); polar motion adds ≲ 15 m. With EOP
//! the Vallado case is reproduced to about 1 cm (GCRF and TEME).
//!
//! **Speed.** The precession-nutation series (thousands of terms) costs tens of microseconds,
//! so it and the polar motion are evaluated on a one-hour UTC grid and interpolated linearly.
//! The Earth rotation angle (ERA, or GMST82 for TEME) is taken from satkit at the nodes and
//! interpolated in UT1, in which it is linear, so per instant only one `sin_cos` remains. The shortest
//! nutation period is 5.6 days (amplitude below 0.03″; the fortnightly term has 0.2″), so the
//! interpolation error is about 1e-11 rad, 0.1 mm at LEO (measured in the tests against the
//! per-instant rotation and satkit's `qgcrf2itrf`).

use std::collections::HashMap;
use std::f64::consts::PI;

use nalgebra::{Rotation2, Rotation3, Vector3};
use satkit::frametransform;
use satkit::{Instant, Quaternion, TimeLike, TimeScale as SatkitScale};

use super::OrbitError;
use super::eop::{EarthOrientation, EopValues};
use crate::time::{Epoch, NANOS_PER_SECOND};
use crate::timescale::{TT_MINUS_TAI_NS, TaiInstant, mjd_of_ns};

/// A 3×3 rotation matrix (nalgebra): `v_out = m · v_in`, element `(i, j)` is row i, column j.
pub type Matrix3 = nalgebra::Matrix3<f64>;

/// The reference frame of a position. In JSON its canonical CCSDS name (`EME2000`, …); read
/// with [`Frame::from_name`], so `ITRF2014` is ITRF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Frame {
    /// Earth mean equator and equinox of J2000.0 (CCSDS `EME2000`).
    #[serde(rename = "EME2000")]
    Eme2000,
    /// Geocentric Celestial Reference Frame.
    #[serde(rename = "GCRF")]
    Gcrf,
    /// International Celestial Reference Frame (Earth-centred: the GCRF axes).
    #[serde(rename = "ICRF")]
    Icrf,
    /// International Terrestrial Reference Frame (= ECEF, WGS84 axes to centimetres).
    #[serde(rename = "ITRF")]
    Itrf,
    /// True Equator, Mean Equinox of date: the SGP4 output frame.
    #[serde(rename = "TEME")]
    Teme,
}

impl<'de> serde::Deserialize<'de> for Frame {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        Frame::from_name(&name)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown frame {name:?}")))
    }
}

impl Frame {
    /// The frame named `name` as in a CCSDS `REF_FRAME` (case-insensitive): `EME2000`,
    /// `GCRF`, `ICRF`, `TEME`, `ITRF` or a realization such as `ITRF-93`, `ITRF2000`,
    /// `ITRF2014`, `ITRF2020`.
    pub fn from_name(name: &str) -> Option<Self> {
        let upper = name.trim().to_ascii_uppercase();
        match upper.as_str() {
            "EME2000" => return Some(Self::Eme2000),
            "GCRF" => return Some(Self::Gcrf),
            "ICRF" => return Some(Self::Icrf),
            "TEME" => return Some(Self::Teme),
            "ITRF" => return Some(Self::Itrf),
            _ => {}
        }
        let year = upper.strip_prefix("ITRF")?;
        let year = year.strip_prefix('-').unwrap_or(year);
        let digits = year.len() == 2 || year.len() == 4;
        (digits && year.bytes().all(|b| b.is_ascii_digit())).then_some(Self::Itrf)
    }

    /// The canonical CCSDS name (`"EME2000"`, `"GCRF"`, `"ICRF"`, `"ITRF"`, `"TEME"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Eme2000 => "EME2000",
            Self::Gcrf => "GCRF",
            Self::Icrf => "ICRF",
            Self::Itrf => "ITRF",
            Self::Teme => "TEME",
        }
    }
}

impl std::fmt::Display for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Spacing of the grid on which the slowly varying rotations are tabulated: one hour.
pub const GRID_STEP_NS: i64 = 3_600 * NANOS_PER_SECOND;

const ARCSEC_TO_RAD: f64 = PI / 180.0 / 3_600.0;

/// The IERS 2003 frame bias matrix: GCRS → mean J2000 (EME2000), `x_eme = B · x_gcrs`.
pub fn frame_bias() -> Matrix3 {
    let mas = ARCSEC_TO_RAD * 1e-3;
    let d_alpha0 = -14.6 * mas;
    // ξ₀ = δψ_b sin ε₀ with δψ_b = −41.775 mas and ε₀ = 84381.448″ (IERS 2003 / ERFA bi00).
    let xi0 = -41.775 * mas * (84_381.448 * ARCSEC_TO_RAD).sin();
    let eta0 = -6.8192 * mas;
    passive_x(-eta0) * passive_y(xi0) * passive_z(d_alpha0)
}

/// The rotation from `frame` to ITRF at the UTC instant `utc`: `r_itrf = M · r_frame`.
///
/// Uses the same one-hour grid as the ephemeris batches (see the module docs), so it agrees
/// with [`super::Ephemeris::positions_itrf_km`] to rounding.
pub fn rotation_to_itrf(
    frame: Frame,
    utc: Epoch,
    eop: &EarthOrientation,
) -> Result<Matrix3, OrbitError> {
    let tai = TaiInstant::from_utc(utc)?;
    Ok(ItrfRotator::new(eop).matrix(frame, utc, tai))
}

/// The rotation from `frame` to ITRF evaluated without the grid (every factor at `utc`).
/// Slower (tens of microseconds); the reference that the grid is tested against.
pub fn rotation_to_itrf_exact(
    frame: Frame,
    utc: Epoch,
    eop: &EarthOrientation,
) -> Result<Matrix3, OrbitError> {
    let tai = TaiInstant::from_utc(utc)?;
    let slow = SlowParts::at(eop, utc, tai);
    Ok(compose(frame, &slow, utc, tai))
}

/// `position_km` in `frame` at `utc`, rotated to ITRF (km).
pub fn to_itrf_km(
    frame: Frame,
    utc: Epoch,
    position_km: [f64; 3],
    eop: &EarthOrientation,
) -> Result<[f64; 3], OrbitError> {
    Ok((rotation_to_itrf(frame, utc, eop)? * Vector3::from(position_km)).into())
}

/// An instant as satkit's rotation functions read it: MJDs on the scales they ask for.
struct Moment {
    utc_ns: i64,
    mjd_utc: f64,
    mjd_tai: f64,
    mjd_tt: f64,
    mjd_ut1: f64,
}

impl Moment {
    fn new(utc: Epoch, tai: TaiInstant, ut1_minus_utc_s: f64) -> Self {
        let mjd_utc = mjd_of_ns(utc.unix_ns());
        Self {
            utc_ns: utc.unix_ns(),
            mjd_utc,
            mjd_tai: tai.mjd_tai(),
            mjd_tt: mjd_of_ns(tai.tai_ns().saturating_add(TT_MINUS_TAI_NS)),
            mjd_ut1: mjd_utc + ut1_minus_utc_s / 86_400.0,
        }
    }
}

impl TimeLike for Moment {
    fn as_mjd_with_scale(&self, scale: SatkitScale) -> f64 {
        match scale {
            SatkitScale::UTC => self.mjd_utc,
            SatkitScale::TAI => self.mjd_tai,
            SatkitScale::GPS => self.mjd_tai - 19.0 / 86_400.0,
            SatkitScale::UT1 => self.mjd_ut1,
            // TDB − TT is below 2 ms; no rotation used here reads TDB.
            SatkitScale::TT | SatkitScale::TDB => self.mjd_tt,
            SatkitScale::Invalid => f64::NAN,
        }
    }

    fn as_instant(&self) -> Instant {
        Instant::from_unixtime_microseconds(self.utc_ns.div_euclid(1_000))
    }
}

/// The slowly varying factors at one instant.
#[derive(Debug, Clone, Copy)]
struct SlowParts {
    /// GCRS → CIRS (precession-nutation with dX, dY).
    pn_gcrf: Matrix3,
    /// EME2000 → CIRS (the above after the frame bias).
    pn_eme: Matrix3,
    /// TIRS → ITRF (polar motion and the TIO locator s′).
    polar_t: Matrix3,
    /// UT1 − TAI in seconds (continuous across leap seconds).
    ut1_minus_tai_s: f64,
    /// The instant these were evaluated at (UTC ns) and UT1 − UTC there, seconds.
    utc_ns: i64,
    ut1_minus_utc_s: f64,
    /// Earth rotation angle and GMST82 there, radians in [0, 2π) (satkit).
    era: f64,
    gmst: f64,
}

impl SlowParts {
    fn at(eop: &EarthOrientation, utc: Epoch, tai: TaiInstant) -> Self {
        let tai_minus_utc = (tai.tai_ns() - utc.unix_ns()).div_euclid(NANOS_PER_SECOND);
        let v: EopValues = eop.at(utc, tai_minus_utc);
        let moment = Moment::new(utc, tai, v.ut1_minus_utc_s);
        let q_cirs2gcrs = frametransform::qcirs2gcrs_dxdy(&moment, Some((v.dx_mas, v.dy_mas)));
        let pn_gcrf = quaternion_matrix(&q_cirs2gcrs.conjugate());
        let pn_eme = pn_gcrf * frame_bias().transpose();
        // ITRF → TIRS is rotz(s′)·roty(−xp)·rotx(−yp) (active), as satkit's qitrf2tirs.
        let t_tt = (moment.mjd_tt - 51_544.5) / 36_525.0;
        let s_prime = -47.0e-6 * ARCSEC_TO_RAD * t_tt;
        let q_itrf2tirs = Quaternion::rotz(s_prime)
            * Quaternion::roty(-v.xp_arcsec * ARCSEC_TO_RAD)
            * Quaternion::rotx(-v.yp_arcsec * ARCSEC_TO_RAD);
        let polar_t = quaternion_matrix(&q_itrf2tirs.conjugate());
        Self {
            pn_gcrf,
            pn_eme,
            polar_t,
            ut1_minus_tai_s: v.ut1_minus_utc_s - tai_minus_utc as f64,
            utc_ns: utc.unix_ns(),
            ut1_minus_utc_s: v.ut1_minus_utc_s,
            era: frametransform::earth_rotation_angle(&moment),
            gmst: frametransform::gmst(&moment),
        }
    }

    /// The matrices and UT1 − TAI interpolated between `a` and `b` (weight `w` on `b`); the
    /// angles are those of `a` (the grid interpolates them separately, see [`grid_angle`]).
    fn lerp(a: &Self, b: &Self, w: f64) -> Self {
        Self {
            pn_gcrf: mat_lerp(&a.pn_gcrf, &b.pn_gcrf, w),
            pn_eme: mat_lerp(&a.pn_eme, &b.pn_eme, w),
            polar_t: mat_lerp(&a.polar_t, &b.polar_t, w),
            ut1_minus_tai_s: a.ut1_minus_tai_s + (b.ut1_minus_tai_s - a.ut1_minus_tai_s) * w,
            ..*a
        }
    }
}

/// The Earth rotation angle (ERA for celestial frames, GMST82 for TEME) at `utc`, between grid
/// nodes `a` and `b`. Both are linear in UT1 (ERA exactly; GMST82's quadratic term moves it by
/// 1e-18 rad over an hour), so they are interpolated in UT1 from satkit's values at the nodes:
/// no `fmod` per instant, and no approximation beyond rounding.
fn grid_angle(
    frame: Frame,
    a: &SlowParts,
    b: &SlowParts,
    w: f64,
    utc: Epoch,
    tai: TaiInstant,
) -> f64 {
    let ut1_minus_tai = a.ut1_minus_tai_s + (b.ut1_minus_tai_s - a.ut1_minus_tai_s) * w;
    let ut1_minus_utc = ut1_minus_tai + (tai.tai_ns() - utc.unix_ns()) as f64 * 1e-9;
    let from_a = (utc.unix_ns() - a.utc_ns) as f64 * 1e-9 + (ut1_minus_utc - a.ut1_minus_utc_s);
    let span = (b.utc_ns - a.utc_ns) as f64 * 1e-9 + (b.ut1_minus_utc_s - a.ut1_minus_utc_s);
    let (start, end) = match frame {
        Frame::Teme => (a.gmst, b.gmst),
        _ => (a.era, b.era),
    };
    let mut advance = end - start;
    if advance < 0.0 {
        advance += 2.0 * PI;
    }
    start + advance * (from_a / span)
}

/// The rotation for `frame` from slow parts and the Earth rotation angle `angle` (ERA for
/// celestial frames, GMST82 for TEME).
fn assemble(frame: Frame, slow: &SlowParts, angle: f64) -> Matrix3 {
    match frame {
        Frame::Itrf => IDENTITY,
        Frame::Teme => slow.polar_t * passive_z(angle),
        Frame::Gcrf | Frame::Icrf | Frame::Eme2000 => {
            let pn = if frame == Frame::Eme2000 {
                &slow.pn_eme
            } else {
                &slow.pn_gcrf
            };
            slow.polar_t * passive_z(angle) * pn
        }
    }
}

/// The rotation with every factor evaluated by satkit at the instant itself.
fn compose(frame: Frame, slow: &SlowParts, utc: Epoch, tai: TaiInstant) -> Matrix3 {
    let ut1_minus_utc = slow.ut1_minus_tai_s + (tai.tai_ns() - utc.unix_ns()) as f64 * 1e-9;
    let moment = Moment::new(utc, tai, ut1_minus_utc);
    let angle = match frame {
        Frame::Teme => frametransform::gmst(&moment),
        _ => frametransform::earth_rotation_angle(&moment),
    };
    assemble(frame, slow, angle)
}

/// Rotates positions to ITRF for many instants, tabulating the slow factors on the one-hour
/// grid once per node (memoized, so unsorted instants cost no more nodes than sorted ones;
/// the two nodes around the last instant are kept at hand for sorted walks).
pub(crate) struct ItrfRotator<'a> {
    eop: &'a EarthOrientation,
    nodes: HashMap<i64, SlowParts>,
    pair_k: Option<i64>,
    pair: [SlowParts; 2],
}

/// Silences satkit's one-time EOP warnings (stderr). magcal never asks satkit for its own EOP
/// table (UT1 and the pole come from [`EarthOrientation`]), so they cannot fire today; this
/// keeps it so should a satkit call that reads its table be added.
pub(crate) fn quiet_satkit() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(satkit::earth_orientation_params::disable_eop_time_warning);
}

const ZERO_PARTS: SlowParts = SlowParts {
    pn_gcrf: IDENTITY,
    pn_eme: IDENTITY,
    polar_t: IDENTITY,
    ut1_minus_tai_s: 0.0,
    utc_ns: 0,
    ut1_minus_utc_s: 0.0,
    era: 0.0,
    gmst: 0.0,
};

impl<'a> ItrfRotator<'a> {
    pub(crate) fn new(eop: &'a EarthOrientation) -> Self {
        quiet_satkit();
        Self {
            eop,
            nodes: HashMap::new(),
            pair_k: None,
            pair: [ZERO_PARTS; 2],
        }
    }

    fn node(&mut self, k: i64) -> SlowParts {
        let eop = self.eop;
        *self.nodes.entry(k).or_insert_with(|| {
            let utc = Epoch::from_unix_ns(k.saturating_mul(GRID_STEP_NS));
            // A node one step before 1972 (only for instants in 1972's first hour) reuses
            // the instant's own offset: the slow factors do not depend on it measurably.
            let tai = TaiInstant::from_utc(utc).unwrap_or(TaiInstant::from_tai_ns(
                utc.unix_ns().saturating_add(10 * NANOS_PER_SECOND),
            ));
            SlowParts::at(eop, utc, tai)
        })
    }

    /// The grid interval of `utc` and the weight of its upper node; loads the two nodes.
    fn locate(&mut self, utc: Epoch) -> f64 {
        let k = utc.unix_ns().div_euclid(GRID_STEP_NS);
        if self.pair_k != Some(k) {
            self.pair = [self.node(k), self.node(k + 1)];
            self.pair_k = Some(k);
        }
        utc.unix_ns().rem_euclid(GRID_STEP_NS) as f64 / GRID_STEP_NS as f64
    }

    /// The rotation from `frame` to ITRF at `utc` (whose TAI instant is `tai`).
    pub(crate) fn matrix(&mut self, frame: Frame, utc: Epoch, tai: TaiInstant) -> Matrix3 {
        if frame == Frame::Itrf {
            return IDENTITY;
        }
        let w = self.locate(utc);
        let [a, b] = &self.pair;
        let angle = grid_angle(frame, a, b, w, utc, tai);
        assemble(frame, &SlowParts::lerp(a, b, w), angle)
    }

    /// `position_km` in `frame` at `utc` rotated to ITRF (km). The same rotation as
    /// [`Self::matrix`], applied factor by factor to the vector (fewer operations).
    pub(crate) fn rotate_km(
        &mut self,
        frame: Frame,
        utc: Epoch,
        tai: TaiInstant,
        position_km: [f64; 3],
    ) -> [f64; 3] {
        if frame == Frame::Itrf {
            return position_km;
        }
        let w = self.locate(utc);
        let [a, b] = &self.pair;
        let angle = grid_angle(frame, a, b, w, utc, tai);
        let position = Vector3::from(position_km);
        let celestial = match frame {
            Frame::Teme => position,
            Frame::Eme2000 => mat_lerp(&a.pn_eme, &b.pn_eme, w) * position,
            _ => mat_lerp(&a.pn_gcrf, &b.pn_gcrf, w) * position,
        };
        // The Earth rotation (passive, about z) acts on x and y only.
        let xy = Rotation2::new(-angle) * celestial.xy();
        let terrestrial = Vector3::new(xy.x, xy.y, celestial.z);
        (mat_lerp(&a.polar_t, &b.polar_t, w) * terrestrial).into()
    }
}

const IDENTITY: Matrix3 = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);

/// The matrix of the active rotation `v ↦ q v q*`.
fn quaternion_matrix(q: &Quaternion) -> Matrix3 {
    let m = q.to_rotation_matrix();
    Matrix3::from_fn(|i, j| m[(i, j)])
}

/// Frame (passive) rotation about x by `a` radians: the active rotation by −a.
fn passive_x(a: f64) -> Matrix3 {
    Rotation3::from_axis_angle(&Vector3::x_axis(), -a).into_inner()
}

/// Frame (passive) rotation about y by `a` radians: the active rotation by −a.
fn passive_y(a: f64) -> Matrix3 {
    Rotation3::from_axis_angle(&Vector3::y_axis(), -a).into_inner()
}

/// Frame (passive) rotation about z by `a` radians: the active rotation by −a.
fn passive_z(a: f64) -> Matrix3 {
    Rotation3::from_axis_angle(&Vector3::z_axis(), -a).into_inner()
}

/// `a + (b − a) w`, element by element.
fn mat_lerp(a: &Matrix3, b: &Matrix3, w: f64) -> Matrix3 {
    a + (b - a) * w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_names() {
        for (name, frame) in [
            ("EME2000", Frame::Eme2000),
            ("gcrf", Frame::Gcrf),
            ("ICRF", Frame::Icrf),
            ("TEME", Frame::Teme),
            ("ITRF", Frame::Itrf),
            ("ITRF-93", Frame::Itrf),
            ("ITRF2014", Frame::Itrf),
            ("ITRF2020", Frame::Itrf),
            ("ITRF-2000", Frame::Itrf),
        ] {
            assert_eq!(Frame::from_name(name), Some(frame), "{name}");
        }
        for bad in ["", "TOD", "ITRF-", "ITRF201", "ITRFX", "J2000", "ITRF2014a"] {
            assert_eq!(Frame::from_name(bad), None, "{bad}");
        }
    }

    #[test]
    fn frame_bias_matches_the_iers_values() {
        // Off-diagonal elements of the IAU 2000 frame bias matrix (SOFA/ERFA `bp00` rb).
        let b = frame_bias();
        let expected = [
            (0, 1, -0.707_827_974_419_922_5e-7),
            (0, 2, 0.805_621_714_697_613_4e-7),
            (1, 0, 0.707_827_947_785_733_7e-7),
            (1, 2, 0.330_604_145_422_213_7e-7),
            (2, 0, -0.805_621_738_098_697_2e-7),
            (2, 1, -0.330_604_088_398_055_3e-7),
        ];
        for (i, j, v) in expected {
            assert!(
                (b[(i, j)] - v).abs() < 1e-14,
                "b[{i}][{j}] = {:e}",
                b[(i, j)]
            );
        }
    }
}
