//! The attitude of a vector job: the satellite's attitude uploads that may cover its samples,
//! stitched so that each sample is served by the newest upload that gives it an attitude, and
//! the reference field rotated into the body frame with them
//! ([`crate::attitude::reference_to_body`]: SLERP between records, the ITRF → attitude-frame
//! rotation with the job's Earth orientation).
//!
//! As for ephemerides ([`super::ephemerides`]), an attitude history is refused outside its
//! span: a sample outside the usable span of every upload fails the job, the message naming
//! the first uncovered run of samples by its two ends. A sample inside a span but farther
//! than the gap limit from every record ([`crate::attitude::body::DEFAULT_MAX_GAP_S`]) is
//! excluded and counted; the version records how many.

use crate::attitude::body::{BodyOptions, reference_to_body};
use crate::attitude::{AttitudeHistory, aem, csv, supported_frame};
use crate::orbit::EarthOrientation;
use crate::store::{AttitudeRecordStored, AttitudeUploadKind, Store, StoreError};
use crate::time::Epoch;
use crate::timescale::TaiInstant;

/// An attitude upload that may serve the job, with its text.
pub(crate) struct Candidate {
    /// The stored record.
    pub record: AttitudeRecordStored,
    /// The uploaded text.
    pub text: String,
}

/// An attitude upload that served samples, and which.
#[derive(Debug, Clone)]
pub struct AttitudeServed {
    /// The stored record.
    pub record: AttitudeRecordStored,
    /// First sample instant it served (UTC).
    pub first: Epoch,
    /// Last sample instant it served (UTC).
    pub last: Epoch,
    /// Samples it served.
    pub samples: usize,
}

/// The reference field of a job's samples in the body frame.
#[derive(Debug, Clone)]
pub(crate) struct BodyField {
    /// `R_body` per sample, nT, body axes; `None` for a sample excluded by the gap limit.
    pub field_body_nt: Vec<Option<[f64; 3]>>,
    /// Samples excluded by the gap limit.
    pub in_gap: usize,
    /// The uploads that served samples, in the order of first use.
    pub served: Vec<AttitudeServed>,
}

/// The attitude uploads of `satellite` whose span meets `[first, last]`, newest first.
pub(crate) async fn candidates(
    store: &Store,
    satellite: &str,
    (first, last): (Epoch, Epoch),
) -> Result<Vec<Candidate>, StoreError> {
    let mut out = Vec::new();
    for record in store.attitudes_meeting(satellite, first, last).await? {
        let text = store.attitude_text(record.id).await?;
        out.push(Candidate { record, text });
    }
    Ok(out)
}

/// Parses a stored upload (validated when uploaded: an error here means the stored text, its
/// kind or its frame is damaged).
fn parse(c: &Candidate) -> Result<AttitudeHistory, String> {
    let r = &c.record;
    match r.kind {
        AttitudeUploadKind::Aem => aem::parse(&c.text)
            .map(|a| a.history)
            .map_err(|e| format!("stored attitude {}: AEM: {e}", r.id)),
        AttitudeUploadKind::Csv => {
            let frame = r
                .frames
                .first()
                .and_then(|f| supported_frame(f))
                .ok_or_else(|| format!("stored attitude {}: frame {:?}", r.id, r.frames))?;
            csv::parse(&c.text, frame).map_err(|e| format!("stored attitude {}: CSV: {e}", r.id))
        }
    }
}

