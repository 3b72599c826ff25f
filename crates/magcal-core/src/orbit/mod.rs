//! Spacecraft ephemerides: where the spacecraft is, in ITRF, at each telemetry instant.
//!
//! The reference field R_k needs the ITRF position at every sample time. Ground segments
//! deliver orbits in three forms, all read into one [`Ephemeris`]:
//!
//! * a CCSDS OEM in KVN form ([`oem`]): tabulated states, interpolated ([`interpolate`]);
//!   [`oem_write`] writes one;
//! * two- or three-line element sets ([`tle`]), propagated with SGP4 (satkit) in TEME;
//! * a CSV of state vectors ([`statevectors`]) in a frame the caller names, or of WGS84
//!   geodetic positions `time,lat_deg,lon_deg,alt_km` ([`geodetic_csv`], Earth-fixed: ITRF).
//!
//! Positions are computed in the source's frame and rotated to ITRF ([`frames`], through
//! satkit) with an explicit Earth-orientation model ([`eop`]; none by default, error below
//! 0.5 km). Instants are UTC [`Epoch`]s; internally every elapsed time is counted on the TAI
//! scale ([`crate::timescale`]), so ephemerides in TAI, TT or GPS time and leap seconds are
//! handled exactly.
//!
//! Pure: parsing works on text the caller has read, nothing is downloaded or read from disk.

pub mod eop;
pub mod frames;
pub mod geodetic_csv;
pub mod interpolate;
pub mod oem;
pub mod oem_write;
pub mod oem_xml;
pub mod statevectors;
pub mod stitch;
pub mod tle;

use std::fmt;

pub use eop::{EarthOrientation, EopRow, EopValues};
pub use frames::Frame;
pub use interpolate::Method;
pub use oem::Oem;
pub use oem_write::{OemRecord, OemWriteError, OemWriter, write_kvn};

use crate::tabular::CsvError;
use crate::time::Epoch;
use crate::timescale::{TaiInstant, TimeScaleError};
use frames::ItrfRotator;
use interpolate::Segment;
use tle::ElementSet;

/// Why an ephemeris cannot be read or cannot give a position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrbitError {
    /// A line of an OEM or TLE input is malformed.
    #[error("line {line}{}: {message}", key.as_ref().map(|k| format!(", {k}")).unwrap_or_default())]
    Parse {
        /// 1-based line number.
        line: usize,
        /// The keyword or field concerned, e.g. `REF_FRAME` or `EPOCH`.
        key: Option<String>,
        /// What is wrong.
        message: String,
    },
    /// A state-vector CSV is malformed (line and column inside).
    #[error("{0}")]
    Csv(#[from] CsvError),
    /// An Earth-orientation (finals2000A) file is malformed.
    #[error("EOP file line {line}: {message}")]
    Eop {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The instant is before or after everything the ephemeris covers.
    #[error("no ephemeris covers {instant}: usable span {start} to {end}")]
    OutsideSpan {
        /// The instant asked for.
        instant: Epoch,
        /// Start of the usable span.
        start: Epoch,
        /// End of the usable span.
        end: Epoch,
    },
    /// The instant falls between two segments.
    #[error(
        "no ephemeris covers {instant}: it falls in a gap between segments, {gap_start} to {gap_end}"
    )]
    InGap {
        /// The instant asked for.
        instant: Epoch,
        /// End of the usable span before the gap.
        gap_start: Epoch,
        /// Start of the usable span after the gap.
        gap_end: Epoch,
    },
    /// SGP4 failed at an instant (e.g. the orbit has decayed).
    #[error("SGP4 cannot propagate to {instant}: {reason}")]
    Propagation {
        /// The instant asked for.
        instant: Epoch,
        /// satkit's reason.
        reason: String,
    },
    /// An instant cannot be placed on the TAI scale (before 1972).
    #[error(transparent)]
    TimeScale(#[from] TimeScaleError),
}

