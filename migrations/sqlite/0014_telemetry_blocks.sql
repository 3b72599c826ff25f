-- magcal store, version 14: telemetry as packed blocks of consecutive samples.
-- Instants are INTEGER nanoseconds since the Unix epoch (UTC).
--
-- One row per block: up to a few thousand samples of one sensor with strictly increasing,
-- unique instants from `first_ns` to `last_ns` (both included), and their auxiliary channels
-- (by the ids of `telemetry_channels`), encoded by `magcal_core::telemetry::block` (binary,
-- little-endian; delta-of-delta times, decimal-aware or XOR value columns, zstd where it
-- pays). The blocks of a sensor never overlap in time, so the block holding an instant is the
-- one with the greatest `first_ns` not after it.
--
-- An ordinary (rowid) table: the rows carry blobs of tens of kilobytes, which SQLite keeps
-- better out of a WITHOUT ROWID b-tree; the unique constraint is the (sensor, first instant)
-- index every lookup uses.
--
-- The rows of the old `telemetry` table (one row per sample) are converted into blocks by
-- the service right after this migration, in one transaction that then drops that table
-- (`store::telemetry_blocks::convert_legacy`): SQL cannot encode blocks.
CREATE TABLE telemetry_blocks (
    sensor_key  INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    first_ns    INTEGER NOT NULL,
    last_ns     INTEGER NOT NULL,
    samples     INTEGER NOT NULL CHECK (samples >= 1),
    data        BLOB NOT NULL,
    CHECK (last_ns >= first_ns),
    UNIQUE (sensor_key, first_ns)
);
