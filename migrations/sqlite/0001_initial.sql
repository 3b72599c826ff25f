-- magcal store, version 1. Instants are INTEGER nanoseconds since the Unix epoch (UTC).

CREATE TABLE satellites (
    id          TEXT PRIMARY KEY NOT NULL,
    name        TEXT NOT NULL,
    created_ns  INTEGER NOT NULL
);

-- Magnetometers. `key` is a compact integer handle used by the telemetry table.
CREATE TABLE sensors (
    key             INTEGER PRIMARY KEY,
    satellite_id    TEXT NOT NULL REFERENCES satellites(id) ON DELETE RESTRICT,
    id              TEXT NOT NULL,
    noise_sigma_nt  REAL CHECK (noise_sigma_nt IS NULL OR noise_sigma_nt > 0),
    created_ns      INTEGER NOT NULL,
    UNIQUE (satellite_id, id)
);

-- One row per sample; a repeated (sensor, instant) is not stored twice.
CREATE TABLE telemetry (
    sensor_key  INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    t_ns        INTEGER NOT NULL,
    bx_nt       REAL NOT NULL,
    by_nt       REAL NOT NULL,
    bz_nt       REAL NOT NULL,
    PRIMARY KEY (sensor_key, t_ns)
) WITHOUT ROWID;

-- Uploaded ephemerides: the original text and its parsed span.
CREATE TABLE ephemerides (
    id            INTEGER PRIMARY KEY,
    satellite_id  TEXT NOT NULL REFERENCES satellites(id) ON DELETE RESTRICT,
    kind          TEXT NOT NULL CHECK (kind IN ('oem', 'tle', 'csv')),
    frame         TEXT,
    object_name   TEXT,
    start_ns      INTEGER NOT NULL,
    end_ns        INTEGER NOT NULL,
    sha256        TEXT NOT NULL,
    text          TEXT NOT NULL,
    created_ns    INTEGER NOT NULL,
    CHECK (end_ns >= start_ns)
);
CREATE INDEX ephemerides_by_span ON ephemerides (satellite_id, start_ns, end_ns);

-- Calibration jobs. A worker claims a queued job by setting it running; a job left running by a
-- process that died is queued again at the next start-up.
CREATE TABLE jobs (
    id                TEXT PRIMARY KEY NOT NULL,
    sensor_key        INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    start_ns          INTEGER NOT NULL,
    end_ns            INTEGER NOT NULL,
    method            TEXT NOT NULL,
    fit               TEXT NOT NULL,
    status            TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    progress          REAL NOT NULL DEFAULT 0,
    stage             TEXT,
    error             TEXT,
    attempts          INTEGER NOT NULL DEFAULT 0,
    created_ns        INTEGER NOT NULL,
    started_ns        INTEGER,
    finished_ns       INTEGER,
    CHECK (end_ns > start_ns)
);
CREATE INDEX jobs_by_status ON jobs (status, created_ns);

-- Calibration parameter sets, numbered per sensor; the numbers never change once written.
-- `job_id` is unique: a job yields at most one version, even across crashes.
CREATE TABLE calibrations (
    sensor_key    INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    version       INTEGER NOT NULL CHECK (version >= 1),
    status        TEXT NOT NULL CHECK (status IN ('candidate', 'approved', 'rejected', 'uplinked', 'superseded')),
    job_id        TEXT UNIQUE REFERENCES jobs(id),
    method        TEXT NOT NULL,
    fit           TEXT NOT NULL,
    start_ns      INTEGER NOT NULL,
    end_ns        INTEGER NOT NULL,
    input_sha256  TEXT NOT NULL,
    body          TEXT NOT NULL,
    created_ns    INTEGER NOT NULL,
    PRIMARY KEY (sensor_key, version)
);

-- The audit trail of every lifecycle change of a calibration version.
CREATE TABLE calibration_events (
    id           INTEGER PRIMARY KEY,
    sensor_key   INTEGER NOT NULL,
    version      INTEGER NOT NULL,
    from_status  TEXT,
    to_status    TEXT NOT NULL,
    actor        TEXT NOT NULL,
    note         TEXT,
    at_ns        INTEGER NOT NULL,
    FOREIGN KEY (sensor_key, version) REFERENCES calibrations(sensor_key, version)
);
CREATE INDEX calibration_events_by_version ON calibration_events (sensor_key, version);
