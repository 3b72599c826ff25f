//! The reference field along a run of sorted instants, streamed to the caller one instant at a
//! time, without a full-length table of [`ReferenceSample`](super::ReferenceSample)s.
//!
//! Densely sampled telemetry (1 Hz, 10 Hz) does not need the field model evaluated at every
//! instant: along the orbit the ECEF position and the model field are smooth functions of
//! time whose shortest scale (the degree-13 terms of IGRF-14, about 3000 km, so several
//! minutes of flight) is far longer than the sample spacing. [`along_track`] evaluates the
//! ephemeris and the model exactly at *nodes* at most [`NODE_SPACING_S`] apart, the first
//! and last at the run's first and last instant, and gives each instant the 6-point Lagrange
//! interpolant of the nodes around it (a one-sided stencil at the ends, so every node used
//! lies inside the run and the ephemeris coverage the run was assigned). The interpolation
//! error is below 10⁻³ nT along a LEO orbit (see the tests), three orders of magnitude under
//! any magnetometer's noise; the instants themselves are never moved.
//!
//! Runs too sparse for this to pay (fewer than four instants per node), runs across a leap
//! second, and runs whose nodes cannot all be evaluated (a hole in the ephemeris between two
//! instants), are evaluated
//! exactly at every instant, in chunks of [`EXACT_CHUNK`] instants.
//!
//! [`reference_samples`] gives the same track as full [`ReferenceSample`]s (geodetic
//! coordinates, NED components), interpolated in parallel chunks: the table `magcal reference`
//! writes. Pure: no I/O.

use rayon::prelude::*;

use super::{ReferenceError, ReferenceSample, reference_field};
use crate::geodesy;
use crate::geomag::FieldModel;
use crate::orbit::Ephemeris;
use crate::time::Epoch;

/// Largest spacing of the exact evaluations along a run, s.
pub const NODE_SPACING_S: f64 = 10.0;

/// Nodes of one interpolant.
const STENCIL: usize = 6;

/// Instants per exact evaluation when a run is not interpolated (bounds the memory of the
/// exact path to one chunk of [`ReferenceSample`](super::ReferenceSample)s).
pub const EXACT_CHUNK: usize = 65_536;

/// The reference at one instant: the model field and the position it was evaluated at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// Model field in ECEF axes, nT.
    pub field_ecef_nt: [f64; 3],
    /// Spacecraft position, ITRF (= ECEF), km.
    pub position_itrf_km: [f64; 3],
}

impl TrackPoint {
    /// |R|, nT.
    pub fn magnitude_nt(&self) -> f64 {
        let [x, y, z] = self.field_ecef_nt;
        (x * x + y * y + z * z).sqrt()
    }
}

/// How [`along_track`] computed a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluation {
    /// The model was evaluated at every instant.
    Exact,
    /// The model was evaluated at `nodes` nodes and interpolated between them.
    Interpolated {
        /// Exact evaluations made.
        nodes: usize,
    },
}

/// Calls `sink(k, point)` for every instant `times[k]` (sorted, non-decreasing), in order,
/// with the reference field there: interpolated between exact nodes when the run is dense
/// enough (see the module documentation), exact otherwise. An error names the failing instant
/// (index into `times`), as [`reference_field`] does; `sink` may then have been called for
/// some instants already.
pub fn along_track(
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    times: &[Epoch],
    mut sink: impl FnMut(usize, &TrackPoint),
) -> Result<Evaluation, ReferenceError> {
    if let Some(nodes) = Nodes::evaluate(ephemeris, model, times) {
        nodes.interpolate(times, &mut sink);
        return Ok(Evaluation::Interpolated {
            nodes: nodes.offsets_s.len(),
        });
    }
    for (c, chunk) in times.chunks(EXACT_CHUNK).enumerate() {
        let field =
            reference_field(ephemeris, model, chunk).map_err(|e| e.offset(c * EXACT_CHUNK))?;
        for (i, r) in field.iter().enumerate() {
            let point = TrackPoint {
                field_ecef_nt: r.field_ecef_nt,
                position_itrf_km: r.position_itrf_km,
            };
            sink(c * EXACT_CHUNK + i, &point);
        }
    }
    Ok(Evaluation::Exact)
}

