//! The fleet summary of the console's first page, in one request: `GET /fleet` (viewer) gives
//! every satellite with its sensors, and per sensor the version in force, the newest
//! candidate, the newest job and the next scheduled run.

use std::collections::HashMap;

use axum::Json;
use axum::extract::State;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::jobs::JobView;
use super::schedules::next_due;
use super::{ApiError, AppState, auth};
use crate::store::{self, CalibrationStatus, Role, VersionSummary};
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Viewer, routes!(get_fleet)))
}

/// A version named by the summary.
#[derive(Debug, Serialize, ToSchema)]
pub struct FleetVersion {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// Computation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
}

impl From<VersionSummary> for FleetVersion {
    fn from(v: VersionSummary) -> Self {
        Self {
            version: v.version,
            status: v.status,
            created: v.created.to_rfc3339(),
        }
    }
}

/// The next due time of a sensor's schedules.
#[derive(Debug, Serialize, ToSchema)]
pub struct FleetNextRun {
    /// The schedule that is due first.
    pub schedule_id: String,
    /// Its next due time, RFC 3339.
    #[schema(format = DateTime)]
    pub due: String,
}

/// One sensor of the fleet.
#[derive(Debug, Serialize, ToSchema)]
pub struct FleetSensorView {
    /// Sensor id.
    pub id: String,
    /// Isotropic noise sigma, nT (`null`: estimated by each job).
    pub noise_sigma_nt: Option<f64>,
    /// How many versions it has.
    pub versions: i64,
    /// The version in force (newest approved or uplinked), `null` when none.
    pub in_force: Option<FleetVersion>,
    /// The newest candidate, `null` when none.
    pub latest_candidate: Option<FleetVersion>,
    /// The newest job (by submission), as `GET /jobs/{id}` gives it; `null` when none.
    pub last_job: Option<JobView>,
    /// The earliest next due time of its schedules, `null` without a schedule.
    pub next_run: Option<FleetNextRun>,
}

/// One satellite of the fleet.
#[derive(Debug, Serialize, ToSchema)]
pub struct FleetSatelliteView {
    /// Satellite id.
    pub id: String,
    /// Its name.
    pub name: String,
    /// Its sensors, by id.
    pub sensors: Vec<FleetSensorView>,
}

/// The fleet summary.
#[derive(Debug, Serialize, ToSchema)]
pub struct FleetView {
    /// Every satellite, by id.
    pub satellites: Vec<FleetSatelliteView>,
}

/// Every satellite and sensor, each sensor with its versions, newest job and next run.
///
/// Per sensor: the version in force (newest approved or uplinked), the newest candidate, the
/// newest job (by submission) and the earliest next due time of its schedules.
#[utoipa::path(
    get,
    path = "/fleet",
    tag = "satellites",
    responses(
        (status = 200, description = "The fleet summary.", body = FleetView),
    )
)]
async fn get_fleet(State(state): State<AppState>) -> Result<Json<FleetView>, ApiError> {
    let fleet = state.store.fleet().await?;
    let mut jobs: HashMap<i64, JobView> = state
        .store
        .latest_job_per_sensor()
        .await?
        .into_iter()
        .map(|j| (j.sensor_key, JobView::from(j)))
        .collect();
    let now = store::now();
    let mut next: HashMap<i64, (Epoch, String)> = HashMap::new();
    for schedule in state.store.schedules().await? {
        let Some(due) = next_due(&schedule, now) else {
            continue;
        };
        let sooner = next
            .get(&schedule.sensor_key)
            .is_none_or(|(d, id)| (due, &schedule.id) < (*d, id));
        if sooner {
            next.insert(schedule.sensor_key, (due, schedule.id));
        }
    }
    let satellites = fleet
        .into_iter()
        .map(|sat| FleetSatelliteView {
            id: sat.id,
            name: sat.name,
            sensors: sat
                .sensors
                .into_iter()
                .map(|s| FleetSensorView {
                    last_job: jobs.remove(&s.key),
                    next_run: next.remove(&s.key).map(|(due, schedule_id)| FleetNextRun {
                        schedule_id,
                        due: due.to_rfc3339(),
                    }),
                    id: s.id,
                    noise_sigma_nt: s.noise_sigma_nt,
                    versions: s.versions,
                    in_force: s.in_force.map(Into::into),
                    latest_candidate: s.latest_candidate.map(Into::into),
                })
                .collect(),
        })
        .collect();
    Ok(Json(FleetView { satellites }))
}
