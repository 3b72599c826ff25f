//! The README's quick start through the console, in headless Chromium: log in with the admin
//! token, see the sensor, submit the job and watch it succeed, open the version (residual
//! plots, nine parameters), approve it (status and history change), download the C header.
//! Nothing is logged as an error in the browser console on the way; the screenshots of the
//! README are written here.

use std::time::{Duration, Instant};

use fantoccini::Locator;
use serde_json::{Value, json};

use super::browser::Browser;
use super::quick_start_data;
use crate::support::TestServer;

/// The file the browser saved in `dir` with extension `ext` (waits at most 10 s).
async fn downloaded(dir: &std::path::Path, ext: &str) -> (String, Vec<u8>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) == Some(ext) {
                let name = path.file_name().unwrap().to_string_lossy().to_string();
                return (name, std::fs::read(&path).unwrap());
            }
        }
        assert!(Instant::now() < deadline, "no .{ext} download in {dir:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn the_quick_start_through_the_console() {
    let server = TestServer::start(1, 64 << 20).await;
    quick_start_data(&server).await;
    let browser = Browser::start().await;
    let t0 = Instant::now();

    // Log in with the admin token; the fleet shows the sensor, with no version yet.
    browser.login(&server.root, &server.admin_token).await;
    let stored = browser
        .js("return sessionStorage.getItem('magcal.token')", vec![])
        .await;
    assert_eq!(stored, Value::String(server.admin_token.clone()));
    assert!(
        !browser
            .client
            .current_url()
            .await
            .unwrap()
            .as_str()
            .contains("mgc_"),
        "the token is in the URL"
    );
    let row = browser.wait("tr[data-sensor=\"mag-1\"]").await;
    assert!(row.text().await.unwrap().contains("mag-1"));
    browser.wait("a.sensor-link").await.click().await.unwrap();
    browser.wait("#versions").await;
    assert!(
        browser
            .client
            .current_url()
            .await
            .unwrap()
            .path()
            .ends_with("/ui/satellites/sim-1/sensors/mag-1")
    );

    // Submit the job from the jobs page (prefilled with the sensor) and watch it succeed.
    browser.wait("#calibrate").await.click().await.unwrap();
    let form = browser.wait("#submit-job").await;
    for (name, value) in [
        ("start", "2026-06-01T00:00:00Z"),
        ("end", "2026-06-01T02:00:01Z"),
    ] {
        let input = form
            .find(Locator::Css(&format!("input[name=\"{name}\"]")))
            .await
            .unwrap();
        input.clear().await.unwrap();
        input.send_keys(value).await.unwrap();
    }
    let selected = browser
        .js("return [document.querySelector('#submit-job select[name=satellite]').value, document.querySelector('#submit-job select[name=sensor]').value]", vec![])
        .await;
    assert_eq!(selected, json!(["sim-1", "mag-1"]));
    form.find(Locator::Css("button[type=\"submit\"]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    browser
        .until(
            "return document.querySelector('#recent tr[data-status=\"succeeded\"] a.version-link') !== null",
            Duration::from_secs(60),
            "the job succeeded on the jobs page",
        )
        .await;
    let (_, jobs) = server.get("/jobs?limit=1").await;
    assert_eq!(jobs[0]["status"], "succeeded", "{jobs}");
    assert_eq!(jobs[0]["calibration_version"], 1);
    browser.screenshot("jobs").await;

    // The version: four residual plots (against time and latitude, both residuals each; one
    // histogram panel per residual), nine parameters, the candidate's actions.
    browser
        .wait("#recent a.version-link")
        .await
        .click()
        .await
        .unwrap();
    browser.wait("#status[data-status=\"candidate\"]").await;
    browser
        .until(
            "return document.querySelectorAll('#residuals svg.plot').length === 4",
            Duration::from_secs(10),
            "four residual plots",
        )
        .await;
    let plots = browser
        .js("return [...document.querySelectorAll('#residuals svg.plot')].map(s => [s.getAttribute('aria-label'), s.querySelectorAll('.legend').length, s.querySelectorAll('text.tick').length, s.querySelectorAll('polyline, circle, rect.bar').length, Math.max(0, ...[...s.querySelectorAll('rect.bar')].map(r => Number(r.getAttribute('width'))))])", vec![])
        .await;
    let plots = plots.as_array().unwrap();
    for (k, p) in plots.iter().enumerate() {
        let legend = if k < 2 { 2 } else { 1 };
        assert_eq!(p[1], legend, "{p}: a legend of the residuals drawn");
        assert!(p[2].as_u64().unwrap() >= 6, "{p}: axis ticks");
        assert!(p[3].as_u64().unwrap() >= 2, "{p}: data drawn");
    }
    // Each distribution fills its own panel: several bars, none a hairline (of 640 units).
    for p in &plots[2..] {
        assert!(
            p[3].as_u64().unwrap() >= 5,
            "{p}: a distribution, not a spike"
        );
        assert!(
            p[4].as_f64().unwrap() >= 6.0,
            "{p}: bars wide enough to read"
        );
    }
    let rows = browser
        .js("return [...document.querySelectorAll('#parameters tbody tr')].map(r => r.dataset.parameter)", vec![])
        .await;
    assert_eq!(
        rows,
        json!(["b1", "b2", "b3", "D11", "D22", "D33", "D12", "D13", "D23"])
    );
    let (_, v1) = server
        .get("/satellites/sim-1/sensors/mag-1/calibrations/1")
        .await;
    let b1 = browser
        .js(
            "return document.querySelector('#parameters tr[data-parameter=b1] td').textContent",
            vec![],
        )
        .await;
    let shown: f64 = b1.as_str().unwrap().parse().unwrap();
    let stored = v1["bias"][0].as_f64().unwrap();
    assert!(
        (shown - stored).abs() <= 1e-5 * stored.abs().max(1.0),
        "b1 {shown} vs {stored}"
    );
    // No export is offered for a candidate (the API would refuse it).
    let exports = browser
        .js(
            "return document.querySelectorAll('#exports button').length",
            vec![],
        )
        .await;
    assert_eq!(exports, 0);
    browser.client.set_window_size(1280, 2200).await.unwrap();
    browser.screenshot("version").await;
    browser.client.set_window_size(1280, 800).await.unwrap();

    // Approve: the status changes and the history records it with the token's name.
    browser
        .wait("#note")
        .await
        .send_keys("quick start")
        .await
        .unwrap();
    browser.wait("#approve").await.click().await.unwrap();
    browser.wait("#status[data-status=\"approved\"]").await;
    let history = browser.wait("#history").await.text().await.unwrap();
    assert!(history.contains("candidate → approved"), "{history}");
    assert!(
        history.contains("tests-admin") && history.contains("quick start"),
        "{history}"
    );
    let (_, v1) = server
        .get("/satellites/sim-1/sensors/mag-1/calibrations/1")
        .await;
    assert_eq!(v1["status"], "approved");

    // Download the C header: the file the browser saves is the API's export.
    browser.wait("#export-h").await.click().await.unwrap();
    let (name, bytes) = downloaded(browser.downloads.path(), "h").await;
    let expected = server
        .client
        .get(format!(
            "{}/satellites/sim-1/sensors/mag-1/calibrations/1/uplink?format=h",
            server.api
        ))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert_eq!(bytes, expected.to_vec(), "{name}");
    assert!(
        String::from_utf8_lossy(&bytes).contains("#define")
            || String::from_utf8_lossy(&bytes).contains("#ifndef"),
        "{name}"
    );

    // The fleet now shows the version in force.
    browser
        .wait("a[data-nav=\"fleet\"]")
        .await
        .click()
        .await
        .unwrap();
    let row = browser
        .wait("tr[data-sensor=\"mag-1\"] .status-approved")
        .await;
    assert_eq!(row.text().await.unwrap(), "approved");
    browser.screenshot("fleet").await;
    let elapsed = t0.elapsed();

    // A narrow window: one column, nothing wider than the window.
    browser.client.set_window_size(420, 800).await.unwrap();
    for page in [
        "/ui/",
        "/ui/satellites/sim-1/sensors/mag-1/calibrations/1",
        "/ui/jobs",
        "/ui/schedules",
    ] {
        browser.goto(&format!("{}{page}", server.root)).await;
        browser.wait("#logout:not([hidden])").await;
        browser
            .until(
                "return document.querySelector('.loading') === null",
                Duration::from_secs(10),
                page,
            )
            .await;
        let overflow = browser
            .js("return document.documentElement.scrollWidth - document.documentElement.clientWidth", vec![])
            .await;
        assert!(
            overflow.as_i64().unwrap() <= 0,
            "{page} at 420 px overflows by {overflow} px"
        );
    }

    // Nothing logged as an error: the browser's console log (failed requests, CSP
    // violations, script errors) and the page's own record.
    let severe: Vec<String> = browser
        .console_log()
        .await
        .into_iter()
        .filter(|e| e.starts_with("SEVERE"))
        .collect();
    assert!(severe.is_empty(), "browser console errors: {severe:#?}");
    let recorded = browser.js("return window.magcalErrors", vec![]).await;
    assert_eq!(recorded, json!([]), "errors the page recorded");
    eprintln!("console quick start: {elapsed:?} from login to the fleet after approval");
    browser.close().await;
    server.stop().await;
}
