//! The reference field in the body frame: `R_body = A(t) · (ITRF → F)(t) · R_itrf`, where F is
//! the attitude's reference frame and `A(t)` the interpolated attitude.
//!
//! **The ITRF → F rotation** is the transpose of [`crate::orbit::frames`]'s F → ITRF rotation
//! (satkit, IERS 2010, with the [`EarthOrientation`] given). Evaluated per sample it would
//! cost most of the time, so it is tabulated as a quaternion on a grid of TAI instants
//! ([`BodyOptions::grid_step_s`], default 60 s) and interpolated between nodes by SLERP. Over
//! a grid step the rotation is the Earth's turn about a fixed axis at a constant rate (which
//! SLERP reproduces exactly) composed with precession-nutation, whose change over a minute is
//! below 1e-10 rad. Measured over a day at 4000 random instants (test
//! `grid_rotation_matches_the_direct_one`): the interpolated rotation is within 1e-12 rad of
//! the per-instant one and within 4.1e-11 rad (8e-6 arcsec) of satkit's direct evaluation (the
//! latter is the one-hour tabulation of precession-nutation in [`crate::orbit::frames`]),
//! i.e. below 3e-6 nT on a 60 000 nT field. For F = ITRF there is no rotation.
//!
//! Samples without an attitude ([`super::history`]: outside the spans, or farther than
//! [`BodyOptions::max_gap_s`] from a record) get `None` and are counted by reason.
//!
//! Batches of at least [`PARALLEL_MIN`] samples are cut into chunks of consecutive samples
//! done in parallel on rayon's pool; the result is that of a sequential pass.

use std::collections::HashMap;

use rayon::prelude::*;

use super::AttitudeError;
use super::history::{AttitudeHistory, Exclusion};
use super::quaternion::{Quaternion, SlerpArc};
use crate::orbit::EarthOrientation;
use crate::orbit::Frame;
use crate::orbit::frames::ItrfRotator;
use crate::reference::ReferenceSample;
use crate::time::{Epoch, NANOS_PER_SECOND};
use crate::timescale::TaiInstant;

/// Batches at least this long are done in parallel.
pub const PARALLEL_MIN: usize = 65_536;

/// The default gap limit: a sample farther than this from the nearest attitude record is
/// excluded, seconds.
pub const DEFAULT_MAX_GAP_S: f64 = 10.0;

/// The default spacing of the ITRF → attitude-frame rotation grid, seconds.
pub const DEFAULT_GRID_STEP_S: f64 = 60.0;

/// Options of [`reference_to_body`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyOptions {
    /// The gap limit, seconds (≥ 0): samples farther than this from the nearest attitude
    /// record are excluded ([`Exclusion::Gap`]).
    pub max_gap_s: f64,
    /// Spacing of the frame-rotation grid, seconds (1 to 3600).
    pub grid_step_s: f64,
}

impl Default for BodyOptions {
    fn default() -> Self {
        Self {
            max_gap_s: DEFAULT_MAX_GAP_S,
            grid_step_s: DEFAULT_GRID_STEP_S,
        }
    }
}

impl BodyOptions {
    fn checked(&self) -> Result<(i64, i64), AttitudeError> {
        if !(self.max_gap_s >= 0.0 && self.max_gap_s <= 1e9) {
            return Err(AttitudeError::Option(format!(
                "max_gap_s {} must be between 0 and 1e9 s",
                self.max_gap_s
            )));
        }
        if !(1.0..=3600.0).contains(&self.grid_step_s) {
            return Err(AttitudeError::Option(format!(
                "grid_step_s {} must be between 1 and 3600 s",
                self.grid_step_s
            )));
        }
        Ok((
            (self.max_gap_s * 1e9).round() as i64,
            (self.grid_step_s * 1e9).round() as i64,
        ))
    }
}

