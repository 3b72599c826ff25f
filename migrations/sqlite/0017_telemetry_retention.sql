-- magcal store, version 17: telemetry retention.
--
-- `sensors.retain_telemetry_days`: the sensor's own retention (whole days, 1 to 36500); NULL
-- follows the service's `--retain-telemetry-days` (by default: keep everything).
--
-- `telemetry_removed`: one row per sweep that dropped blocks of a sensor: the span of the
-- dropped samples (`first_ns` to `last_ns`, both included), the sweep's cut-off (`before_ns`:
-- every dropped block's newest sample was older than it) and the retention in days that set
-- it, with what was dropped. A job whose window reaches into such a span fails with the
-- reason, instead of calibrating what is left. Versions are never touched: they keep their
-- window, input SHA-256, parameters and residual series.
ALTER TABLE sensors ADD COLUMN retain_telemetry_days INTEGER
    CHECK (retain_telemetry_days IS NULL OR retain_telemetry_days BETWEEN 1 AND 36500);

CREATE TABLE telemetry_removed (
    id          INTEGER PRIMARY KEY,
    sensor_key  INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    first_ns    INTEGER NOT NULL,
    last_ns     INTEGER NOT NULL,
    before_ns   INTEGER NOT NULL,
    days        INTEGER NOT NULL CHECK (days >= 1),
    blocks      INTEGER NOT NULL CHECK (blocks >= 1),
    samples     INTEGER NOT NULL,
    bytes       INTEGER NOT NULL,
    removed_ns  INTEGER NOT NULL,
    CHECK (last_ns >= first_ns)
);
CREATE INDEX telemetry_removed_by_sensor ON telemetry_removed (sensor_key, first_ns);
