//! What a job does: load the window's samples, find an ephemeris of the satellite covering
//! them, compute the IGRF-14 reference field at every sample, calibrate, and store the result
//! as a new `candidate` version, with the job's success, in one transaction.
//!
//! Between stages the worker records progress, which is also where it notices a cancellation
//! (the job is no longer `running`) or a shutdown (the job is released to the queue). A failure
//! records a reason a person can act on.

use crate::calibration::{self, Fit, Method, Noise, Options, Sample};
use crate::geomag::igrf::Igrf14;
use crate::metrics::Metrics;
use crate::orbit::{Ephemeris, EphemerisKind, Frame};
use crate::reference::reference_field;
use crate::store::{EphemerisRecord, Job, NewCalibration, Store, StoreError};
use crate::telemetry::TelemetrySample;
use crate::time::Epoch;

use super::version::{self, VersionContext};
use super::{Shutdown, WorkerConfig};

/// Why a job stopped before storing a version.
#[derive(Debug)]
enum Stop {
    /// The data cannot give a calibration: the message says why.
    Failed(String),
    /// The job was cancelled.
    Cancelled,
    /// The service is shutting down: release the job.
    Shutdown,
    /// A fault of the service (database).
    Store(StoreError),
}

impl From<StoreError> for Stop {
    fn from(e: StoreError) -> Self {
        Stop::Store(e)
    }
}

/// Runs a claimed job and records its outcome.
pub(crate) async fn run_and_record(
    store: &Store,
    job: &Job,
    shutdown: &Shutdown,
    config: &WorkerConfig,
    metrics: &Metrics,
) {
    let started = std::time::Instant::now();
    let outcome = run(store, job, shutdown, config).await;
    let label = match &outcome {
        Ok(_) => "succeeded",
        Err(Stop::Failed(_) | Stop::Store(_)) => "failed",
        Err(Stop::Cancelled) => "cancelled",
        Err(Stop::Shutdown) => "released",
    };
    metrics.observe_job(label, started.elapsed().as_secs_f64());
    let recorded = match outcome {
        Ok(version) => {
            tracing::info!(
                version,
                seconds = started.elapsed().as_secs_f64(),
                "job succeeded"
            );
            Ok(())
        }
        Err(Stop::Failed(reason)) => {
            tracing::info!(%reason, "job failed");
            store.fail_job(&job.id, &reason).await
        }
        Err(Stop::Cancelled) => {
            tracing::info!("job cancelled");
            Ok(())
        }
        Err(Stop::Shutdown) => {
            tracing::info!("job released at shutdown");
            store.release_job(&job.id).await
        }
        Err(Stop::Store(e)) => {
            tracing::error!(error = %e, "job failed on a database error");
            store
                .fail_job(&job.id, &format!("internal error: {e}"))
                .await
        }
    };
    if let Err(e) = recorded {
        tracing::error!(error = %e, "cannot record the job outcome; it is requeued at the next start");
    }
}

/// Records progress; stops on cancellation or shutdown.
async fn stage(
    store: &Store,
    job: &Job,
    shutdown: &Shutdown,
    progress: f64,
    what: &str,
) -> Result<(), Stop> {
    if shutdown.requested() {
        return Err(Stop::Shutdown);
    }
    if !store.set_job_progress(&job.id, progress, what).await? {
        return Err(Stop::Cancelled);
    }
    Ok(())
}

async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> Result<T, Stop> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| Stop::Failed(format!("internal error: worker thread failed: {e}")))
}

