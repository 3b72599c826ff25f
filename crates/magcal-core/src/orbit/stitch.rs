//! Several ephemerides of one satellite over one window: which one serves each instant.
//!
//! Flight dynamics deliver a new OEM or TLE every day, each overlapping the last, so a
//! 24-hour window usually spans two or three files. Given the usable coverage of each
//! candidate in priority order (the newest upload first) and the sorted sample instants,
//! [`assign`] gives every instant to the first candidate that covers it, as runs of
//! consecutive instants, or names the first gap that no candidate covers by its start and end.
//!
//! Coverage comes from [`Ephemeris::coverage`](super::Ephemeris::coverage): the usable
//! intervals of tabulated states (gaps between segments are not covered) and, for element
//! sets, a maximum age on either side of each set's epoch. Pure: no I/O.

use std::ops::Range;

use super::Interval;
use crate::time::Epoch;

/// Consecutive instants served by one candidate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Run {
    /// Index of the candidate in the priority list.
    pub candidate: usize,
    /// Indices of the instants it serves.
    pub instants: Range<usize>,
}

/// Instants that no candidate covers: the first such stretch of the input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "no ephemeris covers the gap from {start} to {end} ({samples} sample instant{} in it, the first at {first_instant}); upload an ephemeris covering it",
    if *samples == 1 { "" } else { "s" }
)]
pub struct Gap {
    /// The last covered instant before the gap, or the first uncovered instant when nothing
    /// before it is covered.
    pub start: Epoch,
    /// The first covered instant after the gap, or the last uncovered instant of the stretch
    /// when nothing after it is covered.
    pub end: Epoch,
    /// The first uncovered instant.
    pub first_instant: Epoch,
    /// Uncovered instants between `start` and `end`.
    pub samples: usize,
}

/// Whether `coverage` (sorted, disjoint, closed intervals) contains `t`, moving `cursor`
/// forward (the instants are visited in increasing order).
fn covers(coverage: &[Interval], cursor: &mut usize, t: Epoch) -> bool {
    while coverage.get(*cursor).is_some_and(|i| i.end < t) {
        *cursor += 1;
    }
    coverage.get(*cursor).is_some_and(|i| i.start <= t)
}

/// Gives each of the sorted `instants` to the first of `coverages` (in priority order) that
/// covers it. Each coverage is a sorted list of disjoint closed intervals.
pub fn assign(coverages: &[Vec<Interval>], instants: &[Epoch]) -> Result<Vec<Run>, Gap> {
    let mut cursors = vec![0usize; coverages.len()];
    let mut runs: Vec<Run> = Vec::new();
    for (k, &t) in instants.iter().enumerate() {
        let found = coverages
            .iter()
            .zip(cursors.iter_mut())
            .position(|(coverage, cursor)| covers(coverage, cursor, t));
        let Some(candidate) = found else {
            return Err(gap_at(coverages, instants, k));
        };
        match runs.last_mut() {
            Some(run) if run.candidate == candidate && run.instants.end == k => {
                run.instants.end = k + 1
            }
            _ => runs.push(Run {
                candidate,
                instants: k..k + 1,
            }),
        }
    }
    Ok(runs)
}

/// The gap around the uncovered instant `instants[k]`.
fn gap_at(coverages: &[Vec<Interval>], instants: &[Epoch], k: usize) -> Gap {
    let t = instants[k];
    let all = coverages.iter().flatten();
    let before = all.clone().map(|i| i.end).filter(|&e| e < t).max();
    let after = all.map(|i| i.start).filter(|&s| s > t).min();
    let inside = |u: &Epoch| before.is_none_or(|b| *u > b) && after.is_none_or(|a| *u < a);
    let uncovered: Vec<Epoch> = instants[k..]
        .iter()
        .copied()
        .take_while(|u| inside(u))
        .collect();
    let last = uncovered.last().copied().unwrap_or(t);
    Gap {
        start: before.unwrap_or(t),
        end: after.unwrap_or(last),
        first_instant: t,
        samples: uncovered.len(),
    }
}

/// The union of sorted closed intervals (overlapping or touching ones merged).
pub fn merge(mut intervals: Vec<Interval>) -> Vec<Interval> {
    intervals.sort_by_key(|i| (i.start, i.end));
    let mut out: Vec<Interval> = Vec::with_capacity(intervals.len());
    for i in intervals {
        match out.last_mut() {
            Some(last) if i.start <= last.end => last.end = last.end.max(i.end),
            _ => out.push(i),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(minutes: i64) -> Epoch {
        Epoch::from_unix_ns(1_800_000_000_000_000_000 + minutes * 60_000_000_000)
    }

    fn span(a: i64, b: i64) -> Interval {
        Interval {
            start: at(a),
            end: at(b),
        }
    }

    fn instants(a: i64, b: i64) -> Vec<Epoch> {
        (a..=b).map(at).collect()
    }

    #[test]
    fn newest_covering_candidate_serves_each_instant() {
        // Priority: [30, 90] (newest), then [0, 60], then [50, 120].
        let coverages = vec![vec![span(30, 90)], vec![span(0, 60)], vec![span(50, 120)]];
        let runs = assign(&coverages, &instants(0, 120)).unwrap();
        assert_eq!(
            runs,
            vec![
                Run {
                    candidate: 1,
                    instants: 0..30
                },
                Run {
                    candidate: 0,
                    instants: 30..91
                },
                Run {
                    candidate: 2,
                    instants: 91..121
                },
            ]
        );
    }

    #[test]
    fn a_gap_between_files_is_named_by_its_ends() {
        let coverages = vec![vec![span(0, 50)], vec![span(60, 120)]];
        let err = assign(&coverages, &instants(0, 120)).unwrap_err();
        assert_eq!(err.start, at(50));
        assert_eq!(err.end, at(60));
        assert_eq!(err.first_instant, at(51));
        assert_eq!(err.samples, 9);
        let message = err.to_string();
        assert!(
            message.contains(&format!("gap from {} to {}", at(50), at(60))),
            "{message}"
        );
    }

    #[test]
    fn a_gap_inside_one_file_is_not_covered() {
        // One OEM with two segments; another file covers the hole.
        let coverages = vec![vec![span(0, 40), span(70, 120)]];
        let err = assign(&coverages, &instants(0, 120)).unwrap_err();
        assert_eq!((err.start, err.end), (at(40), at(70)));
        let filled = vec![coverages[0].clone(), vec![span(35, 75)]];
        let runs = assign(&filled, &instants(0, 120)).unwrap();
        assert_eq!(runs.len(), 3);
        assert_eq!(runs[1].candidate, 1);
        assert_eq!(runs[1].instants, 41..70);
    }

    #[test]
    fn uncovered_ends_of_the_window_are_gaps() {
        let coverages = vec![vec![span(10, 100)]];
        let early = assign(&coverages, &instants(0, 100)).unwrap_err();
        assert_eq!((early.start, early.end, early.samples), (at(0), at(10), 10));
        let late = assign(&coverages, &instants(10, 130)).unwrap_err();
        assert_eq!((late.start, late.end, late.samples), (at(100), at(130), 30));
        let none = assign(&[], &instants(0, 3)).unwrap_err();
        assert_eq!((none.start, none.end, none.samples), (at(0), at(3), 4));
    }

    #[test]
    fn merge_joins_overlapping_and_touching_intervals() {
        let merged = merge(vec![span(50, 60), span(0, 10), span(10, 20), span(15, 30)]);
        assert_eq!(merged, vec![span(0, 30), span(50, 60)]);
    }
}
