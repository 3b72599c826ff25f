//! Telemetry over packed blocks: duplicates and conflicts across block boundaries and within a
//! request, windows that start and end inside blocks (count, page, read-back), inserts into
//! the middle of stored blocks, bit-exact channels, chunked reads, all-or-nothing on a bad
//! line deep in a big body, and the stored size of realistic telemetry.

use crate::support;

use magcal::calibration::flight::Channel;
use magcal::store::Store;
use magcal::telemetry::{AuxColumns, TelemetrySample};
use magcal::time::Epoch;
use support::TestServer;

const T0: i64 = 1_780_000_000_000_000_000;
const SEC: i64 = 1_000_000_000;

fn sample(k: i64) -> TelemetrySample {
    TelemetrySample {
        time: Epoch::from_unix_ns(T0 + k * SEC),
        b_nt: [
            20_000.0 + k as f64 * 0.001,
            -(k as f64) * 0.125,
            f64::from_bits(0x3ff0_0000_0000_0000 ^ (k as u64).wrapping_mul(0x9e37_79b9)),
        ],
    }
}

fn at(k: i64) -> Epoch {
    Epoch::from_unix_ns(T0 + k * SEC)
}

async fn store_with_sensor() -> (tempfile::TempDir, Store, i64) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("magcal.db")).await.unwrap();
    store.insert_satellite("sat", "Sat").await.unwrap();
    let key = store.insert_sensor("sat", "mag", None).await.unwrap().key;
    (dir, store, key)
}

async fn block_sizes(dir: &tempfile::TempDir) -> Vec<i64> {
    use sqlx::Connection as _;
    let url = format!(
        "sqlite://{}?mode=ro",
        dir.path().join("magcal.db").display()
    );
    let mut conn = sqlx::SqliteConnection::connect(&url).await.unwrap();
    let sizes: Vec<i64> =
        sqlx::query_scalar("SELECT samples FROM telemetry_blocks ORDER BY sensor_key, first_ns")
            .fetch_all(&mut conn)
            .await
            .unwrap();
    conn.close().await.unwrap();
    sizes
}