/// The reference along one list of instants, prepared once and then read in any pieces, in
/// any order or in parallel: the nodes of [`along_track`] when the instants are sorted and
/// dense, or nothing (each piece is then evaluated exactly). For writers that stream a long
/// track out piece by piece instead of holding every [`ReferenceSample`] at once.
pub struct Track<'a> {
    ephemeris: &'a Ephemeris,
    model: &'a dyn FieldModel,
    times: &'a [Epoch],
    nodes: Option<Nodes>,
}

impl<'a> Track<'a> {
    /// Prepares the track of `times` (any order; sorted and dense ones are interpolated,
    /// their nodes evaluated now).
    pub fn new(ephemeris: &'a Ephemeris, model: &'a dyn FieldModel, times: &'a [Epoch]) -> Self {
        let nodes = if times.is_sorted() {
            Nodes::evaluate(ephemeris, model, times)
        } else {
            None
        };
        Self {
            ephemeris,
            model,
            times,
            nodes,
        }
    }

    /// How the pieces are computed.
    pub fn evaluation(&self) -> Evaluation {
        match &self.nodes {
            Some(nodes) => Evaluation::Interpolated {
                nodes: nodes.offsets_s.len(),
            },
            None => Evaluation::Exact,
        }
    }

    /// Number of instants.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether there are no instants.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The instants, UTC.
    pub fn times(&self) -> &'a [Epoch] {
        self.times
    }

    /// The track points (ECEF position and field) of the instants `range` of the list, in
    /// order: interpolated (exactly what the sequential walk of [`along_track`] gives; it
    /// cannot fail) or exact, where an error names the failing instant by its index in the
    /// whole list.
    pub fn points(&self, range: std::ops::Range<usize>) -> Result<Vec<TrackPoint>, ReferenceError> {
        let times = self.times.get(range.clone()).unwrap_or_default();
        let Some(nodes) = &self.nodes else {
            let field = reference_field(self.ephemeris, self.model, times)
                .map_err(|e| e.offset(range.start))?;
            return Ok(field
                .iter()
                .map(|r| TrackPoint {
                    field_ecef_nt: r.field_ecef_nt,
                    position_itrf_km: r.position_itrf_km,
                })
                .collect());
        };
        let mut interval = times
            .first()
            .map_or(0, |t| nodes.search(t.seconds_since(nodes.first)));
        Ok(times
            .iter()
            .map(|t| {
                let s = t.seconds_since(nodes.first);
                interval = nodes.walk(s, interval);
                nodes.point(s, interval)
            })
            .collect())
    }
}

/// Instants per parallel task of [`reference_samples`] (at least).
const SAMPLE_CHUNK: usize = 16_384;

/// The reference field at every instant of `times` (any order), as [`reference_field`] gives
/// it, but along the track when `times` are sorted (non-decreasing): the position and the
/// field of [`along_track`] (exact nodes, interpolated between them when the run is dense),
/// and from them, at every instant, the geodetic coordinates, the NED components and |R|.
/// Unsorted instants are evaluated exactly. The instants are interpolated in parallel, each
/// as the sequential walk of [`along_track`] gives it; an error names the first failing
/// instant (index into `times`) as [`reference_field`] does.
pub fn reference_samples(
    ephemeris: &Ephemeris,
    model: &dyn FieldModel,
    times: &[Epoch],
) -> Result<(Vec<ReferenceSample>, Evaluation), ReferenceError> {
    let nodes = if times.is_sorted() {
        Nodes::evaluate(ephemeris, model, times)
    } else {
        None
    };
    let Some(nodes) = nodes else {
        return Ok((reference_field(ephemeris, model, times)?, Evaluation::Exact));
    };
    // Every instant in parallel, written in place; within a task the instants come in order,
    // so each one's interval is walked forward from the previous one's.
    let first_failure: std::sync::Mutex<Option<ReferenceError>> = std::sync::Mutex::new(None);
    let mut out = Vec::with_capacity(times.len());
    out.par_extend(
        times
            .par_iter()
            .enumerate()
            .with_min_len(SAMPLE_CHUNK)
            .map_init(
                || None,
                |hint: &mut Option<usize>, (k, &time)| {
                    let s = time.seconds_since(nodes.first);
                    let from = match *hint {
                        Some(h) if nodes.offsets_s[h] <= s => h,
                        _ => nodes.search(s),
                    };
                    let interval = nodes.walk(s, from);
                    *hint = Some(interval);
                    let point = nodes.point(s, interval);
                    sample(time, &point, k).unwrap_or_else(|e| {
                        if let Ok(mut first) = first_failure.lock()
                            && first.as_ref().is_none_or(|f| f.index() > e.index())
                        {
                            *first = Some(e);
                        }
                        placeholder(time)
                    })
                },
            ),
    );
    if let Some(e) = first_failure.into_inner().ok().flatten() {
        return Err(e);
    }
    Ok((
        out,
        Evaluation::Interpolated {
            nodes: nodes.offsets_s.len(),
        },
    ))
}

