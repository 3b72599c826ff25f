-- magcal store, version 2: periodic recalibration. Instants are INTEGER nanoseconds since the
-- Unix epoch (UTC).

-- A schedule: a five-field cron expression (UTC) and a window length per sensor. A deleted
-- schedule keeps its row (deleted_ns set) so that its runs keep their history.
CREATE TABLE schedules (
    id           TEXT PRIMARY KEY NOT NULL,
    sensor_key   INTEGER NOT NULL REFERENCES sensors(key) ON DELETE RESTRICT,
    cron         TEXT NOT NULL,
    window_s     INTEGER NOT NULL CHECK (window_s > 0),
    method       TEXT NOT NULL,
    fit          TEXT NOT NULL,
    min_samples  INTEGER CHECK (min_samples IS NULL OR min_samples >= 1),
    created_ns   INTEGER NOT NULL,
    deleted_ns   INTEGER
);
CREATE INDEX schedules_by_creation ON schedules (created_ns);

-- What the scheduler did at each due time of a schedule: enqueued a job for the window
-- [due - window, due), or skipped it with a reason. The primary key is the exactly-once
-- guarantee: a due time has at most one run, across restarts and concurrent schedulers.
CREATE TABLE schedule_runs (
    schedule_id  TEXT NOT NULL REFERENCES schedules(id) ON DELETE RESTRICT,
    due_ns       INTEGER NOT NULL,
    status       TEXT NOT NULL CHECK (status IN ('enqueued', 'skipped')),
    job_id       TEXT UNIQUE REFERENCES jobs(id),
    reason       TEXT,
    at_ns        INTEGER NOT NULL,
    PRIMARY KEY (schedule_id, due_ns),
    CHECK ((status = 'enqueued' AND job_id IS NOT NULL AND reason IS NULL)
        OR (status = 'skipped' AND job_id IS NULL AND reason IS NOT NULL))
) WITHOUT ROWID;
