//! Calibration jobs: `POST /jobs` (202, queued), `GET /jobs`, `GET /jobs/{id}`,
//! `POST /jobs/{id}/cancel`.

use std::collections::HashMap;

use axum::Json;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, ApiJson, AppState, FitName, Gate, MethodName, parse_time};
use crate::calibration::Method;
use crate::store::Role;
use crate::store::{Job, JobModel, JobStatus, NewJob, StoreError};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_jobs)))
        .routes(auth::role(Role::Operator, routes!(submit_job)))
        .routes(auth::role(Role::Viewer, routes!(get_job)))
        .routes(auth::role(Role::Operator, routes!(cancel_job)))
}

/// Request body of `POST /jobs`: calibrate the samples of a sensor with
/// `start <= time < end`, using an ephemeris of the satellite that covers the window.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SubmitJob {
    /// Satellite id.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64)]
    pub satellite: String,
    /// Sensor id.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64)]
    pub sensor: String,
    /// Window start, RFC 3339 (inclusive).
    #[schema(format = DateTime, example = "2026-06-01T00:00:00Z")]
    pub start: String,
    /// Window end, RFC 3339 (exclusive; after `start`).
    #[schema(format = DateTime, example = "2026-06-02T00:00:00Z")]
    pub end: String,
    /// `consistent` (default), `twostep`, `centered` or `vector` (the attitude-aided vector
    /// fit: needs attitude histories of the satellite covering the window).
    #[schema(value_type = Option<MethodName>, example = "consistent")]
    pub method: Option<String>,
    /// `symmetric` (default: bias and symmetric D), `diagonal` (bias and diagonal D) or `bias`
    /// (bias only).
    #[schema(value_type = Option<FitName>, example = "symmetric")]
    pub fit: Option<String>,
    /// The flight model (needs `method` `consistent`): auxiliary-channel bias and scale terms,
    /// an external field, the magnetic-latitude cut and a mask channel. With `method`
    /// `vector`, only `aux` (the magnetorquer couplings). Absent: the 9-parameter model.
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that the TLE serves when the job stitches the
    /// satellite's ephemerides (more than 0, at most 365). Absent: the service default
    /// (`serve --tle-max-age-days`, 3).
    #[schema(minimum = 0, maximum = 365, example = 3)]
    pub tle_max_age_days: Option<f64>,
    /// Estimate the time shift δt of the magnetometer's time tags (the sample tagged t was
    /// taken at t + δt) with the vector fit; the version's `vector` member then has
    /// `time_shift_s` and `time_shift_sigma3_s`. Needs `method` `vector` (422 otherwise).
    /// Absent: `false`.
    #[schema(example = false)]
    pub time_shift: Option<bool>,
}

/// A job as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct JobView {
    /// UUID.
    pub id: String,
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// Window start, RFC 3339 (inclusive).
    #[schema(format = DateTime)]
    pub start: String,
    /// Window end, RFC 3339 (exclusive).
    #[schema(format = DateTime)]
    pub end: String,
    /// Estimator: `consistent`, `twostep`, `centered` or `vector`.
    #[schema(value_type = MethodName)]
    pub method: String,
    /// Fit kind: `symmetric`, `diagonal` or `bias`.
    #[schema(value_type = FitName)]
    pub fit: String,
    /// The flight-model options (`null`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that a TLE serves (`null`: the service default).
    pub tle_max_age_days: Option<f64>,
    /// Whether the vector fit estimates the time shift of the time tags.
    pub time_shift: bool,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub status: JobStatus,
    /// Fraction done, 0 to 1.
    pub progress: f64,
    /// What the worker is doing.
    pub stage: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// The calibration version it produced (when `succeeded`).
    pub calibration_version: Option<i64>,
    /// How many times a worker started it.
    pub attempts: i64,
    /// The service instance (`PID-RANDOM`) that claimed it last: while `running`, the one
    /// whose worker holds it.
    pub claimed_by: Option<String>,
    /// Until when that instance's lease holds, RFC 3339: renewed by its heartbeat; once past,
    /// any instance may requeue the job.
    #[schema(format = DateTime)]
    pub lease_until: Option<String>,
    /// Submission instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// When a worker last started it, RFC 3339.
    #[schema(format = DateTime)]
    pub started: Option<String>,
    /// When it finished, RFC 3339.
    #[schema(format = DateTime)]
    pub finished: Option<String>,
}

