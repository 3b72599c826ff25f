//! CCSDS OEM in NDM/XML form: an XML OEM and its KVN twin give identical states and positions
//! (two segments, a covariance block, accelerations), the CLI and HTTP take it, and malformed
//! XML is an error naming the line and the element.

use crate::support;

use magcal::orbit::{Ephemeris, EphemerisKind, OrbitError, oem};

/// The XML twin of a KVN OEM: the header keys, each segment's metadata and states as
/// elements, each covariance block as a `<covarianceMatrix>` (its values as `<CX_X>`
/// elements, which the reader skips).
fn xml_twin(kvn: &str) -> String {
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let mut in_meta = false;
    let mut in_cov = false;
    let mut segment_open = false;
    let mut header_open = false;
    for line in kvn.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(v) = line.strip_prefix("CCSDS_OEM_VERS") {
            let v = v.trim_start_matches([' ', '=']).trim();
            out.push_str(&format!(
                "<oem xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" id=\"CCSDS_OEM_VERS\" version=\"{v}\">\n<header>\n"
            ));
            header_open = true;
            continue;
        }
        match line {
            "META_START" => {
                if header_open {
                    out.push_str("</header>\n<body>\n");
                    header_open = false;
                }
                if segment_open {
                    out.push_str("</data>\n</segment>\n");
                }
                out.push_str("<segment>\n<metadata>\n");
                in_meta = true;
                segment_open = true;
            }
            "META_STOP" => {
                out.push_str("</metadata>\n<data>\n");
                in_meta = false;
            }
            "COVARIANCE_START" => {
                out.push_str(
                    "<covarianceMatrix>\n<EPOCH>2026-01-01T00:00:00</EPOCH>\n<CX_X>1e-3</CX_X>\n",
                );
                in_cov = true;
            }
            "COVARIANCE_STOP" => {
                out.push_str("</covarianceMatrix>\n");
                in_cov = false;
            }
            _ if in_cov => {}
            _ if line.starts_with("COMMENT") => {
                out.push_str(&format!("<COMMENT>{}</COMMENT>\n", &line[7..].trim()));
            }
            _ if in_meta || header_open => {
                let (k, v) = line.split_once('=').unwrap();
                out.push_str(&format!("<{0}>{1}</{0}>\n", k.trim(), v.trim()));
            }
            _ => {
                let names = [
                    "EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT", "X_DDOT", "Y_DDOT", "Z_DDOT",
                ];
                out.push_str("<stateVector>");
                for (name, value) in names.iter().zip(line.split_whitespace()) {
                    let unit = if *name == "EPOCH" {
                        ""
                    } else if name.ends_with("_DDOT") {
                        " units=\"km/s**2\""
                    } else if name.ends_with("_DOT") {
                        " units=\"km/s\""
                    } else {
                        " units=\"km\""
                    };
                    out.push_str(&format!("<{name}{unit}>{value}</{name}>"));
                }
                out.push_str("</stateVector>\n");
            }
        }
    }
    out.push_str("</data>\n</segment>\n</body>\n</oem>\n");
    out
}

/// A KVN OEM with two segments (the second with accelerations and a covariance block).
fn two_segment_kvn() -> String {
    let t0 = support::orbit_epoch();
    let first = support::oem_text(t0, 3600.0);
    // The first segment ends 600 s after t0 + 3600 s; the second starts 600 s before its own
    // start: a gap between them.
    let second_start = t0.checked_add_ns(5_400_000_000_000).unwrap();
    let second = support::oem_text(second_start, 1800.0);
    let segment = &second[second.find("META_START").unwrap()..];
    let mut text = first.trim_end().to_string();
    text.push('\n');
    let mut in_data = false;
    for l in segment.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if in_data && !l.starts_with("COMMENT") {
            text.push_str(&format!("{l} 0.0 0.0 0.0\n"));
        } else {
            text.push_str(l);
            text.push('\n');
        }
        in_data |= l == "META_STOP";
    }
    text.push_str(
        "COVARIANCE_START\nEPOCH = 2026-06-01T00:00:00\nCOV_REF_FRAME = EME2000\n1.0e-3\nCOVARIANCE_STOP\n",
    );
    text
}

