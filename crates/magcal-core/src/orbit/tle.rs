//! Two-line and three-line element sets, propagated with SGP4 (satkit) in TEME.
//!
//! Input: one or more element sets of one satellite, each two data lines of 69 characters
//! (`1 …`, `2 …`), optionally preceded by a name line (three-line form, `0 NAME` or `NAME`).
//! Both checksums (column 69, mod-10 sum of the digits with `-` counting 1) are verified, and
//! the catalogue numbers of the two lines must match. Blank lines are ignored.
//!
//! Propagation is satkit's SGP4 (Vallado's code: WGS-72 constants, AFSPC mode, the mode the
//! published element sets are fitted in). The time since the element epoch is the elapsed SI
//! time, leap seconds included. With several element sets, each instant is propagated from
//! the set whose epoch is nearest.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use satkit::sgp4::{SGP4Error, sgp4};
use satkit::{Instant, TLE};

use super::OrbitError;
use crate::time::Epoch;

/// An SGP4 state in TEME.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemeState {
    /// Position, km, TEME.
    pub position_km: [f64; 3],
    /// Velocity, km/s, TEME.
    pub velocity_km_s: [f64; 3],
}

/// One parsed element set.
#[derive(Debug, Clone)]
pub struct ElementSet {
    /// The name line of a three-line set (without a leading `0 `).
    pub name: Option<String>,
    /// Line number of the set's first line (name or line 1).
    pub line: usize,
    /// NORAD catalogue number.
    pub satellite_number: i32,
    /// Element epoch (UTC).
    pub epoch: Epoch,
    tle: TLE,
}

/// The mod-10 TLE checksum of the first 68 characters.
fn checksum(line: &str) -> u32 {
    line.bytes()
        .take(68)
        .map(|b| match b {
            b'0'..=b'9' => u32::from(b - b'0'),
            b'-' => 1,
            _ => 0,
        })
        .sum::<u32>()
        % 10
}

/// Checks the length, the leading line number and the checksum of a data line.
fn check_data_line(line: &str, n: usize, which: u8) -> Result<(), OrbitError> {
    let key = format!("TLE line {which}");
    if !line.is_ascii() {
        return Err(OrbitError::parse(n, Some(&key), "not ASCII"));
    }
    if line.len() != 69 {
        return Err(OrbitError::parse(
            n,
            Some(&key),
            format!(
                "a TLE data line has 69 characters, this one has {}",
                line.len()
            ),
        ));
    }
    let found = line.as_bytes().get(68).copied().unwrap_or(b' ');
    let expected = checksum(line);
    if !found.is_ascii_digit() || u32::from(found - b'0') != expected {
        return Err(OrbitError::parse(
            n,
            Some(&format!("{key} checksum")),
            format!(
                "column 69 is {:?} but the checksum of the line is {expected}",
                char::from(found)
            ),
        ));
    }
    Ok(())
}

fn is_line(line: &str, which: char) -> bool {
    let mut chars = line.chars();
    chars.next() == Some(which) && chars.next() == Some(' ')
}

/// Parses element sets of one satellite, sorted by epoch.
pub fn parse(text: &str) -> Result<Vec<ElementSet>, OrbitError> {
    let lines: Vec<(usize, &str)> = text
        .split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l).trim_end()))
        .filter(|(_, l)| !l.trim().is_empty())
        .collect();
    let mut sets = Vec::new();
    let mut i = 0;
    while let Some(&(n0, first)) = lines.get(i) {
        let (name, l1) = if is_line(first, '1') {
            (None, (n0, first))
        } else if is_line(first, '2') {
            return Err(OrbitError::parse(
                n0,
                Some("TLE line 1"),
                "line 2 without a line 1 before it",
            ));
        } else {
            let name = first.trim();
            let name = name.strip_prefix("0 ").unwrap_or(name).trim().to_string();
            i += 1;
            match lines.get(i) {
                Some(&(n, l)) if is_line(l, '1') => (Some(name), (n, l)),
                Some(&(n, _)) => {
                    return Err(OrbitError::parse(
                        n,
                        Some("TLE line 1"),
                        format!("expected line 1 of the element set named at line {n0}"),
                    ));
                }
                None => {
                    return Err(OrbitError::parse(
                        n0,
                        Some("TLE line 1"),
                        "a name line with no element set after it",
                    ));
                }
            }
        };
        let l2 = match lines.get(i + 1) {
            Some(&(n, l)) if is_line(l, '2') => (n, l),
            Some(&(n, _)) => {
                return Err(OrbitError::parse(
                    n,
                    Some("TLE line 2"),
                    format!("expected line 2 after line 1 at line {}", l1.0),
                ));
            }
            None => {
                return Err(OrbitError::parse(
                    l1.0,
                    Some("TLE line 2"),
                    "line 1 without a line 2 after it",
                ));
            }
        };
        check_data_line(l1.1, l1.0, 1)?;
        check_data_line(l2.1, l2.0, 2)?;
        if l1.1.get(2..7) != l2.1.get(2..7) {
            return Err(OrbitError::parse(
                l2.0,
                Some("TLE line 2"),
                "the catalogue number (columns 3-7) differs from line 1",
            ));
        }
        let tle = TLE::load_2line(l1.1, l2.1)
            .map_err(|e| OrbitError::parse(l1.0, Some("TLE"), e.to_string()))?;
        let epoch = Epoch::from_unix_ns(tle.epoch.as_unixtime_microseconds().saturating_mul(1_000));
        sets.push(ElementSet {
            line: name.as_ref().map_or(l1.0, |_| n0),
            name,
            satellite_number: tle.sat_num,
            epoch,
            tle,
        });
        i += 2;
    }
    let Some(first) = sets.first() else {
        return Err(OrbitError::parse(
            0,
            Some("TLE line 1"),
            "empty input: expected a TLE",
        ));
    };
    if let Some(other) = sets
        .iter()
        .find(|s| s.satellite_number != first.satellite_number)
    {
        return Err(OrbitError::parse(
            other.line,
            Some("TLE line 1"),
            format!(
                "satellite {} differs from satellite {} at line {}: a TLE ephemeris is one satellite",
                other.satellite_number, first.satellite_number, first.line
            ),
        ));
    }
    sets.sort_by_key(|s| s.epoch);
    Ok(sets)
}

