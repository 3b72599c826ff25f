//! The stored document of a calibration version: its schema, owned by the store.
//!
//! [`StoredVersion`] is what a job writes (`jobs::version` builds it from the calibration and
//! its provenance), what the HTTP views show (flattened beside the version's record columns),
//! what the uplink export reads and what the next version is compared with. It is one typed
//! struct so that none of them reads the JSON by field-path strings, and reading a document
//! with a missing member is an error naming it, never a silent 0.0.
//!
//! Units: field values in nT (b, residuals, σ), D dimensionless, instants as RFC 3339 UTC text.
//! Parameter order everywhere: `b1, b2, b3, D11, D22, D33, D12, D13, D23`.
//! `model` (the flight model) is optional and absent for 9-parameter versions, so the documents
//! written before it read back unchanged.
//! Databases written before this schema are upgraded by migration 0009 (warnings, which were
//! plain sentences, become `{code, message}` objects); everything else already had this shape.

use std::collections::BTreeMap;

use crate::calibration::diagnostics::Diagnostics;
use crate::calibration::flight::{AuxEstimate, AuxScaleEstimate, ExternalEstimate, Selection};
use crate::calibration::vector::{Misalignment, ScalarCheck};
use crate::calibration::{
    CenteredStatus, ChiSquare, Fit, FitSelection, Method, NoiseReport, Observability, ResidualRms,
    SampleCounts, Warning,
};
use crate::orbit::{EphemerisKind, Frame};
use crate::store::{AttitudeUploadKind, JobModel};
use crate::time::Epoch;

/// The schema of a stored calibration version (the `body` column, JSON).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct StoredVersion {
    /// The estimator used.
    pub method: Method,
    /// The fit kind (which parameters were estimated).
    pub fit: Fit,
    /// Names of the estimated parameters, a prefix of the parameter order.
    pub estimated: Vec<String>,
    /// Bias b, nT, sensor frame: calibrated = (I + D)·B − b.
    pub bias: [f64; 3],
    /// Symmetric D, dimensionless.
    pub d: [[f64; 3]; 3],
    /// The correction matrix I + D.
    pub correction: [[f64; 3]; 3],
    /// Covariance of the nine parameters (zeros where not estimated): nT² for b×b, nT for
    /// b×D, 1 for D×D.
    pub covariance: [[f64; 9]; 9],
    /// 3σ bounds of the nine parameters (zeros where not estimated).
    pub sigma3: [f64; 9],
    /// Iterations of the final iterative step (0 for `centered`).
    pub iterations: usize,
    /// η = ΔᵀFΔ of each step of the final iteration.
    pub eta_history: Vec<f64>,
    /// Whether the final iteration converged within its cap; when false the version carries
    /// the warning `not_converged` (versions computed before the damped iteration are always
    /// true).
    pub converged: bool,
    /// Equilibrated condition number of the Fisher information of the parameters.
    pub condition_number: f64,
    /// The noise level used.
    pub noise: NoiseReport,
    /// RMS of the scalar residual before and after calibration, nT.
    pub residual_rms: ResidualRms,
    /// Goodness of fit; `null` when σ was estimated from the same residuals.
    pub chi_square: Option<ChiSquare>,
    /// Samples given, used and rejected.
    pub samples: SampleCounts,
    /// 0-based indices (in the window) of the samples rejected as outliers; omitted when none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rejected_indices: Vec<usize>,
    /// What the centered step could see.
    pub centered_step: CenteredStatus,
    /// 95th-percentile angle of the calibrated field directions from their mean, degrees.
    pub direction_spread_deg: f64,
    /// The weakest-determined bias direction (sensor axes) with its 3σ, and the spread of the
    /// field direction along its principal axes; absent in versions computed before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observability: Option<Observability>,
    /// With `fit: auto`, every fit tried and why the version's `fit` was chosen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_selection: Option<FitSelection>,
    /// Serial correlation of the time-ordered residuals, the Newey–West covariance beside the
    /// Fisher one, and which of them `covariance` reports; `null` for versions computed before
    /// these diagnostics existed.
    pub diagnostics: Option<Diagnostics>,
    /// What an operator must know before trusting the numbers: `{code, message}`.
    pub warnings: Vec<Warning>,
    /// The job's window and the samples in it.
    pub window: VersionWindow,
    /// The reference field model, e.g. `IGRF-14`.
    pub field_model: String,
    /// The ephemeris the reference field was computed along (when several were stitched,
    /// the one that served the first sample; all are in `ephemerides`).
    pub ephemeris: EphemerisUsed,
    /// Every ephemeris the reference field was computed along, in the order of first use,
    /// with the span of samples each served (the newest upload covering an instant serves
    /// it). Absent in versions computed before ephemerides were stitched.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ephemerides: Vec<EphemerisSpanUsed>,
    /// The Earth-orientation table the positions were rotated to ITRF with; absent when none
    /// was loaded (UT1 = UTC, no polar motion: < 0.5 km) and in versions computed before
    /// Earth orientation was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub earth_orientation: Option<EarthOrientationUsed>,
    /// `magcal <version>` of the software that computed it.
    pub software_version: String,
    /// SHA-256 (hex) of the input samples (see `docs/formats.md#input-sha-256`).
    pub input_sha256: String,
    /// Per-parameter difference to the version in force when this one was computed.
    pub difference_to_approved: Option<Difference>,
    /// The flight model of the job and its extra parameters; absent for the 9-parameter model
    /// (and for every version computed before the flight model existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<VersionModel>,
    /// The attitude-aided vector fit (method `vector`): the misalignment, the couplings, the
    /// scalar check and the attitude histories used; absent for the scalar methods. `bias`,
    /// `d` mean what they mean in the scalar fit; `correction` is C = Q (I + D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vector: Option<VersionVector>,
}

