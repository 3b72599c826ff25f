//! What a job does: count the window's samples against the limit, load them, stitch the
//! satellite's ephemerides over them (the newest upload covering each sample serves it, see
//! [`super::ephemerides`]), compute the IGRF-14 reference field at every
//! sample, calibrate (with the flight model of [`super::flight`] when the job has one: its
//! channels, its index series interpolated to the samples, R̂ and the dipole latitude along
//! the ephemeris; for method `vector` the reference vectors rotated into the body frame by the
//! satellite's stitched attitude histories, [`super::attitude`], and the vector fit of
//! [`super::vector`]), bin the residuals before and after for the plots ([`super::residuals`]),
//! and store the result as a new `candidate` version (with its residual series), with the
//! job's success, in one transaction.
//!
//! Between stages the pipeline records progress under its [`Claim`], which is also where it
//! notices that the claim is no longer held (the job was cancelled or taken over). The worker
//! around it ([`super::worker`]) renews the lease, stops it at shutdown and records the other
//! outcomes. A failure records a reason a person can act on; storing the version is retried
//! while the database reports a transient error (busy, full, I/O).

use crate::attitude::body::DEFAULT_MAX_GAP_S;
use crate::calibration::flight::{FlightData, ModelOptions};
use crate::calibration::{self, Fit, Method, Noise, Options, Sample};
use crate::orbit::EarthOrientation;
use crate::orbit::eop::parse_iers;
use crate::store::{
    Claim, EarthOrientationSource, Job, NewCalibration, Store, StoreError, StoredEarthOrientation,
};
use crate::task::{BlockingError, blocking};
use crate::time::Epoch;

use super::attitude;
use super::ephemerides;
use super::faults::Faults;
use super::flight;
use super::residuals;
use super::vector;
use super::version::{self, FlightContext, VectorContext, VersionContext};
use super::worker::is_transient;
use super::{EopInUse, WorkerConfig};

/// Why a job stopped before storing a version.
#[derive(Debug)]
pub(crate) enum Stop {
    /// The job cannot give a calibration (the data, a limit, a panic): the message says why.
    Failed(String),
    /// The claim is no longer held: the job was cancelled or another instance took it over.
    Lost,
    /// A fault of the database.
    Store(StoreError),
}

/// The failure of a stage run on the blocking pool ([`blocking`]): a panic in it fails the
/// job with the panic's message.
impl From<BlockingError> for Stop {
    fn from(e: BlockingError) -> Self {
        match e {
            BlockingError::Panicked(message) => {
                Stop::Failed(format!("internal error: the job panicked: {message}"))
            }
            BlockingError::Cancelled => Stop::Failed(format!("internal error: {e}")),
        }
    }
}

impl From<StoreError> for Stop {
    fn from(e: StoreError) -> Self {
        Stop::Store(e)
    }
}

/// What a running job needs: the store, the claim it holds and the worker settings.
pub(crate) struct JobContext<'a> {
    /// The store.
    pub store: &'a Store,
    /// The claim under which every update is made.
    pub claim: &'a Claim,
    /// Worker settings (limits, Earth orientation, retry backoff).
    pub config: &'a WorkerConfig,
}

impl JobContext<'_> {
    /// Records progress; `Lost` when the claim is no longer held.
    async fn stage(&self, progress: f64, what: &str) -> Result<(), Stop> {
        if self
            .store
            .set_job_progress(self.claim, progress, what)
            .await?
        {
            Ok(())
        } else {
            Err(Stop::Lost)
        }
    }
}

