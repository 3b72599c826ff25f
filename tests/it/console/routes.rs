//! The console's routes over plain HTTP: public, the shell on every deep link, the assets with
//! their media types, the security headers on every answer, revalidation, and the schedule
//! preview it uses.

use crate::support::TestServer;

const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

fn anonymous() -> reqwest::Client {
    reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

fn header<'a>(r: &'a reqwest::Response, name: &str) -> &'a str {
    r.headers()
        .get(name)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_else(|| panic!("{} has no {name} header", r.url()))
}

#[tokio::test]
async fn the_console_is_public_and_every_deep_link_serves_the_shell() {
    let server = TestServer::start(0, 1 << 20).await;
    let http = anonymous();
    for path in ["/", "/ui"] {
        let r = http
            .get(format!("{}{path}", server.root))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 303, "{path}");
        assert_eq!(header(&r, "location"), "/ui/", "{path}");
    }
    let mut shell = None;
    for path in [
        "/ui/",
        "/ui/jobs",
        "/ui/schedules",
        "/ui/api",
        "/ui/satellites/sim-1/sensors/mag-1",
        "/ui/satellites/sim-1/sensors/mag-1/calibrations/12",
    ] {
        let r = http
            .get(format!("{}{path}", server.root))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{path} without a token");
        assert_eq!(header(&r, "content-type"), "text/html; charset=utf-8");
        assert_eq!(header(&r, "content-security-policy"), CSP, "{path}");
        assert_eq!(header(&r, "x-content-type-options"), "nosniff");
        assert_eq!(header(&r, "cache-control"), "no-cache");
        let body = r.text().await.unwrap();
        assert!(body.contains("name=\"token\""), "{path}: no login form");
        match &shell {
            None => shell = Some(body),
            Some(first) => assert_eq!(first, &body, "{path} serves another page"),
        }
    }
    // The API next to it still wants a token.
    let r = http
        .get(format!("{}/satellites", server.api))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    // Another method on a console path is 405 with the JSON error body, without a token (the
    // console is public, GET and HEAD only) and with one.
    for (method, path) in [
        (reqwest::Method::POST, "/ui/"),
        (reqwest::Method::POST, "/"),
        (reqwest::Method::PUT, "/ui/jobs"),
        (reqwest::Method::DELETE, "/ui/assets/app.js"),
        (reqwest::Method::PATCH, "/ui/satellites/sim-1/sensors/mag-1"),
    ] {
        for client in [&http, &server.client] {
            let r = client
                .request(method.clone(), format!("{}{path}", server.root))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 405, "{method} {path}");
            assert_eq!(header(&r, "allow"), "GET,HEAD", "{method} {path}");
            let body: serde_json::Value = r.json().await.unwrap();
            assert_eq!(
                body["error"]["code"], "method_not_allowed",
                "{method} {path}: {body}"
            );
        }
    }
    server.stop().await;
}

#[tokio::test]
async fn every_asset_the_shell_and_the_modules_name_is_served_with_its_type() {
    let server = TestServer::start(0, 1 << 20).await;
    let http = anonymous();
    let shell = http
        .get(format!("{}/ui/", server.root))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    // The shell's links, then every module's relative imports, transitively.
    let mut todo: Vec<String> = shell
        .split("/ui/assets/")
        .skip(1)
        .map(|rest| rest.split('"').next().unwrap().to_string())
        .collect();
    assert!(todo.iter().any(|a| a == "app.js") && todo.iter().any(|a| a == "style.css"));
    let mut seen = std::collections::BTreeSet::new();
    while let Some(name) = todo.pop() {
        if !seen.insert(name.clone()) {
            continue;
        }
        let r = http
            .get(format!("{}/ui/assets/{name}", server.root))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{name}");
        assert_eq!(header(&r, "content-security-policy"), CSP, "{name}");
        let expected = match name.rsplit('.').next().unwrap() {
            "js" => "text/javascript; charset=utf-8",
            "css" => "text/css; charset=utf-8",
            "svg" => "image/svg+xml",
            other => panic!("{name}: unexpected asset type {other}"),
        };
        assert_eq!(header(&r, "content-type"), expected, "{name}");
        let etag = header(&r, "etag").to_string();
        let text = r.text().await.unwrap();
        if name.ends_with(".js") {
            for line in text.lines().filter(|l| l.starts_with("import ")) {
                let module = line
                    .split("\"./")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap();
                todo.push(module.to_string());
            }
        }
        // Revalidation: the same ETag answers 304 with the headers and no body.
        let r = http
            .get(format!("{}/ui/assets/{name}", server.root))
            .header("if-none-match", &etag)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 304, "{name}");
        assert_eq!(header(&r, "content-security-policy"), CSP);
    }
    assert!(seen.len() >= 10, "only {seen:?}");
    let r = http
        .get(format!("{}/ui/assets/nothing.js", server.root))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    assert_eq!(header(&r, "content-security-policy"), CSP);
    let body: serde_json::Value = r.json().await.unwrap();
    assert_eq!(body["error"]["code"], "not_found", "{body}");
    server.stop().await;
}

#[tokio::test]
async fn the_schedule_preview_lists_the_next_due_times_and_refuses_bad_expressions() {
    let server = TestServer::start(0, 1 << 20).await;
    let (s, b) = server
        .get("/schedules/preview?cron=30%202%20*%20*%201-5&count=4&after=2026-06-05T12:00:00Z")
        .await;
    assert_eq!(s, 200, "{b}");
    // 2026-06-05 is a Friday: the next weekday mornings are Mon 8th to Thu 11th.
    assert_eq!(
        b["due"],
        serde_json::json!([
            "2026-06-08T02:30:00Z",
            "2026-06-09T02:30:00Z",
            "2026-06-10T02:30:00Z",
            "2026-06-11T02:30:00Z"
        ])
    );
    assert_eq!(b["cron"], "30 2 * * 1-5");
    let (s, b) = server
        .get("/schedules/preview?cron=0%203%20*%20*%20*")
        .await;
    assert_eq!(s, 200, "{b}");
    assert_eq!(b["due"].as_array().unwrap().len(), 5, "default count: {b}");
    for bad in [
        "cron=61%20*%20*%20*%20*",
        "cron=0%200%2030%202%20*",
        "cron=*%20*%20*%20*%20*&count=0",
    ] {
        let (s, b) = server.get(&format!("/schedules/preview?{bad}")).await;
        assert_eq!(s, 422, "{bad}: {b}");
    }
    let (s, _) = server
        .get("/schedules/preview?cron=*%20*%20*%20*%20*&count=x")
        .await;
    assert_eq!(s, 400);
    let r = anonymous()
        .get(format!(
            "{}/schedules/preview?cron=*%20*%20*%20*%20*",
            server.api
        ))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    server.stop().await;
}
