//! The ephemerides of a job: the satellite's uploads that may cover its samples, stitched so
//! that each sample is served by the newest upload covering it.
//!
//! [`candidates`] loads, newest first, every upload of the satellite whose stored span meets
//! the samples' span (element sets have no stored span and are always candidates; their
//! coverage is their epochs ± the job's TLE maximum age). [`stitched_track`] parses them,
//! keeps those whose coverage meets the samples, assigns each sample to the first covering one
//! ([`crate::orbit::stitch::assign`]) and streams the reference field run by run
//! ([`crate::reference::track::along_track`]: exact nodes, interpolated between). A sample no
//! upload covers fails the job with the gap named by its two ends.

use crate::geomag::igrf::Igrf14;
use crate::orbit::stitch::{self, Run};
use crate::orbit::{EarthOrientation, Ephemeris, EphemerisKind, Frame, Interval};
use crate::reference::track::{TrackPoint, along_track};
use crate::store::{EphemerisRecord, Store, StoreError};
use crate::time::Epoch;

/// An upload that may serve the job, with its text.
pub(crate) struct Candidate {
    /// The stored record.
    pub record: EphemerisRecord,
    /// The uploaded text.
    pub text: String,
}

/// An upload that served samples, and which.
#[derive(Debug, Clone)]
pub struct Served {
    /// The stored record.
    pub record: EphemerisRecord,
    /// First sample instant it served.
    pub first: Epoch,
    /// Last sample instant it served.
    pub last: Epoch,
    /// Samples it served.
    pub samples: usize,
}

/// The uploads of `satellite` that may cover `[first, last]`, newest first.
pub(crate) async fn candidates(
    store: &Store,
    satellite: &str,
    (first, last): (Epoch, Epoch),
) -> Result<Vec<Candidate>, StoreError> {
    let mut out = Vec::new();
    for record in store.ephemerides(satellite).await? {
        let meets = record.kind == EphemerisKind::Tle.name()
            || (record.start <= last && record.end >= first);
        if meets {
            let text = store.ephemeris_text(record.id).await?;
            out.push(Candidate { record, text });
        }
    }
    Ok(out)
}

/// Streams the reference field at `times` (sorted) along the stitched `candidates`:
/// `sink(k, point)` for every instant `times[k]`, in order. Returns the uploads that served
/// them in the order of first use; a failure says why in words (no upload, a gap, an
/// unreadable stored ephemeris, the field model).
pub(crate) fn stitched_track(
    satellite: &str,
    candidates: &[Candidate],
    eop: Option<&EarthOrientation>,
    times: &[Epoch],
    tle_max_age_days: f64,
    mut sink: impl FnMut(usize, &TrackPoint),
) -> Result<Vec<Served>, String> {
    let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
        return Ok(Vec::new());
    };
    if candidates.is_empty() {
        return Err(format!(
            "no ephemeris for satellite {satellite:?} covers {first} to {last}: upload one"
        ));
    }
    let mut parsed: Vec<(&Candidate, Ephemeris, Vec<Interval>)> = Vec::new();
    for c in candidates {
        let ephemeris = parse(c, eop)?;
        let coverage: Vec<Interval> = ephemeris
            .coverage(tle_max_age_days * 86_400.0)
            .into_iter()
            .filter(|i| i.start <= last && i.end >= first)
            .collect();
        if !coverage.is_empty() {
            parsed.push((c, ephemeris, coverage));
        }
    }
    let coverages: Vec<Vec<Interval>> = parsed.iter().map(|p| p.2.clone()).collect();
    let runs = stitch::assign(&coverages, times).map_err(|gap| {
        format!(
            "{gap} (satellite {satellite:?}; element sets serve {tle_max_age_days} days either side of their epoch)"
        )
    })?;
    for Run {
        candidate,
        instants,
    } in &runs
    {
        let ephemeris = &parsed[*candidate].1;
        let offset = instants.start;
        along_track(
            ephemeris,
            Igrf14::get(),
            &times[instants.clone()],
            |i, p| {
                sink(offset + i, p);
            },
        )
        .map_err(|e| e.to_string())?;
    }
    Ok(served(&runs, &parsed, times))
}

/// The uploads that served the runs, in the order of first use.
fn served(
    runs: &[Run],
    parsed: &[(&Candidate, Ephemeris, Vec<Interval>)],
    times: &[Epoch],
) -> Vec<Served> {
    let mut out: Vec<(usize, Served)> = Vec::new();
    for run in runs {
        let (Some(&a), Some(&b)) = (
            times.get(run.instants.start),
            times.get(run.instants.end.saturating_sub(1)),
        ) else {
            continue;
        };
        match out.iter_mut().find(|(c, _)| *c == run.candidate) {
            Some((_, s)) => {
                s.last = b;
                s.samples += run.instants.len();
            }
            None => out.push((
                run.candidate,
                Served {
                    record: parsed[run.candidate].0.record.clone(),
                    first: a,
                    last: b,
                    samples: run.instants.len(),
                },
            )),
        }
    }
    out.into_iter().map(|(_, s)| s).collect()
}

/// Parses a stored upload (it was validated when uploaded, so an error here means the stored
/// text or its kind is damaged).
fn parse(c: &Candidate, eop: Option<&EarthOrientation>) -> Result<Ephemeris, String> {
    let r = &c.record;
    let kind = match r.kind.as_str() {
        "oem" => EphemerisKind::Oem,
        "tle" => EphemerisKind::Tle,
        "csv" => EphemerisKind::Csv,
        other => return Err(format!("stored ephemeris {}: unknown kind {other:?}", r.id)),
    };
    let frame = r.frame.as_deref().and_then(Frame::from_name);
    let ephemeris = Ephemeris::parse(&c.text, kind, frame)
        .map_err(|e| format!("stored ephemeris {}: {e}", r.id))?;
    Ok(match eop {
        Some(eop) => ephemeris.with_earth_orientation(eop.clone()),
        None => ephemeris,
    })
}
