//! Recalibration schedules: `POST /schedules` (201), `GET /schedules`, `GET /schedules/{id}`,
//! `DELETE /schedules/{id}` (204).
//!
//! A schedule queues a calibration job of a sensor at every due time of a five-field cron
//! expression in UTC, for the window of `window_s` seconds that ends at the due time. The
//! scheduler ([`crate::jobs::scheduler`]) records each due time once, as `enqueued` (with the
//! job) or `skipped` (with the reason: no or too few samples, or missed while the service was
//! down).

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, ApiJson, AppState, FitName, Gate, MethodName};
use crate::jobs::cron::{CronError, CronSchedule};
use crate::store::Role;
use crate::store::{self, JobModel, JobStatus, NewSchedule, RunStatus, Schedule, ScheduleRun};
use crate::time::Epoch;

/// The longest window, seconds (366 days).
pub const MAX_WINDOW_S: i64 = 366 * 86_400;

/// The longest cron expression, characters.
pub const MAX_CRON_CHARS: usize = 256;

/// Runs shown per schedule in `GET /schedules` (newest first).
const RUNS_IN_LIST: i64 = 5;
/// Runs shown in `GET /schedules/{id}` (newest first).
const RUNS_IN_ONE: i64 = 100;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_schedules)))
        .routes(auth::role(Role::Operator, routes!(create_schedule)))
        .routes(auth::role(Role::Viewer, routes!(get_schedule)))
        .routes(auth::role(Role::Operator, routes!(delete_schedule)))
}

/// Request body of `POST /schedules`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSchedule {
    /// Satellite id.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64)]
    pub satellite: String,
    /// Sensor id.
    #[schema(pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64)]
    pub sensor: String,
    /// Five-field cron expression (minute hour day-of-month month day-of-week), UTC; at most
    /// 256 characters.
    #[schema(example = "0 3 * * *", max_length = 256)]
    pub cron: String,
    /// Window length, seconds (1 to 31 622 400, i.e. 366 days): a run at due time `d`
    /// calibrates the samples with `d − window_s <= time < d`.
    #[schema(minimum = 1, maximum = 31_622_400, example = 86_400)]
    #[serde(deserialize_with = "super::integer")]
    pub window_s: i64,
    /// `consistent` (default), `twostep`, `centered` or `vector` (as for `POST /jobs`).
    #[schema(value_type = Option<MethodName>)]
    pub method: Option<String>,
    /// `symmetric` (default), `diagonal` or `bias`.
    #[schema(value_type = Option<FitName>)]
    pub fit: Option<String>,
    /// The fewest samples in the window for a job to be queued (default 1); fewer records a
    /// skipped run.
    #[schema(minimum = 1)]
    #[serde(default, deserialize_with = "super::optional_integer")]
    pub min_samples: Option<i64>,
    /// The flight model of the jobs it queues (as `model` of `POST /jobs`; needs `method`
    /// `consistent`, or `aux` alone with `vector`). Absent: the 9-parameter model.
    pub model: Option<JobModel>,
    /// As `tle_max_age_days` of `POST /jobs`, for the jobs it queues.
    #[schema(minimum = 0, maximum = 365, example = 3)]
    pub tle_max_age_days: Option<f64>,
    /// As `time_shift` of `POST /jobs` (needs `method` `vector`), for the jobs it queues.
    #[schema(example = false)]
    pub time_shift: Option<bool>,
}

/// One due time of a schedule as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct RunView {
    /// The due time, RFC 3339 (the window's end, exclusive).
    #[schema(format = DateTime)]
    pub due: String,
    /// The window's start, RFC 3339 (inclusive).
    #[schema(format = DateTime)]
    pub start: Option<String>,
    /// `enqueued` or `skipped`.
    pub status: RunStatus,
    /// The queued job.
    pub job_id: Option<String>,
    /// That job's current status.
    pub job_status: Option<JobStatus>,
    /// Why it was skipped.
    pub reason: Option<String>,
    /// When the scheduler recorded it, RFC 3339.
    #[schema(format = DateTime)]
    pub recorded: String,
}

