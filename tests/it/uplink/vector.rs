//! Tables of a vector calibration: format version 3 in the binary form (the documented layout,
//! round trip, a wrong length or a flipped bit refused), the `misalignment_deg` and `aux`
//! members of the JSON, the misalignment columns of the CSV and the constants of the C header;
//! a non-finite misalignment is refused.

use magcal::calibration::Method;
use magcal::uplink::{self, UplinkAux, UplinkError, UplinkFields, UplinkTable};

use super::approved;

const THETA: [f64; 3] = [0.48, -0.6, 0.640625];

fn vector_table(aux: Vec<UplinkAux>) -> Result<UplinkTable, UplinkError> {
    let (t, _) = approved();
    UplinkTable::new(UplinkFields {
        method: Method::Vector,
        aux,
        misalignment_deg: Some(THETA),
        ..t.fields().clone()
    })
}

fn currents() -> Vec<UplinkAux> {
    vec![
        UplinkAux {
            name: "mtq_x_ma".into(),
            reference: 0.0,
            bias_nt_per_unit: [0.8, -0.3, 0.5],
        },
        UplinkAux {
            name: "mtq_y_ma".into(),
            reference: 1.5,
            bias_nt_per_unit: [-0.2, 0.6, 0.4],
        },
    ]
}

#[test]
fn binary_version_3_layout_and_round_trip() {
    let f64_at = |b: &[u8], o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let u16_at = |b: &[u8], o: usize| u16::from_le_bytes(b[o..o + 2].try_into().unwrap());
    let u32_at = |b: &[u8], o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    for (n, aux) in [(0, Vec::new()), (2, currents())] {
        let t = vector_table(aux).unwrap();
        assert_eq!(t.format_version(), 3);
        let bytes = uplink::to_binary(&t);
        assert_eq!(bytes.len(), 324 + 64 * n);
        assert_eq!(u16_at(&bytes, 4), 3);
        assert_eq!(usize::from(u16_at(&bytes, 6)), bytes.len());
        assert_eq!(bytes[8], 4, "method code of vector");
        // Bytes 9..288 are those of the scalar table of the same version.
        let (plain, _) = approved();
        assert_eq!(bytes[9..288], uplink::to_binary(&plain)[9..288]);
        assert_eq!(usize::from(bytes[288]), n);
        assert!(bytes[289..296].iter().all(|&b| b == 0));
        assert_eq!(
            [
                f64_at(&bytes, 296),
                f64_at(&bytes, 304),
                f64_at(&bytes, 312)
            ],
            THETA
        );
        if n == 2 {
            assert_eq!(&bytes[320..328], b"mtq_x_ma");
            assert_eq!(&bytes[384..392], b"mtq_y_ma");
            assert_eq!(f64_at(&bytes, 384 + 32), 1.5);
            assert_eq!(
                [
                    f64_at(&bytes, 384 + 40),
                    f64_at(&bytes, 384 + 48),
                    f64_at(&bytes, 384 + 56)
                ],
                [-0.2, 0.6, 0.4]
            );
        }
        let crc_at = 320 + 64 * n;
        assert_eq!(u32_at(&bytes, crc_at), crc32fast::hash(&bytes[..crc_at]));
        assert_eq!(uplink::from_binary(&bytes).unwrap(), t);

        let mut flipped = bytes.clone();
        flipped[300] ^= 0x10;
        assert!(matches!(
            uplink::from_binary(&flipped),
            Err(UplinkError::Crc { .. })
        ));
        let mut short = bytes.clone();
        short[6..8].copy_from_slice(&(bytes.len() as u16 - 8).to_le_bytes());
        let e = uplink::from_binary(&short).unwrap_err();
        assert!(e.to_string().contains("format version 3"), "{e}");
    }
}

#[test]
fn text_forms_carry_the_misalignment_and_the_channels() {
    let t = vector_table(currents()).unwrap();
    let json: serde_json::Value = serde_json::from_str(&uplink::to_canonical_json(&t)).unwrap();
    assert_eq!(json["format_version"], 3);
    assert_eq!(json["method"], "vector");
    assert_eq!(json["misalignment_deg"], serde_json::json!(THETA));
    assert_eq!(json["aux"][1]["name"], "mtq_y_ma");
    let none = vector_table(Vec::new()).unwrap();
    let json: serde_json::Value = serde_json::from_str(&uplink::to_canonical_json(&none)).unwrap();
    assert_eq!(json["aux"], serde_json::json!([]));

    let csv = uplink::to_csv(&t);
    let lines: Vec<&str> = csv.lines().collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let row: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(header.len(), uplink::CSV_COLUMNS.len() + 3 + 10);
    assert_eq!(header.len(), row.len());
    let n = uplink::CSV_COLUMNS.len();
    assert_eq!(header[n..n + 3], uplink::CSV_MISALIGNMENT_COLUMNS);
    assert_eq!(row[n..n + 3], ["0.48", "-0.6", "0.640625"]);
    assert_eq!(header[n + 3], "aux_1_name");

    let h = uplink::to_c_header(&t);
    assert!(h.contains("format version 3"), "{h}");
    assert!(h.contains("body frame"), "{h}");
    assert!(
        h.contains("_MISALIGNMENT_DEG[3] = {4.8e-1, -6e-1, 6.40625e-1};"),
        "{h}"
    );
    assert!(h.contains("_AUX2_REFERENCE = 1.5e0;"), "{h}");
    assert!(h.contains("_TABLE_SIZE 452u"), "{h}");
}

#[test]
fn a_misalignment_that_is_not_finite_is_refused() {
    let (t, _) = approved();
    let e = UplinkTable::new(UplinkFields {
        misalignment_deg: Some([0.0, f64::NAN, 0.0]),
        ..t.fields().clone()
    })
    .unwrap_err();
    assert!(e.to_string().contains("misalignment_deg"), "{e}");
}