/// The vector fit of a version: calibrated field in the body frame
/// `C E − Q b − Σ_j Q c_j (x_j − reference_j)`, with C = Q (I + D) the version's `correction`,
/// compared with the reference `R + δt Ṙ` (δt: the time shift, when the job estimated it).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct VersionVector {
    /// The rotation Q from the sensor to the body frame, row-major.
    pub rotation: [[f64; 3]; 3],
    /// The misalignment θ (Q = exp([θ]×)), deg, with 3σ.
    pub misalignment: Misalignment,
    /// Coupling coefficients c_j of the `aux` channels (magnetorquer currents; nT per channel
    /// unit, sensor axes), with their reference values and 3σ, in option order.
    pub aux: Vec<AuxEstimate>,
    /// RMS of the residual along each body axis, nT.
    pub residual_rms_nt: [f64; 3],
    /// The time shift δt of the magnetometer's time tags, s: the sample tagged t was taken at
    /// t + δt (only when the job asked for it, `time_shift: true`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_shift_s: Option<f64>,
    /// 3σ of δt, s (with `time_shift_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_shift_sigma3_s: Option<f64>,
    /// The comparison with the consistent scalar fit of the same samples (the warning
    /// `vector_scalar_disagree` above 4σ).
    pub scalar_check: Option<ScalarCheck>,
    /// Names of the full parameter vector: the nine of (b, D), then `theta_1..3` (rad),
    /// `c_<channel>_1..3` and, with the time shift, `dt_s` (s).
    pub parameter_names: Vec<String>,
    /// Reported covariance of the full parameter vector (nT, rad, s).
    pub covariance_full: Vec<Vec<f64>>,
    /// Newey–West covariance of the full parameter vector.
    pub covariance_full_newey_west: Vec<Vec<f64>>,
    /// Every attitude history used, in the order of first use, with the samples each served
    /// (the newest upload giving an instant an attitude serves it).
    pub attitudes: Vec<AttitudeSpanUsed>,
    /// Samples of the window left out because they are farther than `max_attitude_gap_s`
    /// from every attitude record.
    pub excluded_attitude_gap: usize,
    /// The gap limit, s.
    pub max_attitude_gap_s: f64,
}

/// One attitude history of a vector version and the samples it served.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct AttitudeSpanUsed {
    /// Store id of the upload.
    pub id: i64,
    /// Its form: `aem` or `csv`.
    pub kind: AttitudeUploadKind,
    /// The reference frames its quaternions map from.
    pub frames: Vec<String>,
    /// OBJECT_NAME of an AEM, if any.
    pub object_name: Option<String>,
    /// SHA-256 (hex) of the uploaded text.
    pub sha256: String,
    /// The first sample instant it served.
    #[schema(value_type = String, format = DateTime)]
    pub first: Epoch,
    /// The last sample instant it served.
    #[schema(value_type = String, format = DateTime)]
    pub last: Epoch,
    /// How many samples it served.
    pub samples: usize,
}

