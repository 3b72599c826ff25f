//! Uplink export: a version calibrated from `data/examples/sphere.csv` (consistent, symmetric),
//! stored in the form the job pipeline writes, exported in the four formats and read back.
//! This file: the fixture and building a table from a stored version; `binary.rs`: the binary
//! table and CRC; `text.rs`: canonical JSON, CSV, C header and the format names.

mod binary;
mod text;

use magcal::calibration::{self, Fit, Method, Noise, Options, Sample};
use magcal::tabular::Table;
use magcal::time::Epoch;
use magcal::uplink::{self, UplinkError, UplinkFields, UplinkTable};
use sha2::{Digest, Sha256};

pub const WINDOW_START: &str = "2026-03-01T00:00:00Z";
pub const WINDOW_END: &str = "2026-03-02T06:30:00.125Z";

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The body of a version as `jobs::version::body` writes it: the calibration's JSON plus the
/// window and provenance.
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
    let mut body = serde_json::to_value(&c).unwrap();
    let extra = serde_json::json!({
        "window": { "start": WINDOW_START, "end": WINDOW_END,
                    "first_sample": WINDOW_START, "last_sample": "2026-03-02T06:29:50Z",
                    "samples": samples.len() },
        "field_model": "IGRF-14",
        "input_sha256": hex(&Sha256::digest(text.as_bytes())).to_uppercase(),
        "difference_to_approved": null,
    });
    body.as_object_mut()
        .unwrap()
        .extend(extra.as_object().unwrap().clone());
    body
}

pub fn approved() -> (UplinkTable, serde_json::Value) {
    let body = stored_body();
    let t = UplinkTable::from_version("sat-a", "mag-1", 3, "approved", &body).unwrap();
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
    let uplinked = UplinkTable::from_version("sat-a", "mag-1", 3, "uplinked", &body).unwrap();
    assert_eq!(uplinked, t);
}

#[test]
fn stored_text_round_trip_keeps_every_bit() {
    // The store keeps the body as JSON text; the numbers read back must be the computed ones
    // (serde_json's `float_roundtrip` parser), or the uplinked table would differ from the
    // estimate in the last bits.
    let (t, body) = approved();
    let reread: serde_json::Value = serde_json::from_str(&body.to_string()).unwrap();
    let t2 = UplinkTable::from_version("sat-a", "mag-1", 3, "approved", &reread).unwrap();
    assert_eq!(
        flat(&t2).iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        flat(&t).iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn versions_not_approved_are_refused() {
    let body = stored_body();
    for status in ["candidate", "rejected", "superseded", "APPROVED", ""] {
        let err = UplinkTable::from_version("sat-a", "mag-1", 7, status, &body).unwrap_err();
        assert_eq!(
            err,
            UplinkError::NotExportable {
                version: 7,
                status: status.into()
            }
        );
        let text = err.to_string();
        assert!(
            text.contains("version 7") && text.contains("only approved or uplinked"),
            "{text}"
        );
        // Refused before the body is looked at.
        let empty = serde_json::json!({});
        assert!(matches!(
            UplinkTable::from_version("sat-a", "mag-1", 7, status, &empty),
            Err(UplinkError::NotExportable { .. })
        ));
    }
}

#[test]
fn malformed_bodies_name_the_field() {
    let body = stored_body();
    let field_of = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut b = body.clone();
        edit(&mut b);
        match UplinkTable::from_version("sat-a", "mag-1", 1, "approved", &b) {
            Err(UplinkError::Body { field, .. }) => field,
            other => panic!("expected a body error, got {other:?}"),
        }
    };
    let o = |b: &mut serde_json::Value| b.as_object_mut().unwrap().clone();
    assert_eq!(field_of(&|b| *b = serde_json::json!([1, 2])), "method");
    assert_eq!(
        field_of(&|b| {
            let mut m = o(b);
            m.remove("correction");
            *b = m.into();
        }),
        "correction"
    );
    assert_eq!(field_of(&|b| b["bias"][1] = "12".into()), "bias[1]");
    assert_eq!(
        field_of(&|b| b["bias"] = serde_json::json!([1.0, 2.0])),
        "bias"
    );
    assert_eq!(
        field_of(&|b| b["correction"][2] = serde_json::json!([1.0, 0.0])),
        "correction[2]"
    );
    assert_eq!(
        field_of(&|b| b["correction"][0][2] = serde_json::Value::Null),
        "correction[0][2]"
    );
    assert_eq!(
        field_of(&|b| b["window"]["end"] = "yesterday".into()),
        "window.end"
    );
    assert_eq!(
        field_of(&|b| {
            let mut m = o(b);
            m.remove("window");
            *b = m.into();
        }),
        "window.end"
    );
    assert_eq!(field_of(&|b| b["method"] = "magic".into()), "method");
    assert_eq!(field_of(&|b| b["fit"] = 9.into()), "fit");
    let mut b = body.clone();
    b["input_sha256"] = "abc".into();
    let err = UplinkTable::from_version("sat-a", "mag-1", 1, "approved", &b).unwrap_err();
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
        let err = UplinkTable::from_version("sat-a", "mag-1", version, "approved", &body);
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
    let err = UplinkTable::from_version("sat-a", &long, 1, "approved", &body).unwrap_err();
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
    let err = UplinkTable::from_version(&long, "mag-1", 1, "approved", &body).unwrap_err();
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
        let err = UplinkTable::from_version("sat-a", bad, 1, "approved", &body).unwrap_err();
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
    let t = UplinkTable::from_version(&full, &full, 1, "approved", &body).unwrap();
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
