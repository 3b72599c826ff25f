//! Satellites and their magnetometers (sensors).

use super::{Store, StoreError, is_unique_violation, now};
use super::{query, query_as, query_scalar};
use crate::time::Epoch;

/// A satellite.
#[derive(Debug, Clone, PartialEq)]
pub struct Satellite {
    /// Client-chosen slug.
    pub id: String,
    /// Human-readable name.
    pub name: String,
    /// When it was created.
    pub created: Epoch,
}

/// A magnetometer of a satellite.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    /// Internal integer handle (telemetry, jobs and versions refer to it).
    pub key: i64,
    /// The satellite's id.
    pub satellite_id: String,
    /// Client-chosen slug, unique per satellite.
    pub id: String,
    /// Isotropic noise sigma, nT, when known.
    pub noise_sigma_nt: Option<f64>,
    /// When it was created.
    pub created: Epoch,
}

/// A `satellites` row.
#[derive(sqlx::FromRow)]
struct SatelliteRow {
    id: String,
    name: String,
    created_ns: i64,
}

impl From<SatelliteRow> for Satellite {
    fn from(row: SatelliteRow) -> Self {
        Satellite {
            id: row.id,
            name: row.name,
            created: Epoch::from_unix_ns(row.created_ns),
        }
    }
}

/// A `sensors` row.
#[derive(sqlx::FromRow)]
struct SensorRow {
    key: i64,
    satellite_id: String,
    id: String,
    noise_sigma_nt: Option<f64>,
    created_ns: i64,
}

impl From<SensorRow> for Sensor {
    fn from(row: SensorRow) -> Self {
        Sensor {
            key: row.key,
            satellite_id: row.satellite_id,
            id: row.id,
            noise_sigma_nt: row.noise_sigma_nt,
            created: Epoch::from_unix_ns(row.created_ns),
        }
    }
}

impl Store {
    /// Creates a satellite; `Conflict` if the id exists.
    pub async fn insert_satellite(&self, id: &str, name: &str) -> Result<Satellite, StoreError> {
        let created = now();
        query("INSERT INTO satellites (id, name, created_ns) VALUES (?, ?, ?)")
            .bind(id)
            .bind(name)
            .bind(created.unix_ns())
            .execute(self.pool())
            .await
            .map_err(|e| {
                if is_unique_violation(&e) {
                    StoreError::Conflict(format!("satellite {id:?} already exists"))
                } else {
                    e.into()
                }
            })?;
        Ok(Satellite {
            id: id.to_string(),
            name: name.to_string(),
            created,
        })
    }

    /// All satellites, newest first.
    pub async fn satellites(&self) -> Result<Vec<Satellite>, StoreError> {
        let rows: Vec<SatelliteRow> = query_as(
            "SELECT id, name, created_ns FROM satellites ORDER BY created_ns DESC, id DESC",
        )
        .fetch_all(self.pool())
        .await?;
        Ok(rows.into_iter().map(Satellite::from).collect())
    }

    /// One satellite; `NotFound` if it does not exist.
    pub async fn satellite(&self, id: &str) -> Result<Satellite, StoreError> {
        let row: SatelliteRow =
            query_as("SELECT id, name, created_ns FROM satellites WHERE id = ?")
                .bind(id)
                .fetch_optional(self.pool())
                .await?
                .ok_or_else(|| StoreError::NotFound(format!("satellite {id:?}")))?;
        Ok(row.into())
    }

    /// Creates a sensor of an existing satellite; `Conflict` if the id exists there.
    pub async fn insert_sensor(
        &self,
        satellite_id: &str,
        id: &str,
        noise_sigma_nt: Option<f64>,
    ) -> Result<Sensor, StoreError> {
        self.satellite(satellite_id).await?;
        let created = now();
        let key: i64 = query_scalar(
            "INSERT INTO sensors (satellite_id, id, noise_sigma_nt, created_ns) VALUES (?, ?, ?, ?) RETURNING key",
        )
        .bind(satellite_id)
        .bind(id)
        .bind(noise_sigma_nt)
        .bind(created.unix_ns())
        .fetch_one(self.pool())
        .await
        .map_err(|e| {
            if is_unique_violation(&e) {
                StoreError::Conflict(format!("sensor {id:?} of satellite {satellite_id:?} already exists"))
            } else {
                e.into()
            }
        })?;
        Ok(Sensor {
            key,
            satellite_id: satellite_id.to_string(),
            id: id.to_string(),
            noise_sigma_nt,
            created,
        })
    }

    /// The sensors of a satellite, newest first; `NotFound` for an unknown satellite.
    pub async fn sensors(&self, satellite_id: &str) -> Result<Vec<Sensor>, StoreError> {
        self.satellite(satellite_id).await?;
        let rows: Vec<SensorRow> = query_as(
            "SELECT key, satellite_id, id, noise_sigma_nt, created_ns FROM sensors WHERE satellite_id = ? ORDER BY created_ns DESC, key DESC",
        )
        .bind(satellite_id)
        .fetch_all(self.pool())
        .await?;
        Ok(rows.into_iter().map(Sensor::from).collect())
    }

    /// One sensor; `NotFound` names the satellite or the sensor that is missing.
    pub async fn sensor(&self, satellite_id: &str, id: &str) -> Result<Sensor, StoreError> {
        let row: Option<SensorRow> = query_as("SELECT key, satellite_id, id, noise_sigma_nt, created_ns FROM sensors WHERE satellite_id = ? AND id = ?")
            .bind(satellite_id)
            .bind(id)
            .fetch_optional(self.pool())
            .await?;
        match row {
            Some(row) => Ok(row.into()),
            None => {
                self.satellite(satellite_id).await?;
                Err(StoreError::NotFound(format!(
                    "sensor {id:?} of satellite {satellite_id:?}"
                )))
            }
        }
    }

    /// The sensor with internal handle `key`.
    pub async fn sensor_by_key(&self, key: i64) -> Result<Sensor, StoreError> {
        let row: SensorRow = query_as(
            "SELECT key, satellite_id, id, noise_sigma_nt, created_ns FROM sensors WHERE key = ?",
        )
        .bind(key)
        .fetch_optional(self.pool())
        .await?
        .ok_or_else(|| StoreError::NotFound(format!("sensor #{key}")))?;
        Ok(row.into())
    }
}
