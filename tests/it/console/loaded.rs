//! The console on a loaded database: 1000 versions of one sensor (one real job, then copied
//! with SQL, see [`super::seed`]).
//!
//! - Over HTTP: the list's summary form and paging, the version's `residuals` and `in_force`,
//!   and the list's query errors.
//! - In headless Chromium: the fleet, sensor and version pages render completely (and a
//!   version without a residual series says so, requesting none), with no console error.
//!   The time from navigation to each page's rendered state (the Performance API mark the
//!   page sets) is printed, not asserted: `cargo test --release --test it -- console::loaded
//!   --nocapture`.

use serde_json::{Value, json};

use super::browser::Browser;
use super::quick_start_version;
use super::seed::{WITHOUT_SERIES, seed_versions};
use crate::support::TestServer;

/// Versions of the loaded sensor.
const VERSIONS: i64 = 1000;
/// Its API path.
const SENSOR: &str = "/satellites/sim-1/sensors/mag-1";

/// A server whose sensor `sim-1`/`mag-1` has [`VERSIONS`] versions; returns it and the
/// version in force.
async fn loaded() -> (TestServer, i64) {
    let server = TestServer::start(1, 64 << 20).await;
    assert_eq!(quick_start_version(&server).await, 1);
    let in_force = seed_versions(
        &server.dir.path().join("magcal.db"),
        "sim-1",
        "mag-1",
        VERSIONS,
    )
    .await;
    (server, in_force)
}

/// The nine parameters and their 3σ of a full version document.
fn nine(v: &Value) -> ([f64; 9], [f64; 9]) {
    let p = crate::support::version_parameters(v);
    let mut s = [0.0; 9];
    for (i, x) in v["sigma3"].as_array().unwrap().iter().enumerate() {
        s[i] = x.as_f64().unwrap();
    }
    (p, s)
}

