//! What the console offers a role and what happens to a revoked or expired token, in headless
//! Chromium: a viewer sees no approve button or job form, and an API call forced from its page
//! is 403; a revoked token, or one that is revoked or expires while a page is open, returns to
//! the login with the service's reason; a
//! 409 on approve (the version changed behind the page) shows the service's message.

use std::time::Duration;

use serde_json::{Value, json};

use super::browser::Browser;
use super::{quick_start_version, token};
use crate::support::TestServer;

#[tokio::test]
async fn a_viewer_is_offered_no_action_and_a_forced_call_is_forbidden() {
    let server = TestServer::start(1, 64 << 20).await;
    let version = quick_start_version(&server).await;
    let viewer = token(&server, "watcher", "viewer").await;
    let browser = Browser::start().await;
    browser.login(&server.root, &viewer).await;
    let who = browser.wait("#whoami").await.text().await.unwrap();
    assert!(who.contains("watcher") && who.contains("viewer"), "{who}");

    let page = format!(
        "{}/ui/satellites/sim-1/sensors/mag-1/calibrations/{version}",
        server.root
    );
    browser.goto(&page).await;
    browser.wait("#status[data-status=\"candidate\"]").await;
    browser.wait("#parameters").await;
    let offered = browser
        .js("return ['#approve', '#reject', '#uplinked', '#exports button'].filter(s => document.querySelector(s) !== null)", vec![])
        .await;
    assert_eq!(offered, json!([]), "actions offered to a viewer");
    // Forced from its page, with its own token: the API refuses it.
    let status = browser
        .js(
            "return fetch(arguments[0], {method: 'POST', headers: {Authorization: 'Bearer ' + sessionStorage.getItem('magcal.token')}}).then(r => r.status)",
            vec![Value::String(format!("/api/v1/satellites/sim-1/sensors/mag-1/calibrations/{version}/approve"))],
        )
        .await;
    assert_eq!(status, 403);
    let (_, v) = server
        .get(&format!(
            "/satellites/sim-1/sensors/mag-1/calibrations/{version}"
        ))
        .await;
    assert_eq!(v["status"], "candidate");

    // The sensor page offers no calibration and the jobs page no form, cancel or submit.
    browser
        .goto(&format!(
            "{}/ui/satellites/sim-1/sensors/mag-1",
            server.root
        ))
        .await;
    browser.wait("#versions").await;
    assert_eq!(
        browser
            .js("return document.querySelector('#calibrate')", vec![])
            .await,
        Value::Null
    );
    browser.goto(&format!("{}/ui/jobs", server.root)).await;
    browser.wait("#recent").await;
    let offered = browser
        .js("return ['#submit-job', 'button.cancel'].filter(s => document.querySelector(s) !== null)", vec![])
        .await;
    assert_eq!(offered, json!([]));
    browser.goto(&format!("{}/ui/schedules", server.root)).await;
    browser.wait("#schedule-list").await;
    assert_eq!(
        browser
            .js("return document.querySelector('#create-schedule')", vec![])
            .await,
        Value::Null
    );
    browser.close().await;
    server.stop().await;
}

#[tokio::test]
async fn a_token_that_expires_while_a_page_is_open_returns_to_the_login() {
    let server = TestServer::start(0, 1 << 20).await;
    let now_ns = magcal::store::now().unix_ns();
    let expires = magcal::time::Epoch::from_unix_ns(now_ns + 4_000_000_000).to_rfc3339();
    let (s, t) = server
        .post_json(
            "/tokens",
            json!({"name": "day-pass", "role": "operator", "expires": expires}),
        )
        .await;
    assert_eq!(s, 201, "{t}");
    let day_pass = t["token"].as_str().unwrap().to_string();
    let browser = Browser::start().await;
    browser.login(&server.root, &day_pass).await;
    browser.goto(&format!("{}/ui/jobs", server.root)).await;
    browser.wait("#submit-job").await;
    // The jobs page polls every second: the first poll after the expiry is a 401.
    browser
        .until(
            "return !document.querySelector('#login').hidden && document.querySelector('#page').hidden",
            Duration::from_secs(15),
            "the login after the token expired",
        )
        .await;
    let message = browser.wait("#login-error").await.text().await.unwrap();
    assert!(
        message.contains("Logged out") && message.contains("expired at"),
        "{message}"
    );
    assert_eq!(
        browser
            .js("return sessionStorage.getItem('magcal.token')", vec![])
            .await,
        Value::Null
    );
    // Logging in again with it is refused with the same reason.
    browser.submit_token(&day_pass).await;
    browser
        .until(
            "return document.querySelector('#login-error').textContent.includes('Refused: this token expired at')",
            Duration::from_secs(10),
            "the refusal of an expired token",
        )
        .await;
    browser.close().await;
    server.stop().await;
}

