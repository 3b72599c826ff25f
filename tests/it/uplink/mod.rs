//! Uplink export: a version calibrated from `data/examples/sphere.csv` (consistent, symmetric),
//! stored in the form the job pipeline writes, exported in the four formats and read back.
//! This file: the fixture and building a table from a stored version; `binary.rs`: the binary
//! table and CRC; `text.rs`: canonical JSON, CSV, C header and the format names; `aux.rs` and
//! `vector.rs`: format versions 2 and 3.

mod aux;
mod binary;
mod text;
mod vector;

use magcal::calibration::{self, Fit, Method, Noise, Options, Sample};
use magcal::jobs::ephemerides::Served;
use magcal::jobs::version::{self, VersionContext};
use magcal::store::CalibrationStatus::{self, Approved};
use magcal::store::{CalibrationRecord, EphemerisRecord, StoredVersion};
use magcal::tabular::Table;
use magcal::time::Epoch;
use magcal::uplink::{self, UplinkError, UplinkFields, UplinkTable};
use sha2::{Digest, Sha256};

pub const WINDOW_START: &str = "2026-03-01T00:00:00Z";
pub const WINDOW_END: &str = "2026-03-02T06:30:00.125Z";

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The stored document of a version as the job pipeline writes it (`jobs::version::document`),
/// as JSON: the calibration plus the window and provenance.
pub fn stored_body() -> serde_json::Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/examples/sphere.csv");
    let text = std::fs::read_to_string(path).unwrap();
    let table = Table::parse(&text).unwrap();
    let h = table.header();
    let cols = ["bx_nt", "by_nt", "bz_nt", "r_nt"].map(|c| h.require(c).unwrap());
    let samples: Vec<Sample> = table
        .records()
        .map(|r| {
            let r = r.unwrap();
            let v = cols.map(|c| r.finite(c).unwrap());
            Sample {
                measured: [v[0], v[1], v[2]],
                reference_magnitude: v[3],
            }
        })
        .collect();
    let c = calibration::calibrate(
        &samples,
        Noise::Isotropic { sigma: 50.0 },
        &Options::default(),
    )
    .unwrap();
    let epoch = |t: &str| Epoch::parse_rfc3339(t).unwrap();
    let ephemeris = EphemerisRecord {
        id: 4,
        satellite_id: "sat-a".into(),
        kind: "oem".into(),
        frame: None,
        object_name: Some("SAT-A".into()),
        start: epoch(WINDOW_START),
        end: epoch(WINDOW_END),
        sha256: "00".repeat(32),
        created: epoch(WINDOW_END),
    };
    let input_sha256 = hex(&Sha256::digest(text.as_bytes())).to_uppercase();
    let context = VersionContext {
        window: (epoch(WINDOW_START), epoch(WINDOW_END)),
        samples: (
            epoch(WINDOW_START),
            epoch("2026-03-02T06:29:50Z"),
            samples.len(),
        ),
        ephemerides: &[Served {
            record: ephemeris,
            first: epoch(WINDOW_START),
            last: epoch("2026-03-02T06:29:50Z"),
            samples: samples.len(),
        }],
        earth_orientation: None,
        input_sha256: &input_sha256,
        previous: None,
        flight: None,
        vector: None,
    };
    serde_json::to_value(version::document(&c, &context).unwrap()).unwrap()
}

/// The uplink table of a version with this number, status and stored document, as the service
/// builds it (the document read through the typed `StoredVersion`).
pub fn from_version(
    satellite: &str,
    sensor: &str,
    version: i64,
    status: CalibrationStatus,
    body: &serde_json::Value,
) -> Result<UplinkTable, UplinkError> {
    let record = CalibrationRecord {
        sensor_key: 1,
        version,
        status,
        job_id: None,
        start: Epoch::parse_rfc3339(WINDOW_START).unwrap(),
        end: Epoch::parse_rfc3339(WINDOW_END).unwrap(),
        body: serde_json::from_value::<StoredVersion>(body.clone()).unwrap(),
        created: Epoch::parse_rfc3339(WINDOW_END).unwrap(),
        has_residuals: false,
    };
    record.uplink_table(satellite, sensor)
}

pub fn approved() -> (UplinkTable, serde_json::Value) {
    let body = stored_body();
    let t = from_version("sat-a", "mag-1", 3, Approved, &body).unwrap();
    (t, body)
}

pub fn body_numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

pub fn flat(t: &UplinkTable) -> Vec<f64> {
    let f = t.fields();
    f.correction
        .iter()
        .flatten()
        .chain(&f.bias_nt)
        .copied()
        .collect()
}

#[test]
fn from_version_takes_the_stored_values() {
    let (t, body) = approved();
    let f = t.fields();
    assert_eq!(
        (f.satellite.as_str(), f.sensor.as_str(), f.version),
        ("sat-a", "mag-1", 3)
    );
    assert_eq!((f.method, f.fit), (Method::Consistent, Fit::Symmetric));
    assert_eq!(f.bias_nt.to_vec(), body_numbers(&body["bias"]));
    for i in 0..3 {
        assert_eq!(
            f.correction[i].to_vec(),
            body_numbers(&body["correction"][i])
        );
        // The stored correction is I + D of the stored D.
        let d = body_numbers(&body["d"][i]);
        for (j, d_ij) in d.iter().enumerate() {
            let identity = if i == j { 1.0 } else { 0.0 };
            assert!((f.correction[i][j] - identity - d_ij).abs() < 1e-15);
        }
    }
    // Real estimate of the sphere case (truth b = [800, -1200, 500] nT): not a placeholder.
    assert!((f.bias_nt[0] - 800.0).abs() < 50.0 && (f.bias_nt[1] + 1200.0).abs() < 50.0);
    assert_eq!(f.valid_from, Epoch::parse_rfc3339(WINDOW_END).unwrap());
    assert_eq!(f.valid_to, None);
    assert_eq!(
        f.input_sha256,
        body["input_sha256"].as_str().unwrap().to_lowercase()
    );
    let uplinked = from_version("sat-a", "mag-1", 3, CalibrationStatus::Uplinked, &body).unwrap();
    assert_eq!(uplinked, t);
}

