//! MCAP imports: resolve the sensors of decoded MCAP contents and store every channel in one
//! transaction (the shared back end of `magcal import mcap` and the HTTP endpoint).

use super::{Store, StoreError};
use crate::telemetry::mcap::{McapContents, McapImportReport, StoredCounts};
use crate::telemetry::{AuxColumns, TelemetrySample};

impl Store {
    /// Stores the samples of `contents` (with their joined auxiliary channels) for satellite
    /// `satellite_id` in one transaction (all or nothing) and reports per channel. Channels without a sensor of their own go to
    /// `default_sensor`. Every sensor involved, the default one included, must exist
    /// (`NotFound` otherwise, and nothing is stored).
    pub async fn import_mcap(
        &self,
        satellite_id: &str,
        default_sensor: &str,
        contents: &McapContents,
    ) -> Result<McapImportReport, StoreError> {
        let mut keys: Vec<(&str, i64)> = Vec::new();
        for id in std::iter::once(default_sensor).chain(contents.sensor_ids(default_sensor)) {
            if !keys.iter().any(|(k, _)| *k == id) {
                keys.push((id, self.sensor(satellite_id, id).await?.key));
            }
        }
        let batches: Vec<(i64, &[TelemetrySample], &AuxColumns)> = contents
            .batches(default_sensor)
            .into_iter()
            .map(|(id, samples, aux)| {
                let key = keys.iter().find(|(k, _)| *k == id).map(|(_, key)| *key);
                key.map(|key| (key, samples, aux))
                    .ok_or_else(|| StoreError::NotFound(format!("sensor {id:?}")))
            })
            .collect::<Result<_, _>>()?;
        let counts = self.insert_telemetry_many(&batches).await?;
        let counts: Vec<StoredCounts> = counts
            .iter()
            .map(|c| StoredCounts {
                imported: c.stored,
                duplicates: c.duplicates,
                conflicts: c.conflicts,
            })
            .collect();
        Ok(contents.report(default_sensor, &counts))
    }
}