/// A schedule as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct ScheduleView {
    /// UUID.
    pub id: String,
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// Five-field cron expression, UTC.
    pub cron: String,
    /// Window length, seconds.
    pub window_s: i64,
    /// Estimator: `consistent`, `twostep`, `centered` or `vector`.
    #[schema(value_type = MethodName)]
    pub method: String,
    /// Fit kind: `symmetric`, `diagonal` or `bias`.
    #[schema(value_type = FitName)]
    pub fit: String,
    /// The fewest samples for a job (`null`: 1).
    pub min_samples: Option<i64>,
    /// The flight-model options of the jobs it queues (`null`: the 9-parameter model).
    pub model: Option<JobModel>,
    /// Days on either side of a TLE's epoch that a TLE serves its jobs (`null`: the service
    /// default).
    pub tle_max_age_days: Option<f64>,
    /// Whether its (vector) jobs estimate the time shift of the time tags.
    pub time_shift: bool,
    /// The next due time after now, RFC 3339 (`null` if the expression matches no later
    /// instant).
    #[schema(format = DateTime)]
    pub next_due: Option<String>,
    /// The latest due time that has a run, RFC 3339.
    #[schema(format = DateTime)]
    pub last_due: Option<String>,
    /// Creation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// The latest runs, newest first.
    pub runs: Vec<RunView>,
}

fn run_view(schedule: &Schedule, r: ScheduleRun) -> RunView {
    RunView {
        due: r.due.to_rfc3339(),
        start: schedule.window(r.due).map(|(s, _)| s.to_rfc3339()),
        status: r.status,
        job_id: r.job_id,
        job_status: r.job_status,
        reason: r.reason,
        recorded: r.at.to_rfc3339(),
    }
}

/// The next due time of a schedule after `now` (and after its latest run), `None` when its
/// expression matches no later instant.
pub(crate) fn next_due(schedule: &Schedule, now: Epoch) -> Option<Epoch> {
    let after = schedule.last_due.map_or(now, |d| d.max(now));
    schedule
        .cron
        .parse::<CronSchedule>()
        .and_then(|c| c.next_after(after))
        .ok()
}

fn view(schedule: Schedule, runs: Vec<ScheduleRun>, now: Epoch) -> ScheduleView {
    let next_due = next_due(&schedule, now).map(Epoch::to_rfc3339);
    let runs = runs.into_iter().map(|r| run_view(&schedule, r)).collect();
    ScheduleView {
        next_due,
        last_due: schedule.last_due.map(Epoch::to_rfc3339),
        created: schedule.created.to_rfc3339(),
        runs,
        id: schedule.id,
        satellite: schedule.satellite_id,
        sensor: schedule.sensor_id,
        cron: schedule.cron,
        window_s: schedule.window_s,
        method: schedule.method,
        fit: schedule.fit,
        min_samples: schedule.min_samples,
        model: schedule.model,
        tle_max_age_days: schedule.tle_max_age_days,
        time_shift: schedule.time_shift,
    }
}

