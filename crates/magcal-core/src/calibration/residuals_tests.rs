use super::*;

/// A deterministic series: `n` samples 1 s apart from t0, latitude sweeping a sine, the before
/// residual a slow wave plus an offset, the after residual a small alternating one.
fn series(n: usize) -> (Vec<(i64, f64, f64, f64)>, ResidualSeries) {
    let t0 = 1_780_000_000_000_000_000i64;
    let samples: Vec<(i64, f64, f64, f64)> = (0..n)
        .map(|k| {
            let x = k as f64;
            (
                t0 + k as i64 * 1_000_000_000,
                80.0 * (x / 500.0).sin(),
                300.0 + 150.0 * (x / 97.0).cos(),
                if k % 2 == 0 { 2.0 } else { -3.0 } + (x / 13.0).sin(),
            )
        })
        .collect();
    let mut acc = Accumulator::new(t0, samples.last().map_or(t0, |s| s.0), 320.0, 2.6);
    for &(t, lat, b, a) in &samples {
        acc.push(t, lat, b, a);
    }
    (samples, acc.finish())
}

fn ordered(s: &Stats) -> bool {
    s.min <= s.mean && s.mean <= s.max
}

#[test]
fn the_fine_bins_hold_every_sample_with_its_extremes() {
    let (samples, s) = series(10_000);
    assert_eq!(s.samples(), 10_000);
    assert_eq!(s.time.len(), TIME_BINS, "10 000 samples fill all 2000 bins");
    let lat_total: u64 = s.latitude.iter().map(|b| b.samples).sum();
    assert_eq!(lat_total, 10_000);
    let max_before = samples.iter().map(|s| s.2).fold(f64::MIN, f64::max);
    let min_after = samples.iter().map(|s| s.3).fold(f64::MAX, f64::min);
    assert_eq!(
        s.time.iter().map(|b| b.before.max).fold(f64::MIN, f64::max),
        max_before
    );
    assert_eq!(
        s.time.iter().map(|b| b.after.min).fold(f64::MAX, f64::min),
        min_after
    );
    // The first fine bin: samples 0..5 (the span of 9999 s + 1 ns in 2000 bins is 5 s wide).
    assert_eq!(s.time[0].samples, 5);
    let mean: f64 = samples[..5].iter().map(|s| s.2).sum::<f64>() / 5.0;
    assert!((s.time[0].before.mean - mean).abs() < 1e-9);
    // Latitude bins sit where the latitudes are.
    for b in &s.latitude {
        let lower = -90.0 + LATITUDE_BIN_DEG * f64::from(b.index);
        assert!(
            b.latitude_deg >= lower && b.latitude_deg < lower + LATITUDE_BIN_DEG,
            "{b:?}"
        );
    }
    let hist_total: u64 = s.histogram_after.counts.iter().sum::<u64>()
        + s.histogram_after.below
        + s.histogram_after.above;
    assert_eq!(hist_total, 10_000);
}

#[test]
fn rebinning_preserves_totals_and_extremes_within_the_point_bound() {
    let (_, s) = series(7_321);
    for points in [1, 2, 3, 7, 50, 64, 89, 90, 300, 400, 1999, 2000] {
        let bins = s.time_bins(points).unwrap();
        assert!(bins.len() <= points, "{points}: {}", bins.len());
        assert_eq!(bins.iter().map(|b| b.bin.samples).sum::<u64>(), 7_321);
        let max = |f: fn(&Bin) -> f64, v: &[Bin]| v.iter().map(f).fold(f64::MIN, f64::max);
        let min = |f: fn(&Bin) -> f64, v: &[Bin]| v.iter().map(f).fold(f64::MAX, f64::min);
        let coarse: Vec<Bin> = bins.iter().map(|b| b.bin).collect();
        assert_eq!(
            max(|b| b.before.max, &coarse),
            max(|b| b.before.max, &s.time)
        );
        assert_eq!(min(|b| b.after.min, &coarse), min(|b| b.after.min, &s.time));
        // The count-weighted mean of all samples is kept.
        let total_mean = |v: &[Bin]| {
            v.iter()
                .map(|b| b.before.mean * b.samples as f64)
                .sum::<f64>()
                / 7_321.0
        };
        assert!((total_mean(&coarse) - total_mean(&s.time)).abs() < 1e-9);
        for w in bins.windows(2) {
            assert!(w[0].end_ns <= w[1].start_ns, "{points}");
        }
        for b in &bins {
            assert!(b.start_ns < b.end_ns);
            assert!(ordered(&b.bin.before) && ordered(&b.bin.after), "{b:?}");
        }
        let lat = s.latitude_bins(points).unwrap();
        assert!(lat.len() <= points);
        assert_eq!(lat.iter().map(|b| b.bin.samples).sum::<u64>(), 7_321);
        let (hb, ha) = s.histograms(points).unwrap();
        assert!(hb.len() <= points && ha.len() <= points);
        assert_eq!(
            ha.iter().map(|b| b.samples).sum::<u64>(),
            s.histogram_after.counts.iter().sum::<u64>()
        );
        assert_eq!(ha.first().unwrap().lower_nt, s.histogram_after.lower_nt);
        let upper = s.histogram_after.lower_nt + 64.0 * s.histogram_after.width_nt;
        assert!((ha.last().unwrap().upper_nt - upper).abs() < 1e-9);
    }
    // The whole span is covered: first start at the first sample, last end past the last.
    let bins = s.time_bins(50).unwrap();
    assert_eq!(bins[0].start_ns, s.start_ns);
    assert!(bins.last().unwrap().end_ns > s.start_ns + 7_320 * 1_000_000_000);
}

