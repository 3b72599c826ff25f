-- magcal store, version 15: the residual series of a calibration version, for the console's
-- plots (`GET .../calibrations/{version}/residuals`). Written by the job in the transaction
-- that stores the version; a version stored before this migration, or whose series could not
-- be computed, has no row.

CREATE TABLE calibration_residuals (
    sensor_key  INTEGER NOT NULL,
    version     INTEGER NOT NULL,
    -- The layout of `series` (`calibration::residuals`, stored form): 1.
    format      INTEGER NOT NULL CHECK (format = 1),
    -- Little-endian bytes: fine time bins, dipole-latitude bins and histograms of
    -- |B| − |R| and |(I+D)B − b| − |R| (see `crates/magcal-core/src/calibration/residuals_codec.rs`).
    series      BLOB NOT NULL,
    PRIMARY KEY (sensor_key, version),
    FOREIGN KEY (sensor_key, version) REFERENCES calibrations(sensor_key, version) ON DELETE CASCADE
);
