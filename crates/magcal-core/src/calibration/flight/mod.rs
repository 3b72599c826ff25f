//! Calibration on flight data: auxiliary channels, an external field, data selection and
//! diagnostics that make over-confidence visible.
//!
//! Model, for sample k (fields in nT, sensor frame for B, ECEF for the reference):
//!
//! ```text
//! B_k = (I + D(x_k))⁻¹ (h_k + b(x_k) + ε_k),   |h_k| = |R_k + e_k| ≈ |R_k| + R̂_k·e_k
//! b(x) = b0 + Σ_j c_j (x_j − x_j,ref)                 (aux: c_j in nT per channel unit)
//! D(x) = D0 + Σ_j diag(s_j) (x_j − x_j,ref)           (aux_scale: s_j per channel unit)
//! e_k  = e (constant ECEF vector)  or  q · I(t_k) · ẑ_dip   (index-driven, one scale q)
//! ```
//!
//! The x_jk are named per-sample telemetry channels (temperatures, coil currents), I(t_k) an
//! index series (Dst or a ring-current index, nT) already interpolated to the samples, ẑ_dip
//! the unit dipole axis of the main-field model (toward the northern geomagnetic pole), R̂_k
//! the unit reference direction. The reported (b, D) keep the 9-parameter layout; b is b0,
//! the bias at the channels' reference values.
//!
//! Estimation ([`calibrate_flight`]): maximum likelihood with a corrected score over the
//! extended parameter vector, from the 9-parameter consistent fit with the extra terms at zero
//! (see `model`). Diagnostics on the time-ordered residuals of the final fit (see
//! `diagnostics`): lag-1 autocorrelation, effective sample size, the Newey–West covariance,
//! and the correlation of the residuals with each unmodelled channel, the magnetic latitude
//! and time. Pure computation, no I/O.

pub(crate) mod dense;
mod diagnostics;
mod geometry;
mod index;
pub(crate) mod model;
mod plain;
mod prepare;
mod types;

#[cfg(test)]
mod tests;

pub use geometry::{dipole_axis_ecef, magnetic_latitude_deg};
pub use index::{IndexSeries, parse_index_csv};
pub use model::calibrate_flight;
pub use types::{
    AuxEstimate, AuxScaleEstimate, AuxTerm, Channel, ExternalEstimate, ExternalModel,
    ExternalSigma3, FlightCalibration, FlightData, FlightError, ModelOptions, Selection,
};
