//! A database of the schema before packed blocks (migrations 1 to 13: one `telemetry` row per
//! sample, channels in a per-row blob) upgrades on open: the old table becomes blocks and is
//! dropped, every sample and channel value reads back bit for bit, and the input SHA-256 of
//! every stored version is still that of the samples read back from its window.

use std::path::Path;

use magcal::store::Store;
use magcal::time::Epoch;
use sqlx::migrate::{Migration, MigrationType, Migrator};
use sqlx::{Row, SqlSafeStr, SqlitePool};

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/store-v0/magcal.db");

/// Migrations 1 to 13 exactly as the release before blocks embedded them.
const PREVIOUS: &[(i64, &str, &str)] = &[
    (
        1,
        "initial",
        include_str!("../../migrations/sqlite/0001_initial.sql"),
    ),
    (
        2,
        "schedules",
        include_str!("../../migrations/sqlite/0002_schedules.sql"),
    ),
    (
        3,
        "tokens",
        include_str!("../../migrations/sqlite/0003_tokens.sql"),
    ),
    (
        4,
        "job leases",
        include_str!("../../migrations/sqlite/0004_job_leases.sql"),
    ),
    (
        5,
        "health probe",
        include_str!("../../migrations/sqlite/0005_health_probe.sql"),
    ),
    (
        9,
        "typed versions",
        include_str!("../../migrations/sqlite/0009_typed_versions.sql"),
    ),
    (
        10,
        "telemetry aux",
        include_str!("../../migrations/sqlite/0010_telemetry_aux.sql"),
    ),
    (
        11,
        "indices and models",
        include_str!("../../migrations/sqlite/0011_indices_and_models.sql"),
    ),
    (
        12,
        "tle max age",
        include_str!("../../migrations/sqlite/0012_tle_max_age.sql"),
    ),
    (
        13,
        "earth orientation",
        include_str!("../../migrations/sqlite/0013_earth_orientation.sql"),
    ),
];

/// (sensor, t_ns, field bits, channel pairs as (id, bits)) of every old row.
type OldRow = (i64, i64, [u64; 3], Vec<(u16, u64)>);

fn pairs(blob: Option<Vec<u8>>) -> Vec<(u16, u64)> {
    blob.unwrap_or_default()
        .chunks_exact(10)
        .map(|p| {
            let id = u16::from_le_bytes([p[0], p[1]]);
            (
                id,
                f64::from_le_bytes(p[2..10].try_into().unwrap()).to_bits(),
            )
        })
        .collect()
}

fn blob(pairs: &[(u16, f64)]) -> Option<Vec<u8>> {
    let mut b = Vec::new();
    for (id, v) in pairs {
        b.extend_from_slice(&id.to_le_bytes());
        b.extend_from_slice(&v.to_le_bytes());
    }
    (!b.is_empty()).then_some(b)
}