async fn run(
    store: &Store,
    job: &Job,
    shutdown: &Shutdown,
    config: &WorkerConfig,
) -> Result<i64, Stop> {
    let method: Method = job.method.parse().map_err(Stop::Failed)?;
    let fit: Fit = job.fit.parse().map_err(Stop::Failed)?;
    let sensor = store.sensor_by_key(job.sensor_key).await?;

    let mut timer = StageTimer::new();
    stage(store, job, shutdown, 0.05, "loading telemetry").await?;
    let telemetry = store.telemetry(job.sensor_key, job.start, job.end).await?;
    timer.lap("load");
    let needed = fit.parameter_count() + usize::from(sensor.noise_sigma_nt.is_none());
    let (Some(first), Some(last)) = (
        telemetry.first().map(|s| s.time),
        telemetry.last().map(|s| s.time),
    ) else {
        return Err(Stop::Failed(format!(
            "too few samples: 0 in the window {} to {}",
            job.start, job.end
        )));
    };
    if telemetry.len() < needed {
        return Err(Stop::Failed(format!(
            "too few samples: {} in the window {} to {} (a {fit} fit needs at least {needed})",
            telemetry.len(),
            job.start,
            job.end
        )));
    }

    stage(store, job, shutdown, 0.15, "finding an ephemeris").await?;
    let (record, text) = find_ephemeris(store, &sensor.satellite_id, &telemetry).await?;
    timer.lap("ephemeris");

    stage(store, job, shutdown, 0.25, "computing the reference field").await?;
    let times: Vec<Epoch> = telemetry.iter().map(|s| s.time).collect();
    let eop = config.earth_orientation.clone();
    let kind = record.kind.clone();
    let frame = record.frame.clone();
    let reference = blocking(move || -> Result<Vec<f64>, String> {
        let kind = match kind.as_str() {
            "oem" => EphemerisKind::Oem,
            "tle" => EphemerisKind::Tle,
            _ => EphemerisKind::Csv,
        };
        let frame = frame.as_deref().and_then(Frame::from_name);
        let mut ephemeris =
            Ephemeris::parse(&text, kind, frame).map_err(|e| format!("stored ephemeris: {e}"))?;
        if let Some(eop) = eop {
            ephemeris = ephemeris.with_earth_orientation(eop);
        }
        let field =
            reference_field(&ephemeris, Igrf14::get(), &times).map_err(|e| e.to_string())?;
        Ok(field.iter().map(|r| r.magnitude_nt).collect())
    })
    .await?
    .map_err(Stop::Failed)?;
    timer.lap("reference");

    stage(store, job, shutdown, 0.7, "calibrating").await?;
    let samples: Vec<Sample> = telemetry
        .iter()
        .zip(&reference)
        .map(|(t, &r)| Sample {
            measured: t.b_nt,
            reference_magnitude: r,
        })
        .collect();
    let noise_sigma = sensor.noise_sigma_nt;
    let options = Options {
        method,
        fit,
        ..Options::default()
    };
    let calibration = blocking(move || {
        let noise = match noise_sigma {
            Some(sigma) => Noise::Isotropic { sigma },
            None => Noise::Unknown,
        };
        calibration::calibrate(&samples, noise, &options)
    })
    .await?
    .map_err(|e| Stop::Failed(e.to_string()))?;
    timer.lap("calibrate");

    stage(store, job, shutdown, 0.9, "storing the version").await?;
    let previous = store.current_calibration(job.sensor_key).await?;
    let input_sha256 = version::samples_sha256(&telemetry);
    let context = VersionContext {
        window: (job.start, job.end),
        samples: (first, last, telemetry.len()),
        ephemeris: &record,
        input_sha256: &input_sha256,
        previous: previous.as_ref(),
    };
    let body = version::body(&calibration, &context);
    let new = NewCalibration {
        sensor_key: job.sensor_key,
        method: method.as_str().into(),
        fit: fit.as_str().into(),
        start: job.start,
        end: job.end,
        input_sha256,
        body,
    };
    match store.complete_job(&job.id, &new).await {
        Ok(v) => {
            timer.lap("store");
            tracing::info!(samples = telemetry.len(), stages = %timer, "job stage timings");
            Ok(v)
        }
        Err(StoreError::Conflict(_)) => Err(Stop::Cancelled),
        Err(e) => Err(e.into()),
    }
}

/// Wall-clock time per stage, for the log.
struct StageTimer {
    last: std::time::Instant,
    laps: Vec<(&'static str, f64)>,
}

impl StageTimer {
    fn new() -> Self {
        Self {
            last: std::time::Instant::now(),
            laps: Vec::new(),
        }
    }

    fn lap(&mut self, name: &'static str) {
        let now = std::time::Instant::now();
        self.laps.push((name, (now - self.last).as_secs_f64()));
        self.last = now;
    }
}

impl std::fmt::Display for StageTimer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self
            .laps
            .iter()
            .map(|(n, s)| format!("{n} {s:.3} s"))
            .collect();
        f.write_str(&parts.join(", "))
    }
}

/// The newest ephemeris of the satellite covering every sample, with its text; otherwise a
/// failure naming the first sample instant no ephemeris covers.
async fn find_ephemeris(
    store: &Store,
    satellite: &str,
    telemetry: &[TelemetrySample],
) -> Result<(EphemerisRecord, String), Stop> {
    let (first, last) = (telemetry[0].time, telemetry[telemetry.len() - 1].time);
    if let Some(record) = store
        .ephemerides_covering(satellite, first, last)
        .await?
        .into_iter()
        .next()
    {
        let text = store.ephemeris_text(record.id).await?;
        return Ok((record, text));
    }
    let all = store.ephemerides(satellite).await?;
    if all.is_empty() {
        return Err(Stop::Failed(format!(
            "no ephemeris for satellite {satellite:?}: upload one covering {first} to {last}"
        )));
    }
    let uncovered = telemetry
        .iter()
        .map(|s| s.time)
        .find(|&t| !all.iter().any(|e| e.start <= t && t <= e.end))
        .unwrap_or(first);
    Err(Stop::Failed(format!(
        "no ephemeris covers {uncovered} (the samples span {first} to {last}; no single ephemeris of {satellite:?} covers them all)"
    )))
}
