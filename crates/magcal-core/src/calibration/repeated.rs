//! Repeated and stuck values (`docs/estimators.md#repeated-samples`).
//!
//! A stream read faster than the sensor updates repeats each vector; a stuck sensor repeats
//! one value. Such copies carry no new information: counting them as independent samples
//! would shrink every σ by the square root of the repetition. A sample whose measured vector
//! is bit-for-bit the one of the sample before it is therefore left out of the fit (the first
//! of a run is kept, with its own reference) and counted in `diagnostics.repeated_samples`.

use super::Sample;

/// Whether each sample repeats the measured vector of the sample before it.
pub(crate) fn mark(samples: &[Sample]) -> Vec<bool> {
    let mut out = vec![false; samples.len()];
    for k in 1..samples.len() {
        out[k] = samples[k].measured == samples[k - 1].measured;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_keep_their_first_sample() {
        let s = |x: f64| Sample {
            measured: [x, 1.0, 2.0],
            reference_magnitude: 3.0,
        };
        let samples = [s(1.0), s(1.0), s(1.0), s(2.0), s(1.0), s(1.0)];
        assert_eq!(mark(&samples), [false, true, true, false, false, true]);
        assert!(mark(&[]).is_empty());
    }
}
