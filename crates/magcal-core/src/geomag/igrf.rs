//! IGRF-14, the 14th-generation International Geomagnetic Reference Field (degree 13).
//!
//! [`Igrf14`] holds the official coefficient table (embedded from `crates/magcal-core/data/igrf14coeffs.txt`,
//! parsed once; [`Igrf14::get`]). A time is a decimal year by the UTC rule of
//! `docs/architecture.md#igrf-time` ([`ModelTime`], from an [`Epoch`] or given directly); the model is valid from 1900.0 to
//! 2030.0 inclusive: linear in each 5-year interval up to 2025.0, then extrapolated with the
//! secular variation. [`Igrf14::coefficients_at`] gives the [`CoefficientSet`] at one time,
//! whose methods evaluate the field at any number of points; the batch methods share that
//! interpolation between consecutive points with the same time.
//!
//! Inputs: WGS84 geodetic positions ([`Geodetic`], exact WGS84), ECEF (ITRF/WGS84 axes)
//! positions in km, or geocentric spherical coordinates. Outputs ([`FieldComponents`]): the
//! field in geodetic North-East-Down, geocentric spherical (B_r up, B_θ south, B_φ east) and
//! ECEF components, all nT, and the elements F, H, D, I. At a geographic pole, North and East
//! are the limit along the meridian of the given longitude (`docs/architecture.md#poles`); the ECEF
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
use super::evaluate::{
    self, Coefficients, FieldComponents, GeocentricField, at_ecef, at_ecef_nt, at_geocentric,
    at_geodetic, check_geodetic,
};
use super::{FieldError, FieldModel};
use crate::geodesy::Geodetic;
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
    /// The decimal year (UTC rule of `docs/architecture.md#igrf-time`).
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
    pub const MIN_ALT_KM: f64 = evaluate::MIN_ALT_KM;
    /// Highest accepted geodetic height, km.
    pub const MAX_ALT_KM: f64 = evaluate::MAX_ALT_KM;
    /// Smallest accepted geocentric radius (WGS84 b − 1000 km), km.
    pub const MIN_RADIUS_KM: f64 = evaluate::MIN_RADIUS_KM;
    /// Largest accepted geocentric radius (WGS84 a + 100 000 km), km.
    pub const MAX_RADIUS_KM: f64 = evaluate::MAX_RADIUS_KM;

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
        let (piece, year) = self.piece_at(time.into())?;
        Ok(CoefficientSet::from_piece(piece, year))
    }

    /// Checks that `time` is within the model's validity, without evaluating anything.
    pub fn check_time(&self, time: impl Into<ModelTime>) -> Result<(), FieldError> {
        self.piece_at(time.into()).map(|_| ())
    }

    /// Checks that a geodetic position is accepted (finite, latitude in [−90°, 90°], height
    /// in [−1000, 100 000] km), without evaluating anything.
    pub fn check_geodetic(position: &Geodetic) -> Result<(), FieldError> {
        check_geodetic(position)
    }

    /// The linear piece holding `time`, and the decimal year.
    fn piece_at(&self, time: ModelTime) -> Result<(&Piece, f64), FieldError> {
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
        Ok((piece, year))
    }

    /// The coefficients at `time` as a piece evaluated inside the synthesis: the cheapest
    /// form for a single point.
    #[inline]
    fn linear_at(&self, time: ModelTime) -> Result<Coefficients<'_>, FieldError> {
        let (piece, year) = self.piece_at(time)?;
        Ok(Coefficients::Linear(piece, year - piece.start_year))
    }

    /// The field at a geodetic (WGS84) position at `time`.
    pub fn field_geodetic(
        &self,
        time: impl Into<ModelTime>,
        position: &Geodetic,
    ) -> Result<FieldComponents, FieldError> {
        at_geodetic(self.linear_at(time.into())?, position)
    }

    /// The field at a geocentric position: radius (km), colatitude θ in [0, π] and east
    /// longitude φ (radians).
    pub fn field_geocentric(
        &self,
        time: impl Into<ModelTime>,
        r_km: f64,
        colat_rad: f64,
        lon_rad: f64,
    ) -> Result<GeocentricField, FieldError> {
        at_geocentric(self.linear_at(time.into())?, r_km, colat_rad, lon_rad)
    }

    /// The field at an ECEF (ITRF/WGS84 axes) position in km, with NED components at the
    /// point's geodetic coordinates (longitude 0 on the polar axis).
    pub fn field_ecef(
        &self,
        time: impl Into<ModelTime>,
        position_ecef_km: [f64; 3],
    ) -> Result<FieldComponents, FieldError> {
        at_ecef(self.linear_at(time.into())?, position_ecef_km)
    }

    /// The field at many (time, geodetic position) pairs, one result per pair, in order.
    /// Consecutive pairs with the same decimal year share one coefficient interpolation.
    pub fn field_geodetic_batch<T: Copy + Into<ModelTime>>(
        &self,
        points: &[(T, Geodetic)],
    ) -> Vec<Result<FieldComponents, FieldError>> {
        self.batch(points, at_geodetic)
    }

    /// The ECEF field (nT) at many (time, ECEF position in km) pairs, one result per pair, in
    /// order; shares the interpolation like [`Igrf14::field_geodetic_batch`].
    pub fn field_ecef_nt_batch<T: Copy + Into<ModelTime>>(
        &self,
        points: &[(T, [f64; 3])],
    ) -> Vec<Result<[f64; 3], FieldError>> {
        self.batch(points, |c, p| at_ecef_nt(c, *p))
    }

    /// Evaluates `eval` at every point: a run of points with the same decimal year uses one
    /// interpolated [`CoefficientSet`]; a point with a time of its own evaluates its piece
    /// inside the synthesis.
    fn batch<T: Copy + Into<ModelTime>, P, R>(
        &self,
        points: &[(T, P)],
        eval: impl Fn(Coefficients<'_>, &P) -> Result<R, FieldError>,
    ) -> Vec<Result<R, FieldError>> {
        let mut out = Vec::with_capacity(points.len());
        let mut shared: Option<CoefficientSet> = None;
        let mut next: Option<ModelTime> = points.first().map(|(t, _)| (*t).into());
        for (i, (_, position)) in points.iter().enumerate() {
            let Some(time) = next.take() else { break };
            next = points.get(i + 1).map(|(t, _)| (*t).into());
            // Validity is checked for every point: two instants can share a decimal year.
            let (piece, year) = match self.piece_at(time) {
                Ok(found) => found,
                Err(e) => {
                    out.push(Err(e));
                    continue;
                }
            };
            let same_year = |y: f64| y.to_bits() == year.to_bits();
            let is_shared = shared.as_ref().is_some_and(|s| same_year(s.decimal_year()));
            let coefficients = if is_shared || next.is_some_and(|t| same_year(t.decimal_year)) {
                if !is_shared {
                    shared = None;
                }
                Coefficients::Set(
                    shared.get_or_insert_with(|| CoefficientSet::from_piece(piece, year)),
                )
            } else {
                Coefficients::Linear(piece, year - piece.start_year)
            };
            out.push(eval(coefficients, position));
        }
        out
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
        at_ecef_nt(self.linear_at(epoch.into())?, position_ecef_km)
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