#[test]
fn the_xml_sample_reads_as_the_kvn_sample() {
    let kvn = oem::parse(include_str!("../data/ephemeris/sample_oem.txt")).unwrap();
    let xml = oem::parse(include_str!("../data/ephemeris/sample_oem.xml")).unwrap();
    assert_eq!(xml.segments[0].metadata, kvn.segments[0].metadata);
    let states = |o: &oem::Oem| -> Vec<_> {
        o.segments[0]
            .states
            .iter()
            .map(|s| (s.tai, s.position_km, s.velocity_km_s))
            .collect()
    };
    assert_eq!(states(&xml), states(&kvn));
    assert_eq!(
        xml.segments[0].states[1].line, 27,
        "the line of the <stateVector>"
    );
}

#[test]
fn an_xml_oem_and_its_kvn_twin_give_identical_states_and_positions() {
    let kvn = two_segment_kvn();
    let xml = xml_twin(&kvn);
    let from_kvn = oem::parse(&kvn).unwrap();
    let from_xml = oem::parse(&xml).unwrap();
    assert_eq!(from_kvn.segments.len(), 2, "{kvn}");
    assert_eq!(from_xml.version, from_kvn.version);
    assert_eq!(from_xml.originator, from_kvn.originator);
    for (a, b) in from_xml.segments.iter().zip(&from_kvn.segments) {
        assert_eq!(a.metadata, b.metadata);
        assert_eq!(a.states.len(), b.states.len());
        for (s, t) in a.states.iter().zip(&b.states) {
            assert_eq!(
                (s.tai, s.position_km, s.velocity_km_s, s.acceleration_km_s2),
                (t.tai, t.position_km, t.velocity_km_s, t.acceleration_km_s2)
            );
        }
    }
    assert!(from_xml.segments[1].states[0].acceleration_km_s2.is_some());
    assert_eq!(EphemerisKind::detect(&xml), Some(EphemerisKind::Oem));
    let e_kvn = Ephemeris::from_oem(&kvn).unwrap();
    let e_xml = Ephemeris::from_oem(&xml).unwrap();
    let t0 = support::orbit_epoch();
    let mut compared = 0;
    for k in 0..80 {
        let t = t0.checked_add_ns(k * 97_000_000_000 + 1_234_567).unwrap();
        let (a, b) = (
            e_xml.position_itrf_km(t).ok(),
            e_kvn.position_itrf_km(t).ok(),
        );
        assert_eq!(a, b, "at {t}");
        compared += usize::from(a.is_some());
    }
    assert!(compared > 50, "{compared} instants inside the segments");
}

