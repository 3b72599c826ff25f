//! Attitude-aided vector calibration (`docs/estimators.md#vector-fit`): the scalar fit's
//! sensor model plus the rotation from the sensor to the body frame, fitted on the three
//! components of the reference field in the body frame.
//!
//! Model, for sample k (fields in nT; E_k sensor frame, R_k body frame):
//!
//! ```text
//! a_k = (I + D) E_k − b − Σ_j c_j (x_jk − x_j,ref)      (the scalar fit's calibrated vector)
//! R_k + δt Ṙ_k ≈ Q a_k,   Q = exp([θ]×)                  (θ: misalignment rotation vector)
//! C = Q (I + D)                                          (the correction matrix to upload)
//! ```
//!
//! D is symmetric, so C = Q (I + D) is the polar decomposition of C and b, D mean the same as
//! in the scalar fit. δt (optional) is the error of the magnetometer's time tags: the sample
//! tagged t was taken at t + δt; Ṙ_k is the body reference's rate by central differences.
//!
//! Estimation ([`calibrate_vector`]): the consistent scalar fit of the same samples (with the
//! same auxiliary channels) gives the start of (b, D, c_j) and the scalar check; the rotation
//! starts at the one that best maps the scalar-calibrated vectors onto the references; then a
//! corrected-score Gauss–Newton iteration ([`super::solver`]) on the components. The residual
//! is evaluated in the sensor frame, r̃_k = Qᵀ r_k = M f_k, linear in a feature vector
//! f_k = [E_k, 1, Δx_k, R_k, Ṙ_k]; so one pass over the samples gives the sums Σ f fᵀ from
//! which every iteration is computed exactly, without another pass.

mod assemble;
mod checks;
mod fit;
mod model;
pub mod rotation;
mod samples;
mod types;

#[cfg(test)]
mod tests;

pub use fit::calibrate_vector;
pub use samples::reference_rate;
pub use types::{
    Misalignment, ScalarCheck, VectorCalibration, VectorData, VectorError, VectorOptions,
    VectorSample,
};