/// The sample standing in for one that failed (the batch then fails).
fn placeholder(time: Epoch) -> ReferenceSample {
    ReferenceSample {
        time,
        position_itrf_km: [0.0; 3],
        geodetic: geodesy::Geodetic {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_km: 0.0,
        },
        field_ecef_nt: [0.0; 3],
        field_ned_nt: [0.0; 3],
        magnitude_nt: 0.0,
    }
}

/// The full sample at `time` (input index `index`) from its track point.
fn sample(
    time: Epoch,
    point: &TrackPoint,
    index: usize,
) -> Result<ReferenceSample, ReferenceError> {
    let geodetic = geodesy::ecef_to_geodetic(point.position_itrf_km).map_err(|source| {
        ReferenceError::Geodesy {
            index,
            instant: time,
            source,
        }
    })?;
    Ok(ReferenceSample {
        time,
        position_itrf_km: point.position_itrf_km,
        geodetic,
        field_ecef_nt: point.field_ecef_nt,
        field_ned_nt: geodetic.ned_basis().ecef_to_ned(point.field_ecef_nt),
        magnitude_nt: point.magnitude_nt(),
    })
}

/// The exact nodes of a run.
struct Nodes {
    /// The run's first instant, from which offsets are counted.
    first: Epoch,
    /// Node times, s after `first`, increasing.
    offsets_s: Vec<f64>,
    /// Field and position at each node.
    points: Vec<TrackPoint>,
}

impl Nodes {
    /// The nodes of `times`, evaluated; `None` when the run should be evaluated exactly (too
    /// sparse, too short, or a node the ephemeris or model cannot serve).
    fn evaluate(ephemeris: &Ephemeris, model: &dyn FieldModel, times: &[Epoch]) -> Option<Self> {
        let (&first, &last) = (times.first()?, times.last()?);
        // Offsets are UTC seconds: a leap second inside the run would put a one-second step
        // into them, so such a run is evaluated exactly.
        let leap = |t| crate::timescale::tai_minus_utc_s(t).ok();
        if leap(first)?.ne(&leap(last)?) {
            return None;
        }
        let span_ns = i128::from(last.unix_ns()) - i128::from(first.unix_ns());
        let intervals = (span_ns as f64 * 1e-9 / NODE_SPACING_S).ceil();
        // At least one stencil, and at least four instants per node.
        if !(intervals >= (STENCIL - 1) as f64 && intervals * 4.0 <= times.len() as f64) {
            return None;
        }
        let intervals = intervals as i128;
        let node_times: Vec<Epoch> = (0..=intervals)
            .map(|j| {
                let offset = i64::try_from(span_ns * j / intervals).ok()?;
                first.checked_add_ns(offset)
            })
            .collect::<Option<_>>()?;
        let field = reference_field(ephemeris, model, &node_times).ok()?;
        Some(Self {
            first,
            offsets_s: node_times.iter().map(|t| t.seconds_since(first)).collect(),
            points: field
                .iter()
                .map(|r| TrackPoint {
                    field_ecef_nt: r.field_ecef_nt,
                    position_itrf_km: r.position_itrf_km,
                })
                .collect(),
        })
    }