/// Runs a claimed job up to its stored version; returns the version number.
pub(crate) async fn run(ctx: &JobContext<'_>, job: &Job) -> Result<i64, Stop> {
    let store = ctx.store;
    let method: Method = job.method.parse().map_err(Stop::Failed)?;
    let fit: Fit = job.fit.parse().map_err(Stop::Failed)?;
    let sensor = store.sensor_by_key(job.sensor_key).await?;
    let faults = Faults::for_sensor(&sensor.id);

    let mut timer = StageTimer::new();
    ctx.stage(0.02, "counting samples").await?;
    if let Some(removed) = store
        .removed_telemetry(job.sensor_key, job.start, job.end)
        .await?
    {
        return Err(Stop::Failed(format!(
            "telemetry before {} was removed by the retention policy ({} days)",
            removed.before, removed.days
        )));
    }
    let count = store
        .telemetry_count(job.sensor_key, job.start, job.end)
        .await?;
    let limit = ctx.config.max_job_samples;
    if u64::try_from(count).unwrap_or(0) > limit {
        return Err(Stop::Failed(format!(
            "too many samples: {count} in the window {} to {}, more than the limit of {limit} \
             per job (serve --max-job-samples); calibrate shorter windows or raise the limit",
            job.start, job.end
        )));
    }
    ctx.stage(0.05, "loading telemetry").await?;
    let (telemetry, channels) = store
        .telemetry_with_channels(job.sensor_key, job.start, job.end)
        .await?;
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

    ctx.stage(0.15, "finding the ephemerides").await?;
    let candidates = ephemerides::candidates(store, &sensor.satellite_id, (first, last)).await?;
    timer.lap("ephemeris");
    let is_vector = method == Method::Vector;
    let attitude_candidates = if is_vector {
        ctx.stage(0.2, "finding the attitude histories").await?;
        attitude::candidates(store, &sensor.satellite_id, (first, last)).await?
    } else {
        Vec::new()
    };

    let model = job.model.clone();
    if job.time_shift && !is_vector {
        return Err(Stop::Failed(format!(
            "time_shift needs method vector, not {method}"
        )));
    }
    let time_shift = job.time_shift;
    if let (true, Some(m)) = (is_vector, &model) {
        m.check_vector().map_err(Stop::Failed)?;
    }
    let index = match &model {
        Some(m) => flight::load_index(store, m).await?,
        None => None,
    };
    let flight_channels = match &model {
        Some(m) => flight::select_channels(&channels, job, m, telemetry.len())?,
        None => Vec::new(),
    };

    ctx.stage(0.25, "computing the reference field").await?;
    let stored_eop = store.earth_orientation().await?;
    let eop = match stored_eop {
        Some(stored) => Some(
            blocking(move || eop_upload(&stored))
                .await?
                .map_err(Stop::Failed)?,
        ),
        None => ctx.config.earth_orientation.clone(),
    };
    let eop_record = eop.as_ref().map(|e| e.record.clone());
    let eop_table = eop
        .as_ref()
        .map_or_else(EarthOrientation::none, |e| e.table.clone());
    let tle_max_age_days = job.tle_max_age_days.unwrap_or(ctx.config.tle_max_age_days);
    let satellite = sensor.satellite_id.clone();
    let stage_faults = faults.clone();
    let wants_geometry = model.is_some() && !is_vector;
    let (input_sha256, times, samples, geometry, served, latitudes, field_itrf) =
        blocking(move || -> Result<_, String> {
            stage_faults.blocking_stage();
            stage_faults.reference_stage();
            // The digest of the input first: the samples are then reshaped in place (one
            // full-length copy of the window at a time).
            let input_sha256 = version::input_sha256(&telemetry, &channels)?;
            let times: Vec<Epoch> = telemetry.iter().map(|s| s.time).collect();
            let mut samples: Vec<Sample> = telemetry
                .into_iter()
                .map(|t| Sample {
                    measured: t.b_nt,
                    reference_magnitude: f64::NAN,
                })
                .collect();
            let mut latitudes = residuals::Latitudes::new(first, times.len())?;
            let mut geometry = if wants_geometry {
                Some(flight::Geometry::new(latitudes.axis(), times.len()))
            } else {
                None
            };
            // The vector fit rotates the reference vectors (ECEF) into the body frame.
            let mut field_itrf = if is_vector {
                vec![[f64::NAN; 3]; times.len()]
            } else {
                Vec::new()
            };
            let served = ephemerides::stitched_track(
                &satellite,
                &candidates,
                eop.as_ref().map(|e| &e.table),
                &times,
                tle_max_age_days,
                |k, point| {
                    if let Some(s) = samples.get_mut(k) {
                        s.reference_magnitude = point.magnitude_nt();
                    }
                    let latitude_deg = latitudes.set(k, point);
                    if let Some(g) = geometry.as_mut() {
                        g.set(k, point, latitude_deg);
                    }
                    if let Some(f) = field_itrf.get_mut(k) {
                        *f = point.field_ecef_nt;
                    }
                },
            )?;
            Ok((
                input_sha256,
                times,
                samples,
                geometry,
                served,
                latitudes,
                field_itrf,
            ))
        })
        .await?
        .map_err(Stop::Failed)?;
    timer.lap("reference");
    let index_nt = match &index {
        Some((record, series)) => {
            Some(flight::index_values(record, series, &times).map_err(Stop::Failed)?)
        }
        None => None,
    };

    let (input, times, latitudes, body) = if is_vector {
        ctx.stage(0.55, "rotating the reference into the body frame")
            .await?;
        let satellite = sensor.satellite_id.clone();
        let vector_model = model.clone();
        blocking(move || -> Result<_, String> {
            let body = attitude::stitched_body(
                &satellite,
                &attitude_candidates,
                &eop_table,
                &times,
                &field_itrf,
                DEFAULT_MAX_GAP_S,
            )?;
            let prepared = vector::prepare(
                &samples,
                &times,
                latitudes.values(),
                &flight_channels,
                &body,
                (vector_model.as_ref(), time_shift),
            )?;
            Ok((
                Input::Vector(Box::new(prepared)),
                times,
                latitudes,
                Some(body),
            ))
        })
        .await?
        .map_err(Stop::Failed)?
    } else {
        let input = match (&model, geometry) {
            (Some(m), Some(g)) => Input::Flight(
                m.options(),
                Box::new(flight::data(samples, &times, g, flight_channels, index_nt)),
            ),
            _ => Input::Plain(samples),
        };
        (input, times, latitudes, None)
    };
    timer.lap("attitude");

    ctx.stage(0.7, "calibrating").await?;
    let noise_sigma = sensor.noise_sigma_nt;
    let options = Options {
        method,
        fit,
        ..Options::default()
    };
    let sample_count = times.len();
    let (calibration, flight_result, vector_result, (residuals, axis_residuals)) =
        blocking(move || -> Result<_, String> {
            faults.blocking_stage();
            faults.calibration_stage();
            let noise = match noise_sigma {
                Some(sigma) => Noise::Isotropic { sigma },
                None => Noise::Unknown,
            };
            let (calibration, flight_result, vector_result, residuals) = match &input {
                Input::Flight(model, data) => {
                    let r = calibration::flight::calibrate_flight(data, noise, &options, model)
                        .map_err(|e| e.to_string())?;
                    let residuals = residuals::series(
                        &times,
                        &data.samples,
                        latitudes.values(),
                        &r.calibration,
                    );
                    (r.calibration.clone(), Some(r), None, (residuals, None))
                }
                Input::Plain(samples) => {
                    let c = calibration::calibrate(samples, noise, &options)
                        .map_err(|e| e.to_string())?;
                    let residuals = residuals::series(&times, samples, latitudes.values(), &c);
                    (c, None, None, (residuals, None))
                }
                Input::Vector(prepared) => {
                    let r = vector::fit(prepared, noise, &options)?;
                    let residuals = residuals::series(
                        &prepared.times,
                        &prepared.samples,
                        &prepared.latitudes,
                        &r.calibration,
                    );
                    let axes = vector::axis_series(prepared, &r);
                    (r.calibration.clone(), None, Some(r), (residuals, axes))
                }
            };
            Ok((calibration, flight_result, vector_result, residuals))
        })
        .await?
        .map_err(Stop::Failed)?;
    timer.lap("calibrate");

    ctx.stage(0.9, "storing the version").await?;
    let previous = store.current_calibration(job.sensor_key).await?;
    let context = VersionContext {
        window: (job.start, job.end),
        samples: (first, last, sample_count),
        ephemerides: &served,
        earth_orientation: eop_record.as_ref(),
        input_sha256: &input_sha256,
        previous: previous.as_ref(),
        flight: match (&flight_result, &model) {
            (Some(result), Some(options)) => Some(FlightContext {
                result,
                options,
                index: index.as_ref().map(|(record, _)| record),
            }),
            _ => None,
        },
        vector: match (&vector_result, &body) {
            (Some(result), Some(body)) => Some(VectorContext {
                result,
                attitudes: &body.served,
                excluded_gap: body.in_gap,
                max_gap_s: DEFAULT_MAX_GAP_S,
            }),
            _ => None,
        },
    };
    let body = version::document(&calibration, &context).map_err(Stop::Failed)?;
    let new = NewCalibration {
        sensor_key: job.sensor_key,
        start: job.start,
        end: job.end,
        body,
        residuals,
        axis_residuals,
    };
    let version = complete(ctx, &new).await?;
    timer.lap("store");
    tracing::info!(samples = sample_count, stages = %timer, "job stage timings");
    Ok(version)
}

