//! The streamed read-back over real HTTP: pages that start and end inside blocks, followed by
//! `X-Next-Start`, give back the uploaded text exactly in CSV; JSON and NDJSON carry the same
//! samples; a channel that first appears deep in the window becomes a column of the pages
//! that hold it; a multi-block page is sent without a length (streamed, not rendered whole).

use crate::support;
use crate::support::db::TestDb;

use support::TestServer;

const T0: i64 = 1_780_000_000_000_000_000;
const SEC: i64 = 1_000_000_000;
const PATH: &str = "/satellites/sat/sensors/mag/telemetry";

/// Upload of `n` samples at 1 Hz; `coil_ma` only from sample `coil_from` on.
fn upload(n: usize, coil_from: usize) -> String {
    let mut csv = String::from("time,bx_nt,by_nt,bz_nt,temp_c,coil_ma\n");
    for k in 0..n {
        let time = magcal::time::Epoch::from_unix_ns(T0 + k as i64 * SEC);
        let coil = if k >= coil_from {
            format!("{}", (k % 7) as f64 * 0.25)
        } else {
            String::new()
        };
        csv.push_str(&format!(
            "{time},{},{},{},{},{coil}\n",
            21_000.0 + k as f64 * 0.001,
            -3_000.5 + (k % 13) as f64,
            40_000.0 - k as f64 * 0.01,
            20.0 + (k % 3) as f64 * 0.5,
        ));
    }
    csv
}

/// GET of one page: (body, next start, content length header).
async fn page(server: &TestServer, query: &str) -> (String, Option<String>, Option<String>) {
    let r = server
        .client
        .get(format!("{}{PATH}?{query}", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "{query}");
    let header = |name: &str| {
        r.headers()
            .get(name)
            .map(|v| v.to_str().unwrap().to_string())
    };
    let (next, length) = (header("x-next-start"), header("content-length"));
    (r.text().await.unwrap(), next, length)
}

async fn pages_followed_by_next_start_give_back_the_upload_in_csv_json_and_ndjson(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 << 20).await;
    server.create_sensor("sat", "mag", None).await;
    let (n, coil_from) = (12_000usize, 9_500usize);
    let csv = upload(n, coil_from);
    let (s, r) = server.post_body(PATH, "text/csv", csv.clone()).await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(n as u64)), "{r}");

    // CSV pages of 5000 samples: they start and end inside the 4096-sample blocks.
    let lines: Vec<&str> = csv.lines().skip(1).collect();
    let mut start: Option<String> = None;
    let mut pages = 0;
    let mut rows_seen = 0usize;
    loop {
        let query = match &start {
            Some(s) => format!("format=csv&limit=5000&start={s}"),
            None => "format=csv&limit=5000".to_string(),
        };
        let (body, next, length) = page(&server, &query).await;
        assert_eq!(
            length, None,
            "a multi-block page is streamed without a length"
        );
        let mut body_lines = body.lines();
        let header = body_lines.next().unwrap();
        let rows: Vec<&str> = body_lines.collect();
        let holds_coil = rows_seen + rows.len() > coil_from;
        let want_header = if holds_coil {
            "time,bx_nt,by_nt,bz_nt,temp_c,coil_ma"
        } else {
            "time,bx_nt,by_nt,bz_nt,temp_c"
        };
        assert_eq!(header, want_header, "page {pages}");
        for (k, row) in rows.iter().enumerate() {
            let uploaded = lines[rows_seen + k];
            // Without the coil column the uploaded line's trailing empty cell is absent.
            let want = if holds_coil {
                uploaded
            } else {
                uploaded.strip_suffix(',').unwrap()
            };
            assert_eq!(*row, want, "sample {}", rows_seen + k);
        }
        rows_seen += rows.len();
        pages += 1;
        match next {
            Some(next) => start = Some(next),
            None => break,
        }
    }
    assert_eq!((pages, rows_seen), (3, n));

    // The same window as one JSON array and as NDJSON: the same samples.
    let (json, next, _) = page(&server, "format=json&limit=12000").await;
    assert_eq!(next, None);
    let json: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap();
    let r = server
        .client
        .get(format!("{}{PATH}?limit=12000", server.api))
        .header("accept", "application/x-ndjson")
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.headers()["content-type"].to_str().unwrap(),
        "application/x-ndjson"
    );
    let ndjson = r.text().await.unwrap();
    let ndjson: Vec<serde_json::Value> = ndjson
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(json.len(), n);
    assert_eq!(json, ndjson);
    for (k, row) in json.iter().enumerate() {
        let cells: Vec<&str> = lines[k].split(',').collect();
        let b: Vec<f64> = cells[1..4].iter().map(|c| c.parse().unwrap()).collect();
        assert_eq!(row["b_nt"], serde_json::json!(b), "sample {k}");
        assert_eq!(row["aux"]["temp_c"].as_f64(), cells[4].parse().ok());
        assert_eq!(
            row["aux"]["coil_ma"].as_f64(),
            cells[5].parse().ok(),
            "{row}"
        );
    }

    // An empty window is an empty array, a bare header, an empty NDJSON body.
    let after = "start=2100-01-01T00:00:00Z";
    assert_eq!(page(&server, &format!("{after}&format=json")).await.0, "[]");
    assert_eq!(
        page(&server, &format!("{after}&format=csv")).await.0,
        "time,bx_nt,by_nt,bz_nt\n"
    );
    assert_eq!(page(&server, &format!("{after}&format=ndjson")).await.0, "");
    let (s, e) = server.get(&format!("{PATH}?format=xml")).await;
    assert_eq!(s, 400);
    assert!(
        e["error"]["message"].as_str().unwrap().contains("ndjson"),
        "{e}"
    );
    server.stop().await;
}

crate::on_both_backends!(pages_followed_by_next_start_give_back_the_upload_in_csv_json_and_ndjson,);
