//! The text formats: canonical JSON and its hash, numbers, CSV, the C header, format names.

use magcal::tabular::Table;
use magcal::uplink::{self, CSV_COLUMNS, UplinkError, UplinkFormat, UplinkTable};
use rand::{RngExt, SeedableRng};
use sha2::{Digest, Sha256};

use super::{WINDOW_END, approved, body_numbers, flat, hex};

#[test]
fn canonical_json_is_stable_sorted_and_hashed() {
    let (t, body) = approved();
    let json = uplink::to_canonical_json(&t);
    let again = super::from_version(
        "sat-a",
        "mag-1",
        3,
        magcal::store::CalibrationStatus::Approved,
        &body.clone(),
    )
    .unwrap();
    assert_eq!(
        uplink::to_canonical_json(&again).as_bytes(),
        json.as_bytes()
    );
    assert!(!json.contains(' ') && !json.contains('\n'), "{json}");
    let keys = [
        "bias_nt",
        "correction",
        "fit",
        "format",
        "format_version",
        "input_sha256",
        "method",
        "satellite",
        "sensor",
        "sha256",
        "valid_from",
        "valid_to",
        "version",
    ];
    let positions: Vec<usize> = keys
        .iter()
        .map(|k| {
            json.find(&format!("\"{k}\":"))
                .unwrap_or_else(|| panic!("{k} missing"))
        })
        .collect();
    assert!(positions.windows(2).all(|w| w[0] < w[1]), "{json}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v.as_object().unwrap().len(), keys.len());
    assert_eq!(body_numbers(&v["bias_nt"]), t.fields().bias_nt.to_vec());
    for i in 0..3 {
        assert_eq!(
            body_numbers(&v["correction"][i]),
            t.fields().correction[i].to_vec()
        );
    }
    assert_eq!(v["valid_from"], WINDOW_END);
    assert_eq!(v["valid_to"], serde_json::Value::Null);
    assert_eq!(
        (v["version"].as_u64(), v["format_version"].as_u64()),
        (Some(3), Some(1))
    );
    // The hash covers the document without its sha256 member.
    let sha = v["sha256"].as_str().unwrap();
    let payload = json.replace(&format!(",\"sha256\":\"{sha}\""), "");
    assert_eq!(payload.len(), json.len() - 76);
    assert_eq!(hex(&Sha256::digest(payload.as_bytes())), sha);
    assert_eq!(uplink::canonical_json_sha256(&t), sha);
    // Any change of a value changes the hash.
    let mut f = t.into_fields();
    f.bias_nt[0] = f64::from_bits(f.bias_nt[0].to_bits() + 1);
    let other = UplinkTable::new(f).unwrap();
    assert_ne!(uplink::canonical_json_sha256(&other), sha);
}

#[test]
fn numbers_are_shortest_round_trip_in_the_ecmascript_form() {
    // Examples of Number::toString (ECMA-262) as RFC 8785 uses it.
    for (x, text) in [
        (0.0, "0"),
        (-0.0, "0"),
        (1.0, "1"),
        (-1200.5, "-1200.5"),
        (0.05, "0.05"),
        (0.1 + 0.2, "0.30000000000000004"),
        (1e-6, "0.000001"),
        (1e-7, "1e-7"),
        (1.5e-7, "1.5e-7"),
        (1e20, "100000000000000000000"),
        (1e21, "1e+21"),
        (123456789012345680000.0, "123456789012345680000"),
        (5e-324, "5e-324"),
        (f64::MAX, "1.7976931348623157e+308"),
    ] {
        assert_eq!(uplink::format_number(x), text, "{x:e}");
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    for _ in 0..20_000 {
        let x = f64::from_bits(rng.random());
        if x.is_finite() {
            let text = uplink::format_number(x);
            assert_eq!(
                text.parse::<f64>().unwrap(),
                if x == 0.0 { 0.0 } else { x },
                "{text}"
            );
        }
    }
}

#[test]
fn csv_parses_back() {
    let (t, _) = approved();
    let f = t.fields();
    let csv = uplink::to_csv(&t);
    assert_eq!(csv.lines().count(), 2);
    assert!(csv.ends_with('\n'));
    let table = Table::parse(&csv).unwrap();
    assert_eq!(table.header().names(), CSV_COLUMNS);
    let records: Vec<_> = table.records().collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len(), 1);
    let r = &records[0];
    let col = |name: &str| table.header().require(name).unwrap();
    assert_eq!(r.text(col("satellite")), "sat-a");
    assert_eq!(r.text(col("sensor")), "mag-1");
    assert_eq!(r.text(col("version")), "3");
    assert_eq!(r.text(col("method")), "consistent");
    assert_eq!(r.text(col("fit")), "symmetric");
    assert_eq!(r.epoch(col("valid_from")).unwrap(), f.valid_from);
    assert_eq!(r.text(col("valid_to")), "");
    for i in 0..3 {
        for j in 0..3 {
            let v = r
                .finite(col(&format!("correction_{}{}", i + 1, j + 1)))
                .unwrap();
            assert_eq!(v, f.correction[i][j]);
        }
        assert_eq!(
            r.finite(col(&format!("bias_{}_nt", i + 1))).unwrap(),
            f.bias_nt[i]
        );
    }
    assert_eq!(r.text(col("input_sha256")), f.input_sha256);
}

/// The numbers between `{` and `}` after `name` in the header.
fn c_numbers(header: &str, name: &str) -> Vec<String> {
    let start = header
        .find(name)
        .unwrap_or_else(|| panic!("{name} missing"));
    let rest = &header[start..];
    let open = rest.find('{').unwrap();
    let close = rest.find("};").unwrap();
    rest[open..close]
        .split(|c: char| c == ',' || c == '{' || c == '}' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect()
}

#[test]
fn c_header_carries_the_exact_numbers_and_table() {
    let (t, _) = approved();
    let f = t.fields();
    let h = uplink::to_c_header(&t);
    assert_eq!(uplink::c_identifier_prefix("mag.x-1"), "MAGCAL_MAG_X_1");
    for needle in [
        "#ifndef MAGCAL_MAG_1_UPLINK_H\n#define MAGCAL_MAG_1_UPLINK_H\n",
        "#include <stdint.h>\n",
        "static const uint32_t MAGCAL_MAG_1_VERSION = 3u;",
        &format!(
            "static const int64_t MAGCAL_MAG_1_VALID_FROM_NS = INT64_C({});",
            f.valid_from.unix_ns()
        ),
        "static const int64_t MAGCAL_MAG_1_VALID_TO_NS = INT64_MAX;",
        "static const double MAGCAL_MAG_1_CORRECTION[3][3] = {",
        "static const double MAGCAL_MAG_1_BIAS_NT[3] = {",
        "#define MAGCAL_MAG_1_TABLE_SIZE 292u",
        "static const uint8_t MAGCAL_MAG_1_TABLE[MAGCAL_MAG_1_TABLE_SIZE] = {",
        " * satellite:     sat-a\n",
        " * sensor:        mag-1\n",
        &format!(" * valid from:    {WINDOW_END} "),
        &format!(" * input sha256:  {}\n", f.input_sha256),
        &format!(" * json sha256:   {} ", uplink::canonical_json_sha256(&t)),
        "#endif /* MAGCAL_MAG_1_UPLINK_H */\n",
    ] {
        assert!(h.contains(needle), "missing {needle:?} in\n{h}");
    }
    let comment_end = h.find("*/").unwrap();
    assert!(h[..comment_end].starts_with("/*") && h.find("#ifndef").unwrap() > comment_end);
    let matrix: Vec<f64> = c_numbers(&h, "_CORRECTION[3][3]")
        .iter()
        .chain(&c_numbers(&h, "_BIAS_NT[3]"))
        .map(|s| {
            assert!(s.contains('e'), "{s} is not a floating constant");
            s.parse().unwrap()
        })
        .collect();
    assert_eq!(matrix, flat(&t));
    let table: Vec<u8> = c_numbers(&h, "_TABLE[MAGCAL_MAG_1_TABLE_SIZE]")
        .iter()
        .map(|s| u8::from_str_radix(s.strip_prefix("0x").unwrap(), 16).unwrap())
        .collect();
    assert_eq!(table, uplink::to_binary(&t));
    let crc = crc32fast::hash(&table[..288]);
    assert!(
        h.contains(&format!("MAGCAL_MAG_1_TABLE_CRC32 = 0x{crc:08X}u;")),
        "{h}"
    );
}

#[test]
fn formats_for_the_http_layer() {
    let (t, _) = approved();
    for (name, media, format) in [
        ("json", "application/json", UplinkFormat::Json),
        ("csv", "text/csv", UplinkFormat::Csv),
        ("bin", "application/octet-stream", UplinkFormat::Binary),
        ("h", "text/x-c", UplinkFormat::CHeader),
    ] {
        let parsed: UplinkFormat = name.parse().unwrap();
        assert_eq!(parsed, format);
        assert_eq!(
            (format.as_str(), format.media_type(), format.extension()),
            (name, media, name)
        );
        assert_eq!(format.file_name(&t), format!("sat-a_mag-1_v3.{name}"));
    }
    assert_eq!(
        UplinkFormat::Json.encode(&t),
        uplink::to_canonical_json(&t).into_bytes()
    );
    assert_eq!(
        UplinkFormat::Csv.encode(&t),
        uplink::to_csv(&t).into_bytes()
    );
    assert_eq!(UplinkFormat::Binary.encode(&t), uplink::to_binary(&t));
    assert_eq!(
        UplinkFormat::CHeader.encode(&t),
        uplink::to_c_header(&t).into_bytes()
    );
    assert_eq!(UplinkFormat::default(), UplinkFormat::Json);
    let err = "xml".parse::<UplinkFormat>().unwrap_err();
    assert_eq!(err, UplinkError::UnknownFormat("xml".into()));
    assert!(err.to_string().contains("json, csv, bin or h"));
}