impl OrbitError {
    /// The instant the error is about, for coverage, propagation and time-scale errors.
    pub fn instant(&self) -> Option<Epoch> {
        match self {
            Self::OutsideSpan { instant, .. }
            | Self::InGap { instant, .. }
            | Self::Propagation { instant, .. } => Some(*instant),
            Self::TimeScale(TimeScaleError::BeforeLeapSecondTable { instant })
            | Self::TimeScale(TimeScaleError::OutOfRange { instant }) => Some(*instant),
            Self::Parse { .. } | Self::Csv(_) | Self::Eop { .. } => None,
        }
    }

    /// A parse error at `line` about `key`.
    pub fn parse(line: usize, key: Option<&str>, message: impl Into<String>) -> Self {
        Self::Parse {
            line,
            key: key.map(str::to_string),
            message: message.into(),
        }
    }
}

/// The three input forms of an ephemeris (`oem`, `tle`, `csv` in JSON).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum EphemerisKind {
    /// CCSDS OEM, KVN form.
    Oem,
    /// Two- or three-line element sets.
    Tle,
    /// CSV state vectors `time,x_km,y_km,z_km[,vx_km_s,vy_km_s,vz_km_s]` in a named frame,
    /// or WGS84 geodetic positions `time,lat_deg,lon_deg,alt_km` (ITRF; told by the header).
    Csv,
}

impl EphemerisKind {
    /// Guesses the form of `text` from its first content line: `CCSDS_OEM_VERS` or XML (`<`)
    /// means OEM, a
    /// line starting with `1 ` (or a name line followed by one) means TLE, a header naming
    /// `time` and `x_km`, or `time,lat_deg,lon_deg,alt_km`, means CSV. The frame of a
    /// state-vector CSV is never guessed (a geodetic one is ITRF).
    pub fn detect(text: &str) -> Option<Self> {
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with("COMMENT") && !l.starts_with('#'));
        let first = lines.next()?;
        if first.starts_with("CCSDS_OEM_VERS") || oem_xml::looks_like_xml(first) {
            return Some(Self::Oem);
        }
        let columns: Vec<&str> = first.split(',').map(str::trim).collect();
        if columns.contains(&"time") && columns.contains(&"x_km")
            || geodetic_csv::COLUMNS.iter().all(|c| columns.contains(c))
        {
            return Some(Self::Csv);
        }
        let second = lines.next();
        let is_line1 = |l: &str| l.starts_with("1 ") && l.len() >= 69;
        (is_line1(first) || second.is_some_and(is_line1)).then_some(Self::Tle)
    }

    /// The name used on the command line and in the API: `oem`, `tle`, `csv`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Oem => "oem",
            Self::Tle => "tle",
            Self::Csv => "csv",
        }
    }
}

/// A closed interval of UTC instants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    /// First instant.
    pub start: Epoch,
    /// Last instant.
    pub end: Epoch,
}

/// What instants an ephemeris can answer for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Span {
    /// Any instant (SGP4 element sets; their accuracy degrades by km per day from the epoch).
    Unbounded,
    /// The usable intervals, sorted and disjoint; gaps lie between them.
    Intervals(Vec<Interval>),
}

impl Span {
    /// First usable instant, if bounded.
    pub fn first(&self) -> Option<Epoch> {
        match self {
            Self::Unbounded => None,
            Self::Intervals(v) => v.first().map(|i| i.start),
        }
    }

    /// Last usable instant, if bounded.
    pub fn last(&self) -> Option<Epoch> {
        match self {
            Self::Unbounded => None,
            Self::Intervals(v) => v.last().map(|i| i.end),
        }
    }

    /// The gaps between usable intervals.
    pub fn gaps(&self) -> Vec<Interval> {
        match self {
            Self::Unbounded => Vec::new(),
            Self::Intervals(v) => v
                .windows(2)
                .map(|w| Interval {
                    start: w[0].end,
                    end: w[1].start,
                })
                .collect(),
        }
    }
}

impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unbounded => f.write_str("unbounded (SGP4)"),
            Self::Intervals(v) => {
                let parts: Vec<String> = v
                    .iter()
                    .map(|i| format!("{} to {}", i.start, i.end))
                    .collect();
                f.write_str(&parts.join(", "))
            }
        }
    }
}

/// Where positions come from.
#[derive(Debug, Clone)]
enum Source {
    /// Tabulated states; `coverage` is the union of the usable spans (TAI), sorted.
    Tabulated {
        segments: Vec<Segment>,
        coverage: Vec<(TaiInstant, TaiInstant)>,
    },
    /// SGP4 element sets of one satellite, sorted by epoch.
    Sgp4 { sets: Vec<ElementSet> },
}

/// A spacecraft ephemeris from any source, answering ITRF positions at UTC instants.
#[derive(Debug, Clone)]
pub struct Ephemeris {
    kind: EphemerisKind,
    source: Source,
    object: Option<String>,
    eop: EarthOrientation,
    notes: Vec<String>,
}

impl Ephemeris {
    /// Reads a CCSDS OEM (KVN, version 2.0 or 3.0).
    pub fn from_oem(text: &str) -> Result<Self, OrbitError> {
        let oem = oem::parse(text)?;
        let object = oem.segments.first().map(|s| s.metadata.object_name.clone());
        let mut segments = Vec::with_capacity(oem.segments.len());
        let mut notes = Vec::new();
        for (n, seg) in oem.segments.iter().enumerate() {
            let segment = seg.to_segment()?;
            if let Some(note) = segment.degree_note() {
                notes.push(format!(
                    "OEM segment {} (META_START at line {}): {note}",
                    n + 1,
                    seg.meta_line
                ));
            }
            segments.push(segment);
        }
        Ok(Self::tabulated(EphemerisKind::Oem, segments, object, notes))
    }

    /// Reads two- or three-line element sets of one satellite (checksums verified).
    pub fn from_tle(text: &str) -> Result<Self, OrbitError> {
        let sets = tle::parse(text)?;
        let object = sets.first().map(|s| {
            s.name
                .clone()
                .unwrap_or_else(|| s.satellite_number.to_string())
        });
        Ok(Self {
            kind: EphemerisKind::Tle,
            source: Source::Sgp4 { sets },
            object,
            eop: EarthOrientation::none(),
            notes: Vec::new(),
        })
    }

    /// Reads a state-vector CSV whose positions are in `frame` (the caller states it).
    pub fn from_state_vectors_csv(text: &str, frame: Frame) -> Result<Self, OrbitError> {
        let segment = statevectors::parse(text, frame)?;
        let notes = segment.degree_note().into_iter().collect();
        Ok(Self::tabulated(
            EphemerisKind::Csv,
            vec![segment],
            None,
            notes,
        ))
    }

    /// Reads a CSV of WGS84 geodetic positions `time,lat_deg,lon_deg,alt_km` (ITRF).
    pub fn from_geodetic_csv(text: &str) -> Result<Self, OrbitError> {
        let segment = geodetic_csv::parse(text)?;
        let notes = segment.degree_note().into_iter().collect();
        Ok(Self::tabulated(
            EphemerisKind::Csv,
            vec![segment],
            None,
            notes,
        ))
    }

    /// Whether a CSV ephemeris needs its frame stated: true for state vectors, false for
    /// geodetic positions (Earth-fixed, ITRF; told by the header).
    pub fn csv_needs_frame(text: &str) -> bool {
        !geodetic_csv::is_geodetic(text)
    }