impl ElementSet {
    /// SGP4 positions (km) and velocities (km/s) in TEME at the UTC instants `times`.
    pub fn propagate_teme(&self, times: &[Epoch]) -> Result<Vec<TemeState>, OrbitError> {
        let instants: Vec<Instant> = times
            .iter()
            .map(|t| Instant::from_unixtime_microseconds(t.unix_ns().div_euclid(1_000)))
            .collect();
        // satkit caches its SGP4 initialisation in the element set: work on a copy so that
        // the ephemeris stays shareable between threads.
        let mut tle = self.tle.clone();
        super::frames::quiet_satkit();
        let state = sgp4(&mut tle, &instants).map_err(|e| OrbitError::Propagation {
            instant: self.epoch,
            reason: e.to_string(),
        })?;
        let mut out = Vec::with_capacity(times.len());
        for (k, &t) in times.iter().enumerate() {
            let code = state
                .errcode
                .get(k)
                .copied()
                .unwrap_or(SGP4Error::SGP4ErrorUnused);
            if code != SGP4Error::SGP4Success {
                return Err(OrbitError::Propagation {
                    instant: t,
                    reason: code.to_string(),
                });
            }
            let p = [state.pos[(0, k)], state.pos[(1, k)], state.pos[(2, k)]].map(|m| m * 1e-3);
            let v = [state.vel[(0, k)], state.vel[(1, k)], state.vel[(2, k)]].map(|m| m * 1e-3);
            out.push(TemeState {
                position_km: p,
                velocity_km_s: v,
            });
        }
        Ok(out)
    }
}

/// TEME positions (km) at `times`, each from the element set with the nearest epoch.
pub(crate) fn propagate_teme_km(
    sets: &[ElementSet],
    times: &[Epoch],
) -> Result<Vec<[f64; 3]>, OrbitError> {
    // Boundaries halfway between consecutive epochs.
    let bounds: Vec<i64> = sets
        .windows(2)
        .filter_map(|w| match w {
            [a, b] => Some(a.epoch.unix_ns() / 2 + b.epoch.unix_ns() / 2),
            _ => None,
        })
        .collect();
    // Instants grouped by the set that serves them, in one pass.
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); sets.len()];
    for (k, t) in times.iter().enumerate() {
        let s = bounds.partition_point(|&b| b <= t.unix_ns());
        if let Some(g) = groups.get_mut(s) {
            g.push(k);
        }
    }
    let mut out = vec![[0.0; 3]; times.len()];
    for (set, idx) in sets.iter().zip(&groups) {
        if idx.is_empty() {
            continue;
        }
        // `idx` holds indices of `times`, and `out` has one slot per time.
        let picked: Vec<Epoch> = idx.iter().filter_map(|&k| times.get(k).copied()).collect();
        for (&k, s) in idx.iter().zip(set.propagate_teme(&picked)?) {
            if let Some(slot) = out.get_mut(k) {
                *slot = s.position_km;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ISS: [&str; 3] = [
        "ISS (ZARYA)",
        "1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
        "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537",
    ];

    #[test]
    fn two_and_three_line_forms() {
        let three = parse(&ISS.join("\n")).unwrap();
        assert_eq!(three.len(), 1);
        assert_eq!(three[0].name.as_deref(), Some("ISS (ZARYA)"));
        assert_eq!(three[0].satellite_number, 25_544);
        assert_eq!(three[0].epoch.to_rfc3339(), "2008-09-20T12:25:40.104192Z");
        let two = parse(&ISS[1..].join("\r\n")).unwrap();
        assert_eq!(two[0].name, None);
        assert_eq!(two[0].line, 1);
    }

    #[test]
    fn checksums_and_structure_are_checked() {
        let bad = ISS[2].replace("563537", "563538");
        let e = parse(&format!("{}\n{bad}", ISS[1])).unwrap_err();
        assert!(e.to_string().contains("line 2, TLE line 2 checksum"), "{e}");
        let e = parse(ISS[1]).unwrap_err();
        assert!(e.to_string().contains("without a line 2"), "{e}");
        let e = parse(ISS[2]).unwrap_err();
        assert!(e.to_string().starts_with("line 1"), "{e}");
        let short = ISS[1].get(..60).unwrap();
        assert!(parse(&format!("{short}\n{}", ISS[2])).is_err());
        assert!(parse("").is_err());
    }
}