impl From<Job> for JobView {
    fn from(j: Job) -> Self {
        Self {
            id: j.id,
            satellite: j.satellite_id,
            sensor: j.sensor_id,
            start: j.start.to_rfc3339(),
            end: j.end.to_rfc3339(),
            method: j.method,
            fit: j.fit,
            model: j.model,
            tle_max_age_days: j.tle_max_age_days,
            time_shift: j.time_shift,
            status: j.status,
            progress: j.progress,
            stage: j.stage,
            error: j.error,
            calibration_version: j.calibration_version,
            attempts: j.attempts,
            claimed_by: j.claimed_by,
            lease_until: j.lease_until.map(|e| e.to_rfc3339()),
            created: j.created.to_rfc3339(),
            started: j.started.map(|e| e.to_rfc3339()),
            finished: j.finished.map(|e| e.to_rfc3339()),
        }
    }
}

/// Checks a job's or schedule's `tle_max_age_days` (422 unless in (0, 365]).
pub(super) fn check_tle_max_age(days: Option<f64>) -> Result<(), ApiError> {
    match days {
        Some(d) if !(d > 0.0 && d <= 365.0) => Err(ApiError::Unprocessable(format!(
            "tle_max_age_days: {d} is not in (0, 365] days"
        ))),
        _ => Ok(()),
    }
}

/// Checks a job's or schedule's `time_shift` (422 when asked for with a method other than
/// `vector`); returns it.
pub(super) fn check_time_shift(method: Method, time_shift: Option<bool>) -> Result<bool, ApiError> {
    match time_shift {
        Some(true) if method != Method::Vector => Err(ApiError::Unprocessable(format!(
            "time_shift: the time shift is estimated by the vector fit only (method vector, not {method})"
        ))),
        t => Ok(t.unwrap_or(false)),
    }
}

