//! Property: random ROS 2 MagneticField messages (stamps, field values, frame_id strings of
//! every length so that every alignment case occurs, both byte orders) written to MCAP with
//! random layouts are imported identically: the same instants and the tesla values × 10⁹,
//! bit for bit.

use crate::mcap_util;

use std::io::Cursor;

use magcal::telemetry::mcap::{McapOptions, TimeSource, read_mcap};
use mcap::{Compression, WriteOptions};
use mcap_util::*;
use proptest::prelude::*;

#[derive(Debug, Clone)]
struct Msg {
    stamp_ns: i64,
    log_time: u64,
    field_t: [f64; 3],
    frame_id: String,
    big_endian: bool,
}

fn field_component() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e-3..1e-3f64,
        (prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO)
            .prop_filter("finite in nT", |v| (v * 1e9).is_finite()),
    ]
}

fn message() -> impl Strategy<Value = Msg> {
    (
        (i32::MIN as i64..=i32::MAX as i64, 0..1_000_000_000i64),
        0..=i64::MAX as u64,
        [field_component(), field_component(), field_component()],
        "[a-z_/]{0,23}",
        any::<bool>(),
    )
        .prop_map(
            |((sec, nanos), log_time, field_t, frame_id, big_endian)| Msg {
                stamp_ns: sec * 1_000_000_000 + nanos,
                log_time,
                field_t,
                frame_id,
                big_endian,
            },
        )
}

fn layout() -> impl Strategy<Value = WriteOptions> {
    (0..3u8, any::<bool>(), any::<bool>(), 64..4096u64).prop_map(
        |(compression, chunks, summary, chunk_size)| {
            let compression =
                [None, Some(Compression::Lz4), Some(Compression::Zstd)][usize::from(compression)];
            WriteOptions::new()
                .profile("ros2")
                .compression(compression)
                .use_chunks(chunks)
                .chunk_size(Some(chunk_size))
                .emit_summary_records(summary)
                .emit_summary_offsets(summary)
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn random_messages_are_imported_identically(
        messages in prop::collection::vec(message(), 1..120),
        options in layout(),
    ) {
        let specs: Vec<MsgSpec> = messages
            .iter()
            .map(|m| MsgSpec {
                channel: 0,
                log_time: m.log_time,
                data: mag_cdr(m.stamp_ns, m.field_t, &m.frame_id, m.big_endian),
            })
            .collect();
        let bytes = write_mcap(options, &[ros2_channel("/mag")], &specs);
        for source in [TimeSource::HeaderStamp, TimeSource::LogTime] {
            let opts = McapOptions { time_source: source, ..McapOptions::default() };
            let contents = read_mcap(Cursor::new(&bytes), &opts).unwrap();
            let samples = &contents.channels[0].samples;
            prop_assert_eq!(samples.len(), messages.len());
            for (s, m) in samples.iter().zip(&messages) {
                let want_t = match source {
                    TimeSource::HeaderStamp => m.stamp_ns,
                    TimeSource::LogTime => m.log_time as i64,
                };
                prop_assert_eq!(s.time.unix_ns(), want_t);
                for k in 0..3 {
                    prop_assert_eq!(s.b_nt[k].to_bits(), (m.field_t[k] * 1e9).to_bits());
                }
            }
        }
    }
}
