//! The vector fit of a job (method `vector`): the samples that have a body-frame reference
//! ([`super::attitude::stitched_body`]), with the model's `aux` channels, assembled into the
//! core's [`VectorData`] and fitted with [`calibrate_vector`].
//!
//! The residual series stored with the version is that of its (b, D) on the samples used
//! (as for the flight model, [`super::residuals`]): |(I + D) E − b| − |R|, which the rotation
//! does not change. Beside it, [`axis_series`]: the residual along each body axis
//! ([`VectorCalibration::body_residual`]) on the samples the fit used (its outliers left out),
//! binned by time ([`crate::calibration::axis_residuals`]).

use crate::calibration::axis_residuals::AxisAccumulator;
use crate::calibration::flight::Channel;
use crate::calibration::vector::reference_rate;
use crate::calibration::{
    Noise, Options, Sample, VectorCalibration, VectorData, VectorError, VectorOptions,
    VectorSample, calibrate_vector,
};
use crate::store::JobModel;
use crate::time::Epoch;

use super::attitude::BodyField;

/// The input of a vector job's fit: the samples with attitude, and what the residual series
/// needs of them.
pub(super) struct Prepared {
    /// The fit's input.
    pub data: VectorData,
    /// The fit's model options (the job model's `aux` channels).
    pub options: VectorOptions,
    /// Instants of the samples used.
    pub times: Vec<Epoch>,
    /// The samples used: measured B and |R|, nT.
    pub samples: Vec<Sample>,
    /// Dipole latitude of the samples used, deg.
    pub latitudes: Vec<f32>,
}

/// The samples of the window (`samples[k]` at `times[k]`, dipole latitude `latitudes[k]`,
/// channel values `channels[c].values[k]`) that have a body-frame reference in `body`; with
/// `time_shift`, the fit estimates the time shift of the time tags (and gets the samples'
/// instants, in seconds from the first one used).
pub(super) fn prepare(
    samples: &[Sample],
    times: &[Epoch],
    latitudes: &[f32],
    channels: &[Channel],
    body: &BodyField,
    (model, time_shift): (Option<&JobModel>, bool),
) -> Result<Prepared, String> {
    let n = samples.len();
    if times.len() != n || latitudes.len() != n || body.field_body_nt.len() != n {
        return Err(format!(
            "internal error: {n} samples, {} instants, {} latitudes, {} body references",
            times.len(),
            latitudes.len(),
            body.field_body_nt.len()
        ));
    }
    let options = VectorOptions {
        aux: model.map(|m| m.options().aux).unwrap_or_default(),
        time_shift,
    };
    let kept: Vec<usize> = (0..n)
        .filter(|&k| body.field_body_nt[k].is_some())
        .collect();
    let mut vector_samples = Vec::with_capacity(kept.len());
    for &k in &kept {
        if let Some(reference_body) = body.field_body_nt[k] {
            vector_samples.push(VectorSample {
                measured: samples[k].measured,
                reference_body,
            });
        }
    }
    let channels = channels
        .iter()
        .filter(|c| options.aux.iter().any(|a| a.name == c.name))
        .map(|c| {
            if c.values.len() != n {
                return Err(format!(
                    "internal error: channel {:?} has {} values for {n} samples",
                    c.name,
                    c.values.len()
                ));
            }
            Ok(Channel {
                name: c.name.clone(),
                values: kept.iter().map(|&k| c.values[k]).collect(),
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    let time_s = match (time_shift, kept.first()) {
        (true, Some(&k0)) => kept
            .iter()
            .map(|&k| times[k].seconds_since(times[k0]))
            .collect(),
        _ => Vec::new(),
    };
    Ok(Prepared {
        data: VectorData {
            samples: vector_samples,
            time_s,
            channels,
        },
        options,
        times: kept.iter().map(|&k| times[k]).collect(),
        samples: kept.iter().map(|&k| samples[k]).collect(),
        latitudes: kept.iter().map(|&k| latitudes[k]).collect(),
    })
}

/// Runs the vector fit of `prepared`.
pub(super) fn fit(
    prepared: &Prepared,
    noise: Noise<'_>,
    options: &Options,
) -> Result<VectorCalibration, String> {
    calibrate_vector(&prepared.data, noise, options, &prepared.options).map_err(|e| match e {
        VectorError::TimeNotIncreasing { index } => format!(
            "vector fit: two samples at {} (the time shift needs increasing time tags)",
            prepared
                .times
                .get(index)
                .map_or_else(|| format!("sample {index}"), ToString::to_string)
        ),
        e => format!("vector fit: {e}"),
    })
}

/// The stored form of the per-axis residual series of `result` over the samples of
/// `prepared` that the fit used (its rejected outliers left out: the RMS of each axis over the
/// series is then the version's `residual_rms_nt`); `None` (logged) when there are none.
pub(super) fn axis_series(prepared: &Prepared, result: &VectorCalibration) -> Option<Vec<u8>> {
    let data = &prepared.data;
    let n = data.samples.len();
    let (Some(first), Some(last)) = (prepared.times.first(), prepared.times.last()) else {
        return None;
    };
    if prepared.times.len() != n {
        tracing::warn!(
            samples = n,
            times = prepared.times.len(),
            "per-axis residual series not computed: the inputs do not line up"
        );
        return None;
    }
    let mut used = vec![true; n];
    for &k in &result.calibration.rejected_indices {
        if let Some(u) = used.get_mut(k) {
            *u = false;
        }
    }
    // The channels in the order of the estimates.
    let channels: Vec<Option<&Channel>> = result
        .aux
        .iter()
        .map(|a| data.channels.iter().find(|c| c.name == a.name))
        .collect();
    let rates = if result.time_shift_s.is_some() && data.time_s.len() == n {
        let body: Vec<[f64; 3]> = data.samples.iter().map(|s| s.reference_body).collect();
        reference_rate(&body, &data.time_s)
    } else {
        Vec::new()
    };
    let mut acc = AxisAccumulator::new(first.unix_ns(), last.unix_ns());
    let mut aux = vec![0.0; channels.len()];
    for (k, s) in data.samples.iter().enumerate() {
        if !used[k] {
            continue;
        }
        for (value, (c, term)) in aux.iter_mut().zip(channels.iter().zip(&result.aux)) {
            *value = c
                .and_then(|c| c.values.get(k).copied())
                .unwrap_or(term.reference);
        }
        let rate = rates.get(k).copied().unwrap_or([0.0; 3]);
        let r = result.body_residual(&s.measured, &s.reference_body, &rate, &aux);
        acc.push(prepared.times[k].unix_ns(), r);
    }
    let series = acc.finish();
    if series.skipped > 0 {
        tracing::warn!(
            skipped = series.skipped,
            "per-axis residual series: samples with a value that is not finite left out"
        );
    }
    Some(series.to_bytes())
}