fn bits(samples: &[TelemetrySample]) -> Vec<(i64, [u64; 3])> {
    samples
        .iter()
        .map(|s| (s.time.unix_ns(), s.b_nt.map(f64::to_bits)))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn duplicates_and_conflicts_are_found_across_blocks_and_gaps_fill_in_order() {
    let (dir, store, key) = store_with_sensor().await;
    // Even instants 0..20 000: several blocks.
    let even: Vec<TelemetrySample> = (0..10_000).map(|k| sample(2 * k)).collect();
    let c = store.insert_telemetry(key, &even).await.unwrap();
    assert_eq!((c.stored, c.duplicates, c.conflicts), (10_000, 0, 0));
    let sizes = block_sizes(&dir).await;
    assert!(sizes.len() >= 3, "{sizes:?}");
    assert!(sizes.iter().all(|&n| n <= 4096), "{sizes:?}");
    // A request around the first block boundary (sample index 4096 = instant 8192): odd
    // instants fill gaps, the even ones repeat stored samples, one of them with other values,
    // and the request repeats an instant itself, out of order.
    let mut request: Vec<TelemetrySample> = (8000..8400).map(sample).collect();
    request[100].b_nt[0] += 1.0; // instant 8100, even: a conflict with the stored one
    request.reverse();
    request.push(sample(8191)); // repeated in the request, same values: a duplicate
    let mut changed = sample(8193);
    changed.b_nt[2] = -0.0;
    request.push(changed); // repeated in the request, other values: a conflict
    let c = store.insert_telemetry(key, &request).await.unwrap();
    assert_eq!(c.received, 402);
    assert_eq!(c.stored, 200, "the odd instants");
    assert_eq!(c.conflicts, 2, "{c:?}");
    assert_eq!(c.duplicates, 200, "{c:?}");
    let all = store.telemetry(key, at(0), at(30_000)).await.unwrap();
    let mut want: Vec<TelemetrySample> = even.clone();
    want.extend((8000..8400).filter(|k| k % 2 == 1).map(sample));
    want.sort_by_key(|s| s.time);
    assert_eq!(
        bits(&all),
        bits(&want),
        "gaps filled in order, first stored kept"
    );
    // The same request again: nothing new, same judgement against the stored samples.
    let again = store.insert_telemetry(key, &request).await.unwrap();
    assert_eq!(
        (again.stored, again.duplicates, again.conflicts),
        (0, 400, 2)
    );
    let sizes = block_sizes(&dir).await;
    assert_eq!(sizes.iter().sum::<i64>(), 10_200);
    assert!(sizes.iter().all(|&n| n <= 4096), "{sizes:?}");
    store.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn windows_inside_blocks_count_page_and_chunk_exactly() {
    let (dir, store, key) = store_with_sensor().await;
    let all: Vec<TelemetrySample> = (0..12_000).map(sample).collect();
    let temps: Vec<f64> = (0..12_000)
        .map(|k| {
            if k % 3 == 0 {
                f64::NAN
            } else {
                k as f64 * 0.01
            }
        })
        .collect();
    // In small appends: each fills the last block before a new one starts.
    for chunk in 0..12 {
        let range = chunk * 1000..(chunk + 1) * 1000;
        let part = AuxColumns::from_channels(
            1000,
            vec![Channel {
                name: "temp_c".into(),
                values: temps[range.clone()].to_vec(),
            }],
        )
        .unwrap();
        let c = store
            .insert_telemetry_with_aux(key, &all[range], &part)
            .await
            .unwrap();
        assert_eq!(c.stored, 1000);
    }
    let sizes = block_sizes(&dir).await;
    assert_eq!(sizes.iter().sum::<i64>(), 12_000);
    assert!(sizes.len() <= 4, "appends fill blocks: {sizes:?}");
    for (from, to) in [
        (1234, 9876),
        (4095, 4097),
        (0, 12_000),
        (5000, 5001),
        (7, 7),
    ] {
        let (start, end) = (at(from), at(to));
        let n = store.telemetry_count(key, start, end).await.unwrap();
        assert_eq!(n, to - from, "count {from}..{to}");
        let page = store
            .telemetry_page(key, start, end, Some(100))
            .await
            .unwrap();
        let want = &all[from as usize..(to as usize).min(from as usize + 100)];
        assert_eq!(bits(&page), bits(want), "page {from}..{to}");
        let (samples, channels) = store
            .telemetry_with_channels(key, start, end)
            .await
            .unwrap();
        assert_eq!(bits(&samples), bits(&all[from as usize..to as usize]));
        let want_temps = &temps[from as usize..to as usize];
        if want_temps.iter().any(|v| !v.is_nan()) {
            let got: Vec<u64> = channels[0].values.iter().map(|v| v.to_bits()).collect();
            let want: Vec<u64> = want_temps.iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, want, "channels {from}..{to}");
        } else {
            assert!(channels.is_empty());
        }
        // Chunks: the same samples and channel values, none longer than asked.
        let mut chunked = Vec::new();
        let mut chunk_temps = Vec::new();
        store
            .telemetry_chunks(key, start, end, 777, |batch| {
                assert!(!batch.samples.is_empty() && batch.samples.len() <= 777);
                let column = batch.aux.channels().first().map(|c| c.values.clone());
                chunk_temps.extend(column.unwrap_or(vec![f64::NAN; batch.samples.len()]));
                chunked.extend(batch.samples);
                Ok::<(), magcal::store::StoreError>(())
            })
            .await
            .unwrap();
        assert_eq!(bits(&chunked), bits(&samples), "chunks {from}..{to}");
        let got: Vec<u64> = chunk_temps.iter().map(|v| v.to_bits()).collect();
        let want: Vec<u64> = want_temps.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want);
    }
    store.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn read_back_of_a_window_inside_blocks_matches_the_samples_in_csv_and_json() {
    let server = TestServer::start(1, 64 << 20).await;
    server.create_sensor("sat", "mag", None).await;
    let mut csv = String::from("time,bx_nt,by_nt,bz_nt,temp_c\n");
    for k in 0..9000 {
        let s = sample(k);
        let temp = if k % 5 == 0 {
            String::new()
        } else {
            format!("{}", k as f64 * 0.5)
        };
        csv.push_str(&format!(
            "{},{},{},{},{temp}\n",
            s.time, s.b_nt[0], s.b_nt[1], s.b_nt[2]
        ));
    }
    let path = "/satellites/sat/sensors/mag/telemetry";
    let (s, r) = server.post_body(path, "text/csv", csv.clone()).await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(9000)), "{r}");
    let (from, to) = (4000usize, 4200usize);
    let window = format!(
        "{path}?start={}&end={}",
        at(from as i64).to_rfc3339(),
        at(to as i64).to_rfc3339()
    );
    let got = server
        .client
        .get(format!("{}{window}&format=csv", server.api))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let mut want = String::from("time,bx_nt,by_nt,bz_nt,temp_c\n");
    for line in csv.lines().skip(1 + from).take(to - from) {
        want.push_str(line);
        want.push('\n');
    }
    assert_eq!(got, want, "CSV read-back is the uploaded text");
    let (status, json) = server.get(&window).await;
    assert_eq!(status, 200);
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), to - from);
    for (k, row) in rows.iter().enumerate() {
        let s = sample((from + k) as i64);
        let b: Vec<f64> = row["b_nt"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(b, s.b_nt.to_vec());
        assert_eq!(row["aux"].is_null(), (from + k) % 5 == 0, "{row}");
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_line_in_the_middle_of_a_big_body_stores_nothing() {
    let server = TestServer::start(1, 256 << 20).await;
    server.create_sensor("sat", "mag", None).await;
    let mut csv = String::with_capacity(200_001 * 60);
    csv.push_str("time,bx_nt,by_nt,bz_nt\n");
    for k in 0..200_000i64 {
        let s = sample(k);
        if k == 99_999 {
            // Line 100 001 (the header is line 1).
            csv.push_str(&format!("{},1,oops,3\n", s.time));
        } else {
            csv.push_str(&format!("{},{},2,3\n", s.time, s.b_nt[0]));
        }
    }
    let path = "/satellites/sat/sensors/mag/telemetry";
    let (s, e) = server.post_body(path, "text/csv", csv).await;
    assert_eq!(s, 400, "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(message.starts_with("line 100001"), "{message}");
    let (_, back) = server.get(path).await;
    assert_eq!(back.as_array().map(Vec::len), Some(0), "nothing stored");
    server.stop().await;
}

#[test]
fn realistic_telemetry_packs_into_at_most_20_bytes_per_sample() {
    use magcal::telemetry::block;
    let data = support::dataset(20_000, 1.0, 7);
    let batch = magcal::telemetry::csv::parse(&data.telemetry_csv).unwrap();
    let quantized: Vec<TelemetrySample> = batch
        .samples
        .iter()
        .map(|s| TelemetrySample {
            time: s.time,
            b_nt: s.b_nt.map(|v| format!("{v:.3}").parse().unwrap()),
        })
        .collect();
    let size = |samples: &[TelemetrySample]| -> f64 {
        let bytes: usize = samples
            .chunks(4096)
            .map(|c| block::encode(c, &[]).unwrap().len())
            .sum();
        bytes as f64 / samples.len() as f64
    };
    let (q, full) = (size(&quantized), size(&batch.samples));
    println!("bytes/sample: quantized to 0.001 nT {q:.2}, full precision {full:.2}");
    assert!(q <= 20.0, "{q} bytes/sample");
    assert!(full <= 32.0, "{full} bytes/sample");
}
