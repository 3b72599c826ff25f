//! The binary table: round trip, documented layout, CRC, corruption and truncation.

use magcal::time::Epoch;
use magcal::uplink::{self, CRC_OFFSET, MAGIC, TABLE_BYTES, UplinkError, UplinkTable};

use super::{approved, flat, hex};

#[test]
fn binary_round_trip_and_documented_layout() {
    let (t, _) = approved();
    let f = t.fields();
    let bytes = uplink::to_binary(&t);
    assert_eq!(bytes.len(), TABLE_BYTES);
    assert_eq!(uplink::from_binary(&bytes).unwrap(), t);
    // Layout read independently at the offsets of the module doc.
    let u16_at = |o: usize| u16::from_le_bytes(bytes[o..o + 2].try_into().unwrap());
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let i64_at = |o: usize| i64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    let f64_at = |o: usize| f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
    assert_eq!(&bytes[0..4], b"MAGC");
    assert_eq!(MAGIC, *b"MAGC");
    assert_eq!((u16_at(4), usize::from(u16_at(6))), (1, TABLE_BYTES));
    assert_eq!((bytes[8], bytes[9], u16_at(10)), (3, 3, 0));
    assert_eq!(u32_at(12), 3);
    assert_eq!(&bytes[16..21], b"mag-1");
    assert!(bytes[21..80].iter().all(|&b| b == 0));
    assert_eq!(&bytes[80..85], b"sat-a");
    assert!(bytes[85..144].iter().all(|&b| b == 0));
    assert_eq!(i64_at(144), f.valid_from.unix_ns());
    assert_eq!(i64_at(152), i64::MAX);
    let stored: Vec<f64> = (0..12).map(|k| f64_at(160 + 8 * k)).collect();
    assert_eq!(stored, flat(&t));
    assert_eq!(hex(&bytes[256..288]), f.input_sha256);
    assert_eq!(CRC_OFFSET, 288);
    assert_eq!(u32_at(288), crc32fast::hash(&bytes[..288]));
    assert_eq!(uplink::crc32(&bytes[..288]), u32_at(288));
}

#[test]
fn closed_validity_window_round_trips() {
    let (t, _) = approved();
    let mut fields = t.into_fields();
    let to = fields
        .valid_from
        .checked_add_ns(86_400_000_000_000)
        .unwrap();
    fields.valid_to = Some(to);
    let t = UplinkTable::new(fields.clone()).unwrap();
    let bytes = uplink::to_binary(&t);
    assert_eq!(
        i64::from_le_bytes(bytes[152..160].try_into().unwrap()),
        to.unix_ns()
    );
    assert_eq!(uplink::from_binary(&bytes).unwrap(), t);
    for bad in [fields.valid_from, Epoch::from_unix_ns(i64::MAX)] {
        let mut f = fields.clone();
        f.valid_to = Some(bad);
        let err = UplinkTable::new(f).unwrap_err();
        assert!(
            matches!(
                err,
                UplinkError::Field {
                    field: "valid_to",
                    ..
                }
            ),
            "{err:?}"
        );
    }
    let mut f = fields;
    f.bias_nt[2] = f64::NAN;
    assert!(matches!(
        UplinkTable::new(f),
        Err(UplinkError::Field {
            field: "bias_nt",
            ..
        })
    ));
}

#[test]
fn crc32_is_the_standard_crc() {
    assert_eq!(uplink::crc32(b"123456789"), 0xCBF4_3926);
    assert_eq!(uplink::crc32(b""), 0);
    assert_eq!(
        uplink::crc32(b"The quick brown fox jumps over the lazy dog"),
        0x414F_A339
    );
}

