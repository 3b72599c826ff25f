-- magcal store, version 11: index series for the external-field model, and the flight-model
-- options of jobs and schedules. Instants are INTEGER nanoseconds since the Unix epoch (UTC).

-- An index series (Dst, a ring-current index; nT) by name. Posting a name again replaces the
-- series (`created_ns` is kept, `updated_ns` set); a version records the SHA-256 and span of the
-- series it was computed with, so a replaced series leaves the provenance of old versions intact.
CREATE TABLE indices (
    name          TEXT PRIMARY KEY NOT NULL,
    value_column  TEXT NOT NULL,
    start_ns      INTEGER NOT NULL,
    end_ns        INTEGER NOT NULL,
    points        INTEGER NOT NULL CHECK (points >= 1),
    sha256        TEXT NOT NULL,
    created_ns    INTEGER NOT NULL,
    updated_ns    INTEGER NOT NULL,
    CHECK (end_ns >= start_ns)
);

-- The points of a series, strictly increasing in time.
CREATE TABLE index_values (
    name      TEXT NOT NULL REFERENCES indices(name) ON DELETE CASCADE,
    t_ns      INTEGER NOT NULL,
    value_nt  REAL NOT NULL,
    PRIMARY KEY (name, t_ns)
) WITHOUT ROWID;

-- The flight-model options of a job or schedule (JSON of `store::JobModel`); NULL: the
-- 9-parameter model, as before.
ALTER TABLE jobs ADD COLUMN model TEXT;
ALTER TABLE schedules ADD COLUMN model TEXT;
