//! Schedules over real HTTP: create (201 with the next due time), list and get with their
//! runs, delete (204, then 404), the roles (viewer reads, operator writes), and the rejections
//! (bad cron 422, unknown sensor 404, bad window or minimum 422, unknown field 400).

use crate::support;
use crate::support::db::TestDb;

use magcal::jobs::cron::next_due;
use magcal::time::Epoch;
use serde_json::json;
use support::TestServer;

async fn create_list_delete_and_rejections(db: TestDb) {
    let server = TestServer::start_on(db, 1, 1024 * 1024).await;
    server.create_sensor("sat-1", "mag-1", Some(5.0)).await;

    let before = magcal::store::now();
    let (s, created) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat-1", "sensor": "mag-1", "cron": " 0 3 * * * ",
                   "window_s": 86400, "method": "twostep", "min_samples": 100}),
        )
        .await;
    let after = magcal::store::now();
    assert_eq!(s, 201, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    assert_eq!(created["satellite"], "sat-1");
    assert_eq!(created["sensor"], "mag-1");
    assert_eq!(created["cron"], "0 3 * * *");
    assert_eq!(created["window_s"], 86400);
    assert_eq!(created["method"], "twostep");
    assert_eq!(created["fit"], "symmetric");
    assert_eq!(created["min_samples"], 100);
    assert_eq!(created["runs"], json!([]));
    assert_eq!(created["last_due"], serde_json::Value::Null);
    let created_at = Epoch::parse_rfc3339(created["created"].as_str().unwrap()).unwrap();
    assert!(before <= created_at && created_at <= after);
    // The next 03:00 UTC after creation.
    let next = Epoch::parse_rfc3339(created["next_due"].as_str().unwrap()).unwrap();
    assert_eq!(next, next_due("0 3 * * *", created_at).unwrap());
    let (_, _, _, hour, minute, second, _) = next.to_utc_fields();
    assert_eq!((hour, minute, second), (3, 0, 0));
    assert!(next > created_at && next.seconds_since(created_at) <= 86_400.0);

    let (s, second) = server
        .post_json(
            "/schedules",
            json!({"satellite": "sat-1", "sensor": "mag-1", "cron": "*/10 * * * *", "window_s": 600}),
        )
        .await;
    assert_eq!(s, 201, "{second}");
    assert_eq!(second["method"], "consistent");
    assert_eq!(second["min_samples"], serde_json::Value::Null);

    let (s, list) = server.get("/schedules").await;
    assert_eq!(s, 200, "{list}");
    let list = list.as_array().unwrap();
    assert_eq!(list.len(), 2);
    // Newest first, each with its next due time.
    assert_eq!(list[0]["id"], second["id"]);
    assert_eq!(list[1]["id"], json!(id));
    assert_eq!(list[1]["next_due"], created["next_due"]);
    let ten = Epoch::parse_rfc3339(list[0]["next_due"].as_str().unwrap()).unwrap();
    assert_eq!(ten.to_utc_fields().4 % 10, 0);
    assert!(ten.seconds_since(magcal::store::now()) <= 600.0);

    let (s, one) = server.get(&format!("/schedules/{id}")).await;
    assert_eq!(s, 200, "{one}");
    assert_eq!(one["cron"], "0 3 * * *");
    assert!(one["runs"].as_array().unwrap().is_empty());

    // A viewer reads schedules but cannot create or delete them; no token is 401.
    let (s, viewer) = server
        .post_json("/tokens", json!({"name": "watcher", "role": "viewer"}))
        .await;
    assert_eq!(s, 201, "{viewer}");
    let viewer = support::client_with(viewer["token"].as_str().unwrap());
    let url = format!("{}/schedules/{id}", server.api);
    assert_eq!(
        viewer.get(&url).send().await.unwrap().status().as_u16(),
        200
    );
    let r = viewer.delete(&url).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 403);
    let r = viewer
        .post(format!("{}/schedules", server.api))
        .json(
            &json!({"satellite": "sat-1", "sensor": "mag-1", "cron": "0 3 * * *", "window_s": 60}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 403);
    let anonymous = reqwest::Client::new();
    assert_eq!(
        anonymous.get(&url).send().await.unwrap().status().as_u16(),
        401
    );

    let r = server.client.delete(&url).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 204);
    let r = server.client.delete(&url).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 404);
    let (s, _) = server.get(&format!("/schedules/{id}")).await;
    assert_eq!(s, 404);
    let (_, list) = server.get("/schedules").await;
    assert_eq!(list.as_array().unwrap().len(), 1);

    let base =
        json!({"satellite": "sat-1", "sensor": "mag-1", "cron": "0 3 * * *", "window_s": 3600});
    let with = |key: &str, value: serde_json::Value| {
        let mut b = base.clone();
        b[key] = value;
        b
    };
    for (body, status, needle) in [
        (with("cron", json!("61 * * * *")), 422, "61 * * * *"),
        (with("cron", json!("0 3 * *")), 422, "cron expression"),
        (with("cron", json!("0 0 3 * * *")), 422, "cron expression"),
        (with("cron", json!("0 0 30 2 *")), 422, "never due"),
        (with("sensor", json!("mag-9")), 404, "mag-9"),
        (with("satellite", json!("sat-9")), 404, "sat-9"),
        (with("window_s", json!(0)), 422, "window_s"),
        (with("window_s", json!(400 * 86400)), 422, "window_s"),
        (with("min_samples", json!(0)), 422, "min_samples"),
        (with("method", json!("magic")), 422, "magic"),
        (
            {
                let mut b = with("method", json!("vector"));
                b["model"] = json!({"aux": [{"name": "mtq_x_ma"}], "external": "constant"});
                b
            },
            422,
            "model.external: the vector fit takes model.aux only",
        ),
        (with("fit", json!("full")), 422, "full"),
        (with("window", json!("PT24H")), 400, "window"),
    ] {
        let (s, e) = server.post_json("/schedules", body.clone()).await;
        assert_eq!(s, status, "{body} -> {e}");
        let message = e["error"]["message"].as_str().unwrap_or_default();
        assert!(message.contains(needle), "{body} -> {message}");
    }
    let (s, e) = server.get("/schedules/no-such-id").await;
    assert_eq!(s, 404, "{e}");
    server.stop().await;
}

crate::on_both_backends!(create_list_delete_and_rejections,);
