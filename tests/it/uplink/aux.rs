//! Tables with auxiliary-channel bias coefficients: format version 2 in the binary form (the
//! documented layout, round trip, corruption), the `aux` member of the JSON and the extra CSV
//! columns; without channels the exports stay format version 1.

use magcal::uplink::{self, AUX_ENTRY_BYTES, UplinkAux, UplinkError, UplinkFields, UplinkTable};

use super::approved;

fn with_aux(aux: Vec<UplinkAux>) -> Result<UplinkTable, UplinkError> {
    let (t, _) = approved();
    UplinkTable::new(UplinkFields {
        aux,
        ..t.fields().clone()
    })
}

fn temperature() -> Vec<UplinkAux> {
    vec![
        UplinkAux {
            name: "temp_c".into(),
            reference: 20.0,
            bias_nt_per_unit: [6.25, -4.5, 8.0],
        },
        UplinkAux {
            name: "coil_a".into(),
            reference: 0.0,
            bias_nt_per_unit: [1.5e-7, 0.0, -3.0],
        },
    ]
}

#[test]
fn binary_version_2_layout_and_round_trip() {
    let t = with_aux(temperature()).unwrap();
    assert_eq!(t.format_version(), 2);
    let bytes = uplink::to_binary(&t);
    assert_eq!(AUX_ENTRY_BYTES, 64);
    assert_eq!(bytes.len(), 300 + 64 * 2);
    let u16_at = |o: usize| u16::from_le_bytes(bytes[o..o + 2].try_into().unwrap());
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let f64_at = |o: usize| f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    assert_eq!((u16_at(4), usize::from(u16_at(6))), (2, bytes.len()));
    // Bytes 8..288 are those of the version-1 table of the same version.
    let (plain, _) = approved();
    let v1 = uplink::to_binary(&plain);
    assert_eq!(bytes[8..288], v1[8..288]);
    assert_eq!(bytes[288], 2);
    assert!(bytes[289..296].iter().all(|&b| b == 0));
    assert_eq!(&bytes[296..302], b"temp_c");
    assert!(bytes[302..328].iter().all(|&b| b == 0));
    assert_eq!(f64_at(328), 20.0);
    assert_eq!([f64_at(336), f64_at(344), f64_at(352)], [6.25, -4.5, 8.0]);
    assert_eq!(&bytes[360..366], b"coil_a");
    assert_eq!([f64_at(400), f64_at(408), f64_at(416)], [1.5e-7, 0.0, -3.0]);
    assert_eq!(u32_at(424), crc32fast::hash(&bytes[..424]));
    assert_eq!(uplink::from_binary(&bytes).unwrap(), t);

    // A flipped bit anywhere is refused; a wrong count with a valid CRC names its byte.
    for k in [5, 288, 300, 340, 425] {
        let mut bad = bytes.clone();
        bad[k] ^= 0x10;
        assert!(uplink::from_binary(&bad).is_err(), "byte {k}");
    }
    let mut bad = bytes.clone();
    bad[288] = 3;
    let crc = crc32fast::hash(&bad[..424]);
    bad[424..428].copy_from_slice(&crc.to_le_bytes());
    let e = uplink::from_binary(&bad).unwrap_err();
    assert!(
        matches!(e, UplinkError::BadField { offset: 288, .. }),
        "{e:?}"
    );
    assert!(matches!(
        uplink::from_binary(&bytes[..400]),
        Err(UplinkError::Truncated { .. })
    ));
}

#[test]
fn json_and_csv_carry_the_coefficients() {
    let t = with_aux(temperature()).unwrap();
    let json: serde_json::Value = serde_json::from_str(&uplink::to_canonical_json(&t)).unwrap();
    assert_eq!(json["format_version"], 2);
    let aux = json["aux"].as_array().unwrap();
    assert_eq!(aux.len(), 2);
    for (got, want) in aux.iter().zip(temperature()) {
        assert_eq!(got["name"], want.name.as_str());
        assert_eq!(got["reference"].as_f64(), Some(want.reference));
        let c: Vec<f64> = got["bias_nt_per_unit"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(c, want.bias_nt_per_unit);
        assert_eq!(got.as_object().unwrap().len(), 3);
    }
    let text = uplink::to_canonical_json(&t);
    assert!(
        text.contains(
            r#""aux":[{"bias_nt_per_unit":[6.25,-4.5,8],"name":"temp_c","reference":20}"#
        ),
        "{text}"
    );
    assert!(text.contains(&format!(
        r#""sha256":"{}""#,
        uplink::canonical_json_sha256(&t)
    )));
    let csv = uplink::to_csv(&t);
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let row: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(header.len(), uplink::CSV_COLUMNS.len() + 10);
    assert_eq!(header.len(), row.len());
    let at = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!(at("aux_1_name"), "temp_c");
    assert_eq!(at("aux_1_reference"), "20");
    assert_eq!(at("aux_1_bias_2_nt_per_unit"), "-4.5");
    assert_eq!(at("aux_2_name"), "coil_a");
    assert_eq!(at("aux_2_bias_1_nt_per_unit"), "1.5e-7");
    let h = uplink::to_c_header(&t);
    assert!(h.contains("format version 2"), "{h}");
    assert!(h.contains("_TABLE_SIZE 428u"), "{h}");
    assert!(h.contains("aux temp_c:"), "{h}");

    // Without channels: format version 1, no member, no columns.
    let (plain, _) = approved();
    assert_eq!(plain.format_version(), 1);
    let json: serde_json::Value = serde_json::from_str(&uplink::to_canonical_json(&plain)).unwrap();
    assert_eq!(json["format_version"], 1);
    assert!(json.get("aux").is_none());
    assert_eq!(
        uplink::to_csv(&plain).lines().next().unwrap(),
        uplink::CSV_COLUMNS.join(",")
    );
}

#[test]
fn channels_that_do_not_fit_are_refused() {
    let one = |name: &str, reference: f64| UplinkAux {
        name: name.into(),
        reference,
        bias_nt_per_unit: [1.0, 2.0, 3.0],
    };
    for aux in [
        vec![one("temp c", 0.0)],
        vec![one(&"t".repeat(33), 0.0)],
        vec![one("t", f64::NAN)],
        vec![one("t", 0.0), one("t", 1.0)],
        (0..9).map(|k| one(&format!("t{k}"), 0.0)).collect(),
    ] {
        let e = with_aux(aux.clone()).unwrap_err();
        assert!(
            matches!(e, UplinkError::Field { field: "aux", .. }),
            "{aux:?}: {e:?}"
        );
    }
    assert!(with_aux(vec![one(&"t".repeat(32), 0.0)]).is_ok());
}
