//! Inputs, options, result and errors of the vector calibration.

use crate::calibration::flight::{AuxEstimate, AuxTerm, Channel, FlightError};
use crate::calibration::{Calibration, CalibrationError};

/// One sample of the vector fit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VectorSample {
    /// Raw magnetometer output E_k, sensor frame, nT.
    pub measured: [f64; 3],
    /// The reference field R_k in the body frame (the model field rotated by the attitude), nT.
    pub reference_body: [f64; 3],
}

/// Everything the vector fit reads, per sample in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VectorData {
    /// The samples.
    pub samples: Vec<VectorSample>,
    /// Sample instants, seconds from any origin, strictly increasing; needed by the time
    /// shift (empty otherwise).
    pub time_s: Vec<f64>,
    /// Auxiliary channels (coil currents in mA, temperatures); only those named in
    /// [`VectorOptions::aux`] are used.
    pub channels: Vec<Channel>,
}

/// The model options of a vector fit.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct VectorOptions {
    /// Channels of the bias model (magnetorquer currents), each with its reference value.
    #[serde(default)]
    pub aux: Vec<AuxTerm>,
    /// Estimate the time shift δt of the magnetometer's time tags.
    #[serde(default)]
    pub time_shift: bool,
}

/// The estimated misalignment Q = exp([θ]×) from the sensor to the body frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Misalignment {
    /// θ, the rotation vector, deg (sensor axes = body axes to first order).
    pub rotation_vector_deg: [f64; 3],
    /// 3σ of each component of θ, deg.
    pub sigma3_deg: [f64; 3],
    /// |θ|, the rotation angle, deg.
    pub angle_deg: f64,
}

/// The vector fit against the consistent scalar fit of the same samples.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ScalarCheck {
    /// The largest |z_i| = |p_vector,i − p_scalar,i| / sqrt(σ²_vector,i + σ²_scalar,i) over
    /// the estimated (b, D) entries.
    pub max_abs_z: f64,
    /// The parameter where it occurs.
    pub parameter: String,
    /// z_i of every estimated (b, D) entry, in the parameter order.
    pub z: Vec<f64>,
}

/// A vector calibration: (b, D) with the scalar layout, diagnostics and warnings, plus the
/// misalignment, the coupling coefficients, the time shift and the scalar check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct VectorCalibration {
    /// (b, D), their 9×9 covariance block, diagnostics and warnings as for the scalar fit;
    /// `method` is `vector` and `correction` is C = Q (I + D), so that the calibrated field in
    /// the body frame is C E − Q b − Σ Q c_j Δx_j. `residual_rms` is that of the vector
    /// residual's length |R_k − Q a_k| (before: |R_k − E_k|).
    #[serde(flatten)]
    pub calibration: Calibration,
    /// The rotation Q from the sensor to the body frame (row-major).
    pub rotation: [[f64; 3]; 3],
    /// The misalignment θ.
    pub misalignment: Misalignment,
    /// Coupling coefficients c_j of the `aux` channels (nT per channel unit, sensor axes), in
    /// option order.
    pub aux: Vec<AuxEstimate>,
    /// δt, s (with the time shift only): the sample tagged t was taken at t + δt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_shift_s: Option<f64>,
    /// 3σ of δt, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_shift_sigma3_s: Option<f64>,
    /// RMS of the residual R_k + δt Ṙ_k − Q a_k along each body axis, nT.
    pub residual_rms_nt: [f64; 3],
    /// The comparison with the scalar fit (absent only for the halves of the split-window
    /// check).
    pub scalar_check: Option<ScalarCheck>,
    /// Names of the full parameter vector: the nine of (b, D) (estimated or not), then
    /// `theta_1..3` (rad), `c_<channel>_1..3`, `dt_s`.
    pub parameter_names: Vec<String>,
    /// The reported covariance of the full parameter vector (nT, rad, s; the (b, D) block is
    /// `covariance`).
    pub covariance_full: Vec<Vec<f64>>,
    /// The Newey–West covariance of the full parameter vector.
    pub covariance_full_newey_west: Vec<Vec<f64>>,
}

impl VectorCalibration {
    /// The full parameter vector in the order of `parameter_names` (θ in rad).
    pub fn parameters_full(&self) -> Vec<f64> {
        let mut p = self.calibration.parameters().to_vec();
        p.extend(
            self.misalignment
                .rotation_vector_deg
                .map(|v| v.to_radians()),
        );
        for a in &self.aux {
            p.extend(a.bias_nt_per_unit);
        }
        if let Some(dt) = self.time_shift_s {
            p.push(dt);
        }
        p
    }

    /// The residual of one sample along the body axes, nT: the calibrated field in the body
    /// frame minus the reference, `C E − Q b − Σ_j Q c_j (x_j − x_j,ref) − (R + δt Ṙ)`, whose
    /// RMS over the samples the fit used is `residual_rms_nt`. `aux_values[j]` is the value of
    /// channel `aux[j]` at the sample (missing values count as the reference), `rate_body` is
    /// Ṙ (nT/s, [`super::reference_rate`]; not used without a time shift).
    pub fn body_residual(
        &self,
        measured: &[f64; 3],
        reference_body: &[f64; 3],
        rate_body: &[f64; 3],
        aux_values: &[f64],
    ) -> [f64; 3] {
        let d = &self.calibration.d;
        let b = &self.calibration.bias;
        let mut a: [f64; 3] = std::array::from_fn(|i| {
            measured[i] + (0..3).map(|j| d[i][j] * measured[j]).sum::<f64>() - b[i]
        });
        for (term, x) in self.aux.iter().zip(aux_values) {
            for i in 0..3 {
                a[i] -= term.bias_nt_per_unit[i] * (x - term.reference);
            }
        }
        let dt = self.time_shift_s.unwrap_or(0.0);
        let q = &self.rotation;
        std::array::from_fn(|i| {
            (0..3).map(|j| q[i][j] * a[j]).sum::<f64>() - reference_body[i] - dt * rate_body[i]
        })
    }
}

/// Why a vector calibration cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VectorError {
    /// The scalar fit of the same samples (the start and the check) failed.
    #[error("scalar fit: {0}")]
    Scalar(#[from] FlightError),
    /// The vector estimation failed.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// A per-sample input has the wrong length.
    #[error("{what} has {found} values for {samples} samples")]
    LengthMismatch {
        /// Which input.
        what: String,
        /// Its length.
        found: usize,
        /// The number of samples.
        samples: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what} at sample {index} is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// 0-based sample index.
        index: usize,
    },
    /// The time tags do not increase (needed by the time shift).
    #[error("time at sample {index} does not increase (the time shift needs increasing time tags)")]
    TimeNotIncreasing {
        /// 0-based sample index.
        index: usize,
    },
    /// The scalar-calibrated vectors cannot be rotated onto the body references: their
    /// cross-covariance reflects (a wrong attitude convention or frame).
    #[error(
        "the calibrated vectors cannot be rotated onto the body-frame references (their cross-covariance has determinant {determinant:.3e}): check the attitude convention and frames"
    )]
    NoRotation {
        /// det Σ R_k a_kᵀ (scaled).
        determinant: f64,
    },
}
