-- magcal store, version 12: the maximum age of element sets for a job, and for the jobs a
-- schedule queues. A TLE serves the instants at most this many days from its epoch (on either
-- side) when a job stitches ephemerides; NULL: the service's default (`serve
-- --tle-max-age-days`, 3 days).
ALTER TABLE jobs ADD COLUMN tle_max_age_days REAL CHECK (tle_max_age_days IS NULL OR tle_max_age_days > 0);
ALTER TABLE schedules ADD COLUMN tle_max_age_days REAL CHECK (tle_max_age_days IS NULL OR tle_max_age_days > 0);
