-- Uploaded attitude histories (CCSDS AEM or the attitude CSV): the original text, its parsed
-- span (UTC, ns since 1970), the reference frames of its segments and its record count.
CREATE TABLE attitudes (
    id            INTEGER PRIMARY KEY,
    satellite_id  TEXT NOT NULL REFERENCES satellites(id) ON DELETE RESTRICT,
    kind          TEXT NOT NULL CHECK (kind IN ('aem', 'csv')),
    frames        TEXT NOT NULL,
    object_name   TEXT,
    start_ns      INTEGER NOT NULL,
    end_ns        INTEGER NOT NULL,
    records       INTEGER NOT NULL CHECK (records > 0),
    sha256        TEXT NOT NULL,
    text          TEXT NOT NULL,
    created_ns    INTEGER NOT NULL,
    CHECK (end_ns >= start_ns)
);
CREATE INDEX attitudes_by_span ON attitudes (satellite_id, start_ns, end_ns);
