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
        let mut reports = self
            .import_mcap_files(satellite_id, default_sensor, std::slice::from_ref(contents))
            .await?;
        reports
            .pop()
            .ok_or_else(|| StoreError::Corrupt("an import of one file gave no report".into()))
    }

    /// Stores the imported channels of several MCAP files (the files of a rosbag2 folder, in
    /// recording order) in one transaction: all or nothing. Duplicates across the files are
    /// counted as within one file (a later file's instant that an earlier one stored is a
    /// duplicate or a conflict). One report per file, in the same order.
    pub async fn import_mcap_files(
        &self,
        satellite_id: &str,
        default_sensor: &str,
        files: &[McapContents],
    ) -> Result<Vec<McapImportReport>, StoreError> {
        let mut keys: Vec<(&str, i64)> = Vec::new();
        for contents in files {
            for id in std::iter::once(default_sensor).chain(contents.sensor_ids(default_sensor)) {
                if !keys.iter().any(|(k, _)| *k == id) {
                    keys.push((id, self.sensor(satellite_id, id).await?.key));
                }
            }
        }
        let mut batches: Vec<(i64, &[TelemetrySample], &AuxColumns)> = Vec::new();
        let mut per_file = Vec::with_capacity(files.len());
        for contents in files {
            let file_batches = contents.batches(default_sensor);
            per_file.push(file_batches.len());
            for (id, samples, aux) in file_batches {
                let key = keys.iter().find(|(k, _)| *k == id).map(|(_, key)| *key);
                let key = key.ok_or_else(|| StoreError::NotFound(format!("sensor {id:?}")))?;
                batches.push((key, samples, aux));
            }
        }
        let counts = self.insert_telemetry_many(&batches).await?;
        let mut counts = counts.iter().map(|c| StoredCounts {
            imported: c.stored,
            duplicates: c.duplicates,
            conflicts: c.conflicts,
        });
        Ok(files
            .iter()
            .zip(per_file)
            .map(|(contents, n)| {
                let file_counts: Vec<StoredCounts> = counts.by_ref().take(n).collect();
                contents.report(default_sensor, &file_counts)
            })
            .collect())
    }
}
