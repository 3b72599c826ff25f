-- Job leases. A running job is held by one service instance (`claimed_by`, an id generated at
-- each process start) until `lease_until_ns`, which the instance's heartbeat pushes forward
-- while the job runs. Only a job whose lease has expired is taken from its instance (queued
-- again, or failed once it has used up its attempts).
--
-- `claims` counts every claim (also those released at shutdown or after a transient database
-- error, which do not count in `attempts`): the worker's updates name the claim they hold, so
-- a worker whose job was taken over cannot overwrite it. `not_before_ns` holds a job requeued
-- after a transient error back until then; `retries` counts those requeues (the backoff).
ALTER TABLE jobs ADD COLUMN claimed_by TEXT;
ALTER TABLE jobs ADD COLUMN lease_until_ns INTEGER;
ALTER TABLE jobs ADD COLUMN claims INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN not_before_ns INTEGER;
ALTER TABLE jobs ADD COLUMN retries INTEGER NOT NULL DEFAULT 0;

CREATE INDEX jobs_by_lease ON jobs (status, lease_until_ns);
