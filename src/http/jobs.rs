//! Calibration jobs: `POST /jobs` (202, queued), `GET /jobs`, `GET /jobs/{id}`,
//! `POST /jobs/{id}/cancel`.

use std::collections::HashMap;

use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

use super::{ApiError, ApiJson, AppState, parse_time};
use crate::calibration::{Fit, Method};
use crate::store::{Job, JobStatus, NewJob};

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/jobs", get(list).post(submit))
        .route("/jobs/{id}", get(get_one))
        .route("/jobs/{id}/cancel", post(cancel))
}

/// Request body of `POST /jobs`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubmitJob {
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// Window start, RFC 3339 (inclusive).
    pub start: String,
    /// Window end, RFC 3339 (exclusive).
    pub end: String,
    /// `consistent` (default), `twostep` or `centered`.
    pub method: Option<String>,
    /// `symmetric` (default), `diagonal` or `bias`.
    pub fit: Option<String>,
}

/// A job as returned by the API.
#[derive(Debug, Serialize)]
pub struct JobView {
    /// UUID.
    pub id: String,
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// Window start.
    pub start: String,
    /// Window end.
    pub end: String,
    /// Estimator.
    pub method: String,
    /// Fit kind.
    pub fit: String,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub status: JobStatus,
    /// 0 to 1.
    pub progress: f64,
    /// What the worker is doing.
    pub stage: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// The calibration version it produced.
    pub calibration_version: Option<i64>,
    /// How many times a worker started it.
    pub attempts: i64,
    /// Submission instant.
    pub created: String,
    /// When a worker last started it.
    pub started: Option<String>,
    /// When it finished.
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
            status: j.status,
            progress: j.progress,
            stage: j.stage,
            error: j.error,
            calibration_version: j.calibration_version,
            attempts: j.attempts,
            created: j.created.to_rfc3339(),
            started: j.started.map(|e| e.to_rfc3339()),
            finished: j.finished.map(|e| e.to_rfc3339()),
        }
    }
}

async fn submit(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<SubmitJob>,
) -> Result<Response, ApiError> {
    let start = parse_time("start", &body.start)?;
    let end = parse_time("end", &body.end)?;
    if end <= start {
        return Err(ApiError::Unprocessable(format!(
            "end {end} is not after start {start}"
        )));
    }
    let method: Method = body
        .method
        .as_deref()
        .unwrap_or("consistent")
        .parse()
        .map_err(ApiError::Unprocessable)?;
    let fit: Fit = body
        .fit
        .as_deref()
        .unwrap_or("symmetric")
        .parse()
        .map_err(ApiError::Unprocessable)?;
    let sensor = state.store.sensor(&body.satellite, &body.sensor).await?;
    let job = state
        .store
        .insert_job(&NewJob {
            sensor_key: sensor.key,
            start,
            end,
            method: method.as_str().into(),
            fit: fit.as_str().into(),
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

async fn list(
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

async fn get_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(state.store.job(&id).await?.into()))
}

async fn cancel(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    Ok(Json(state.store.cancel_job(&id).await?.into()))
}