#[test]
fn stored_text_round_trip_keeps_every_bit() {
    // The store keeps the body as JSON text; the numbers read back must be the computed ones
    // (serde_json's `float_roundtrip` parser), or the uplinked table would differ from the
    // estimate in the last bits.
    let (t, body) = approved();
    let reread: serde_json::Value = serde_json::from_str(&body.to_string()).unwrap();
    let t2 = from_version("sat-a", "mag-1", 3, Approved, &reread).unwrap();
    assert_eq!(
        flat(&t2).iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        flat(&t).iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn versions_not_approved_are_refused() {
    let body = stored_body();
    for status in [
        CalibrationStatus::Candidate,
        CalibrationStatus::Rejected,
        CalibrationStatus::Superseded,
    ] {
        let err = from_version("sat-a", "mag-1", 7, status, &body).unwrap_err();
        assert_eq!(
            err,
            UplinkError::NotExportable {
                version: 7,
                status: status.to_string()
            }
        );
        let text = err.to_string();
        assert!(
            text.contains("version 7") && text.contains("only approved or uplinked"),
            "{text}"
        );
    }
}

#[test]
fn malformed_documents_name_the_member() {
    // A stored document with a member missing or mistyped is an error naming it, never a 0.0.
    let body = stored_body();
    let error_of = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut b = body.clone();
        edit(&mut b);
        serde_json::from_value::<StoredVersion>(b)
            .expect_err("a malformed document is refused")
            .to_string()
    };
    let without = |member: &'static str| {
        move |b: &mut serde_json::Value| {
            b.as_object_mut().unwrap().remove(member);
        }
    };
    for member in [
        "correction",
        "bias",
        "window",
        "input_sha256",
        "sigma3",
        "method",
    ] {
        let text = error_of(&without(member));
        assert!(
            text.contains(&format!("missing field `{member}`")),
            "{member}: {text}"
        );
    }
    let text = error_of(&|b| b["bias"] = serde_json::json!([1.0, 2.0]));
    assert!(
        text.contains("array of length 3") || text.contains("3 elements"),
        "{text}"
    );
    let text = error_of(&|b| b["window"]["end"] = "yesterday".into());
    assert!(
        text.contains("yesterday") || text.contains("RFC 3339") || text.contains("time"),
        "{text}"
    );
    let text = error_of(&|b| b["method"] = "magic".into());
    assert!(text.contains("magic"), "{text}");
    let text = error_of(&|b| b["correction"][0][2] = serde_json::Value::Null);
    assert!(text.contains("null"), "{text}");
    let mut b = body.clone();
    b["input_sha256"] = "abc".into();
    let err = from_version("sat-a", "mag-1", 1, Approved, &b).unwrap_err();
    assert!(
        matches!(
            err,
            UplinkError::Field {
                field: "input_sha256",
                ..
            }
        ),
        "{err:?}"
    );
    for version in [0, -1, i64::from(u32::MAX) + 1] {
        let err = from_version("sat-a", "mag-1", version, Approved, &body);
        assert!(
            matches!(
                err,
                Err(UplinkError::Field {
                    field: "version",
                    ..
                })
            ),
            "{err:?}"
        );
    }
}

#[test]
fn ids_must_fit_the_table() {
    let body = stored_body();
    let long = "m".repeat(65);
    let err = from_version("sat-a", &long, 1, Approved, &body).unwrap_err();
    assert!(
        matches!(
            err,
            UplinkError::Field {
                field: "sensor",
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("65 bytes"), "{err}");
    let err = from_version(&long, "mag-1", 1, Approved, &body).unwrap_err();
    assert!(
        matches!(
            err,
            UplinkError::Field {
                field: "satellite",
                ..
            }
        ),
        "{err:?}"
    );
    for bad in ["", "a b", "-mag", "mag\"1", "mag*/x", "mäg"] {
        let err = from_version("sat-a", bad, 1, Approved, &body).unwrap_err();
        assert!(
            matches!(
                err,
                UplinkError::Field {
                    field: "sensor",
                    ..
                }
            ),
            "{bad:?}: {err:?}"
        );
    }
    // 64 bytes fill the field with no NUL and still read back.
    let full = format!("M{}", "x.-_9".repeat(13).get(..63).unwrap());
    assert_eq!(full.len(), 64);
    let t = from_version(&full, &full, 1, Approved, &body).unwrap();
    let bytes = uplink::to_binary(&t);
    assert_eq!(&bytes[16..80], full.as_bytes());
    assert_eq!(uplink::from_binary(&bytes).unwrap(), t);
}

#[test]
fn new_validates_like_from_version() {
    let (t, _) = approved();
    let fields: UplinkFields = t.fields().clone();
    assert_eq!(UplinkTable::new(fields.clone()).unwrap(), t);
    let mut f = fields.clone();
    f.input_sha256 = f.input_sha256.to_uppercase();
    assert_eq!(UplinkTable::new(f).unwrap(), t, "digest stored lower-case");
    let mut f = fields;
    f.version = 0;
    assert!(matches!(
        UplinkTable::new(f),
        Err(UplinkError::Field {
            field: "version",
            ..
        })
    ));
}