/// The fixture at schema 13, plus a sensor with channel values (including -0.0 and a
/// subnormal) over more than one block.
async fn previous_schema(path: &Path) -> Vec<OldRow> {
    std::fs::copy(FIXTURE, path).unwrap();
    let url = format!("sqlite://{}", path.display());
    let pool = SqlitePool::connect(&url).await.unwrap();
    let migrator = Migrator::with_migrations(
        PREVIOUS
            .iter()
            .map(|&(v, d, sql)| {
                Migration::new(
                    v,
                    d.into(),
                    MigrationType::Simple,
                    sql.into_sql_str(),
                    false,
                )
            })
            .collect(),
    );
    migrator.run(&pool).await.unwrap();
    let key: i64 = sqlx::query_scalar(
        "INSERT INTO sensors (satellite_id, id, created_ns) VALUES ('sim-1', 'mag-hk', 0) RETURNING key",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    for (id, name) in [(1, "temp_c"), (2, "mtq_on")] {
        sqlx::query("INSERT INTO telemetry_channels (sensor_key, id, name) VALUES (?, ?, ?)")
            .bind(key)
            .bind(id)
            .bind(name)
            .execute(&pool)
            .await
            .unwrap();
    }
    let mut tx = pool.begin().await.unwrap();
    for k in 0..5000i64 {
        let channels: Vec<(u16, f64)> = match k % 4 {
            0 => vec![],
            1 => vec![(1, 20.0 + k as f64 * 0.001)],
            2 => vec![(1, -0.0), (2, 1.0)],
            _ => vec![(2, 5e-324)],
        };
        sqlx::query("INSERT INTO telemetry (sensor_key, t_ns, bx_nt, by_nt, bz_nt, aux) VALUES (?, ?, ?, ?, ?, ?)")
            .bind(key)
            .bind(1_780_300_000_000_000_000 + k * 100_000_000)
            .bind(k as f64 / 3.0)
            .bind(-(k as f64) * 1e-310)
            .bind(1e300 / (k + 1) as f64)
            .bind(blob(&channels))
            .execute(&mut *tx)
            .await
            .unwrap();
    }
    tx.commit().await.unwrap();
    let rows = sqlx::query("SELECT sensor_key, t_ns, bx_nt, by_nt, bz_nt, aux FROM telemetry ORDER BY sensor_key, t_ns")
        .fetch_all(&pool)
        .await
        .unwrap();
    pool.close().await;
    rows.iter()
        .map(|r| {
            let b: [f64; 3] = [r.get(2), r.get(3), r.get(4)];
            (r.get(0), r.get(1), b.map(f64::to_bits), pairs(r.get(5)))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_old_telemetry_table_becomes_blocks_read_back_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("magcal.db");
    let old = previous_schema(&path).await;
    assert!(old.len() > 5000, "the fixture's samples and the added ones");
    let store = Store::open(&path).await.unwrap();
    let mut back: Vec<OldRow> = Vec::new();
    for sensor in ["mag-1", "mag-hk"] {
        let key = store.sensor("sim-1", sensor).await.unwrap().key;
        let batch = store
            .telemetry_window(
                key,
                Epoch::from_unix_ns(i64::MIN),
                Epoch::from_unix_ns(i64::MAX),
            )
            .await
            .unwrap();
        let ids = [("temp_c", 1u16), ("mtq_on", 2u16)];
        for (k, s) in batch.samples.iter().enumerate() {
            let mut channels: Vec<(u16, u64)> = batch
                .aux
                .row(k)
                .map(|(name, v)| (ids.iter().find(|(n, _)| *n == name).unwrap().1, v.to_bits()))
                .collect();
            channels.sort_unstable();
            back.push((key, s.time.unix_ns(), s.b_nt.map(f64::to_bits), channels));
        }
    }
    assert_eq!(back.len(), old.len());
    assert!(back == old, "every sample and channel value bit for bit");
    // Every version's input hash is that of the samples now read back from its window.
    let versions: Vec<(i64, i64, i64, String)> = sqlx::query_as(
        "SELECT sensor_key, start_ns, end_ns, input_sha256 FROM calibrations ORDER BY version",
    )
    .fetch_all(
        &SqlitePool::connect(&format!("sqlite://{}?mode=ro", path.display()))
            .await
            .unwrap(),
    )
    .await
    .unwrap();
    assert_eq!(versions.len(), 4);
    for (key, start, end, sha) in versions {
        let (samples, channels) = store
            .telemetry_with_channels(key, Epoch::from_unix_ns(start), Epoch::from_unix_ns(end))
            .await
            .unwrap();
        assert_eq!(
            magcal::jobs::version::input_sha256(&samples, &channels).unwrap(),
            sha
        );
    }
    store.close().await;
    // The old table is gone, and opening again converts nothing twice.
    let store = Store::open(&path).await.unwrap();
    let key = store.sensor("sim-1", "mag-hk").await.unwrap().key;
    let n = store
        .telemetry_count(
            key,
            Epoch::from_unix_ns(i64::MIN),
            Epoch::from_unix_ns(i64::MAX),
        )
        .await
        .unwrap();
    assert_eq!(n, 5000);
    store.close().await;
    let pool = SqlitePool::connect(&format!("sqlite://{}?mode=ro", path.display()))
        .await
        .unwrap();
    let tables: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'telemetry'",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(tables, 0);
    pool.close().await;
}