#[test]
fn every_flipped_bit_is_detected_with_its_offset() {
    let (t, _) = approved();
    let bytes = uplink::to_binary(&t);
    for i in 0..bytes.len() {
        for bit in 0..8 {
            let mut b = bytes.clone();
            b[i] ^= 1 << bit;
            let err = uplink::from_binary(&b).unwrap_err();
            match i {
                0..4 => assert!(matches!(err, UplinkError::BadMagic { .. }), "{i}: {err:?}"),
                // Version 1 with bit 1 flipped is 3, a supported version whose length differs.
                4..6 => assert!(
                    matches!(err, UplinkError::UnsupportedVersion { .. })
                        || (i == 4
                            && bit == 1
                            && matches!(err, UplinkError::BadField { offset: 6, .. })),
                    "{i}: {err:?}"
                ),
                6..8 => assert!(
                    matches!(err, UplinkError::BadField { offset: 6, .. }),
                    "{i}: {err:?}"
                ),
                _ => {
                    let stored = u32::from_le_bytes(b[288..292].try_into().unwrap());
                    assert_eq!(
                        err,
                        UplinkError::Crc {
                            offset: 288,
                            stored,
                            computed: crc32fast::hash(&b[..288]),
                        },
                        "byte {i} bit {bit}"
                    );
                }
            }
            assert!(err.to_string().contains("byte "), "{err}");
        }
    }
    assert!(
        UplinkError::Crc {
            offset: 288,
            stored: 1,
            computed: 2
        }
        .to_string()
        .contains("byte 288")
    );
}

#[test]
fn truncated_or_overlong_input_is_refused() {
    let (t, _) = approved();
    let bytes = uplink::to_binary(&t);
    for n in 0..bytes.len() {
        match uplink::from_binary(&bytes[..n]) {
            Err(UplinkError::Truncated { offset, needed }) => {
                assert_eq!(offset, n);
                assert!(needed > n && needed <= TABLE_BYTES);
            }
            other => panic!("{n} bytes: {other:?}"),
        }
    }
    let mut long = bytes.clone();
    long.push(0);
    assert_eq!(
        uplink::from_binary(&long),
        Err(UplinkError::TrailingBytes {
            offset: 292,
            extra: 1
        })
    );
}

/// Rewrites the CRC after an edit, so that the content checks (not the CRC) must catch it.
fn with_crc(mut b: Vec<u8>) -> Vec<u8> {
    let crc = crc32fast::hash(&b[..288]);
    b[288..292].copy_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn wrong_magic_version_or_content_is_refused_even_with_a_valid_crc() {
    let (t, _) = approved();
    let bytes = uplink::to_binary(&t);
    let edit = |f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = bytes.clone();
        f(&mut b);
        uplink::from_binary(&with_crc(b)).unwrap_err()
    };
    assert_eq!(
        edit(&|b| b[3] = b'D'),
        UplinkError::BadMagic { found: *b"MAGD" }
    );
    assert_eq!(
        edit(&|b| b[4] = 4),
        UplinkError::UnsupportedVersion { version: 4 }
    );
    let offset_of = |e: UplinkError| match e {
        UplinkError::BadField { offset, .. } => offset,
        other => panic!("expected a field error, got {other:?}"),
    };
    // Version 2 (auxiliary channels) has another length.
    assert_eq!(offset_of(edit(&|b| b[4] = 2)), 6);
    assert_eq!(offset_of(edit(&|b| b[8] = 0)), 8);
    assert_eq!(offset_of(edit(&|b| b[9] = 4)), 9);
    assert_eq!(offset_of(edit(&|b| b[11] = 1)), 10);
    assert_eq!(offset_of(edit(&|b| b[12..16].fill(0))), 12);
    assert_eq!(offset_of(edit(&|b| b[40] = b'x')), 40); // after the NUL padding starts
    assert_eq!(offset_of(edit(&|b| b[16] = 0xFF)), 16); // not UTF-8
    assert_eq!(offset_of(edit(&|b| b[80] = b' ')), 80); // not a slug
    assert_eq!(offset_of(edit(&|b| b[16..80].fill(0))), 16); // empty id
    assert_eq!(
        offset_of(edit(
            &|b| b[200..208].copy_from_slice(&f64::NAN.to_le_bytes())
        )),
        160
    );
    assert_eq!(
        offset_of(edit(
            &|b| b[240..248].copy_from_slice(&f64::INFINITY.to_le_bytes())
        )),
        232
    );
    assert_eq!(
        offset_of(edit(&|b| b[152..160].copy_from_slice(&0i64.to_le_bytes()))),
        152
    );
}
