//! The flight-model options of a job or a schedule: what `POST /jobs` and `POST /schedules`
//! take as `model`, what their `model` column stores (JSON) and what a version records.
//!
//! They map one to one onto the core's [`ModelOptions`]; the external model names its index
//! series (`index:NAME`, a series stored with `POST /api/v1/indices/{name}`), which the job
//! reads when it runs.

use std::fmt;
use std::str::FromStr;

use super::StoreError;
use crate::calibration::flight::{AuxTerm, ExternalModel, ModelOptions};

/// The longest channel or index name, characters.
pub const MAX_MODEL_NAME_CHARS: usize = 64;

/// The flight-model options (every member optional; `{}` is the 9-parameter model with the
/// flight diagnostics).
#[derive(
    Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(deny_unknown_fields)]
pub struct JobModel {
    /// Channels of the bias model, each with its reference value: b(x) = b0 + Σ c_j (x_j − ref_j).
    #[serde(default)]
    pub aux: Vec<AuxSpec>,
    /// Channels of the diagonal scale model (reference: that of the same channel in `aux`,
    /// else 0).
    #[serde(default)]
    pub aux_scale: Vec<String>,
    /// The external field: `none` (default), `constant` (a constant ECEF vector, three
    /// parameters, nT) or `index:NAME` (q · I(t) along the dipole axis, I the stored index
    /// series NAME interpolated to the samples, one scale q).
    #[serde(default)]
    #[schema(value_type = String, pattern = "^(none|constant|index:[A-Za-z0-9][A-Za-z0-9._-]{0,63})$", example = "index:dst")]
    pub external: ExternalSpec,
    /// Keep only samples with |dipole latitude| at most this, deg (0 < x ≤ 90); the dipole is
    /// IGRF-14's degree-1 terms.
    #[serde(default)]
    #[schema(exclusive_minimum = 0, maximum = 90, example = 55)]
    pub max_magnetic_latitude_deg: Option<f64>,
    /// Exclude samples where this channel is non-zero (e.g. magnetorquers on).
    #[serde(default)]
    pub mask_channel: Option<String>,
}

/// One channel of the bias model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AuxSpec {
    /// The channel name (as in the telemetry).
    #[schema(example = "temp_c")]
    pub name: String,
    /// The channel value at which b0 holds, channel unit (default 0).
    #[serde(default)]
    #[schema(example = 20)]
    pub reference: f64,
}

/// The external-field model of [`JobModel`], written `none`, `constant` or `index:NAME`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ExternalSpec {
    /// No external field.
    #[default]
    None,
    /// A constant ECEF vector.
    Constant,
    /// Driven by the stored index series of this name.
    Index(String),
}

impl ExternalSpec {
    /// The name of the index series, for `index:NAME`.
    pub fn index(&self) -> Option<&str> {
        match self {
            ExternalSpec::Index(name) => Some(name),
            _ => None,
        }
    }
}

impl fmt::Display for ExternalSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExternalSpec::None => f.write_str("none"),
            ExternalSpec::Constant => f.write_str("constant"),
            ExternalSpec::Index(name) => write!(f, "index:{name}"),
        }
    }
}

/// Whether `name` is a slug: 1 to 64 letters, digits, `.`, `_`, `-`, starting with a letter
/// or digit (the rule of the service's ids, and of index names).
pub fn is_slug(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_MODEL_NAME_CHARS
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
        && name.as_bytes()[0].is_ascii_alphanumeric()
}

impl FromStr for ExternalSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(ExternalSpec::None),
            "constant" => Ok(ExternalSpec::Constant),
            other => match other.strip_prefix("index:") {
                Some(name) if is_slug(name) => Ok(ExternalSpec::Index(name.to_string())),
                Some(name) => Err(format!(
                    "index name {name:?}: use 1 to 64 letters, digits, '.', '_' or '-', starting with a letter or digit"
                )),
                None => Err(format!(
                    "{other:?}: expected \"none\", \"constant\" or \"index:NAME\""
                )),
            },
        }
    }
}

impl serde::Serialize for ExternalSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for ExternalSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

