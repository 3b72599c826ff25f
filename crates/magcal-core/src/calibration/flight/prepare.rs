//! Validation, data selection, identifiability checks and scaling of the flight problem.

use crate::calibration::diagnostics::correlation;
use crate::calibration::quality::{Warning, WarningCode};
use crate::calibration::{CalibrationError, Fit};

use rayon::prelude::*;

use super::model::Prepared;
use super::types::{ExternalModel, FlightData, FlightError, ModelOptions, Selection};

/// |correlation| above which two modelled quantities are collinear (an error).
const COLLINEAR: f64 = 0.9999;
/// |correlation| above which they are weakly identified (a warning).
const NEARLY_COLLINEAR: f64 = 0.99;

fn check_len(what: &str, found: usize, samples: usize) -> Result<(), FlightError> {
    if found != samples {
        return Err(FlightError::LengthMismatch {
            what: what.to_string(),
            found,
            samples,
        });
    }
    Ok(())
}

fn check_finite<'a>(what: &str, values: impl Iterator<Item = &'a f64>) -> Result<(), FlightError> {
    for (index, v) in values.enumerate() {
        if !v.is_finite() {
            return Err(FlightError::NonFinite {
                what: what.to_string(),
                index,
            });
        }
    }
    Ok(())
}

/// Looks a channel up by name.
pub(crate) fn channel<'a>(data: &'a FlightData, name: &str) -> Option<&'a [f64]> {
    data.channels
        .iter()
        .find(|c| c.name == name)
        .map(|c| c.values.as_slice())
}