#[tokio::test]
async fn the_summary_list_pages_and_names_the_version_in_force() {
    let (server, in_force) = loaded().await;
    let url = format!("{}{SENSOR}/calibrations?view=summary", server.api);
    let bytes = server
        .client
        .get(&url)
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    let all: Vec<Value> = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(all.len(), VERSIONS as usize);
    assert!(
        bytes.len() < 550_000,
        "summary of {VERSIONS} versions: {} bytes",
        bytes.len()
    );
    let numbers: Vec<i64> = all.iter().map(|v| v["version"].as_i64().unwrap()).collect();
    assert_eq!(
        numbers,
        (1..=VERSIONS).rev().collect::<Vec<_>>(),
        "newest first"
    );

    // The digest of a version agrees with its full document, and the largest |Δ/σ| is the
    // one of its parameters against the version in force.
    let (_, force) = server
        .get(&format!("{SENSOR}/calibrations/{in_force}"))
        .await;
    let (fp, fs) = nine(&force);
    for n in [1, 3, 500, VERSIONS] {
        let (s, full) = server.get(&format!("{SENSOR}/calibrations/{n}")).await;
        assert_eq!(s, 200, "{full}");
        assert_eq!(full["in_force"], in_force, "{n}");
        let d = &all[(VERSIONS - n) as usize];
        let (p, sg) = nine(&full);
        let single = |key: &str, from: usize| {
            let got: Vec<f64> = d[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let full = if key.ends_with("sigma3") { &sg } else { &p };
            for (i, g) in got.iter().enumerate() {
                let want = full[from + i];
                assert!(
                    (g - want).abs() <= 1e-6 * want.abs(),
                    "{n} {key}[{i}]: {g} vs {want}"
                );
            }
        };
        single("bias", 0);
        single("d_diagonal", 3);
        single("bias_sigma3", 0);
        single("d_diagonal_sigma3", 3);
        assert_eq!(d["status"], full["status"], "{n}");
        assert_eq!(d["window"]["start"], full["window"]["start"], "{n}");
        assert_eq!(d["window"]["end"], full["window"]["end"], "{n}");
        assert_eq!(d["samples"], full["samples"], "{n}");
        let codes: Vec<Value> = full["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w["code"].clone())
            .collect();
        assert_eq!(d["warnings"], Value::Array(codes), "{n}");
        let expected = (0..9)
            .filter_map(|i| {
                let sigma = ((sg[i] / 3.0).powi(2) + (fs[i] / 3.0).powi(2)).sqrt();
                (sigma > 0.0).then(|| ((p[i] - fp[i]) / sigma).abs())
            })
            .fold(0.0_f64, f64::max);
        let got = d["max_abs_sigma_units_to_in_force"].as_f64().unwrap();
        assert!(
            (got - expected).abs() <= 1e-6 * expected.max(1.0),
            "{n}: {got} vs {expected}"
        );
    }
    let force_digest = &all[(VERSIONS - in_force) as usize];
    assert_eq!(force_digest["status"], "approved");
    assert_eq!(force_digest["max_abs_sigma_units_to_in_force"], Value::Null);
    // Seeded versions differ in b1, so some are far from the version in force.
    assert!(all.iter().any(|d| {
        d["max_abs_sigma_units_to_in_force"]
            .as_f64()
            .is_some_and(|m| m > 3.0)
    }));

    // The version stored without a series says so, and its series is a 404.
    let (s, v) = server
        .get(&format!("{SENSOR}/calibrations/{WITHOUT_SERIES}"))
        .await;
    assert_eq!((s, &v["residuals"]), (200, &json!(false)));
    let (s, _) = server
        .get(&format!("{SENSOR}/calibrations/{WITHOUT_SERIES}/residuals"))
        .await;
    assert_eq!(s, 404);

    // Paging: `limit` newest, then `before` the smallest of them, in both forms.
    for view in ["summary", "full"] {
        let (s, page) = server
            .get(&format!("{SENSOR}/calibrations?view={view}&limit=30"))
            .await;
        assert_eq!(s, 200, "{page}");
        let got: Vec<i64> = page
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["version"].as_i64().unwrap())
            .collect();
        assert_eq!(got, (971..=1000).rev().collect::<Vec<_>>(), "{view}");
        let (_, page) = server
            .get(&format!(
                "{SENSOR}/calibrations?view={view}&limit=30&before=971"
            ))
            .await;
        let got: Vec<i64> = page
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["version"].as_i64().unwrap())
            .collect();
        assert_eq!(got, (941..=970).rev().collect::<Vec<_>>(), "{view}");
        let (_, page) = server
            .get(&format!("{SENSOR}/calibrations?view={view}&before=3"))
            .await;
        let got: Vec<i64> = page
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v["version"].as_i64().unwrap())
            .collect();
        assert_eq!(got, vec![2, 1], "{view}: the last page");
    }
    let (_, page) = server.get(&format!("{SENSOR}/calibrations?limit=1")).await;
    assert_eq!(
        page[0]["in_force"], in_force,
        "the full form names the version in force"
    );
    assert!(
        page[0]["covariance"].is_array(),
        "the full form has the document"
    );

    // Bad queries are a 400 naming the parameter.
    for (query, names) in [
        ("view=compact", "view"),
        ("limit=0", "limit"),
        ("limit=10001", "limit"),
        ("limit=ten", "limit"),
        ("before=0", "before"),
        ("before=x", "before"),
        ("page=2", "page"),
    ] {
        let (s, e) = server.get(&format!("{SENSOR}/calibrations?{query}")).await;
        assert_eq!(s, 400, "{query}: {e}");
        assert_eq!(e["error"]["code"], "bad_request", "{query}");
        assert!(
            e["error"]["message"].as_str().unwrap().contains(names),
            "{query}: {e}"
        );
    }
    server.stop().await;
}