/// The line and element (key) of a parse error.
fn where_(e: &OrbitError) -> (usize, Option<String>, String) {
    match e {
        OrbitError::Parse { line, key, message } => (*line, key.clone(), message.clone()),
        other => panic!("expected a parse error, got {other}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn malformed_xml_oems_name_the_line_and_the_element() {
    let xml = xml_twin(&support::oem_text(support::orbit_epoch(), 600.0));
    // A missing element in a state vector.
    let first_state = xml.lines().find(|l| l.contains("<stateVector>")).unwrap();
    let without = first_state.replace(
        &first_state[first_state.find("<Y_DOT").unwrap()..first_state.find("<Z_DOT").unwrap()],
        "",
    );
    let bad = xml.replacen(first_state, &without, 1);
    let e = oem::parse(&bad).unwrap_err();
    let (line, key, message) = where_(&e);
    assert_eq!(
        (line, key.as_deref()),
        (line_of(&bad, "<stateVector>"), Some("Y_DOT")),
        "{e}"
    );
    assert!(message.contains("<Z_DOT> where <Y_DOT> belongs"), "{e}");

    // A wrong frame.
    let frame_line = xml.lines().find(|l| l.contains("<REF_FRAME>")).unwrap();
    let bad = xml.replacen(frame_line, "<REF_FRAME>MOON_ME</REF_FRAME>", 1);
    let e = oem::parse(&bad).unwrap_err();
    let (line, key, message) = where_(&e);
    assert_eq!(
        (line, key.as_deref()),
        (line_of(&bad, "<REF_FRAME>"), Some("REF_FRAME")),
        "{e}"
    );
    assert!(message.contains("MOON_ME"), "{e}");

    // A missing metadata element.
    let bad = xml.replacen(
        xml.lines().find(|l| l.contains("<TIME_SYSTEM>")).unwrap(),
        "",
        1,
    );
    let (_, key, _) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(key.as_deref(), Some("TIME_SYSTEM"));

    // Wrong units.
    let bad = xml.replacen("<X units=\"km\">", "<X units=\"m\">", 1);
    let (line, key, message) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(
        (line, key.as_deref()),
        (line_of(&bad, "units=\"m\""), Some("X"))
    );
    assert!(message.contains("expected \"km\""), "{message}");

    // A non-number, an unknown element, a missing header element, not well-formed XML, an
    // unsupported version.
    let open = xml.find("<Y units=\"km\">").unwrap() + "<Y units=\"km\">".len();
    let close = open + xml[open..].find("</Y>").unwrap();
    let bad = format!("{}abc{}", &xml[..open], &xml[close..]);
    let (line, key, message) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!((line, key.as_deref()), (line_of(&bad, ">abc<"), Some("Y")));
    assert!(message.contains("not a number"), "{message}");
    let bad = xml.replacen("<data>", "<data>\n<orbit/>", 1);
    let (_, key, _) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(key.as_deref(), Some("orbit"));
    let bad = xml.replacen(
        xml.lines().find(|l| l.contains("<ORIGINATOR>")).unwrap(),
        "",
        1,
    );
    let (_, key, _) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(key.as_deref(), Some("ORIGINATOR"));
    let bad = xml.replacen("</metadata>", "</metadta>", 1);
    let (line, _, message) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(line, line_of(&bad, "</metadta>"), "{message}");
    assert!(message.contains("not well-formed XML"), "{message}");
    let bad = xml.replacen("version=\"2.0\"", "version=\"1.0\"", 1);
    let (_, key, _) = where_(&oem::parse(&bad).unwrap_err());
    assert_eq!(key.as_deref(), Some("version"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn http_takes_an_xml_oem_as_application_xml_and_as_text_plain() {
    let server = support::TestServer::start(1, 16 * 1024 * 1024).await;
    let (s, v) = server
        .post_json("/satellites", serde_json::json!({"id": "sat"}))
        .await;
    assert_eq!(s, 201, "{v}");
    let kvn = support::oem_text(support::orbit_epoch(), 600.0);
    let xml = xml_twin(&kvn);
    let path = "/satellites/sat/ephemerides";
    for media in ["application/xml", "text/plain"] {
        let (s, v) = server.post_body(path, media, xml.clone()).await;
        assert_eq!(s, 201, "{media}: {v}");
        assert_eq!(v["kind"], "oem", "{v}");
    }
    // Malformed: 400 naming the element, nothing stored.
    let bad = xml.replacen("<REF_FRAME>", "<REF_FRAME>X", 1);
    let (s, v) = server.post_body(path, "application/xml", bad).await;
    assert_eq!(s, 400, "{v}");
    let message = v["error"]["message"].as_str().unwrap();
    assert!(message.contains("REF_FRAME"), "{message}");
    let (_, list) = server.get(path).await;
    assert_eq!(list.as_array().unwrap().len(), 2, "{list}");

    // The CLI detects it too.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("orbit.xml");
    std::fs::write(&file, &xml).unwrap();
    let times = dir.path().join("times.csv");
    let t = support::orbit_epoch()
        .checked_add_ns(60_000_000_000)
        .unwrap();
    std::fs::write(&times, format!("time\n{}\n", t.to_rfc3339())).unwrap();
    let (code, out, err) = support::binary::magcal(&[
        "reference",
        "--ephemeris",
        file.to_str().unwrap(),
        "--times",
        times.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, kvn_out, err) = {
        let kvn_file = dir.path().join("orbit.oem");
        std::fs::write(&kvn_file, &kvn).unwrap();
        support::binary::magcal(&[
            "reference",
            "--ephemeris",
            kvn_file.to_str().unwrap(),
            "--times",
            times.to_str().unwrap(),
        ])
    };
    assert_eq!(code, 0, "{err}");
    assert_eq!(out, kvn_out, "the CLI gives the same reference field");
    server.stop().await;
}