pub(crate) fn validate(data: &FlightData, model: &ModelOptions) -> Result<(), FlightError> {
    let n = data.samples.len();
    for (index, s) in data.samples.iter().enumerate() {
        if s.measured.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::InvalidSample {
                index,
                reason: "measured vector is not finite".into(),
            }
            .into());
        }
        if !(s.reference_magnitude > 0.0 && s.reference_magnitude.is_finite()) {
            return Err(CalibrationError::InvalidSample {
                index,
                reason: format!(
                    "reference magnitude must be positive and finite, got {}",
                    s.reference_magnitude
                ),
            }
            .into());
        }
    }
    if !data.time_s.is_empty() {
        check_len("time", data.time_s.len(), n)?;
        check_finite("time", data.time_s.iter())?;
    }
    if let Some(r) = &data.reference_direction {
        check_len("reference direction", r.len(), n)?;
        check_finite("reference direction", r.iter().flatten())
            .map_err(|_| first_bad_vector("reference direction", r))?;
    }
    if let Some(l) = &data.magnetic_latitude_deg {
        check_len("magnetic latitude", l.len(), n)?;
        check_finite("magnetic latitude", l.iter())?;
    }
    if let Some(i) = &data.index_nt {
        check_len("index", i.len(), n)?;
        check_finite("index", i.iter())?;
    }
    for c in &data.channels {
        check_len(&format!("channel {:?}", c.name), c.values.len(), n)?;
        check_finite(&c.name, c.values.iter())?;
    }
    let mut seen = Vec::new();
    for a in &model.aux {
        if seen.contains(&a.name.as_str()) {
            return Err(FlightError::InvalidOption {
                option: "aux",
                reason: format!("channel {:?} listed twice", a.name),
            });
        }
        seen.push(&a.name);
        if !a.reference.is_finite() {
            return Err(FlightError::InvalidOption {
                option: "aux",
                reason: format!("reference of {:?} is not finite", a.name),
            });
        }
        channel(data, &a.name).ok_or_else(|| FlightError::MissingChannel {
            name: a.name.clone(),
            option: "aux",
        })?;
    }
    for (i, name) in model.aux_scale.iter().enumerate() {
        if model.aux_scale[..i].contains(name) {
            return Err(FlightError::InvalidOption {
                option: "aux_scale",
                reason: format!("channel {name:?} listed twice"),
            });
        }
        channel(data, name).ok_or_else(|| FlightError::MissingChannel {
            name: name.clone(),
            option: "aux_scale",
        })?;
    }
    if let Some(name) = &model.mask_channel {
        channel(data, name).ok_or_else(|| FlightError::MissingChannel {
            name: name.clone(),
            option: "mask_channel",
        })?;
    }
    if let Some(max) = model.max_magnetic_latitude_deg {
        if !(max > 0.0 && max <= 90.0) {
            return Err(FlightError::InvalidOption {
                option: "max_magnetic_latitude_deg",
                reason: format!("must be in (0, 90], got {max}"),
            });
        }
        if data.magnetic_latitude_deg.is_none() {
            return Err(FlightError::MissingInput {
                what: "the magnetic latitude (a position)",
                option: "max_magnetic_latitude_deg",
            });
        }
    }
    match model.external {
        ExternalModel::None => {}
        ExternalModel::Constant | ExternalModel::Index => {
            let option = if model.external == ExternalModel::Constant {
                "external constant"
            } else {
                "external index"
            };
            if data.reference_direction.is_none() {
                return Err(FlightError::MissingInput {
                    what: "the reference direction (rx_nt, ry_nt, rz_nt)",
                    option,
                });
            }
            if model.external == ExternalModel::Index {
                if data.index_nt.is_none() {
                    return Err(FlightError::MissingInput {
                        what: "the index series",
                        option,
                    });
                }
                match data.dipole_axis {
                    Some(z) if z.iter().all(|v| v.is_finite()) => {}
                    _ => {
                        return Err(FlightError::MissingInput {
                            what: "a finite dipole axis",
                            option,
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

fn first_bad_vector(what: &str, v: &[[f64; 3]]) -> FlightError {
    let index = v
        .iter()
        .position(|x| x.iter().any(|c| !c.is_finite()))
        .unwrap_or(0);
    FlightError::NonFinite {
        what: what.to_string(),
        index,
    }
}

fn std_dev(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Validates, selects and scales; returns the problem, the selection counts and the
/// identifiability warnings.
pub(crate) fn prepare(
    data: &FlightData,
    model: &ModelOptions,
    fit: Fit,
) -> Result<(Prepared, Selection, Vec<Warning>), FlightError> {
    validate(data, model)?;
    let mut selection = Selection {
        used: 0,
        excluded_latitude: 0,
        excluded_mask: 0,
    };
    let mask = model.mask_channel.as_deref().and_then(|m| channel(data, m));
    let mut original = Vec::with_capacity(data.samples.len());
    for k in 0..data.samples.len() {
        if let (Some(max), Some(lat)) = (
            model.max_magnetic_latitude_deg,
            data.magnetic_latitude_deg.as_ref(),
        ) && lat[k].abs() > max
        {
            selection.excluded_latitude += 1;
            continue;
        }
        if mask.is_some_and(|m| m[k] != 0.0) {
            selection.excluded_mask += 1;
            continue;
        }
        original.push(k);
    }
    selection.used = original.len();
    if original.is_empty() {
        return Err(CalibrationError::TooFewSamples {
            samples: 0,
            parameters: fit.parameter_count(),
        }
        .into());
    }
    let mean_r2 = original
        .iter()
        .map(|&k| data.samples[k].reference_magnitude.powi(2))
        .sum::<f64>()
        / original.len() as f64;
    let h0 = mean_r2.sqrt();
    let inv = 1.0 / h0;
    let pick = |values: &[f64], reference: f64| -> Vec<f64> {
        original.iter().map(|&k| values[k] - reference).collect()
    };
    let reference_of = |name: &str| {
        model
            .aux
            .iter()
            .find(|a| a.name == name)
            .map_or(0.0, |a| a.reference)
    };
    // Validated above: every modelled channel exists.
    let values = |name: &str| channel(data, name).unwrap_or(&[]);
    let aux: Vec<Vec<f64>> = model
        .aux
        .iter()
        .map(|a| pick(values(&a.name), a.reference))
        .collect();
    let scale: Vec<Vec<f64>> = model
        .aux_scale
        .iter()
        .map(|name| pick(values(name), reference_of(name)))
        .collect();
    // The scaled copies are written in parallel: at 10⁶ samples they are 32 MB of fresh
    // memory, whose first touch is most of their cost.
    let r: Vec<f64> = original
        .par_iter()
        .map(|&k| data.samples[k].reference_magnitude * inv)
        .collect();
    let mut warnings = Vec::new();
    identifiability(model, &aux, &scale, &r, &mut warnings)?;
    let rhat_all = data.reference_direction.as_deref().unwrap_or(&[]);
    let rhat = match model.external {
        ExternalModel::Constant => original.iter().map(|&k| unit(&rhat_all[k])).collect(),
        _ => Vec::new(),
    };
    let ext: Vec<f64> = match (model.external, &data.index_nt, data.dipole_axis) {
        (ExternalModel::Index, Some(index), Some(z)) => original
            .iter()
            .map(|&k| {
                let u = unit(&rhat_all[k]);
                index[k] * inv * (u[0] * z[0] + u[1] * z[1] + u[2] * z[2])
            })
            .collect(),
        _ => Vec::new(),
    };
    if model.external == ExternalModel::Index {
        let (mean, sd) = std_dev(&ext);
        if !(sd > 1e-9 * mean.abs()) || sd == 0.0 {
            return Err(FlightError::ConstantChannel {
                name: "index".into(),
                option: "external index",
            });
        }
    }
    let prep = Prepared {
        b: original
            .par_iter()
            .map(|&k| data.samples[k].measured.map(|v| v * inv))
            .collect(),
        original,
        r,
        rhat,
        ext,
        aux,
        scale,
        external: model.external,
        base: fit.parameter_count(),
        h0,
    };
    Ok((prep, selection, warnings))
}

fn unit(v: &[f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > 0.0 { v.map(|x| x / n) } else { [0.0; 3] }
}

fn identifiability(
    model: &ModelOptions,
    aux: &[Vec<f64>],
    scale: &[Vec<f64>],
    r: &[f64],
    warnings: &mut Vec<Warning>,
) -> Result<(), FlightError> {
    let mut terms: Vec<(&str, &'static str, &[f64])> = Vec::new();
    for (a, x) in model.aux.iter().zip(aux) {
        terms.push((&a.name, "aux", x));
    }
    for (name, x) in model.aux_scale.iter().zip(scale) {
        terms.push((name, "aux_scale", x));
    }
    for &(name, option, x) in &terms {
        let (mean, sd) = std_dev(x);
        if sd == 0.0 || sd <= 1e-9 * mean.abs() {
            return Err(FlightError::ConstantChannel {
                name: name.to_string(),
                option,
            });
        }
        let with_r = correlation(x, r);
        if with_r.abs() > COLLINEAR {
            return Err(FlightError::CollinearWith {
                name: name.to_string(),
                with: "|R|",
                correlation: with_r,
            });
        }
        if with_r.abs() > NEARLY_COLLINEAR {
            warnings.push(Warning::new(
                WarningCode::WeaklyIdentified,
                format!(
                    "channel {name:?} is nearly collinear with |R| (correlation {with_r:.4}): its coefficient and the scale factors are weakly separated"
                ),
            ));
        }
    }
    // Pairs within the bias model and within the scale model (a channel in both is fine).
    for list in [&terms[..model.aux.len()], &terms[model.aux.len()..]] {
        for (i, a) in list.iter().enumerate() {
            for b in &list[i + 1..] {
                let c = correlation(a.2, b.2);
                if c.abs() > COLLINEAR {
                    return Err(FlightError::CollinearChannels {
                        first: a.0.to_string(),
                        second: b.0.to_string(),
                        correlation: c,
                    });
                }
                if c.abs() > NEARLY_COLLINEAR {
                    warnings.push(Warning::new(
                        WarningCode::WeaklyIdentified,
                        format!(
                            "channels {:?} and {:?} are nearly collinear (correlation {c:.4}): their coefficients are weakly separated",
                            a.0, b.0
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}