/// Rotates the reference field `field_itrf_nt[k]` (ECEF, nT) at `times[k]` (sorted) into the
/// body frame with the stitched `candidates` (newest first): each sample takes the attitude
/// of the first candidate that gives it one. Fails, in words, when there is no candidate, a
/// sample lies outside every candidate's usable span, no sample is within `max_gap_s` of a
/// record, or a stored upload does not parse.
pub(crate) fn stitched_body(
    satellite: &str,
    candidates: &[Candidate],
    eop: &EarthOrientation,
    times: &[Epoch],
    field_itrf_nt: &[[f64; 3]],
    max_gap_s: f64,
) -> Result<BodyField, String> {
    let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
        return Ok(BodyField {
            field_body_nt: Vec::new(),
            in_gap: 0,
            served: Vec::new(),
        });
    };
    if times.len() != field_itrf_nt.len() {
        return Err(format!(
            "internal error: {} reference vectors for {} samples",
            field_itrf_nt.len(),
            times.len()
        ));
    }
    if candidates.is_empty() {
        return Err(format!(
            "no attitude history of satellite {satellite:?} covers the samples {first} to {last}: a vector job needs one (POST /api/v1/satellites/{satellite}/attitude)"
        ));
    }
    let histories: Vec<AttitudeHistory> = candidates.iter().map(parse).collect::<Result<_, _>>()?;
    let options = BodyOptions {
        max_gap_s,
        ..BodyOptions::default()
    };
    let mut field_body_nt: Vec<Option<[f64; 3]>> = vec![None; times.len()];
    let mut served_by: Vec<Option<usize>> = vec![None; times.len()];
    let mut pending: Vec<usize> = (0..times.len()).collect();
    for (c, history) in histories.iter().enumerate() {
        if pending.is_empty() {
            break;
        }
        let sub_times: Vec<Epoch> = pending.iter().map(|&k| times[k]).collect();
        let sub_fields: Vec<[f64; 3]> = pending.iter().map(|&k| field_itrf_nt[k]).collect();
        let body = reference_to_body(history, eop, &sub_times, &sub_fields, &options)
            .map_err(|e| format!("attitude {}: {e}", candidates[c].record.id))?;
        let mut still = Vec::with_capacity(pending.len() - body.used);
        for (&k, field) in pending.iter().zip(body.field_body_nt) {
            match field {
                Some(f) => {
                    field_body_nt[k] = Some(f);
                    served_by[k] = Some(c);
                }
                None => still.push(k),
            }
        }
        pending = still;
    }
    let in_gap = check_spans(satellite, &histories, times, &pending)?;
    if in_gap == times.len() {
        return Err(format!(
            "none of the {} samples {first} to {last} is within {max_gap_s} s of an attitude record of satellite {satellite:?}",
            times.len()
        ));
    }
    Ok(BodyField {
        field_body_nt,
        in_gap,
        served: served(candidates, &served_by, times),
    })
}

/// Checks that every sample left without an attitude (`pending`, in time order) lies in the
/// usable span of some history (it is then excluded by the gap limit): returns how many; a
/// sample outside every span is an error naming the first uncovered run of samples.
fn check_spans(
    satellite: &str,
    histories: &[AttitudeHistory],
    times: &[Epoch],
    pending: &[usize],
) -> Result<usize, String> {
    let mut cursors: Vec<_> = histories.iter().map(AttitudeHistory::cursor).collect();
    let mut outside: Vec<usize> = Vec::new();
    for &k in pending {
        let covered = TaiInstant::from_utc(times[k])
            .is_ok_and(|tai| cursors.iter_mut().any(|c| c.at(tai, i64::MAX).is_ok()));
        if !covered {
            outside.push(k);
        }
    }
    let Some(&start) = outside.first() else {
        return Ok(pending.len());
    };
    // The first run of consecutive uncovered samples.
    let mut end = start;
    for &k in &outside[1..] {
        if k == end + 1 {
            end = k;
        } else {
            break;
        }
    }
    Err(format!(
        "no attitude history of satellite {satellite:?} covers the samples from {} to {} ({} of the {} samples have no attitude span; upload attitude covering them with POST /api/v1/satellites/{satellite}/attitude)",
        times[start],
        times[end],
        outside.len(),
        times.len()
    ))
}

/// The uploads that served samples, in the order of first use.
fn served(
    candidates: &[Candidate],
    served_by: &[Option<usize>],
    times: &[Epoch],
) -> Vec<AttitudeServed> {
    let mut out: Vec<(usize, AttitudeServed)> = Vec::new();
    for (k, c) in served_by.iter().enumerate() {
        let Some(c) = *c else { continue };
        let t = times[k];
        match out.iter_mut().find(|(i, _)| *i == c) {
            Some((_, s)) => {
                s.last = t;
                s.samples += 1;
            }
            None => out.push((
                c,
                AttitudeServed {
                    record: candidates[c].record.clone(),
                    first: t,
                    last: t,
                    samples: 1,
                },
            )),
        }
    }
    out.into_iter().map(|(_, s)| s).collect()
}