/// Opens `path` (a full navigation), waits for the page's rendered state and returns the time
/// from the navigation's start to it (ms, the page's Performance API mark).
async fn rendered(browser: &Browser, root: &str, path: &str, page: &str) -> f64 {
    browser.goto(&format!("{root}{path}")).await;
    let check =
        format!("return document.querySelector('#page[data-rendered=\"{page}\"]') !== null");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while browser.js(&check, vec![]).await != json!(true) {
        if std::time::Instant::now() > deadline {
            let state = browser
                .js(
                    "return [window.magcalErrors, document.querySelector('#page').innerText]",
                    vec![],
                )
                .await;
            panic!("{path}: not rendered within 10 s: {state}");
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    let ms = browser
        .js(
            &format!("return performance.getEntriesByName('magcal-rendered-{page}')[0].startTime"),
            vec![],
        )
        .await;
    let recorded = browser.js("return window.magcalErrors", vec![]).await;
    assert_eq!(recorded, json!([]), "{path}: errors the page recorded");
    ms.as_f64().unwrap()
}

#[tokio::test]
async fn the_console_renders_a_loaded_sensor_completely() {
    let (server, in_force) = loaded().await;
    let browser = Browser::start().await;
    browser.login(&server.root, &server.admin_token).await;
    let root = server.root.as_str();

    let fleet_ms = rendered(&browser, root, "/ui/", "fleet").await;
    let row = browser
        .wait("tr[data-sensor=\"mag-1\"]")
        .await
        .text()
        .await
        .unwrap();
    assert!(row.contains(&VERSIONS.to_string()), "{row}");
    assert!(row.contains(&format!("v{in_force}")), "{row}");

    let sensor_ms = rendered(&browser, root, &format!("/ui{SENSOR}"), "sensor").await;
    let counts = browser
        .js("return [document.querySelectorAll('#trend svg.plot').length, document.querySelectorAll('#versions tbody tr').length, [...document.querySelectorAll('#trend .errbar')].reduce((n, e) => n + Number(e.dataset.bars), 0)]", vec![])
        .await;
    assert_eq!(counts[0], 2, "two trend plots");
    assert_eq!(counts[1], 50, "the newest 50 rows");
    assert_eq!(
        counts[2],
        json!(VERSIONS * 6),
        "3σ bars of b and diag(D) for every version"
    );
    browser.wait("#more-versions").await.click().await.unwrap();
    let rows = browser
        .js(
            "return document.querySelectorAll('#versions tbody tr').length",
            vec![],
        )
        .await;
    assert_eq!(rows, 100, "one more page of rows");
    let first = browser
        .js(
            "return document.querySelector('#versions tbody tr').dataset.version",
            vec![],
        )
        .await;
    assert_eq!(first, json!(VERSIONS.to_string()));

    let newest = format!("/ui{SENSOR}/calibrations/{VERSIONS}");
    let version_ms = rendered(&browser, root, &newest, "version").await;
    let facts = browser
        .js("return [document.querySelectorAll('#parameters tbody tr').length, document.querySelectorAll('#residuals svg.plot').length, document.querySelector('#parameters thead').textContent, document.querySelector('#history tbody tr') !== null]", vec![])
        .await;
    assert_eq!(facts[0], 9, "nine parameters");
    assert_eq!(facts[1], 4, "the residual plots");
    assert!(
        facts[2].as_str().unwrap().contains(&format!("v{in_force}")),
        "compared with the version in force: {facts}"
    );
    assert_eq!(facts[3], true, "the history");

    let old = format!("/ui{SENSOR}/calibrations/{WITHOUT_SERIES}");
    let old_ms = rendered(&browser, root, &old, "version").await;
    browser.wait("#residuals #no-residuals").await;
    let plots = browser
        .js(
            "return document.querySelectorAll('#residuals svg.plot').length",
            vec![],
        )
        .await;
    assert_eq!(plots, 0);

    let severe: Vec<String> = browser
        .console_log()
        .await
        .into_iter()
        .filter(|e| e.starts_with("SEVERE"))
        .collect();
    assert!(severe.is_empty(), "browser console errors: {severe:#?}");
    eprintln!(
        "console on {VERSIONS} versions, navigation to rendered: fleet {fleet_ms:.0} ms, sensor \
         {sensor_ms:.0} ms, version {version_ms:.0} ms, version without series {old_ms:.0} ms"
    );
    browser.close().await;
    server.stop().await;
}
