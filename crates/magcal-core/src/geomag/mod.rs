//! Geomagnetic reference field models.
//!
//! The calibration needs |R_k|, the magnitude of the true field at each sample. Code that
//! computes it along an orbit ([`FieldModel`] users such as the `reference` module) does not
//! need to know which model it is; IGRF-14 is the model magcal ships.
//!
//! | submodule | what it is for |
//! |---|---|
//! | [`igrf`] | IGRF-14: the model type, time handling, inputs and output components |
//! | [`coefficients`] | the embedded coefficient table: parsing, interpolation in time |
//! | [`evaluate`] | one point: input checks, geodetic/geocentric/ECEF routes, output components |
//! | [`synthesis`] | the Schmidt-normalised Legendre recursions and the field sums |

pub mod coefficients;
pub mod evaluate;
pub mod igrf;
pub mod synthesis;

pub use coefficients::{CoefficientError, CoefficientSet, CoefficientTable};
pub use evaluate::{FieldComponents, GeocentricField};
pub use igrf::{Igrf14, ModelTime};

use crate::geodesy::GeodesyError;
use crate::time::Epoch;

/// A main-field model evaluated at ITRF (= ECEF, WGS84 axes) positions.
pub trait FieldModel: Send + Sync {
    /// Short name recorded with every result computed from the model, e.g. `"IGRF-14"`.
    fn name(&self) -> &'static str;

    /// The field at `position_ecef_km` (ITRF/ECEF, km) at `epoch`, in ECEF axes, nT.
    fn field_ecef_nt(
        &self,
        epoch: Epoch,
        position_ecef_km: [f64; 3],
    ) -> Result<[f64; 3], FieldError>;

    /// The field (ECEF axes, nT) at many (epoch, ITRF/ECEF position in km) pairs, one result
    /// per pair, in order. The default evaluates them one by one; a model may share work
    /// between consecutive pairs with the same epoch (IGRF-14 shares the interpolation).
    fn field_ecef_nt_batch(
        &self,
        points: &[(Epoch, [f64; 3])],
    ) -> Vec<Result<[f64; 3], FieldError>> {
        points
            .iter()
            .map(|&(epoch, position)| self.field_ecef_nt(epoch, position))
            .collect()
    }
}

/// Why a field model cannot be evaluated at a point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// The instant is outside the model's validity.
    #[error(
        "{epoch} (decimal year {decimal_year:.6}) is outside the validity of {model}, {valid_from} to {valid_to}"
    )]
    OutsideValidity {
        /// The model's name.
        model: &'static str,
        /// The instant asked for.
        epoch: Epoch,
        /// The same instant as a decimal year.
        decimal_year: f64,
        /// First valid decimal year.
        valid_from: f64,
        /// Last valid decimal year (inclusive).
        valid_to: f64,
    },
    /// A decimal year (given without an instant) is outside the model's validity.
    #[error(
        "decimal year {decimal_year} is outside the validity of {model}, {valid_from} to {valid_to}"
    )]
    DecimalYearOutsideValidity {
        /// The model's name.
        model: &'static str,
        /// The decimal year asked for.
        decimal_year: f64,
        /// First valid decimal year.
        valid_from: f64,
        /// Last valid decimal year (inclusive).
        valid_to: f64,
    },
    /// A coordinate is not finite, or the geodetic latitude is outside [-90, 90] degrees.
    #[error(transparent)]
    Geodesy(#[from] GeodesyError),
    /// The geodetic height is outside the model's accepted range.
    #[error("altitude {alt_km} km is outside [{min_km}, {max_km}] km")]
    AltitudeOutOfRange {
        /// The height asked for, km above the WGS84 ellipsoid.
        alt_km: f64,
        /// Lowest accepted height, km.
        min_km: f64,
        /// Highest accepted height, km.
        max_km: f64,
    },
    /// The geocentric radius is outside the model's accepted range.
    #[error("geocentric radius {r_km} km is outside [{min_km}, {max_km}] km")]
    RadiusOutOfRange {
        /// The radius asked for, km.
        r_km: f64,
        /// Smallest accepted radius, km.
        min_km: f64,
        /// Largest accepted radius, km.
        max_km: f64,
    },
    /// The geocentric colatitude is outside [0, 180] degrees.
    #[error("geocentric colatitude {colat_deg} deg is outside [0, 180]")]
    ColatitudeOutOfRange {
        /// The colatitude asked for, degrees.
        colat_deg: f64,
    },
    /// The position cannot be used (non-finite, or outside the model's radius range).
    #[error("position unusable for the field model: {reason}")]
    InvalidPosition {
        /// What is wrong with it.
        reason: String,
    },
}