#[tokio::test]
async fn a_revoked_token_returns_to_the_login() {
    let server = TestServer::start(0, 1 << 20).await;
    let operator = token(&server, "night-shift", "operator").await;
    let browser = Browser::start().await;
    browser.login(&server.root, &operator).await;
    browser
        .wait("a[data-nav=\"jobs\"]")
        .await
        .click()
        .await
        .unwrap();
    browser.wait("#submit-job").await;
    // Revoked while the jobs page polls: the next poll is a 401, back to the login.
    let r = server
        .client
        .delete(format!("{}/tokens/night-shift", server.api))
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "revoke: {}", r.status());
    browser
        .until(
            "return !document.querySelector('#login').hidden && document.querySelector('#page').hidden",
            Duration::from_secs(10),
            "the login after the token was revoked",
        )
        .await;
    let message = browser.wait("#login-error").await.text().await.unwrap();
    assert!(message.contains("Logged out"), "{message}");
    assert_eq!(
        browser
            .js("return sessionStorage.getItem('magcal.token')", vec![])
            .await,
        Value::Null
    );
    // Opening a deep link with the revoked token (put back by hand) shows the login too.
    browser
        .js(
            "sessionStorage.setItem('magcal.token', arguments[0])",
            vec![Value::String(operator.clone())],
        )
        .await;
    browser.goto(&format!("{}/ui/schedules", server.root)).await;
    browser
        .until(
            "return !document.querySelector('#login').hidden",
            Duration::from_secs(10),
            "login on a deep link",
        )
        .await;
    // And the form refuses it with a message.
    browser.submit_token(&operator).await;
    browser
        .until(
            "return document.querySelector('#login-error').textContent.includes('revoked at')",
            Duration::from_secs(10),
            "the refusal of a revoked token",
        )
        .await;
    // Logging out clears the token.
    browser.login(&server.root, &server.admin_token).await;
    browser.wait("#logout").await.click().await.unwrap();
    browser.wait("#login:not([hidden])").await;
    assert_eq!(
        browser
            .js("return sessionStorage.getItem('magcal.token')", vec![])
            .await,
        Value::Null
    );
    browser.close().await;
    server.stop().await;
}

#[tokio::test]
async fn a_conflicting_approve_shows_the_services_message() {
    let server = TestServer::start(1, 64 << 20).await;
    let version = quick_start_version(&server).await;
    let browser = Browser::start().await;
    browser.login(&server.root, &server.admin_token).await;
    browser
        .goto(&format!(
            "{}/ui/satellites/sim-1/sensors/mag-1/calibrations/{version}",
            server.root
        ))
        .await;
    browser.wait("#approve").await;
    // Rejected behind the page's back: its approve is now an invalid transition (409).
    let (s, b) = server
        .post_json(
            &format!("/satellites/sim-1/sensors/mag-1/calibrations/{version}/reject"),
            json!({}),
        )
        .await;
    assert_eq!(s, 200, "{b}");
    browser.wait("#approve").await.click().await.unwrap();
    browser
        .until(
            "return document.querySelector('#action-message').textContent.startsWith('Refused:')",
            Duration::from_secs(10),
            "the 409 message",
        )
        .await;
    let message = browser.wait("#action-message").await.text().await.unwrap();
    assert!(
        message.contains("rejected"),
        "the service's message: {message}"
    );
    browser.close().await;
    server.stop().await;
}