/// The Earth-orientation upload in force, parsed (it was validated when uploaded, so an error
/// here means the stored text is damaged).
fn eop_upload(stored: &StoredEarthOrientation) -> Result<EopInUse, String> {
    let id = stored.record.id;
    let (format, table) = parse_iers(&stored.text)
        .map_err(|e| format!("stored Earth-orientation table {id}: {e}"))?;
    EopInUse::new(
        table,
        format.as_str(),
        &stored.text,
        EarthOrientationSource::Upload,
    )
    .ok_or_else(|| format!("stored Earth-orientation table {id} has no rows"))
}

/// The calibration's input: the samples alone, the flight model's options and data, or the
/// vector fit's samples with their body-frame reference.
enum Input {
    Plain(Vec<Sample>),
    Flight(ModelOptions, Box<FlightData>),
    Vector(Box<vector::Prepared>),
}

/// Stores the version and the job's success, retrying with a growing pause while the
/// database reports a transient error: a computed result is not thrown away because the disk
/// was full for a while.
async fn complete(ctx: &JobContext<'_>, new: &NewCalibration) -> Result<i64, Stop> {
    let mut pause = ctx.config.retry_backoff;
    loop {
        match ctx.store.complete_job(ctx.claim, new).await {
            Ok(version) => return Ok(version),
            Err(StoreError::Conflict(_)) => return Err(Stop::Lost),
            Err(e) if is_transient(&e) => {
                tracing::warn!(error = %e, retry_in_s = pause.as_secs_f64(), "cannot store the version yet");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(ctx.config.retry_backoff_max);
            }
            Err(e) => return Err(e.into()),
        }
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
