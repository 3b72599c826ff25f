//! A loaded database in a second: copies a sensor's version 1 (with its residual series and
//! creation event) into versions 2..=N with SQL, varying b1 so that the trend and Δ/σ are not
//! flat. Shared by the loaded-console browser test and `benches/console.rs`.
//!
//! The copies are `superseded`, except version N − 10 (`approved`: the version in force) and
//! the newest five (`candidate`); version 2 has no residual series, as a version stored before
//! series existed.

use sqlx::Connection as _;

/// The version of the seeded sensor that has no residual series.
pub const WITHOUT_SERIES: i64 = 2;

/// Copies version 1 of `satellite`/`sensor` in the database file `database` into versions 2
/// to `versions`; returns the version in force.
pub async fn seed_versions(
    database: &std::path::Path,
    satellite: &str,
    sensor: &str,
    versions: i64,
) -> i64 {
    assert!(versions > 20, "seed at least 21 versions");
    let url = format!("sqlite://{}", database.display());
    let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let (key,): (i64,) =
        sqlx::query_as("SELECT key FROM sensors WHERE satellite_id = ? AND id = ?")
            .bind(satellite)
            .bind(sensor)
            .fetch_one(&mut conn)
            .await
            .unwrap();
    let in_force = versions - 10;
    let mut tx = conn.begin().await.unwrap();
    sqlx::query(
        "WITH RECURSIVE n(k) AS (SELECT 2 UNION ALL SELECT k + 1 FROM n WHERE k < ?2) \
         INSERT INTO calibrations (sensor_key, version, status, job_id, method, fit, start_ns, end_ns, input_sha256, body, created_ns) \
         SELECT c.sensor_key, n.k, \
           CASE WHEN n.k = ?3 THEN 'approved' WHEN n.k > ?2 - 5 THEN 'candidate' ELSE 'superseded' END, \
           NULL, c.method, c.fit, c.start_ns, c.end_ns, c.input_sha256, \
           json_set(c.body, '$.bias[0]', json_extract(c.body, '$.bias[0]') + ((n.k * 7) % 23 - 11) * 20.0), \
           c.created_ns + n.k * 1000000000 \
         FROM calibrations c, n WHERE c.sensor_key = ?1 AND c.version = 1",
    )
    .bind(key)
    .bind(versions)
    .bind(in_force)
    .execute(&mut *tx)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO calibration_residuals (sensor_key, version, format, series) \
         SELECT c.sensor_key, c.version, r.format, r.series FROM calibrations c \
         JOIN calibration_residuals r ON r.sensor_key = c.sensor_key AND r.version = 1 \
         WHERE c.sensor_key = ?1 AND c.version > 1 AND c.version <> ?2",
    )
    .bind(key)
    .bind(WITHOUT_SERIES)
    .execute(&mut *tx)
    .await
    .unwrap();
    sqlx::query(
        "INSERT INTO calibration_events (sensor_key, version, from_status, to_status, actor, note, at_ns) \
         SELECT sensor_key, version, NULL, 'candidate', 'seed', NULL, created_ns FROM calibrations \
         WHERE sensor_key = ?1 AND version > 1",
    )
    .bind(key)
    .execute(&mut *tx)
    .await
    .unwrap();
    tx.commit().await.unwrap();
    conn.close().await.unwrap();
    in_force
}