/// The reference field in the body frame, sample by sample.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyReference {
    /// `R_body` in nT, body axes; `None` where the sample has no attitude. Same order and
    /// length as the input.
    pub field_body_nt: Vec<Option<[f64; 3]>>,
    /// Samples with a body-frame field.
    pub used: usize,
    /// Samples excluded: outside every usable span (or beyond the records of their segment).
    pub outside_span: usize,
    /// Samples excluded: farther than the gap limit from the nearest record.
    pub in_gap: usize,
}

/// Rotates reference field vectors `field_itrf_nt[k]` (ITRF = ECEF axes, nT, e.g.
/// [`crate::reference::ReferenceSample::field_ecef_nt`]) at the UTC instants `times[k]` into
/// the body frame of `attitude` (module docs). Any order of instants; in time order is
/// fastest.
pub fn reference_to_body(
    attitude: &AttitudeHistory,
    eop: &EarthOrientation,
    times: &[Epoch],
    field_itrf_nt: &[[f64; 3]],
    options: &BodyOptions,
) -> Result<BodyReference, AttitudeError> {
    if times.len() != field_itrf_nt.len() {
        return Err(AttitudeError::LengthMismatch {
            times: times.len(),
            fields: field_itrf_nt.len(),
        });
    }
    let (max_gap_ns, step_ns) = options.checked()?;
    let mut out = BodyReference {
        field_body_nt: vec![None; times.len()],
        used: 0,
        outside_span: 0,
        in_gap: 0,
    };
    if times.len() < PARALLEL_MIN {
        let counts = chunk(
            attitude,
            eop,
            times,
            field_itrf_nt,
            max_gap_ns,
            step_ns,
            &mut out.field_body_nt,
        );
        (out.used, out.outside_span, out.in_gap) = counts;
        return Ok(out);
    }
    let per_chunk = times
        .len()
        .div_ceil(4 * rayon::current_num_threads())
        .max(PARALLEL_MIN / 2);
    let counts: Vec<(usize, usize, usize)> = out
        .field_body_nt
        .par_chunks_mut(per_chunk)
        .zip(times.par_chunks(per_chunk))
        .zip(field_itrf_nt.par_chunks(per_chunk))
        .map(|((dest, ts), fs)| chunk(attitude, eop, ts, fs, max_gap_ns, step_ns, dest))
        .collect();
    for (used, outside, gap) in counts {
        out.used += used;
        out.outside_span += outside;
        out.in_gap += gap;
    }
    Ok(out)
}

/// [`reference_to_body`] for the reference samples of [`crate::reference::reference_field`]
/// (their instants and ECEF field vectors).
pub fn reference_samples_to_body(
    attitude: &AttitudeHistory,
    eop: &EarthOrientation,
    samples: &[ReferenceSample],
    options: &BodyOptions,
) -> Result<BodyReference, AttitudeError> {
    let times: Vec<Epoch> = samples.iter().map(|s| s.time).collect();
    let fields: Vec<[f64; 3]> = samples.iter().map(|s| s.field_ecef_nt).collect();
    reference_to_body(attitude, eop, &times, &fields, options)
}

/// Fills `dest` for consecutive samples; returns the counts (used, outside span, in gap).
fn chunk(
    attitude: &AttitudeHistory,
    eop: &EarthOrientation,
    times: &[Epoch],
    fields: &[[f64; 3]],
    max_gap_ns: i64,
    step_ns: i64,
    dest: &mut [Option<[f64; 3]>],
) -> (usize, usize, usize) {
    let mut cursor = attitude.cursor();
    let mut grid = FrameGrid::new(eop, step_ns);
    let (mut used, mut outside, mut gap) = (0, 0, 0);
    for ((&time, &field), slot) in times.iter().zip(fields).zip(dest) {
        let Ok(tai) = TaiInstant::from_utc(time) else {
            outside += 1;
            continue;
        };
        match cursor.at(tai, max_gap_ns) {
            Ok((frame, q)) => {
                let in_frame = grid.rotate(frame, tai, field);
                *slot = Some(q.transform(in_frame));
                used += 1;
            }
            Err(Exclusion::OutsideSpan) => outside += 1,
            Err(Exclusion::Gap) => gap += 1,
        }
    }
    (used, outside, gap)
}