    /// Reads `text` as `kind`; `frame` is required for (and only allowed with) a
    /// state-vector CSV. A geodetic-position CSV ([`geodetic_csv`], told by its header) takes
    /// no frame, or `ITRF`, the frame it is in.
    pub fn parse(
        text: &str,
        kind: EphemerisKind,
        frame: Option<Frame>,
    ) -> Result<Self, OrbitError> {
        if kind == EphemerisKind::Csv && geodetic_csv::is_geodetic(text) {
            return match frame {
                None | Some(Frame::Itrf) => Self::from_geodetic_csv(text),
                Some(other) => Err(OrbitError::parse(
                    0,
                    Some("frame"),
                    format!(
                        "a CSV of geodetic positions (time,lat_deg,lon_deg,alt_km) is Earth-fixed, ITRF, not {}",
                        other.name()
                    ),
                )),
            };
        }
        match (kind, frame) {
            (EphemerisKind::Csv, Some(frame)) => Self::from_state_vectors_csv(text, frame),
            (EphemerisKind::Csv, None) => Err(OrbitError::parse(
                0,
                Some("frame"),
                "a state-vector CSV does not say its frame: give it explicitly (EME2000, GCRF, ICRF, ITRF or TEME)",
            )),
            (_, Some(_)) => Err(OrbitError::parse(
                0,
                Some("frame"),
                "a frame is only given for CSV state vectors; OEMs state REF_FRAME and TLEs are TEME",
            )),
            (EphemerisKind::Oem, None) => Self::from_oem(text),
            (EphemerisKind::Tle, None) => Self::from_tle(text),
        }
    }

    fn tabulated(
        kind: EphemerisKind,
        segments: Vec<Segment>,
        object: Option<String>,
        notes: Vec<String>,
    ) -> Self {
        let mut spans: Vec<(TaiInstant, TaiInstant)> =
            segments.iter().map(Segment::usable).collect();
        spans.sort();
        let mut coverage: Vec<(TaiInstant, TaiInstant)> = Vec::with_capacity(spans.len());
        for (start, end) in spans {
            match coverage.last_mut() {
                Some(last) if start <= last.1 => last.1 = last.1.max(end),
                _ => coverage.push((start, end)),
            }
        }
        Self {
            kind,
            source: Source::Tabulated { segments, coverage },
            object,
            eop: EarthOrientation::none(),
            notes,
        }
    }

    /// The same ephemeris rotated to ITRF with `eop` (default: none, UT1 = UTC).
    pub fn with_earth_orientation(mut self, eop: EarthOrientation) -> Self {
        self.eop = eop;
        self
    }

    /// The Earth-orientation model in use.
    pub fn earth_orientation(&self) -> &EarthOrientation {
        &self.eop
    }

    /// The input form.
    pub fn kind(&self) -> EphemerisKind {
        self.kind
    }

    /// The object name (OEM `OBJECT_NAME`, TLE name or catalogue number), when the input has one.
    pub fn object(&self) -> Option<&str> {
        self.object.as_deref()
    }

    /// Things the reader did that a user should know (e.g. a declared interpolation degree
    /// larger than a segment supports).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// The frames positions are computed in before the rotation to ITRF.
    pub fn source_frames(&self) -> Vec<Frame> {
        match &self.source {
            Source::Tabulated { segments, .. } => {
                let mut frames: Vec<Frame> = Vec::new();
                for f in segments.iter().map(Segment::frame) {
                    if !frames.contains(&f) {
                        frames.push(f);
                    }
                }
                frames
            }
            Source::Sgp4 { .. } => vec![Frame::Teme],
        }
    }

    /// The usable span: first and last instant and the gaps between segments.
    pub fn span(&self) -> Span {
        match &self.source {
            Source::Sgp4 { .. } => Span::Unbounded,
            Source::Tabulated { coverage, .. } => Span::Intervals(
                coverage
                    .iter()
                    .map(|&(a, b)| Interval {
                        start: utc_label(a),
                        end: utc_label(b),
                    })
                    .collect(),
            ),
        }
    }