/// Checks a job's or schedule's model options (422 naming the member): the options
/// themselves, the method (the flight model is the consistent estimator's; the vector fit
/// takes `aux` channels only) and that a named index series is stored.
pub(super) async fn check_model(
    state: &AppState,
    method: Method,
    model: Option<&JobModel>,
) -> Result<(), ApiError> {
    let Some(model) = model else {
        return Ok(());
    };
    model.check().map_err(ApiError::Unprocessable)?;
    if method == Method::Vector {
        return model.check_vector().map_err(ApiError::Unprocessable);
    }
    if method != Method::Consistent {
        return Err(ApiError::Unprocessable(format!(
            "model: the flight model needs method consistent, not {method}"
        )));
    }
    if let Some(name) = model.external.index() {
        match state.store.index_record(name).await {
            Ok(_) => {}
            Err(StoreError::NotFound(_)) => {
                return Err(ApiError::Unprocessable(format!(
                    "model.external: no index series {name:?} is stored; upload it with POST /api/v1/indices/{name}"
                )));
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// Queues a calibration job; a worker runs it (poll `GET /api/v1/jobs/{id}`).
#[utoipa::path(
    post,
    path = "/jobs",
    tag = "jobs",
    request_body = SubmitJob,
    responses(
        (status = 202, description = "Queued.", body = JobView, headers(
            ("Location" = String, description = "The job's URL, `/api/v1/jobs/{id}`."),
        )),
        (status = 400, description = "Malformed JSON, an unknown or mistyped field, or `start`/`end` not RFC 3339.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 422, description = "`end` is not after `start`, an unknown `method` or `fit`, or an invalid `model`: a name twice, `max_magnetic_latitude_deg` not in (0, 90], an `index:NAME` with no stored index NAME, a method other than `consistent` (or, for `vector`, a member other than `aux`); `time_shift: true` with a method other than `vector`.", body = ErrorBody),
    )
)]
async fn submit_job(
    State(state): State<AppState>,
    gate: Gate,
    ApiJson(body): ApiJson<SubmitJob>,
) -> Result<Response, ApiError> {
    let start = parse_time("start", &body.start)?;
    let end = parse_time("end", &body.end)?;
    if end <= start {
        return Err(ApiError::Unprocessable(format!(
            "end {end} is not after start {start}"
        )));
    }
    let (method, fit) = super::method_and_fit(body.method.as_deref(), body.fit.as_deref())?;
    let sensor = state.store.sensor(&body.satellite, &body.sensor).await?;
    check_model(&state, method, body.model.as_ref()).await?;
    check_tle_max_age(body.tle_max_age_days)?;
    let time_shift = check_time_shift(method, body.time_shift)?;
    gate.commit()?;
    let job = state
        .store
        .insert_job(&NewJob {
            sensor_key: sensor.key,
            start,
            end,
            method: method.as_str().into(),
            fit: fit.as_str().into(),
            model: body.model,
            tle_max_age_days: body.tle_max_age_days,
            time_shift,
        })
        .await?;
    state.jobs.wake();
    let location = format!("/api/v1/jobs/{}", job.id);
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        Json(JobView::from(job)),
    )
        .into_response())
}

/// Lists jobs, newest first.
#[utoipa::path(
    get,
    path = "/jobs",
    tag = "jobs",
    params(
        ("status" = Option<JobStatus>, Query, description = "Only jobs in this state."),
        ("limit" = Option<i64>, Query, minimum = 1, maximum = 10000, description = "At most this many (default 100)."),
    ),
    responses(
        (status = 200, description = "The jobs, newest first.", body = Vec<JobView>),
        (status = 400, description = "An unknown `status`, or `limit` not an integer from 1 to 10000.", body = ErrorBody),
    )
)]
async fn list_jobs(
    State(state): State<AppState>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Json<Vec<JobView>>, ApiError> {
    let status = q
        .get("status")
        .map(|s| s.parse::<JobStatus>().map_err(ApiError::BadRequest))
        .transpose()?;
    let limit = match q.get("limit") {
        Some(l) => l
            .parse::<i64>()
            .ok()
            .filter(|l| (1..=10_000).contains(l))
            .ok_or_else(|| {
                ApiError::BadRequest(format!(
                    "limit must be an integer from 1 to 10000, not {l:?}"
                ))
            })?,
        None => 100,
    };
    Ok(Json(
        state
            .store
            .jobs(status, limit)
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

/// One job: status, progress, error and the version it produced.
#[utoipa::path(
    get,
    path = "/jobs/{id}",
    tag = "jobs",
    params(("id" = String, Path, pattern = "^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$", max_length = 36, description = "Job id (UUID).")),
    responses(
        (status = 200, description = "The job.", body = JobView),
        (status = 404, description = "No such job.", body = ErrorBody),
    )
)]
async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(state.store.job(&id).await?.into()))
}

/// Cancels a queued or running job.
///
/// A running job's worker stops at its next check; the job is `cancelled` at once.
#[utoipa::path(
    post,
    path = "/jobs/{id}/cancel",
    tag = "jobs",
    params(("id" = String, Path, pattern = "^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$", max_length = 36, description = "Job id (UUID).")),
    responses(
        (status = 200, description = "Cancelled.", body = JobView),
        (status = 404, description = "No such job.", body = ErrorBody),
        (status = 409, description = "The job has finished (succeeded, failed or cancelled).", body = ErrorBody),
    )
)]
async fn cancel_job(
    State(state): State<AppState>,
    gate: Gate,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    gate.commit()?;
    Ok(Json(state.store.cancel_job(&id).await?.into()))
}
