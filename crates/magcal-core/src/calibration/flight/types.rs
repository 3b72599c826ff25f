//! The inputs, options, result and errors of the flight calibration.

use crate::calibration::{Calibration, CalibrationError, Sample};

/// A named per-sample auxiliary channel (temperature in °C, a coil current in A, a mask flag).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Channel {
    /// The channel name (as in the telemetry).
    pub name: String,
    /// One value per sample, in the channel's unit.
    pub values: Vec<f64>,
}

/// Everything the flight calibration reads, per sample in time order (plain data).
///
/// Every per-sample vector, when present, has one entry per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FlightData {
    /// Raw B_k (nT, sensor frame) and the reference magnitude |R_k| (nT).
    pub samples: Vec<Sample>,
    /// Sample instants in seconds from any origin, non-decreasing (for the time diagnostics);
    /// empty: the sample index is used as time.
    pub time_s: Vec<f64>,
    /// Unit reference direction R̂_k (ECEF); needed by the external-field models.
    pub reference_direction: Option<Vec<[f64; 3]>>,
    /// Dipole latitude of the position, deg; needed by the latitude cut, used by the diagnostics.
    pub magnetic_latitude_deg: Option<Vec<f64>>,
    /// Auxiliary channels (modelled or not: every channel is seen by the diagnostics).
    pub channels: Vec<Channel>,
    /// The index I(t_k) interpolated to the samples, nT; needed by [`ExternalModel::Index`].
    pub index_nt: Option<Vec<f64>>,
    /// Unit dipole axis ẑ_dip (ECEF, see [`super::dipole_axis_ecef`]); needed by
    /// [`ExternalModel::Index`].
    pub dipole_axis: Option<[f64; 3]>,
}

impl FlightData {
    /// Every `stride`-th sample of `range` (all per-sample series sliced alike).
    pub fn slice(&self, range: std::ops::Range<usize>, stride: usize) -> FlightData {
        fn pick<T: Copy>(v: &[T], range: &std::ops::Range<usize>, stride: usize) -> Vec<T> {
            v.get(range.clone())
                .unwrap_or(&[])
                .iter()
                .step_by(stride.max(1))
                .copied()
                .collect()
        }
        FlightData {
            samples: pick(&self.samples, &range, stride),
            time_s: pick(&self.time_s, &range, stride),
            reference_direction: self
                .reference_direction
                .as_ref()
                .map(|v| pick(v, &range, stride)),
            magnetic_latitude_deg: self
                .magnetic_latitude_deg
                .as_ref()
                .map(|v| pick(v, &range, stride)),
            channels: self
                .channels
                .iter()
                .map(|c| Channel {
                    name: c.name.clone(),
                    values: pick(&c.values, &range, stride),
                })
                .collect(),
            index_nt: self.index_nt.as_ref().map(|v| pick(v, &range, stride)),
            dipole_axis: self.dipole_axis,
        }
    }
}

/// One channel of the bias model: b(x) gains c_j (x_j − reference).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AuxTerm {
    /// The channel name.
    pub name: String,
    /// The reference value x_j,ref (channel unit) at which b0 holds (default 0).
    #[serde(default)]
    pub reference: f64,
}

/// The external-field model.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum ExternalModel {
    /// No external field.
    #[default]
    None,
    /// A constant ECEF vector e (three parameters, nT).
    Constant,
    /// e_k = q · I(t_k) · ẑ_dip with one scale q (dimensionless).
    Index,
}

impl ExternalModel {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            ExternalModel::None => "none",
            ExternalModel::Constant => "constant",
            ExternalModel::Index => "index",
        }
    }
}

/// The model options of a flight calibration.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ModelOptions {
    /// Channels of the bias model, each with its reference value.
    #[serde(default)]
    pub aux: Vec<AuxTerm>,
    /// Channels of the diagonal scale model (reference: that of the same channel in `aux`,
    /// else 0).
    #[serde(default)]
    pub aux_scale: Vec<String>,
    /// The external-field model (default none).
    #[serde(default)]
    pub external: ExternalModel,
    /// Keep only samples with |dipole latitude| ≤ this, deg.
    #[serde(default)]
    pub max_magnetic_latitude_deg: Option<f64>,
    /// Exclude samples where this channel is non-zero.
    #[serde(default)]
    pub mask_channel: Option<String>,
}

impl ModelOptions {
    /// Whether any term beyond the 9-parameter model or any selection is asked for.
    pub fn is_plain(&self) -> bool {
        self.aux.is_empty()
            && self.aux_scale.is_empty()
            && self.external == ExternalModel::None
            && self.max_magnetic_latitude_deg.is_none()
            && self.mask_channel.is_none()
    }
}

/// An estimated bias coefficient of one channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuxEstimate {
    /// The channel.
    pub name: String,
    /// Its reference value.
    pub reference: f64,
    /// c_j, nT per channel unit, sensor axes.
    pub bias_nt_per_unit: [f64; 3],
    /// 3σ of c_j.
    pub sigma3: [f64; 3],
}