    /// Gives every instant of `times` (sorted) its interpolated point.
    fn interpolate(&self, times: &[Epoch], sink: &mut impl FnMut(usize, &TrackPoint)) {
        let mut interval = 0;
        for (k, t) in times.iter().enumerate() {
            let s = t.seconds_since(self.first);
            // Instants are sorted: the interval holding s only moves forward.
            interval = self.walk(s, interval);
            sink(k, &self.point(s, interval));
        }
    }

    /// The interval of `s` walked forward from `from` (at most that interval): the last i
    /// (at most len − 2) with every node 1..=i at or before `s`.
    fn walk(&self, s: f64, from: usize) -> usize {
        let mut interval = from;
        while interval + 2 < self.offsets_s.len() && self.offsets_s[interval + 1] <= s {
            interval += 1;
        }
        interval
    }

    /// The interval of `s` by bisection (what [`Self::walk`] from 0 reaches).
    fn search(&self, s: f64) -> usize {
        self.offsets_s[1..]
            .partition_point(|&o| o <= s)
            .min(self.offsets_s.len() - 2)
    }

    /// The interpolated point at `s` (seconds after the first instant) in `interval`.
    fn point(&self, s: f64, interval: usize) -> TrackPoint {
        let last_start = self.offsets_s.len() - STENCIL;
        let start = interval.saturating_sub(STENCIL / 2 - 1).min(last_start);
        let x = &self.offsets_s[start..start + STENCIL];
        let weights = lagrange_weights(x, s);
        let mut point = TrackPoint {
            field_ecef_nt: [0.0; 3],
            position_itrf_km: [0.0; 3],
        };
        for (w, p) in weights.iter().zip(&self.points[start..start + STENCIL]) {
            for i in 0..3 {
                point.field_ecef_nt[i] += w * p.field_ecef_nt[i];
                point.position_itrf_km[i] += w * p.position_itrf_km[i];
            }
        }
        point
    }
}