/// The flight model of a version: the job's options, the index series used, the extra
/// parameters by name with σ and 3σ, the data selection and the full covariance.
///
/// `bias` of the version is b0, the bias at the `aux` channels' reference values; on board the
/// bias at channel values x is `b0 + Σ_j c_j (x_j − reference_j)` (`aux[j].bias_nt_per_unit`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct VersionModel {
    /// The options of the job, as submitted (or taken from its schedule).
    pub options: JobModel,
    /// The index series of `external` `index:NAME`, as read when the job ran.
    pub index: Option<IndexUsed>,
    /// Bias coefficients c_j of the `aux` channels (nT per channel unit, sensor axes), with
    /// their reference values and 3σ, in option order.
    pub aux: Vec<AuxEstimate>,
    /// Diagonal scale coefficients s_j of the `aux_scale` channels (per channel unit), in
    /// option order.
    pub aux_scale: Vec<AuxScaleEstimate>,
    /// The estimated external field: `scale` q of the index model or `vector_nt` (ECEF, nT)
    /// of the constant one, with 3σ.
    pub external: ExternalEstimate,
    /// Samples used and excluded by the latitude cut and the mask.
    pub selection: Selection,
    /// The parameters beyond the nine of (b, D), by name (`c_<channel>_1..3`,
    /// `s_<channel>_1..3`, `e_1..3` or `q`), with σ and 3σ from `covariance_full`.
    pub parameters: Vec<NamedParameter>,
    /// Names of the full parameter vector: the nine of (b, D), then the extra ones.
    pub parameter_names: Vec<String>,
    /// Reported covariance of the full parameter vector (the (b, D) block is `covariance`).
    pub covariance_full: Vec<Vec<f64>>,
    /// Newey–West covariance of the full parameter vector.
    pub covariance_full_newey_west: Vec<Vec<f64>>,
}

/// The index series a version's external field was computed with.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct IndexUsed {
    /// The name it is stored under.
    pub name: String,
    /// Its value column in the uploaded CSV.
    pub value_column: String,
    /// SHA-256 (hex) of the uploaded CSV.
    pub sha256: String,
    /// First instant of the series.
    #[schema(value_type = String, format = DateTime)]
    pub start: Epoch,
    /// Last instant of the series.
    #[schema(value_type = String, format = DateTime)]
    pub end: Epoch,
}

/// One estimated parameter by name.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct NamedParameter {
    /// The parameter's name.
    pub name: String,
    /// The estimate (nT per channel unit for `c_…`, per channel unit for `s_…`, nT for `e_…`,
    /// dimensionless for `q`).
    pub value: f64,
    /// Its standard deviation, from the reported covariance.
    pub sigma: f64,
    /// 3σ.
    pub sigma3: f64,
}

/// The window of the job that computed a version.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
pub struct VersionWindow {
    /// Window start (inclusive).
    #[schema(value_type = String, format = DateTime)]
    pub start: Epoch,
    /// Window end (exclusive).
    #[schema(value_type = String, format = DateTime)]
    pub end: Epoch,
    /// First sample instant.
    #[schema(value_type = String, format = DateTime)]
    pub first_sample: Epoch,
    /// Last sample instant.
    #[schema(value_type = String, format = DateTime)]
    pub last_sample: Epoch,
    /// Samples in the window.
    pub samples: usize,
}

/// The ephemeris a version's reference field was computed along.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct EphemerisUsed {
    /// Store id of the upload.
    pub id: i64,
    /// Its form.
    pub kind: EphemerisKind,
    /// The frame stated with it (state-vector CSV), if any.
    pub frame: Option<Frame>,
    /// OBJECT_NAME or the TLE title, if any.
    pub object_name: Option<String>,
    /// SHA-256 (hex) of the uploaded text.
    pub sha256: String,
}

/// Where a version's Earth-orientation table came from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum EarthOrientationSource {
    /// Uploaded with `PUT /api/v1/earth-orientation` (the newest upload when the job ran).
    Upload,
    /// The file given at start-up (`serve --eop`).
    File,
}