/// An estimated diagonal scale coefficient of one channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuxScaleEstimate {
    /// The channel.
    pub name: String,
    /// Its reference value.
    pub reference: f64,
    /// s_j: change of D11, D22, D33 per channel unit.
    pub scale_per_unit: [f64; 3],
    /// 3σ of s_j.
    pub sigma3: [f64; 3],
}

/// 3σ of the external-field parameters: one number for the index scale, three for a vector.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(untagged)]
pub enum ExternalSigma3 {
    /// 3σ of q.
    Scale(f64),
    /// 3σ of e, nT.
    Vector([f64; 3]),
}

/// The estimated external field.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ExternalEstimate {
    /// The model.
    pub model: ExternalModel,
    /// q of the index model.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// e of the constant model, ECEF, nT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vector_nt: Option<[f64; 3]>,
    /// 3σ of the estimate (absent for `none`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma3: Option<ExternalSigma3>,
}

/// Which samples the data selection kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Selection {
    /// Samples that passed the selection (before outlier rejection).
    pub used: usize,
    /// Samples excluded by the magnetic-latitude cut.
    pub excluded_latitude: usize,
    /// Samples excluded by the mask channel (not counted again when also above the latitude).
    pub excluded_mask: usize,
}

/// A flight calibration: the 9-parameter result (with its diagnostics and warnings) plus the
/// extra parameters, the selection and the full covariance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlightCalibration {
    /// (b, D) in the 9-parameter layout (b = b0 at the reference values), covariance, sigma3,
    /// diagnostics and warnings, as for [`crate::calibration::calibrate`].
    #[serde(flatten)]
    pub calibration: Calibration,
    /// Bias coefficients of the `aux` channels, in option order.
    pub aux: Vec<AuxEstimate>,
    /// Scale coefficients of the `aux_scale` channels, in option order.
    pub aux_scale: Vec<AuxScaleEstimate>,
    /// The external field.
    pub external: ExternalEstimate,
    /// The data selection.
    pub selection: Selection,
    /// Names of the full parameter vector: the nine of (b, D) (estimated or not), then
    /// `c_<channel>_1..3`, `s_<channel>_1..3`, `e_1..3` or `q`.
    pub parameter_names: Vec<String>,
    /// The reported covariance of the full parameter vector (caller units; the (b, D) block
    /// is `covariance`).
    pub covariance_full: Vec<Vec<f64>>,
    /// The Newey–West covariance of the full parameter vector.
    pub covariance_full_newey_west: Vec<Vec<f64>>,
}

impl FlightCalibration {
    /// The full parameter vector in the order of `parameter_names` (caller units).
    pub fn parameters_full(&self) -> Vec<f64> {
        let mut p = self.calibration.parameters().to_vec();
        for a in &self.aux {
            p.extend(a.bias_nt_per_unit);
        }
        for s in &self.aux_scale {
            p.extend(s.scale_per_unit);
        }
        match self.external.model {
            ExternalModel::None => {}
            ExternalModel::Constant => p.extend(self.external.vector_nt.unwrap_or([0.0; 3])),
            ExternalModel::Index => p.push(self.external.scale.unwrap_or(0.0)),
        }
        p
    }
}

/// Why a flight calibration cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    /// The underlying estimation failed.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// An option names a channel the data do not have.
    #[error("channel {name:?} is not in the data (needed by {option})")]
    MissingChannel {
        /// The channel.
        name: String,
        /// The option that needs it.
        option: &'static str,
    },
    /// An input an option needs is absent.
    #[error("{what} is needed by {option} but not in the data")]
    MissingInput {
        /// What is missing (e.g. "the reference direction").
        what: &'static str,
        /// The option that needs it.
        option: &'static str,
    },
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
        /// Which input (a channel name, "index", "reference direction", …).
        what: String,
        /// 0-based sample index.
        index: usize,
    },
    /// A modelled channel does not vary over the selected samples.
    #[error(
        "channel {name:?} is constant over the selected samples: its coefficient cannot be estimated (drop it from {option})"
    )]
    ConstantChannel {
        /// The channel.
        name: String,
        /// The option that models it.
        option: &'static str,
    },
    /// Two modelled channels are (nearly) collinear.
    #[error(
        "channels {first:?} and {second:?} are collinear over the selected samples (correlation {correlation:.6}): their coefficients cannot be told apart; model only one"
    )]
    CollinearChannels {
        /// The first channel.
        first: String,
        /// The second channel.
        second: String,
        /// Their correlation.
        correlation: f64,
    },
    /// A modelled channel is (nearly) collinear with |R| (or the index with a constant).
    #[error(
        "{name:?} is collinear with {with} over the selected samples (correlation {correlation:.6}): its coefficient is not identifiable"
    )]
    CollinearWith {
        /// The channel (or "index").
        name: String,
        /// What it is collinear with.
        with: &'static str,
        /// The correlation.
        correlation: f64,
    },
    /// The index series does not cover a sample instant.
    #[error("index {index:?} does not cover {time} (it spans {span})")]
    IndexNotCovering {
        /// The index name.
        index: String,
        /// The first instant not covered.
        time: String,
        /// The span of the series.
        span: String,
    },
    /// An option value is out of range.
    #[error("invalid option {option}: {reason}")]
    InvalidOption {
        /// The option.
        option: &'static str,
        /// What is wrong.
        reason: String,
    },
}