/// The ITRF → F rotation of one frame F at one instant, as a quaternion (`v_F = A(q) v_itrf`),
/// evaluated directly (no grid): the reference of [`FrameGrid`]'s interpolation.
pub fn itrf_to_frame(frame: Frame, utc: Epoch, eop: &EarthOrientation) -> Option<Quaternion> {
    let tai = TaiInstant::from_utc(utc).ok()?;
    let mut rotator = ItrfRotator::new(eop);
    Some(node_quaternion(&mut rotator, frame, utc, tai))
}

fn node_quaternion(
    rotator: &mut ItrfRotator<'_>,
    frame: Frame,
    utc: Epoch,
    tai: TaiInstant,
) -> Quaternion {
    // `matrix` maps F to ITRF (r_itrf = M r_F); ITRF → F is its transpose.
    let m = rotator.matrix(frame, utc, tai);
    let to_frame = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(j, i)]));
    Quaternion::from_frame_matrix(&to_frame)
}

/// The ITRF → F rotations on a grid of TAI instants, memoized per frame and node, with the
/// current interval's SLERP arc at hand.
pub(crate) struct FrameGrid<'a> {
    rotator: ItrfRotator<'a>,
    step_ns: i64,
    /// `1 / step_ns`.
    inv_step: f64,
    nodes: HashMap<(Frame, i64), Quaternion>,
    /// The interval in use: frame, node index, arc.
    current: Option<(Frame, i64, SlerpArc)>,
}

impl<'a> FrameGrid<'a> {
    pub(crate) fn new(eop: &'a EarthOrientation, step_ns: i64) -> Self {
        Self {
            rotator: ItrfRotator::new(eop),
            step_ns,
            inv_step: 1.0 / step_ns as f64,
            nodes: HashMap::new(),
            current: None,
        }
    }

    fn node(&mut self, frame: Frame, k: i64) -> Quaternion {
        if let Some(q) = self.nodes.get(&(frame, k)) {
            return *q;
        }
        let tai = TaiInstant::from_tai_ns(k.saturating_mul(self.step_ns));
        // A node before 1972 (only for instants in its first grid step) takes the first
        // offset of the table: the rotation there is not used for anything measurable.
        let utc = tai.to_utc().unwrap_or(Epoch::from_unix_ns(
            tai.tai_ns().saturating_sub(10 * NANOS_PER_SECOND),
        ));
        let q = node_quaternion(&mut self.rotator, frame, utc, tai);
        self.nodes.insert((frame, k), q);
        q
    }

    /// The ITRF → `frame` rotation at `tai`, interpolated on the grid.
    pub(crate) fn at(&mut self, frame: Frame, tai: TaiInstant) -> Quaternion {
        let ns = tai.tai_ns();
        let k = ns.div_euclid(self.step_ns);
        let arc = match self.current {
            Some((f, kk, arc)) if f == frame && kk == k => arc,
            _ => {
                let arc = SlerpArc::new(self.node(frame, k), self.node(frame, k + 1));
                self.current = Some((frame, k, arc));
                arc
            }
        };
        arc.at(ns.rem_euclid(self.step_ns) as f64 * self.inv_step)
    }

    /// `v` (ITRF components) in `frame` at `tai`.
    #[inline]
    pub(crate) fn rotate(&mut self, frame: Frame, tai: TaiInstant, v: [f64; 3]) -> [f64; 3] {
        if frame == Frame::Itrf {
            return v;
        }
        self.at(frame, tai).transform(v)
    }
}

#[cfg(test)]
#[path = "body_tests.rs"]
mod tests;