/// The Lagrange basis weights of the nodes `x` (distinct) at `s`: Σ w_i f(x_i) is the value at
/// `s` of the polynomial through the (x_i, f(x_i)).
fn lagrange_weights(x: &[f64], s: f64) -> [f64; STENCIL] {
    std::array::from_fn(|i| {
        let mut w = 1.0;
        for (m, &xm) in x.iter().enumerate() {
            if m != i {
                w *= (s - xm) / (x[i] - xm);
            }
        }
        w
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geomag::igrf::Igrf14;
    use crate::orbit::{Frame, Method, OemRecord, OemWriter, write_kvn};

    /// An EME2000 OEM of a 500 km, 97.4° circular orbit, one state a minute for `hours`.
    fn leo(start: Epoch, hours: i64) -> Ephemeris {
        let mu = 398_600.441_8_f64;
        let a = 6878.137_f64;
        let n = (mu / a.powi(3)).sqrt();
        let (si, ci) = 97.4_f64.to_radians().sin_cos();
        let states: Vec<OemRecord> = (0..=(hours * 60))
            .map(|k| {
                let t = 60.0 * k as f64;
                let (su, cu) = (n * t).sin_cos();
                OemRecord {
                    epoch: start.checked_add_ns(k * 60_000_000_000).unwrap(),
                    position_km: [a * cu, a * su * ci, a * su * si],
                    velocity_km_s: [-a * n * su, a * n * cu * ci, a * n * cu * si],
                }
            })
            .collect();
        let text = write_kvn(&OemWriter {
            comments: &[],
            creation_date: start,
            originator: "TEST",
            object_name: "TEST",
            object_id: "2026-001A",
            frame: Frame::Eme2000,
            interpolation: Method::Lagrange { degree: 7 },
            states: &states,
            time_decimals: 3,
            position_decimals: 6,
            velocity_decimals: 9,
        })
        .unwrap();
        Ephemeris::from_oem(&text).unwrap()
    }

    fn t(s: &str) -> Epoch {
        Epoch::parse_rfc3339(s).unwrap()
    }

    /// Largest |field| and |position| differences between the track and the exact field.
    fn worst_errors(eph: &Ephemeris, times: &[Epoch]) -> (Evaluation, f64, f64, f64) {
        let exact = reference_field(eph, Igrf14::get(), times).unwrap();
        let (mut field, mut position, mut magnitude) = (0.0_f64, 0.0_f64, 0.0_f64);
        let mut seen = 0;
        let how = along_track(eph, Igrf14::get(), times, |k, p| {
            assert_eq!(k, seen, "instants in order");
            seen += 1;
            let e = &exact[k];
            for i in 0..3 {
                field = field.max((p.field_ecef_nt[i] - e.field_ecef_nt[i]).abs());
                position = position.max((p.position_itrf_km[i] - e.position_itrf_km[i]).abs());
            }
            magnitude = magnitude.max((p.magnitude_nt() - e.magnitude_nt).abs());
        })
        .unwrap();
        assert_eq!(seen, times.len());
        (how, field, position, magnitude)
    }

    #[test]
    fn dense_runs_are_interpolated_within_a_thousandth_of_a_nanotesla() {
        let start = t("2026-03-01T00:00:00Z");
        let eph = leo(start, 4);
        // Two orbits at 10 Hz from 00:10:00.05, with an uneven step (0.1 s, and 0.25 s every
        // 1000th) so that instants fall anywhere between nodes.
        let mut times = Vec::new();
        let mut ns = 600_050_000_000_i64;
        while ns < 600_050_000_000 + 3 * 3_600_000_000_000 {
            times.push(start.checked_add_ns(ns).unwrap());
            ns += if times.len() % 1000 == 0 {
                250_000_000
            } else {
                100_000_000
            };
        }
        let (how, field, position, magnitude) = worst_errors(&eph, &times);
        let Evaluation::Interpolated { nodes } = how else {
            panic!("a 10 Hz run is interpolated, got {how:?}");
        };
        eprintln!(
            "{} instants, {nodes} nodes: worst errors field {field:.2e} nT, |R| {magnitude:.2e} nT, position {position:.2e} km",
            times.len()
        );
        assert!(nodes * 90 < times.len(), "{nodes} nodes");
        assert!(field < 1e-3, "field error {field} nT");
        assert!(magnitude < 1e-3, "|R| error {magnitude} nT");
        assert!(position < 1e-6, "position error {position} km");
    }

    #[test]
    fn reference_samples_are_the_track_in_parallel_chunks_and_exact_when_unsorted() {
        let start = t("2026-03-01T00:00:00Z");
        let eph = leo(start, 2);
        // 1.5 h at 10 Hz from 00:10: several parallel chunks.
        let times: Vec<Epoch> = (0..54_000)
            .map(|k| {
                start
                    .checked_add_ns(600_000_000_000 + k * 100_000_000)
                    .unwrap()
            })
            .collect();
        let (samples, how) = reference_samples(&eph, Igrf14::get(), &times).unwrap();
        assert!(matches!(how, Evaluation::Interpolated { .. }), "{how:?}");
        assert!(times.len() > 3 * SAMPLE_CHUNK);
        let mut points = Vec::new();
        along_track(&eph, Igrf14::get(), &times, |_, p| points.push(*p)).unwrap();
        let exact = reference_field(&eph, Igrf14::get(), &times).unwrap();
        assert_eq!(samples.len(), times.len());
        for ((s, p), e) in samples.iter().zip(&points).zip(&exact) {
            // The sequential track, bit for bit, whatever the chunking.
            assert_eq!(s.field_ecef_nt, p.field_ecef_nt);
            assert_eq!(s.position_itrf_km, p.position_itrf_km);
            assert_eq!(s.time, e.time);
            assert!((s.magnitude_nt - e.magnitude_nt).abs() < 1e-3);
            for i in 0..3 {
                assert!((s.field_ned_nt[i] - e.field_ned_nt[i]).abs() < 1e-3);
            }
            assert!((s.geodetic.lat_deg - e.geodetic.lat_deg).abs() < 1e-9);
            assert!((s.geodetic.lon_deg - e.geodetic.lon_deg).abs() < 1e-9);
            assert!((s.geodetic.alt_km - e.geodetic.alt_km).abs() < 1e-6);
        }
        // Unsorted instants: exact.
        let mut shuffled = times[..20_000].to_vec();
        shuffled.swap(3, 19_000);
        let (samples, how) = reference_samples(&eph, Igrf14::get(), &shuffled).unwrap();
        assert_eq!(how, Evaluation::Exact);
        assert_eq!(
            samples,
            reference_field(&eph, Igrf14::get(), &shuffled).unwrap()
        );
    }

    #[test]
    fn a_prepared_track_read_in_pieces_is_the_sequential_track() {
        let start = t("2026-03-01T00:00:00Z");
        let eph = leo(start, 2);
        let times: Vec<Epoch> = (0..30_000)
            .map(|k| {
                start
                    .checked_add_ns(60_000_000_000 + k * 100_000_000)
                    .unwrap()
            })
            .collect();
        let mut walked = Vec::new();
        along_track(&eph, Igrf14::get(), &times, |_, p| walked.push(*p)).unwrap();
        let track = Track::new(&eph, Igrf14::get(), &times);
        assert!(matches!(
            track.evaluation(),
            Evaluation::Interpolated { .. }
        ));
        assert_eq!(track.len(), times.len());
        // Pieces out of order, of uneven sizes, one of them empty.
        for range in [20_000..30_000, 0..1, 1..7_777, 7_777..7_777, 7_777..20_000] {
            let points = track.points(range.clone()).unwrap();
            assert_eq!(points, walked[range]);
        }
        // Unsorted instants are exact, and an error names its index in the whole list.
        let mut late = times[..100].to_vec();
        late.swap(0, 1);
        late.push(start.checked_add_ns(10 * 3_600_000_000_000).unwrap());
        let track = Track::new(&eph, Igrf14::get(), &late);
        assert_eq!(track.evaluation(), Evaluation::Exact);
        assert_eq!(track.points(0..50).unwrap().len(), 50);
        assert_eq!(track.points(50..101).unwrap_err().index(), 100);
    }

    #[test]
    fn sparse_or_short_runs_are_exact_and_errors_name_the_instant() {
        let start = t("2026-03-01T00:00:00Z");
        let eph = leo(start, 2);
        // One sample a minute: fewer than four per node interval, so exact.
        let sparse: Vec<Epoch> = (1..100)
            .map(|k| start.checked_add_ns(k * 60_000_000_000).unwrap())
            .collect();
        let (how, field, ..) = worst_errors(&eph, &sparse);
        assert_eq!(how, Evaluation::Exact);
        assert_eq!(field, 0.0);
        // 30 samples in 3 s: shorter than one stencil of nodes.
        let short: Vec<Epoch> = (0..30)
            .map(|k| {
                start
                    .checked_add_ns(600_000_000_000 + k * 100_000_000)
                    .unwrap()
            })
            .collect();
        assert_eq!(worst_errors(&eph, &short).0, Evaluation::Exact);
        // A dense run leaving the ephemeris (2 hours long): exact, and the error names the
        // first instant outside, in the second chunk of exact evaluations (index 71 000).
        let leaving: Vec<Epoch> = (0..80_000)
            .map(|k| {
                start
                    .checked_add_ns(100_000_000_000 + k * 100_000_000)
                    .unwrap()
            })
            .collect();
        let e = along_track(&eph, Igrf14::get(), &leaving, |_, _| {}).unwrap_err();
        let outside = leaving
            .iter()
            .position(|t| *t > start.checked_add_ns(7_200_000_000_000).unwrap())
            .unwrap();
        assert!(outside > EXACT_CHUNK, "{outside}");
        assert_eq!(e.index(), outside, "{e}");
    }
}
