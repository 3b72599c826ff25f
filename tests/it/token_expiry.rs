//! Expiring API tokens over real HTTP: `expires` is checked at creation (RFC 3339, in the
//! future), listed, honoured to the second (200 before, 401 naming the expiry after), and an
//! expiring admin token does not count as the admin that keeps the service manageable.

use crate::support::db::TestDb;
use std::time::Duration;

use serde_json::json;

use crate::support;
use magcal::time::Epoch;
use support::{TestServer, client_with};

async fn me(client: &reqwest::Client, server: &TestServer) -> (u16, serde_json::Value) {
    let r = client
        .get(format!("{}/tokens/me", server.api))
        .send()
        .await
        .unwrap();
    (r.status().as_u16(), r.json().await.unwrap())
}

/// The instant `secs` from now, RFC 3339.
fn in_seconds(secs: i64) -> String {
    Epoch::from_unix_ns(magcal::store::now().unix_ns() + secs * 1_000_000_000).to_rfc3339()
}

async fn a_token_is_refused_from_its_expiry_on_and_the_refusal_says_so(db: TestDb) {
    let server = TestServer::start_on(db, 1, 1 << 20).await;

    // Bad expiry instants create nothing.
    for (expires, status, says) in [
        ("yesterday", 400, "expires"),
        ("2020-01-01T00:00:00Z", 422, "not in the future"),
    ] {
        let (s, e) = server
            .post_json(
                "/tokens",
                json!({"name": "short", "role": "viewer", "expires": expires}),
            )
            .await;
        assert_eq!(s, status, "{expires}: {e}");
        assert!(
            e["error"]["message"].as_str().unwrap().contains(says),
            "{e}"
        );
    }
    let (_, list) = server.get("/tokens").await;
    assert!(
        list.as_array()
            .unwrap()
            .iter()
            .all(|t| t["name"] != "short"),
        "{list}"
    );

    // A token that expires in 2 s works until then, is listed with its expiry, then is refused.
    let expires = in_seconds(2);
    let (s, t) = server
        .post_json(
            "/tokens",
            json!({"name": "short", "role": "viewer", "expires": expires}),
        )
        .await;
    assert_eq!(s, 201, "{t}");
    assert_eq!(t["expires"], json!(expires));
    let short = client_with(t["token"].as_str().unwrap());
    assert_eq!(me(&short, &server).await.0, 200);
    let (_, list) = server.get("/tokens").await;
    let listed = list
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "short")
        .unwrap()
        .clone();
    assert_eq!(listed["expires"], json!(expires), "{listed}");
    let (_, admin) = server.get("/tokens/me").await;
    let tokens = list.as_array().unwrap();
    let admin_view = tokens.iter().find(|t| t["name"] == admin["name"]).unwrap();
    assert!(admin_view["expires"].is_null(), "{admin_view}");

    tokio::time::sleep(Duration::from_millis(2300)).await;
    let (s, e) = me(&short, &server).await;
    assert_eq!(s, 401, "{e}");
    let message = e["error"]["message"].as_str().unwrap();
    assert!(message.contains("expired at"), "{e}");
    // The unknown and the revoked are told apart from the expired.
    let (s, e) = me(&client_with("mgc_not_a_token"), &server).await;
    assert_eq!(s, 401);
    assert_eq!(e["error"]["message"], "unknown token");
    server.stop().await;
}

async fn the_last_admin_token_without_expiry_cannot_be_revoked(db: TestDb) {
    let server = TestServer::start_on(db, 1, 1 << 20).await;
    let (_, admin) = server.get("/tokens/me").await;
    let admin = admin["name"].as_str().unwrap().to_string();
    // A second admin that expires in an hour: revoking the lasting one would leave the
    // service without an admin in an hour.
    let (s, t) = server
        .post_json(
            "/tokens",
            json!({"name": "admin-brief", "role": "admin", "expires": in_seconds(3600)}),
        )
        .await;
    assert_eq!(s, 201, "{t}");
    let brief = client_with(t["token"].as_str().unwrap());
    let r = brief
        .delete(format!("{}/tokens/{admin}", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 409);
    let e: serde_json::Value = r.json().await.unwrap();
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("does not expire"),
        "{e}"
    );
    // With another lasting admin it can be revoked, and its holder is told so.
    let (s, _) = server
        .post_json("/tokens", json!({"name": "admin-lasting", "role": "admin"}))
        .await;
    assert_eq!(s, 201);
    let r = brief
        .delete(format!("{}/tokens/{admin}", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    let (s, e) = server.get("/tokens/me").await;
    assert_eq!(s, 401);
    assert!(
        e["error"]["message"]
            .as_str()
            .unwrap()
            .contains("revoked at"),
        "{e}"
    );
    // An expiring admin token may itself be revoked: a lasting admin remains.
    let r = brief
        .delete(format!("{}/tokens/admin-brief", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    server.stop().await;
}

crate::on_both_backends!(
    a_token_is_refused_from_its_expiry_on_and_the_refusal_says_so,
    the_last_admin_token_without_expiry_cannot_be_revoked,
);
