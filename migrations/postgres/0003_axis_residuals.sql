-- The per-axis residual series of a vector version (method `vector`), beside its scalar
-- series: the residual along each body axis against time (`GET .../residuals`, member
-- `body_axes`). NULL for every other version and for vector versions stored before.
-- Little-endian bytes, "MCAR" format 1 (see `crates/magcal-core/src/calibration/axis_residuals.rs`).
ALTER TABLE calibration_residuals ADD COLUMN axes BYTEA;