impl JobModel {
    /// Checks the options; the error names the member (`model.…`). Channel names are not
    /// checked against the telemetry here (it may arrive later): the job does that.
    pub fn check(&self) -> Result<(), String> {
        let name_ok = |what: &str, name: &str| -> Result<(), String> {
            let n = name.chars().count();
            if name.trim().is_empty() || n > MAX_MODEL_NAME_CHARS {
                return Err(format!(
                    "model.{what}: channel name {name:?} must be 1 to {MAX_MODEL_NAME_CHARS} characters"
                ));
            }
            Ok(())
        };
        for (i, a) in self.aux.iter().enumerate() {
            name_ok("aux", &a.name)?;
            if !a.reference.is_finite() {
                return Err(format!("model.aux[{i}].reference must be finite"));
            }
            if self.aux[..i].iter().any(|b| b.name == a.name) {
                return Err(format!("model.aux: channel {:?} is listed twice", a.name));
            }
        }
        for (i, s) in self.aux_scale.iter().enumerate() {
            name_ok("aux_scale", s)?;
            if self.aux_scale[..i].contains(s) {
                return Err(format!("model.aux_scale: channel {s:?} is listed twice"));
            }
        }
        if let Some(m) = &self.mask_channel {
            name_ok("mask_channel", m)?;
        }
        if let Some(x) = self.max_magnetic_latitude_deg
            && !(x > 0.0 && x <= 90.0)
        {
            return Err(format!(
                "model.max_magnetic_latitude_deg must be greater than 0 and at most 90 degrees, not {x}"
            ));
        }
        Ok(())
    }

    /// Checks that the options suit the vector fit, which takes `aux` channels only (the
    /// error names the first other member set).
    pub fn check_vector(&self) -> Result<(), String> {
        let other = if !self.aux_scale.is_empty() {
            Some("aux_scale")
        } else if self.external != ExternalSpec::None {
            Some("external")
        } else if self.max_magnetic_latitude_deg.is_some() {
            Some("max_magnetic_latitude_deg")
        } else if self.mask_channel.is_some() {
            Some("mask_channel")
        } else {
            None
        };
        match other {
            Some(member) => Err(format!(
                "model.{member}: the vector fit takes model.aux only (the magnetorquer couplings); {member} needs method consistent"
            )),
            None => Ok(()),
        }
    }

    /// The core's model options.
    pub fn options(&self) -> ModelOptions {
        ModelOptions {
            aux: self
                .aux
                .iter()
                .map(|a| AuxTerm {
                    name: a.name.clone(),
                    reference: a.reference,
                })
                .collect(),
            aux_scale: self.aux_scale.clone(),
            external: match self.external {
                ExternalSpec::None => ExternalModel::None,
                ExternalSpec::Constant => ExternalModel::Constant,
                ExternalSpec::Index(_) => ExternalModel::Index,
            },
            max_magnetic_latitude_deg: self.max_magnetic_latitude_deg,
            mask_channel: self.mask_channel.clone(),
        }
    }

    /// The channels the options read (bias, scale and mask channels, each once, in that order).
    pub fn channels(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for name in self
            .aux
            .iter()
            .map(|a| a.name.as_str())
            .chain(self.aux_scale.iter().map(String::as_str))
            .chain(self.mask_channel.as_deref())
        {
            if !out.contains(&name) {
                out.push(name);
            }
        }
        out
    }

    /// The stored form (JSON).
    pub(crate) fn to_column(&self) -> Result<String, StoreError> {
        serde_json::to_string(self).map_err(|e| StoreError::Corrupt(format!("model options: {e}")))
    }

    /// Reads the stored form (`None` for NULL).
    pub(crate) fn from_column(
        text: Option<String>,
        what: &str,
    ) -> Result<Option<Self>, StoreError> {
        text.map(|t| {
            serde_json::from_str(&t)
                .map_err(|e| StoreError::Corrupt(format!("{what} model options: {e}")))
        })
        .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_checks_and_round_trips() {
        let m: JobModel = serde_json::from_str(
            r#"{"aux":[{"name":"temp_c","reference":20}],"aux_scale":["temp_c"],"external":"index:dst","max_magnetic_latitude_deg":55,"mask_channel":"mtq_on"}"#,
        )
        .unwrap();
        assert_eq!(m.external.index(), Some("dst"));
        m.check().unwrap();
        assert_eq!(m.channels(), vec!["temp_c", "mtq_on"]);
        let o = m.options();
        assert_eq!(o.external, ExternalModel::Index);
        assert_eq!(o.aux[0].reference, 20.0);
        let back: JobModel = serde_json::from_str(&m.to_column().unwrap()).unwrap();
        assert_eq!(back, m);
        assert_eq!(serde_json::to_value(&m).unwrap()["external"], "index:dst");
        let e = serde_json::from_str::<JobModel>(r#"{"external":"index:"}"#).unwrap_err();
        assert!(e.to_string().contains("index name"), "{e}");
        assert!(serde_json::from_str::<JobModel>(r#"{"external":"ring"}"#).is_err());
        assert!(serde_json::from_str::<JobModel>(r#"{"extra":1}"#).is_err());
        let bad = JobModel {
            max_magnetic_latitude_deg: Some(95.0),
            ..JobModel::default()
        };
        assert!(
            bad.check()
                .unwrap_err()
                .contains("max_magnetic_latitude_deg")
        );
        let twice: JobModel =
            serde_json::from_str(r#"{"aux":[{"name":"t"},{"name":"t","reference":1}]}"#).unwrap();
        assert!(twice.check().unwrap_err().contains("twice"));
    }
}
