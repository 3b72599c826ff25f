-- Whether a job (and the jobs a schedule queues) estimates the time shift of the
-- magnetometer's time tags with the vector fit (`"time_shift": true`, method `vector` only).
-- Existing jobs and schedules did not: 0.
ALTER TABLE jobs ADD COLUMN time_shift BIGINT NOT NULL DEFAULT 0 CHECK (time_shift IN (0, 1));
ALTER TABLE schedules ADD COLUMN time_shift BIGINT NOT NULL DEFAULT 0 CHECK (time_shift IN (0, 1));
