//! The flight model of a job: the inputs it needs beyond the 9-parameter model, read from the
//! store (the index series, the telemetry channels) and derived from the ephemeris (the
//! reference direction R̂ and the dipole latitude of the position), assembled into the core's
//! [`FlightData`].

use crate::calibration::Sample;
use crate::calibration::flight::{Channel, FlightData, IndexSeries};
use crate::reference::track::TrackPoint;
use crate::store::{IndexRecord, Job, JobModel, Store, StoreError};
use crate::time::Epoch;

use super::pipeline::Stop;

/// What the reference stage gives a flight job, per sample: R̂ (ECEF) and the dipole latitude
/// (deg), with the dipole axis (ECEF, at the first sample).
pub(super) struct Geometry {
    /// Unit reference direction, ECEF.
    pub directions: Vec<[f64; 3]>,
    /// Dipole latitude of the position, deg.
    pub latitudes: Vec<f64>,
    /// The unit dipole axis of IGRF-14 at the first sample, ECEF.
    pub axis: [f64; 3],
}

impl Geometry {
    /// Room for `samples` samples, with the unit dipole axis `axis` (ECEF, IGRF-14 at the
    /// first sample: [`super::residuals::Latitudes::axis`]).
    pub(super) fn new(axis: [f64; 3], samples: usize) -> Self {
        Self {
            directions: vec![[0.0; 3]; samples],
            latitudes: vec![0.0; samples],
            axis,
        }
    }

    /// Sets sample `k`'s R̂ from its reference point and its dipole latitude `latitude_deg`
    /// (computed once, by [`super::residuals::Latitudes::set`]).
    pub(super) fn set(&mut self, k: usize, point: &TrackPoint, latitude_deg: f64) {
        let m = point.magnitude_nt().max(f64::MIN_POSITIVE);
        if let Some(d) = self.directions.get_mut(k) {
            *d = point.field_ecef_nt.map(|v| v / m);
        }
        if let Some(l) = self.latitudes.get_mut(k) {
            *l = latitude_deg;
        }
    }
}

/// The index series of the model's `index:NAME`, read as stored now (`None` without one); a
/// series deleted since submission fails the job naming it.
pub(super) async fn load_index(
    store: &Store,
    model: &JobModel,
) -> Result<Option<(IndexRecord, IndexSeries)>, Stop> {
    let Some(name) = model.external.index() else {
        return Ok(None);
    };
    match store.index_series(name).await {
        Ok(found) => Ok(Some(found)),
        Err(StoreError::NotFound(_)) => Err(Stop::Failed(format!(
            "model.external: no index series {name:?} is stored; upload it with POST /api/v1/indices/{name}"
        ))),
        Err(e) => Err(e.into()),
    }
}

/// The index at the sample instants; a failure naming the index and the part of the samples'
/// span it does not cover.
pub(super) fn index_values(
    record: &IndexRecord,
    series: &IndexSeries,
    times: &[Epoch],
) -> Result<Vec<f64>, String> {
    let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
        return Ok(Vec::new());
    };
    let mut uncovered = Vec::new();
    if first < record.start {
        uncovered.push(format!("{first} to {}", record.start));
    }
    if last > record.end {
        uncovered.push(format!("{} to {last}", record.end));
    }
    if !uncovered.is_empty() {
        return Err(format!(
            "index series {:?} covers {} to {}, not the samples' span {first} to {last}: {} is not covered; upload a series that covers it (POST /api/v1/indices/{})",
            record.name,
            record.start,
            record.end,
            uncovered.join(" and "),
            record.name
        ));
    }
    series
        .values_at(times)
        .map_err(|e| format!("index series {:?}: {e}", record.name))
}

/// The telemetry channels of the job's window, aligned with its samples: every channel whose
/// values are present on all samples (the diagnostics see them), and every channel the model
/// names, which must be present on every sample (else a failure naming it and how many
/// samples lack it).
pub(super) fn select_channels(
    all: &[Channel],
    job: &Job,
    model: &JobModel,
    samples: usize,
) -> Result<Vec<Channel>, Stop> {
    let named = model.channels();
    let mut out = Vec::with_capacity(all.len());
    for channel in all {
        if channel.values.len() != samples {
            return Err(Stop::Failed(format!(
                "internal error: channel {:?} has {} values for {samples} samples",
                channel.name,
                channel.values.len()
            )));
        }
        let missing = channel.values.iter().filter(|v| !v.is_finite()).count();
        if missing == 0 {
            out.push(channel.clone());
        } else if named.contains(&channel.name.as_str()) {
            let first = channel
                .values
                .iter()
                .position(|v| !v.is_finite())
                .unwrap_or(0);
            return Err(Stop::Failed(format!(
                "channel {:?} (named by the model) is missing on {missing} of the {samples} samples in the window, the first at sample {first}: ingest it with the samples or drop it from the model",
                channel.name
            )));
        } else {
            tracing::info!(channel = %channel.name, missing, "channel not on every sample: left out of the diagnostics");
        }
    }
    for name in named {
        if !out.iter().any(|c| c.name == name) {
            return Err(Stop::Failed(format!(
                "channel {name:?} (named by the model) is not in the telemetry of the window {} to {}",
                job.start, job.end
            )));
        }
    }
    Ok(out)
}

/// The flight calibration's input.
pub(super) fn data(
    samples: Vec<Sample>,
    times: &[Epoch],
    geometry: Geometry,
    channels: Vec<Channel>,
    index_nt: Option<Vec<f64>>,
) -> FlightData {
    let t0 = times.first().copied();
    FlightData {
        samples,
        time_s: times
            .iter()
            .map(|t| t0.map_or(0.0, |t0| t.seconds_since(t0)))
            .collect(),
        reference_direction: Some(geometry.directions),
        magnetic_latitude_deg: Some(geometry.latitudes),
        channels,
        index_nt,
        dipole_axis: Some(geometry.axis),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_index_that_does_not_cover_the_samples_names_the_uncovered_span() {
        let t = |s: &str| Epoch::parse_rfc3339(s).unwrap();
        let series = IndexSeries {
            name: "dst_nt".into(),
            points: vec![
                (t("2026-06-01T01:00:00Z"), -10.0),
                (t("2026-06-01T02:00:00Z"), -20.0),
            ],
        };
        let record = IndexRecord {
            name: "dst".into(),
            value_column: "dst_nt".into(),
            start: t("2026-06-01T01:00:00Z"),
            end: t("2026-06-01T02:00:00Z"),
            points: 2,
            sha256: String::new(),
            created: t("2026-06-01T00:00:00Z"),
            updated: t("2026-06-01T00:00:00Z"),
        };
        let inside = [t("2026-06-01T01:30:00Z"), t("2026-06-01T02:00:00Z")];
        assert_eq!(
            index_values(&record, &series, &inside).unwrap(),
            vec![-15.0, -20.0]
        );
        let outside = [t("2026-06-01T00:30:00Z"), t("2026-06-01T02:30:00Z")];
        let e = index_values(&record, &series, &outside).unwrap_err();
        assert!(e.contains("\"dst\""), "{e}");
        assert!(
            e.contains("2026-06-01T00:30:00Z to 2026-06-01T01:00:00Z"),
            "{e}"
        );
        assert!(
            e.contains("2026-06-01T02:00:00Z to 2026-06-01T02:30:00Z"),
            "{e}"
        );
    }
}
