//! What the console's fleet page shows of every sensor, in a few queries over all sensors at
//! once: the satellites with their sensors, and per sensor the version in force and the
//! latest candidate (the newest job is [`Store::latest_job_per_sensor`], the schedules
//! [`Store::schedules`]).

use std::collections::HashMap;

use super::calibrations::CalibrationStatus;
use super::query_as;
use super::{Store, StoreError, decode};
use crate::time::Epoch;

/// A satellite with its sensors, for the fleet summary.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSatellite {
    /// Satellite id.
    pub id: String,
    /// Its name.
    pub name: String,
    /// Its sensors, by id.
    pub sensors: Vec<FleetSensor>,
}

/// One sensor of the fleet summary.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSensor {
    /// Sensor key.
    pub key: i64,
    /// Sensor id.
    pub id: String,
    /// Isotropic noise sigma, nT, when known.
    pub noise_sigma_nt: Option<f64>,
    /// The version in force: the newest approved or uplinked one.
    pub in_force: Option<VersionSummary>,
    /// The newest candidate.
    pub latest_candidate: Option<VersionSummary>,
    /// How many versions the sensor has.
    pub versions: i64,
}

/// A version as the fleet summary names it.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionSummary {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// Computation instant.
    pub created: Epoch,
}

/// A row of the sensor query.
#[derive(sqlx::FromRow)]
struct SensorRow {
    satellite_id: String,
    satellite_name: String,
    key: Option<i64>,
    id: Option<String>,
    noise_sigma_nt: Option<f64>,
    versions: i64,
}

/// A row of the version query.
#[derive(sqlx::FromRow)]
struct VersionRow {
    sensor_key: i64,
    version: i64,
    status: String,
    created_ns: i64,
}

impl Store {
    /// Every satellite (by id) with its sensors (by id), each with its version in force and
    /// its newest candidate.
    pub async fn fleet(&self) -> Result<Vec<FleetSatellite>, StoreError> {
        let sensors: Vec<SensorRow> = query_as(
            "SELECT sa.id AS satellite_id, sa.name AS satellite_name, se.key, se.id, se.noise_sigma_nt, \
             (SELECT COUNT(*) FROM calibrations c WHERE c.sensor_key = se.key) AS versions \
             FROM satellites sa LEFT JOIN sensors se ON se.satellite_id = sa.id ORDER BY sa.id, se.id",
        )
        .fetch_all(self.pool())
        .await?;
        // Per sensor, the newest version of each of two groups: in force (approved or
        // uplinked) and candidate.
        let versions: Vec<VersionRow> = query_as(
            "SELECT sensor_key, version, status, created_ns FROM (SELECT sensor_key, version, status, created_ns, \
             ROW_NUMBER() OVER (PARTITION BY sensor_key, status = 'candidate' ORDER BY version DESC) AS n \
             FROM calibrations WHERE status IN ('approved', 'uplinked', 'candidate')) AS ranked WHERE n = 1",
        )
        .fetch_all(self.pool())
        .await?;
        let mut out: Vec<FleetSatellite> = Vec::new();
        for row in sensors {
            if out.last().is_none_or(|s| s.id != row.satellite_id) {
                out.push(FleetSatellite {
                    id: row.satellite_id.clone(),
                    name: row.satellite_name.clone(),
                    sensors: Vec::new(),
                });
            }
            let (Some(key), Some(id), Some(satellite)) = (row.key, row.id, out.last_mut()) else {
                continue;
            };
            satellite.sensors.push(FleetSensor {
                key,
                id,
                noise_sigma_nt: row.noise_sigma_nt,
                in_force: None,
                latest_candidate: None,
                versions: row.versions,
            });
        }
        let at: HashMap<i64, (usize, usize)> = out
            .iter()
            .enumerate()
            .flat_map(|(i, s)| {
                s.sensors
                    .iter()
                    .enumerate()
                    .map(move |(j, e)| (e.key, (i, j)))
            })
            .collect();
        for v in versions {
            let status: CalibrationStatus = decode(&v.status, "calibration status")?;
            let summary = VersionSummary {
                version: v.version,
                status,
                created: Epoch::from_unix_ns(v.created_ns),
            };
            if let Some(&(i, j)) = at.get(&v.sensor_key) {
                let sensor = &mut out[i].sensors[j];
                if status == CalibrationStatus::Candidate {
                    sensor.latest_candidate = Some(summary);
                } else {
                    sensor.in_force = Some(summary);
                }
            }
        }
        Ok(out)
    }
}
