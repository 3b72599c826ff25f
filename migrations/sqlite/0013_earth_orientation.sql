-- magcal store, version 13: Earth-orientation (EOP) tables uploaded over the API.
-- Instants are INTEGER nanoseconds since the Unix epoch (UTC).

-- One uploaded IERS file (finals2000A or a C04 series), kept verbatim with what its parse gave.
-- The row with the highest id is the one in force; earlier uploads are never deleted, so the
-- SHA-256 and span a calibration version recorded can always be checked against the text.
CREATE TABLE earth_orientation (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    -- `finals2000a` or `c04` (`orbit::eop::EopFormat`).
    format       TEXT NOT NULL CHECK (format IN ('finals2000a', 'c04')),
    -- SHA-256 (hex) of `text`.
    sha256       TEXT NOT NULL,
    -- MJD (UTC) of the first and last rows of the table, and the same as instants.
    first_mjd    REAL NOT NULL,
    last_mjd     REAL NOT NULL,
    first_ns     INTEGER NOT NULL,
    last_ns      INTEGER NOT NULL,
    -- Rows of the table (lines read as values; header and blank-prediction lines excluded).
    row_count    INTEGER NOT NULL CHECK (row_count >= 1),
    -- The uploaded text, as received (UTF-8).
    text         TEXT NOT NULL,
    -- The name of the token that uploaded it (NULL when stored outside the API).
    uploaded_by  TEXT,
    created_ns   INTEGER NOT NULL,
    CHECK (last_mjd >= first_mjd),
    CHECK (last_ns >= first_ns)
);
