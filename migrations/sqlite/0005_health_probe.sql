-- One row rewritten by every health check: proves the database can take a write.
CREATE TABLE health_probe (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    checked_ns INTEGER NOT NULL
);