    /// The instants this ephemeris serves when several are stitched ([`stitch`]): the
    /// usable intervals of tabulated states, or for element sets the instants at most
    /// `tle_max_age_s` seconds from a set's epoch (SGP4 errors grow by kilometres per day
    /// away from it). Sorted and disjoint.
    pub fn coverage(&self, tle_max_age_s: f64) -> Vec<Interval> {
        match (&self.source, self.span()) {
            (Source::Sgp4 { sets }, _) => {
                let age_ns = (tle_max_age_s.max(0.0) * 1e9).min(i64::MAX as f64) as i64;
                let around = |e: Epoch| Interval {
                    start: e.checked_add_ns(-age_ns).unwrap_or(e),
                    end: e.checked_add_ns(age_ns).unwrap_or(e),
                };
                stitch::merge(sets.iter().map(|s| around(s.epoch)).collect())
            }
            (_, Span::Intervals(intervals)) => intervals,
            (_, Span::Unbounded) => Vec::new(),
        }
    }

    /// The ITRF (= ECEF) position in km at the UTC instant `epoch`.
    pub fn position_itrf_km(&self, epoch: Epoch) -> Result<[f64; 3], OrbitError> {
        let v = self.positions_itrf_km(&[epoch])?;
        Ok(v.first().copied().unwrap_or([f64::NAN; 3]))
    }

    /// ITRF positions in km at many UTC instants (fastest when they are sorted). Fails on
    /// the first instant that cannot be served.
    pub fn positions_itrf_km(&self, epochs: &[Epoch]) -> Result<Vec<[f64; 3]>, OrbitError> {
        let mut rotator = ItrfRotator::new(&self.eop);
        let mut out = Vec::with_capacity(epochs.len());
        match &self.source {
            Source::Tabulated { segments, coverage } => {
                let mut hints = vec![0usize; segments.len()];
                let mut current = 0usize;
                for &epoch in epochs {
                    let tai = TaiInstant::from_utc(epoch)?;
                    let index = if segments.get(current).is_some_and(|s| s.covers(tai)) {
                        current
                    } else {
                        segments
                            .iter()
                            .position(|s| s.covers(tai))
                            .ok_or_else(|| coverage_error(epoch, tai, coverage))?
                    };
                    current = index;
                    let segment = &segments[index];
                    let p = segment.position_km(tai, &mut hints[index]);
                    out.push(rotator.rotate_km(segment.frame(), epoch, tai, p));
                }
            }
            Source::Sgp4 { sets } => {
                let teme = tle::propagate_teme_km(sets, epochs)?;
                for (&epoch, p) in epochs.iter().zip(teme) {
                    let tai = TaiInstant::from_utc(epoch)?;
                    out.push(rotator.rotate_km(Frame::Teme, epoch, tai, p));
                }
            }
        }
        Ok(out)
    }
}

/// The UTC label of a TAI instant inside the leap-second table (always true for instants
/// built from readings; the fallback keeps the reading itself).
fn utc_label(t: TaiInstant) -> Epoch {
    t.to_utc().unwrap_or(Epoch::from_unix_ns(t.tai_ns()))
}

/// The error for an instant outside every segment: outside the whole span, or in a gap.
fn coverage_error(
    epoch: Epoch,
    tai: TaiInstant,
    coverage: &[(TaiInstant, TaiInstant)],
) -> OrbitError {
    let (Some(first), Some(last)) = (coverage.first(), coverage.last()) else {
        return OrbitError::OutsideSpan {
            instant: epoch,
            start: epoch,
            end: epoch,
        };
    };
    if tai < first.0 || tai > last.1 {
        return OrbitError::OutsideSpan {
            instant: epoch,
            start: utc_label(first.0),
            end: utc_label(last.1),
        };
    }
    let gap = coverage
        .windows(2)
        .find(|w| w[0].1 < tai && tai < w[1].0)
        .map(|w| (w[0].1, w[1].0))
        .unwrap_or((first.0, last.1));
    OrbitError::InGap {
        instant: epoch,
        gap_start: utc_label(gap.0),
        gap_end: utc_label(gap.1),
    }
}
