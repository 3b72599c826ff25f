use proptest::prelude::*;

use super::*;

fn sample(t_ns: i64, b_nt: [f64; 3]) -> TelemetrySample {
    TelemetrySample {
        time: Epoch::from_unix_ns(t_ns),
        b_nt,
    }
}

type Bits = (Vec<(i64, [u64; 3])>, Vec<(u16, Vec<u64>)>);

fn bits(block: &Block) -> Bits {
    (
        block
            .samples
            .iter()
            .map(|s| (s.time.unix_ns(), s.b_nt.map(f64::to_bits)))
            .collect(),
        block
            .channels
            .iter()
            .map(|c| (c.id, c.values.iter().map(|v| v.to_bits()).collect()))
            .collect(),
    )
}

fn round_trip(samples: &[TelemetrySample], channels: &[(u16, Vec<f64>)]) -> Vec<u8> {
    let refs: Vec<(u16, &[f64])> = channels.iter().map(|(i, v)| (*i, v.as_slice())).collect();
    let bytes = encode(samples, &refs).unwrap();
    let back = decode(&bytes).unwrap();
    let want = Block {
        samples: samples.to_vec(),
        channels: channels
            .iter()
            .filter(|(_, v)| v.iter().any(|x| !x.is_nan()))
            .map(|(id, values)| BlockChannel {
                id: *id,
                values: values.clone(),
            })
            .collect(),
    };
    assert_eq!(bits(&back), bits(&want));
    bytes
}

/// Any finite f64 bit pattern (subnormals, -0.0, extremes), or a short decimal.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>()
            .prop_map(f64::from_bits)
            .prop_filter("finite", |v| v.is_finite()),
        (-10_000_000i64..10_000_000, 0u32..5).prop_map(|(m, k)| m as f64 / 10f64.powi(k as i32)),
        Just(-0.0),
        Just(0.0),
        Just(f64::MIN_POSITIVE / 4.0),
        Just(f64::MAX),
    ]
}

fn block_input() -> impl Strategy<Value = (Vec<TelemetrySample>, Vec<(u16, Vec<f64>)>)> {
    (1usize..300).prop_flat_map(|n| {
        let times = prop_oneof![
            // Huge, irregular instants.
            proptest::collection::btree_set(any::<i64>(), n..=n)
                .prop_map(|s| s.into_iter().collect::<Vec<_>>()),
            // A regular cadence with jitter.
            (any::<i32>(), 1i64..2_000_000_000, 0i64..1000).prop_map(move |(t0, step, jitter)| {
                (0..n as i64)
                    .map(|k| i64::from(t0) * 1000 + k * step + (k * 7919) % (jitter + 1))
                    .collect()
            }),
        ];
        let vectors = proptest::collection::vec([value(), value(), value()], n..=n);
        let channel = (
            any::<u16>(),
            proptest::collection::vec(prop_oneof![value(), Just(f64::NAN)], n..=n),
        );
        let channels = proptest::collection::vec(channel, 0..4).prop_map(|mut c| {
            c.sort_by_key(|(id, _)| *id);
            c.dedup_by_key(|(id, _)| *id);
            c
        });
        (times, vectors, channels).prop_map(|(times, vectors, channels)| {
            let samples = times
                .iter()
                .zip(vectors)
                .map(|(&t, b)| sample(t, b))
                .collect();
            (samples, channels)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn blocks_round_trip_bit_for_bit((samples, channels) in block_input()) {
        round_trip(&samples, &channels);
    }

    #[test]
    fn damaged_blocks_are_errors_not_panics(
        (samples, channels) in block_input(),
        cut in any::<prop::sample::Index>(),
        flip in any::<prop::sample::Index>(),
        xor in 1u8..=255,
    ) {
        let bytes = round_trip(&samples, &channels);
        let cut = cut.index(bytes.len());
        let e = decode(&bytes[..cut]).unwrap_err();
        prop_assert!(e.offset <= bytes.len(), "{e}");
        let mut damaged = bytes.clone();
        damaged[flip.index(bytes.len())] ^= xor;
        // A flipped byte may still decode (a value bit); it must never panic.
        let _ = decode(&damaged);
    }
}

#[test]
fn decimals_and_a_regular_cadence_take_few_bytes() {
    let samples: Vec<TelemetrySample> = (0..4096)
        .map(|k| {
            let x = (20_000.0 + 3.0 * k as f64 + 0.123 * (k % 7) as f64) * 1000.0;
            sample(
                1_780_000_000_000_000_000 + k * 1_000_000_000,
                [x.round() / 1000.0, -x.round() / 1000.0, 1.5],
            )
        })
        .collect();
    let temps: Vec<f64> = (0..4096)
        .map(|k| if k % 2 == 0 { 21.25 } else { f64::NAN })
        .collect();
    let bytes = round_trip(&samples, &[(3, temps)]);
    let per_sample = bytes.len() as f64 / 4096.0;
    assert!(per_sample < 8.0, "{per_sample} bytes/sample");
}

#[test]
fn negative_zero_and_ties_stay_exact() {
    let s = [
        sample(-5, [-0.0, 0.1 + 0.2, 5e-324]),
        sample(i64::MAX, [0.0, 1e300, -1e-300]),
    ];
    round_trip(&s, &[(1, vec![-0.0, 0.3])]);
    let s = [sample(i64::MIN, [1.0; 3]), sample(i64::MAX, [2.0; 3])];
    round_trip(&s, &[]);
}

#[test]
fn bad_input_is_refused_with_offsets() {
    assert!(encode(&[], &[]).is_err());
    let unsorted = [sample(2, [1.0; 3]), sample(2, [1.0; 3])];
    assert!(encode(&unsorted, &[]).is_err());
    assert!(encode(&[sample(0, [f64::INFINITY, 0.0, 0.0])], &[]).is_err());
    assert!(encode(&[sample(0, [1.0; 3])], &[(1, &[1.0, 2.0])]).is_err());
    assert!(encode(&[sample(0, [1.0; 3])], &[(1, &[f64::INFINITY])]).is_err());
    let good = encode(&[sample(0, [1.0; 3]), sample(9, [2.0; 3])], &[]).unwrap();
    let e = decode(&good[..good.len() - 1]).unwrap_err();
    assert!(e.message.contains("header says"), "{e}");
    let mut bad_magic = good.clone();
    bad_magic[0] = b'X';
    assert_eq!(decode(&bad_magic).unwrap_err().offset, 0);
    let mut bad_version = good.clone();
    bad_version[2] = 7;
    assert_eq!(decode(&bad_version).unwrap_err().offset, 2);
    let mut trailing = good.clone();
    trailing.push(0);
    assert!(decode(&trailing).is_err());
    // A raw column holding a NaN pattern is refused where the value starts: header 6
    // bytes, time 8, then the tag of bx (raw) and its 8 bytes.
    let raw = encode(&[sample(0, [f64::MAX, -f64::MAX, 1.0])], &[]).unwrap();
    assert_eq!(raw[14], 0, "bx is stored raw");
    let mut nan = raw.clone();
    nan[15..23].copy_from_slice(&f64::NAN.to_le_bytes());
    let e = decode(&nan).unwrap_err();
    assert_eq!(e.offset, 15, "{e}");
    assert!(e.message.contains("not finite"), "{e}");
}
