//! `GET /schedules/preview?cron=…&count=N[&after=…]`: the next due times of a cron expression,
//! computed as the scheduler computes them ([`crate::jobs::cron`], UTC), without creating a
//! schedule. The console shows them while an operator types a new schedule's expression.

use axum::Json;
use axum::extract::{Query, State};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::error::ErrorBody;
use super::schedules::MAX_CRON_CHARS;
use super::{ApiError, AppState, auth, parse_time};
use crate::jobs::cron::{CronError, CronSchedule};
use crate::store::{self, Role};
use crate::time::Epoch;

/// The most due times one preview answers.
pub const MAX_PREVIEW_COUNT: usize = 50;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Viewer, routes!(preview_schedule)))
}

/// Query of the preview.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct PreviewQuery {
    /// Five-field cron expression (UTC), as `cron` of `POST /schedules`.
    #[param(max_length = 256, example = "0 3 * * *")]
    pub cron: String,
    /// How many due times (1 to 50, default 5).
    #[param(minimum = 1, maximum = 50)]
    pub count: Option<usize>,
    /// The instant to count from (RFC 3339; default now): due times strictly after it.
    #[param(format = DateTime)]
    pub after: Option<String>,
}

/// The next due times of an expression.
#[derive(Debug, Serialize, ToSchema)]
pub struct SchedulePreview {
    /// The expression as parsed (trimmed).
    pub cron: String,
    /// The instant counted from, RFC 3339.
    #[schema(format = DateTime)]
    pub after: String,
    /// The next due times, oldest first, RFC 3339; fewer than `count` when the expression
    /// stops matching (a date that comes no more).
    pub due: Vec<String>,
}

/// Previews the next due times of a cron expression without creating a schedule.
#[utoipa::path(
    get,
    path = "/schedules/preview",
    tag = "schedules",
    params(PreviewQuery),
    responses(
        (status = 200, description = "The next due times.", body = SchedulePreview),
        (status = 400, description = "A malformed `count` or `after`, or an unknown parameter.", body = ErrorBody),
        (status = 422, description = "An invalid cron expression or one that is never due after `after`, a `count` out of range or an expression over 256 characters.", body = ErrorBody),
    )
)]
async fn preview_schedule(
    State(_state): State<AppState>,
    Query(q): Query<PreviewQuery>,
) -> Result<Json<SchedulePreview>, ApiError> {
    let after = match q.after.as_deref() {
        Some(t) => parse_time("after", t)?,
        None => store::now(),
    };
    let count = q.count.unwrap_or(5);
    if !(1..=MAX_PREVIEW_COUNT).contains(&count) {
        return Err(ApiError::Unprocessable(format!(
            "count must be from 1 to {MAX_PREVIEW_COUNT}, not {count}"
        )));
    }
    let (cron, due) = preview(&q.cron, after, count)?;
    Ok(Json(SchedulePreview {
        cron,
        after: after.to_rfc3339(),
        due: due.iter().map(|e| e.to_rfc3339()).collect(),
    }))
}

/// The trimmed expression and its first `count` due times after `after` (422 when it does not
/// parse, is too long or is never due).
fn preview(expression: &str, after: Epoch, count: usize) -> Result<(String, Vec<Epoch>), ApiError> {
    if expression.chars().count() > MAX_CRON_CHARS {
        return Err(ApiError::Unprocessable(format!(
            "cron: at most {MAX_CRON_CHARS} characters"
        )));
    }
    let cron: CronSchedule = expression
        .parse()
        .map_err(|e: CronError| ApiError::Unprocessable(e.to_string()))?;
    let mut due = Vec::with_capacity(count);
    let mut from = after;
    while due.len() < count {
        match cron.next_after(from) {
            Ok(next) => {
                due.push(next);
                from = next;
            }
            Err(e) if due.is_empty() => return Err(ApiError::Unprocessable(e.to_string())),
            Err(_) => break,
        }
    }
    Ok((cron.expression().to_string(), due))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: &str) -> Epoch {
        Epoch::parse_rfc3339(s).unwrap()
    }

    #[test]
    fn daily_at_three_gives_consecutive_days() {
        let (cron, due) = preview(" 0 3 * * * ", at("2026-06-01T03:00:00Z"), 3).unwrap();
        assert_eq!(cron, "0 3 * * *");
        let due: Vec<String> = due.iter().map(|e| e.to_rfc3339()).collect();
        assert_eq!(
            due,
            [
                "2026-06-02T03:00:00Z",
                "2026-06-03T03:00:00Z",
                "2026-06-04T03:00:00Z"
            ]
        );
    }

    #[test]
    fn bad_and_never_due_expressions_are_unprocessable() {
        let after = at("2026-06-01T00:00:00Z");
        for bad in ["61 * * * *", "0 0 30 2 *", "* * * * * *"] {
            let e = preview(bad, after, 5).unwrap_err();
            assert_eq!(e.status().as_u16(), 422, "{bad}: {e:?}");
        }
        let long = "0 ".repeat(200);
        assert_eq!(preview(&long, after, 5).unwrap_err().status().as_u16(), 422);
    }
}
