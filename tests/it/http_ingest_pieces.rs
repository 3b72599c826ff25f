//! CSV ingest parsed in pieces on the blocking pool (`csv_chunks`): bodies of several MiB
//! whose problems sit in pieces after the first. The error named is the first by line (line
//! number in the whole body), whatever piece holds it, and nothing is stored; a valid body
//! with every kind of line gives what the line-by-line reader gives.

use crate::support;
use crate::support::db::TestDb;

use support::TestServer;

const PATH: &str = "/satellites/sat/sensors/mag/telemetry";

/// A header and `n` samples at 1 Hz (lines 2 to n + 1), about 60 bytes a line.
fn lines(n: usize) -> Vec<String> {
    let mut out = vec!["time,bx_nt,by_nt,bz_nt,temp_c".to_string()];
    for k in 0..n {
        let t =
            magcal::time::Epoch::from_unix_ns(1_780_000_000_000_000_000 + k as i64 * 1_000_000_000);
        let temp = if k % 3 == 0 {
            String::new()
        } else {
            format!("{:.2}", 20.0 + (k % 7) as f64 * 0.25)
        };
        out.push(format!(
            "{t},{:.3},-5000.125,{:.3},{temp}",
            20000.0 + k as f64 * 0.001,
            41000.25 - k as f64 * 0.5
        ));
    }
    out
}

async fn message(server: &TestServer, body: Vec<u8>) -> String {
    let (s, e) = server.post_body(PATH, "text/csv", body).await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(e["error"]["code"], "bad_request", "{e}");
    e["error"]["message"].as_str().unwrap().to_string()
}

fn body(lines: &[String]) -> Vec<u8> {
    (lines.join("\n") + "\n").into_bytes()
}

async fn the_first_error_by_line_is_named_whatever_piece_holds_it(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    let good = lines(80_000);
    assert!(body(&good).len() > 4 << 20, "the body spans several pieces");

    // Two bad lines in different pieces: the earlier is named.
    let mut bad = good.clone();
    bad[30_000] = bad[30_000].replace("-5000.125", "-5000,125");
    bad[60_000] = bad[60_000].replace("-5000.125", "x");
    assert_eq!(
        message(&server, body(&bad)).await,
        "line 30001: expected 5 fields, found 6"
    );
    bad[30_000] = good[30_000].clone();
    assert_eq!(
        message(&server, body(&bad)).await,
        "line 60001, column \"by_nt\": \"x\" is not a number"
    );

    // A line over the limit late in the body, after a bad channel value, then alone.
    let mut bad = good.clone();
    bad[50_000] = format!("{},{}", bad[50_000], "7".repeat(70_000));
    bad[45_000] = format!("{}NaN", bad[45_000].trim_end_matches(|c: char| c != ','));
    assert_eq!(
        message(&server, body(&bad)).await,
        "line 45001, column \"temp_c\": \"NaN\" is not finite"
    );
    bad[45_000] = good[45_000].clone();
    assert_eq!(
        message(&server, body(&bad)).await,
        "line 50001: longer than the limit of 65536 bytes"
    );

    // Bytes that are not UTF-8 in a late piece.
    let mut bytes = body(&good);
    let at = bytes.len() - 1000;
    bytes[at] = 0xff;
    let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
    assert_eq!(
        message(&server, bytes).await,
        format!("line {line}: not valid UTF-8")
    );

    let (s, v) = server.get(PATH).await;
    assert_eq!(
        (s, v.as_array().map(Vec::len)),
        (200, Some(0)),
        "nothing stored"
    );
    let (s, r) = server.post_body(PATH, "text/csv", body(&good)).await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(80_000)), "{r}");
    server.stop().await;
}

async fn a_body_of_every_kind_of_line_reads_as_line_by_line(db: TestDb) {
    let server = TestServer::start_on(db, 1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;
    // Fast-path lines with CRLF, comments, blank lines, and lines only the general reader
    // takes (offsets, exponents, lower-case separators, padding), across several pieces.
    let mut text = String::from("# pass 7\r\n\r\n time , bx_nt,by_nt,bz_nt,temp_c\r\n");
    for k in 0..40_000_i64 {
        let t = magcal::time::Epoch::from_unix_ns(1_780_000_000_000_000_000 + k * 100_000_000);
        let line = match k % 9 {
            0 => format!(
                "{},1.5e3,-2E-1,+7,\r\n",
                t.checked_add_ns(3_600_000_000_000)
                    .unwrap()
                    .to_rfc3339()
                    .replace('Z', "+01:00")
            ),
            1 => format!(
                "{}, 1.25 ,\t2,3, 21.5 \r\n",
                t.to_rfc3339().replace('T', "t").replace('Z', "z")
            ),
            2 => "# a comment\r\n\r\n".to_string(),
            _ => format!(
                "{t},{:.3},{:.3},{},{:.1}\r\n",
                k as f64 * 0.125,
                -(k as f64),
                k % 100,
                k as f64 * 0.1
            ),
        };
        text.push_str(&line);
    }
    let expected = magcal::telemetry::csv::parse(&text).unwrap();
    let (s, r) = server.post_body(PATH, "text/csv", text.clone()).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(
        r["stored"].as_u64(),
        Some(expected.samples.len() as u64),
        "{r}"
    );
    let read = server
        .client
        .get(format!("{}{PATH}?format=csv", server.api))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let got = magcal::telemetry::csv::parse(&read).unwrap();
    let bits = |b: &magcal::telemetry::TelemetryBatch| {
        b.samples
            .iter()
            .map(|s| (s.time, s.b_nt.map(f64::to_bits)))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&got), bits(&expected));
    let temps = |b: &magcal::telemetry::TelemetryBatch| {
        b.aux.channels()[0]
            .values
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(temps(&got), temps(&expected));
    server.stop().await;
}

crate::on_both_backends!(
    the_first_error_by_line_is_named_whatever_piece_holds_it,
    a_body_of_every_kind_of_line_reads_as_line_by_line,
);