#[test]
fn points_outside_one_to_the_resolution_are_refused() {
    let (_, s) = series(100);
    assert_eq!(s.time_bins(0), Err(ResidualError::ZeroPoints));
    assert_eq!(
        s.time_bins(TIME_BINS + 1),
        Err(ResidualError::TooManyPoints {
            points: 2001,
            max: 2000
        })
    );
    assert!(s.latitude_bins(0).is_err() && s.histograms(5000).is_err());
}

#[test]
fn empty_windows_leave_no_bins() {
    // A gap: samples only in the first and last tenth of a span of 20 µs (2000 bins of 10 ns).
    let mut acc = Accumulator::new(0, 19_999, 10.0, 1.0);
    for t in (0..2_000).chain(18_000..20_000).step_by(10) {
        acc.push(t, 10.0, 5.0, 0.5);
    }
    let s = acc.finish();
    assert_eq!((s.samples(), s.bin_ns), (400, 10));
    let bins = s.time_bins(10).unwrap();
    assert_eq!(bins.len(), 2, "{bins:?}");
    assert_eq!((bins[0].start_ns, bins[0].end_ns), (0, 2_000));
    assert_eq!((bins[1].start_ns, bins[1].end_ns), (18_000, 20_000));
    assert_eq!((bins[0].bin.samples, bins[1].bin.samples), (200, 200));
    // No samples at all: no bins, nothing in the histograms.
    let s = Accumulator::new(0, 0, 1.0, 1.0).finish();
    assert!(s.time.is_empty() && s.latitude.is_empty());
    assert!(s.time_bins(400).unwrap().is_empty());
    assert_eq!(
        s.histograms(10)
            .unwrap()
            .0
            .iter()
            .map(|b| b.samples)
            .sum::<u64>(),
        0
    );
}

#[test]
fn values_that_are_not_finite_are_skipped_and_counted() {
    let mut acc = Accumulator::new(0, 10, 1.0, 1.0);
    acc.push(1, 0.0, 1.0, 0.1);
    acc.push(2, 0.0, f64::NAN, 0.1);
    acc.push(3, f64::INFINITY, 1.0, 0.1);
    let s = acc.finish();
    assert_eq!((s.samples(), s.skipped), (1, 2));
}

#[test]
fn the_stored_form_reads_back_and_damage_is_named() {
    let (_, s) = series(3_000);
    let bytes = s.to_bytes();
    assert!(bytes.len() < 90_000, "{}", bytes.len());
    let back = ResidualSeries::from_bytes(&bytes).unwrap();
    assert_eq!(back.time.len(), s.time.len());
    assert_eq!(back.samples(), s.samples());
    assert_eq!((back.start_ns, back.bin_ns), (s.start_ns, s.bin_ns));
    assert_eq!(back.histogram_before, s.histogram_before);
    for (a, b) in back.time.iter().zip(&s.time) {
        assert_eq!((a.index, a.samples), (b.index, b.samples));
        assert!((a.before.mean - b.before.mean).abs() <= 1e-6 * b.before.mean.abs().max(1.0));
        assert!(ordered(&a.before) && ordered(&a.after));
    }
    let e = ResidualSeries::from_bytes(&bytes[..bytes.len() - 3]).unwrap_err();
    assert!(matches!(e, ResidualError::Malformed { .. }), "{e}");
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(
        ResidualSeries::from_bytes(&bad)
            .unwrap_err()
            .to_string()
            .contains("byte 0")
    );
    let mut extra = bytes;
    extra.push(0);
    assert!(
        ResidualSeries::from_bytes(&extra)
            .unwrap_err()
            .to_string()
            .contains("after the end")
    );
}

#[test]
fn the_residual_pair_applies_the_estimate() {
    let p = Params::from_p(&[10.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
    // (I+D)B − b = (1.1·100 − 10, 0, 0) = (100, 0, 0).
    let (before, after) = residual_pair(&[100.0, 0.0, 0.0], 100.0, &p);
    assert!((before - 0.0).abs() < 1e-12 && (after - 0.0).abs() < 1e-12);
    let (before, after) = residual_pair(&[0.0, 30.0, 40.0], 40.0, &p);
    assert!((before - 10.0).abs() < 1e-12);
    let a = ((10.0f64).powi(2) + 30.0f64.powi(2) + 40.0f64.powi(2)).sqrt() - 40.0;
    assert!((after - a).abs() < 1e-12);
}
