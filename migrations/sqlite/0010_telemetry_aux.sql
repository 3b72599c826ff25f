-- Auxiliary channels of telemetry (temperatures, coil currents, mask flags).
--
-- Each sensor has a dictionary of the channel names it has received, numbered from 1 in the
-- order they first arrived; a sample's values are stored with it in `telemetry.aux`, a blob of
-- (u16 channel id, f64 value) pairs, both little-endian, 10 bytes a channel, in increasing id
-- order. `aux` is NULL when the sample has no channel, so every row stored before this
-- migration is unchanged (and so are the input SHA-256s of the versions computed from them).
CREATE TABLE telemetry_channels (
    sensor_key  INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    id          INTEGER NOT NULL CHECK (id BETWEEN 1 AND 65535),
    name        TEXT NOT NULL,
    PRIMARY KEY (sensor_key, id),
    UNIQUE (sensor_key, name)
) WITHOUT ROWID;

ALTER TABLE telemetry ADD COLUMN aux BLOB
    CHECK (aux IS NULL OR (length(aux) > 0 AND length(aux) % 10 = 0));