/// The Earth-orientation table a version was computed with.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct EarthOrientationUsed {
    /// Upload or start-up file.
    pub source: EarthOrientationSource,
    /// The IERS format: `finals2000a` or `c04`.
    pub format: String,
    /// SHA-256 (hex) of the file's text.
    pub sha256: String,
    /// 0 h UTC of the table's first day.
    #[schema(value_type = String, format = DateTime)]
    pub first: Epoch,
    /// 0 h UTC of the table's last day.
    #[schema(value_type = String, format = DateTime)]
    pub last: Epoch,
}

/// One ephemeris of a version and the samples it served.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct EphemerisSpanUsed {
    /// The ephemeris.
    #[serde(flatten)]
    pub ephemeris: EphemerisUsed,
    /// The first sample instant it served.
    #[schema(value_type = String, format = DateTime)]
    pub first: Epoch,
    /// The last sample instant it served.
    #[schema(value_type = String, format = DateTime)]
    pub last: Epoch,
    /// How many samples it served.
    pub samples: usize,
}

/// Difference of a version to the version in force when it was computed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Difference {
    /// The version compared with.
    pub version: i64,
    /// Per parameter (by name): Δ = new − old and Δ/σ with σ = sqrt(σ_new² + σ_old²).
    pub parameters: BTreeMap<String, ParameterDifference>,
    /// The largest |Δ/σ| over the parameters both versions estimated.
    pub max_abs_sigma_units: f64,
}

/// One parameter's difference to the version in force.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct ParameterDifference {
    /// New minus old (nT for b, dimensionless for D).
    pub delta: f64,
    /// Δ/σ (0 when neither version estimated the parameter).
    pub sigma_units: f64,
}

/// The nine parameters of (b, D) in order: b1, b2, b3, D11, D22, D33, D12, D13, D23.
fn nine(bias: &[f64; 3], d: &[[f64; 3]; 3]) -> [f64; 9] {
    [
        bias[0], bias[1], bias[2], d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2],
    ]
}

/// The largest |Δ/σ| between two parameter sets (nine values and their 3σ each, in the
/// parameter order), σ = sqrt(σ_a² + σ_b²), over the parameters where σ > 0; `None` when there
/// is none. The same measure as [`Difference::max_abs_sigma_units`].
pub fn largest_sigma_units(
    a: &[f64; 9],
    a_sigma3: &[f64; 9],
    b: &[f64; 9],
    b_sigma3: &[f64; 9],
) -> Option<f64> {
    let mut largest: Option<f64> = None;
    for i in 0..9 {
        let (sa, sb) = (a_sigma3[i] / 3.0, b_sigma3[i] / 3.0);
        let sigma = (sa * sa + sb * sb).sqrt();
        if sigma > 0.0 {
            let units = ((a[i] - b[i]) / sigma).abs();
            largest = Some(largest.map_or(units, |m| m.max(units)));
        }
    }
    largest
}

/// What the summary form of the version list reads of a stored document: the members the
/// console's sensor page shows (the rest of the document is skipped unparsed).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct VersionDigest {
    /// The estimator used.
    pub method: Method,
    /// The fit kind.
    pub fit: Fit,
    /// Bias b, nT, sensor frame.
    pub bias: [f64; 3],
    /// Symmetric D, dimensionless.
    pub d: [[f64; 3]; 3],
    /// 3σ bounds of the nine parameters (zeros where not estimated).
    pub sigma3: [f64; 9],
    /// Samples given, used and rejected.
    pub samples: SampleCounts,
    /// The warnings.
    pub warnings: Vec<Warning>,
    /// The job's window.
    pub window: VersionWindow,
    /// Present for a flight-model version (its content is not read).
    #[serde(default)]
    pub model: Option<serde::de::IgnoredAny>,
}

impl VersionDigest {
    /// The nine parameters in order: b1, b2, b3, D11, D22, D33, D12, D13, D23.
    pub fn parameters(&self) -> [f64; 9] {
        nine(&self.bias, &self.d)
    }

    /// Reads the digest of a stored document; a missing or mistyped member is an error
    /// naming it.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}

impl StoredVersion {
    /// The nine parameters in order: b1, b2, b3, D11, D22, D33, D12, D13, D23.
    pub fn parameters(&self) -> [f64; 9] {
        nine(&self.bias, &self.d)
    }

    /// Reads a stored document; a missing or mistyped member is an error naming it.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// The document as stored.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string(self)
    }
}
