//! Geomagnetic reference field models.
//!
//! The calibration needs |R_k|, the magnitude of the true field at each sample. Code that
//! computes it along an orbit ([`FieldModel`] users such as the `reference` module) does not
//! need to know which model it is; IGRF-14 is the model magcal ships.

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
    /// The position cannot be used (non-finite, or outside the model's radius range).
    #[error("position unusable for the field model: {reason}")]
    InvalidPosition {
        /// What is wrong with it.
        reason: String,
    },
}