/// Creates a recalibration schedule; due times are counted from now.
#[utoipa::path(
    post,
    path = "/schedules",
    tag = "schedules",
    request_body = CreateSchedule,
    responses(
        (status = 201, description = "Created.", body = ScheduleView, headers(
            ("Location" = String, description = "The schedule's URL, `/api/v1/schedules/{id}`."),
        )),
        (status = 400, description = "Malformed JSON, or an unknown or mistyped field.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `Content-Type: application/json`.", body = ErrorBody),
        (status = 422, description = "An invalid cron expression or one that never fires again, `window_s` out of range, `min_samples` below 1, an unknown `method` or `fit`, or an invalid `model` or `time_shift` (as for `POST /jobs`).", body = ErrorBody),
    )
)]
async fn create_schedule(
    State(state): State<AppState>,
    gate: Gate,
    ApiJson(body): ApiJson<CreateSchedule>,
) -> Result<Response, ApiError> {
    let now = store::now();
    if body.cron.chars().count() > MAX_CRON_CHARS {
        return Err(ApiError::Unprocessable(format!(
            "cron: at most {MAX_CRON_CHARS} characters"
        )));
    }
    let cron: CronSchedule = body
        .cron
        .parse()
        .map_err(|e: CronError| ApiError::Unprocessable(e.to_string()))?;
    cron.next_after(now)
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    if !(1..=MAX_WINDOW_S).contains(&body.window_s) {
        return Err(ApiError::Unprocessable(format!(
            "window_s must be from 1 to {MAX_WINDOW_S} seconds, not {}",
            body.window_s
        )));
    }
    if let Some(m) = body.min_samples.filter(|m| *m < 1) {
        return Err(ApiError::Unprocessable(format!(
            "min_samples must be at least 1, not {m}"
        )));
    }
    let (method, fit) = super::method_and_fit(body.method.as_deref(), body.fit.as_deref())?;
    let sensor = state.store.sensor(&body.satellite, &body.sensor).await?;
    super::jobs::check_model(&state, method, body.model.as_ref()).await?;
    super::jobs::check_tle_max_age(body.tle_max_age_days)?;
    let time_shift = super::jobs::check_time_shift(method, body.time_shift)?;
    gate.commit()?;
    let schedule = state
        .store
        .insert_schedule(
            &NewSchedule {
                sensor_key: sensor.key,
                cron: cron.expression().to_string(),
                window_s: body.window_s,
                method: method.as_str().into(),
                fit: fit.as_str().into(),
                min_samples: body.min_samples,
                model: body.model,
                tle_max_age_days: body.tle_max_age_days,
                time_shift,
            },
            now,
        )
        .await?;
    state.schedules.wake();
    let location = format!("/api/v1/schedules/{}", schedule.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(view(schedule, Vec::new(), now)),
    )
        .into_response())
}

/// Lists the schedules, each with its latest five runs.
#[utoipa::path(
    get,
    path = "/schedules",
    tag = "schedules",
    responses(
        (status = 200, description = "The schedules.", body = Vec<ScheduleView>),
    )
)]
async fn list_schedules(
    State(state): State<AppState>,
) -> Result<Json<Vec<ScheduleView>>, ApiError> {
    let now = store::now();
    let mut out = Vec::new();
    for schedule in state.store.schedules().await? {
        let runs = state
            .store
            .schedule_runs(&schedule.id, RUNS_IN_LIST)
            .await?;
        out.push(view(schedule, runs, now));
    }
    Ok(Json(out))
}

/// One schedule with its latest 100 runs.
#[utoipa::path(
    get,
    path = "/schedules/{id}",
    tag = "schedules",
    params(("id" = String, Path, pattern = "^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$", max_length = 36, description = "Schedule id (UUID).")),
    responses(
        (status = 200, description = "The schedule.", body = ScheduleView),
        (status = 404, description = "No such schedule (or it was deleted).", body = ErrorBody),
    )
)]
async fn get_schedule(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ScheduleView>, ApiError> {
    let schedule = state.store.schedule(&id).await?;
    let runs = state.store.schedule_runs(&id, RUNS_IN_ONE).await?;
    Ok(Json(view(schedule, runs, store::now())))
}

/// Deletes a schedule: no further runs; jobs it queued are kept.
#[utoipa::path(
    delete,
    path = "/schedules/{id}",
    tag = "schedules",
    params(("id" = String, Path, pattern = "^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$", max_length = 36, description = "Schedule id (UUID).")),
    responses(
        (status = 204, description = "Deleted."),
        (status = 404, description = "No such schedule (or it was already deleted).", body = ErrorBody),
    )
)]
async fn delete_schedule(
    State(state): State<AppState>,
    gate: Gate,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    gate.commit()?;
    state.store.delete_schedule(&id, store::now()).await?;
    state.schedules.wake();
    Ok(StatusCode::NO_CONTENT)
}
