//! Auxiliary telemetry channels over HTTP: CSV columns and the NDJSON/JSON `aux` object are
//! stored with the samples and read back exactly; a non-finite or non-numeric channel value is
//! a 400 naming the line and channel with nothing stored; a repeated instant with other channel
//! values is a conflict (the first sample kept). And the store API the job pipeline reads.

use crate::support;

use magcal::store::Store;
use magcal::time::Epoch;
use serde_json::json;
use support::TestServer;

const PATH: &str = "/satellites/sat/sensors/mag/telemetry";

async fn get_text(server: &TestServer, query: &str) -> String {
    let r = server
        .client
        .get(format!("{}{PATH}?{query}", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    r.text().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn channels_are_stored_read_back_validated_and_deduplicated() {
    let server = TestServer::start(1, 64 * 1024 * 1024).await;
    server.create_sensor("sat", "mag", None).await;

    // CSV: temp_c is a channel; an empty cell is a sample without it.
    let csv = "time,bx_nt,by_nt,bz_nt,temp_c\n\
               2030-01-01T00:00:00Z,1,2,3,21.5\n\
               2030-01-01T00:00:01Z,4,5,6,\n\
               2030-01-01T00:00:02Z,7,8,9,-0.125\n";
    let (s, r) = server.post_body(PATH, "text/csv", csv).await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(3)), "{r}");
    assert_eq!(get_text(&server, "format=csv").await, csv);

    // NDJSON: another channel on later samples, and a value needing all 17 digits.
    let nd = "{\"time\":\"2030-01-01T00:00:03Z\",\"b_nt\":[1,1,1],\"aux\":{\"temp_c\":0.1,\"mtq_on\":1}}\n\
              {\"time\":\"2030-01-01T00:00:04Z\",\"b_nt\":[2,2,2],\"aux\":{\"mtq_on\":0}}\n\
              {\"time\":\"2030-01-01T00:00:05Z\",\"b_nt\":[3,3,3],\"aux\":{\"temp_c\":0.30000000000000004}}\n";
    let (s, r) = server.post_body(PATH, "application/x-ndjson", nd).await;
    assert_eq!((s, r["stored"].as_u64()), (200, Some(3)), "{r}");
    let (s, v) = server
        .get(&format!("{PATH}?start=2030-01-01T00:00:01Z"))
        .await;
    assert_eq!(s, 200);
    assert_eq!(
        v,
        json!([
            {"time": "2030-01-01T00:00:01Z", "b_nt": [4.0, 5.0, 6.0]},
            {"time": "2030-01-01T00:00:02Z", "b_nt": [7.0, 8.0, 9.0], "aux": {"temp_c": -0.125}},
            {"time": "2030-01-01T00:00:03Z", "b_nt": [1.0, 1.0, 1.0], "aux": {"temp_c": 0.1, "mtq_on": 1.0}},
            {"time": "2030-01-01T00:00:04Z", "b_nt": [2.0, 2.0, 2.0], "aux": {"mtq_on": 0.0}},
            {"time": "2030-01-01T00:00:05Z", "b_nt": [3.0, 3.0, 3.0], "aux": {"temp_c": 0.30000000000000004}},
        ])
    );
    assert_eq!(
        v[4]["aux"]["temp_c"].as_f64().unwrap().to_bits(),
        (0.1f64 + 0.2).to_bits()
    );
    // CSV read-back: one column per channel of the page, in order of first arrival.
    assert_eq!(
        get_text(&server, "format=csv&start=2030-01-01T00:00:02Z").await,
        "time,bx_nt,by_nt,bz_nt,temp_c,mtq_on\n\
         2030-01-01T00:00:02Z,7,8,9,-0.125,\n\
         2030-01-01T00:00:03Z,1,1,1,0.1,1\n\
         2030-01-01T00:00:04Z,2,2,2,,0\n\
         2030-01-01T00:00:05Z,3,3,3,0.30000000000000004,\n"
    );
    // A page without channels has none of their columns; paging keeps the channels it needs.
    assert_eq!(
        get_text(&server, "format=csv&start=2030-01-01T00:00:01Z&limit=1").await,
        "time,bx_nt,by_nt,bz_nt\n2030-01-01T00:00:01Z,4,5,6\n"
    );

    // A non-finite or non-numeric channel value: 400 naming line and channel; nothing stored.
    let bad_csv = "time,bx_nt,by_nt,bz_nt,temp_c\n\
                   2031-01-01T00:00:00Z,1,2,3,20\n\
                   2031-01-01T00:00:01Z,1,2,3,inf\n";
    let (s, e) = server.post_body(PATH, "text/csv", bad_csv).await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(e["error"]["code"], "bad_request");
    assert_eq!(
        e["error"]["message"],
        "line 3, column \"temp_c\": \"inf\" is not finite"
    );
    let bad_nd = "{\"time\":\"2031-01-01T00:00:00Z\",\"b_nt\":[1,2,3],\"aux\":{\"temp_c\":20}}\n\
                  {\"time\":\"2031-01-01T00:00:01Z\",\"b_nt\":[1,2,3],\"aux\":{\"temp_c\":\"NaN\"}}\n";
    let (s, e) = server.post_body(PATH, "application/x-ndjson", bad_nd).await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(
        e["error"]["message"],
        "line 2, channel \"temp_c\": \"NaN\" is not a number"
    );
    let bad_nd =
        "{\"time\":\"2031-01-01T00:00:01Z\",\"b_nt\":[1,2,3],\"aux\":{\"temp_c\":1e999}}\n";
    let (s, e) = server.post_body(PATH, "application/x-ndjson", bad_nd).await;
    assert_eq!(s, 400, "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(
        message.starts_with("line 1: channel \"temp_c\": "),
        "{message}"
    );
    let bad_json = json!([
        {"time": "2031-01-01T00:00:00Z", "b_nt": [1, 2, 3]},
        {"time": "2031-01-01T00:00:01Z", "b_nt": [1, 2, 3], "aux": {"i_a": null}},
    ]);
    let (s, e) = server
        .post_body(PATH, "application/json", bad_json.to_string())
        .await;
    assert_eq!(s, 400, "{e}");
    assert_eq!(
        e["error"]["message"],
        "element 1, channel \"i_a\": null is not a number"
    );
    let (_, v) = server
        .get(&format!("{PATH}?start=2031-01-01T00:00:00Z"))
        .await;
    assert_eq!(v, json!([]), "nothing of a rejected request is stored");

    // Repeats: same vector and channels = duplicate; other channel values, or a channel
    // missing, = conflict; the first sample is kept.
    let again = "time,bx_nt,by_nt,bz_nt,temp_c\n\
                 2030-01-01T00:00:00Z,1,2,3,21.5\n\
                 2030-01-01T00:00:01Z,4,5,6,\n\
                 2030-01-01T00:00:02Z,7,8,9,-0.25\n\
                 2030-01-01T00:00:06Z,1,2,3,30\n\
                 2030-01-01T00:00:06Z,1,2,3,31\n";
    let (s, r) = server.post_body(PATH, "text/csv", again).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(
        (
            r["received"].as_u64(),
            r["stored"].as_u64(),
            r["duplicates"].as_u64(),
            r["conflicts"].as_u64()
        ),
        (Some(5), Some(1), Some(2), Some(2)),
        "{r}"
    );
    let nd = "{\"time\":\"2030-01-01T00:00:03Z\",\"b_nt\":[1,1,1],\"aux\":{\"mtq_on\":1}}\n\
              {\"time\":\"2030-01-01T00:00:04Z\",\"b_nt\":[2,2,2],\"aux\":{\"mtq_on\":0}}\n";
    let (s, r) = server.post_body(PATH, "application/x-ndjson", nd).await;
    assert_eq!(s, 200, "{r}");
    assert_eq!(
        (r["duplicates"].as_u64(), r["conflicts"].as_u64()),
        (Some(1), Some(1)),
        "{r}"
    );
    assert_eq!(
        get_text(
            &server,
            "format=csv&start=2030-01-01T00:00:02Z&end=2030-01-01T00:00:07Z"
        )
        .await,
        "time,bx_nt,by_nt,bz_nt,temp_c,mtq_on\n\
         2030-01-01T00:00:02Z,7,8,9,-0.125,\n\
         2030-01-01T00:00:03Z,1,1,1,0.1,1\n\
         2030-01-01T00:00:04Z,2,2,2,,0\n\
         2030-01-01T00:00:05Z,3,3,3,0.30000000000000004,\n\
         2030-01-01T00:00:06Z,1,2,3,30,\n"
    );

    // A bad channel name in the header is named.
    let (s, e) = server
        .post_body(PATH, "text/csv", "time,bx_nt,by_nt,bz_nt,temp c\n")
        .await;
    assert_eq!(s, 400, "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("line 1, column \"temp c\": "),
        "{e}"
    );

    // The store API the job pipeline reads: the same samples and order as `telemetry`, one
    // column per channel of the window, NaN where a sample lacks it.
    let dir = server.stop().await;
    let store = Store::open(&dir.path().join("magcal.db")).await.unwrap();
    let key = store.sensor("sat", "mag").await.unwrap().key;
    let (start, end) = (
        Epoch::parse_rfc3339("2030-01-01T00:00:01Z").unwrap(),
        Epoch::parse_rfc3339("2030-01-01T00:00:05Z").unwrap(),
    );
    let samples = store.telemetry(key, start, end).await.unwrap();
    let channels = store.telemetry_channels(key, start, end).await.unwrap();
    let (with_samples, with_channels) = store
        .telemetry_with_channels(key, start, end)
        .await
        .unwrap();
    assert_eq!(with_samples, samples);
    assert_eq!(samples.len(), 4);
    let names: Vec<&str> = channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["temp_c", "mtq_on"]);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&channels[0].values),
        bits(&[f64::NAN, -0.125, 0.1, f64::NAN])
    );
    assert_eq!(
        bits(&channels[1].values),
        bits(&[f64::NAN, f64::NAN, 1.0, 0.0])
    );
    assert_eq!(bits(&with_channels[0].values), bits(&channels[0].values));
    let early = Epoch::parse_rfc3339("2030-01-01T00:00:02Z").unwrap();
    assert!(
        store
            .telemetry_channels(key, start, early)
            .await
            .unwrap()
            .is_empty(),
        "a window without channel values has no columns"
    );
    // The input SHA-256 covers the channels; without them it is the samples' own.
    let with = magcal::jobs::version::input_sha256(&samples, &channels).unwrap();
    assert_ne!(with, magcal::jobs::version::samples_sha256(&samples));
    store.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_hashes_the_channels_with_the_samples() {
    let server = TestServer::start(1, 64 * 1024 * 1024).await;
    let data = support::dataset(600, 4.0, 3);
    server
        .create_sensor("sat", "plain", Some(data.sigma_nt))
        .await;
    server.create_sensor("sat", "hk", Some(data.sigma_nt)).await;
    let mut with_temp = String::new();
    for (k, line) in data.telemetry_csv.lines().enumerate() {
        with_temp.push_str(line);
        with_temp.push_str(&if k == 0 {
            ",temp_c\n".to_string()
        } else if k % 7 == 0 {
            ",\n".to_string()
        } else {
            format!(",{}\n", 20.0 + k as f64 * 0.01)
        });
    }
    for (sensor, body) in [("plain", data.telemetry_csv.clone()), ("hk", with_temp)] {
        let (s, r) = server
            .post_body(
                &format!("/satellites/sat/sensors/{sensor}/telemetry"),
                "text/csv",
                body,
            )
            .await;
        assert_eq!((s, r["stored"].as_u64()), (200, Some(600)), "{r}");
    }
    let (s, e) = server
        .post_body(
            "/satellites/sat/ephemerides",
            "text/plain",
            data.oem.clone(),
        )
        .await;
    assert_eq!(s, 201, "{e}");
    let (start, end) = (data.first, data.last.checked_add_ns(1).unwrap());
    let mut hashes = Vec::new();
    for sensor in ["plain", "hk"] {
        let window = json!({"satellite": "sat", "sensor": sensor, "start": start.to_rfc3339(),
                            "end": end.to_rfc3339()});
        let (s, job) = server.post_json("/jobs", window).await;
        assert_eq!(s, 202, "{job}");
        let done = server
            .wait_job(
                job["id"].as_str().unwrap(),
                std::time::Duration::from_secs(60),
            )
            .await;
        assert_eq!(done["status"], "succeeded", "{done}");
        let (_, v) = server
            .get(&format!("/satellites/sat/sensors/{sensor}/calibrations/1"))
            .await;
        hashes.push(v["input_sha256"].as_str().unwrap().to_string());
    }
    let dir = server.stop().await;
    let store = Store::open(&dir.path().join("magcal.db")).await.unwrap();
    let plain = store.sensor("sat", "plain").await.unwrap().key;
    let hk = store.sensor("sat", "hk").await.unwrap().key;
    let samples = store.telemetry(plain, start, end).await.unwrap();
    let (hk_samples, channels) = store.telemetry_with_channels(hk, start, end).await.unwrap();
    assert_eq!(hk_samples, samples, "the same vectors under both sensors");
    assert_eq!(channels.len(), 1);
    // Without channels the digest is the samples' own (as before channels existed); with the
    // temperature it covers it too.
    assert_eq!(hashes[0], magcal::jobs::version::samples_sha256(&samples));
    assert_eq!(
        hashes[1],
        magcal::jobs::version::input_sha256(&samples, &channels).unwrap()
    );
    assert_ne!(hashes[0], hashes[1]);
    store.close().await;
}
