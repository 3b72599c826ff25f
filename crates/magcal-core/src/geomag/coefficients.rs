//! The IGRF-14 Gauss coefficient table: parsing and time interpolation.
//!
//! The official table (`data/igrf14coeffs.txt`, embedded in the binary) holds the Schmidt
//! quasi-normalised coefficients gₙᵐ, hₙᵐ (nT) at the 26 epochs 1900.0, 1905.0, ..., 2025.0,
//! and the secular variation (nT/yr) valid from 2025.0 to 2030.0. It is parsed once into a
//! [`CoefficientTable`], and turned into 26 linear pieces (start year, value, slope per year):
//! one per 5-year interval, the last one extrapolating from 2025.0 with the SV. A
//! [`CoefficientSet`] is the model at one decimal year: 208 multiply-adds from its piece
//! (`docs/architecture.md#igrf-time`).
//!
//! Coefficients are stored in triangles indexed by [`tri_index`]: degree n = 1..=13, order
//! m = 0..=n, 104 entries; hₙ⁰ is stored as 0.

use std::fmt;

/// Maximum degree of the IGRF-14 series.
pub const MAX_DEGREE: usize = 13;
/// Number of (n, m) pairs with 1 ≤ n ≤ 13, 0 ≤ m ≤ n.
pub const TRIANGLE_LEN: usize = MAX_DEGREE * (MAX_DEGREE + 3) / 2;
/// Number of main-field epochs in the table (1900.0 to 2025.0).
pub const EPOCH_COUNT: usize = 26;
/// First main-field epoch, decimal year.
pub const FIRST_EPOCH_YEAR: f64 = 1900.0;
/// Spacing of the main-field epochs, years.
pub const EPOCH_STEP_YEARS: f64 = 5.0;
/// Last main-field epoch, decimal year; the secular variation applies from here on.
pub const LAST_EPOCH_YEAR: f64 = 2025.0;
/// End of the model's validity (inclusive), decimal year.
pub const VALID_TO_YEAR: f64 = 2030.0;

/// Number of data rows in the table: 104 g rows and 91 h rows.
const ROW_COUNT: usize = TRIANGLE_LEN + TRIANGLE_LEN - MAX_DEGREE;

/// Index of (n, m) in a coefficient triangle; valid for 1 ≤ n ≤ 13, 0 ≤ m ≤ n.
#[inline]
pub const fn tri_index(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m - 1
}

/// Gauss coefficients of one model state, in triangles indexed by [`tri_index`].
#[derive(Debug, Clone, PartialEq)]
pub struct GaussTriangle {
    /// gₙᵐ (cosine terms), nT (or nT/yr for a secular variation).
    pub g: [f64; TRIANGLE_LEN],
    /// hₙᵐ (sine terms), nT (or nT/yr); hₙ⁰ = 0.
    pub h: [f64; TRIANGLE_LEN],
}

impl GaussTriangle {
    const ZERO: Self = Self {
        g: [0.0; TRIANGLE_LEN],
        h: [0.0; TRIANGLE_LEN],
    };
}

/// A malformed coefficient table, with the 1-based line number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct CoefficientError {
    /// 1-based line number (0 when the problem concerns the table as a whole).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CoefficientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "IGRF coefficient table: {}", self.message)
        } else {
            write!(
                f,
                "IGRF coefficient table, line {}: {}",
                self.line, self.message
            )
        }
    }
}

fn err(line: usize, message: impl Into<String>) -> CoefficientError {
    CoefficientError {
        line,
        message: message.into(),
    }
}

/// The parsed IGRF coefficient table: 26 main-field epochs and the secular variation.
#[derive(Debug, Clone, PartialEq)]
pub struct CoefficientTable {
    /// Main field at 1900.0, 1905.0, ..., 2025.0, nT.
    pub epochs: Vec<GaussTriangle>,
    /// Secular variation from 2025.0 to 2030.0, nT/yr.
    pub secular_variation: GaussTriangle,
}

impl CoefficientTable {
    /// Parses a table in the `igrfNNcoeffs.txt` layout with exactly the IGRF-14 columns:
    /// `g/h n m 1900.0 ... 2025.0 2025-30`, 195 rows, each (g|h, n, m) exactly once.
    pub fn parse(text: &str) -> Result<Self, CoefficientError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (type_line, types) = lines.next().ok_or_else(|| err(0, "no column-type line"))?;
        if !types.starts_with("c/s") {
            return Err(err(
                type_line,
                "expected the column-type line `c/s deg ord ...`",
            ));
        }
        let (names_line, names) = lines.next().ok_or_else(|| err(0, "no column-name line"))?;
        check_column_names(names_line, names)?;

        let mut epochs = vec![GaussTriangle::ZERO; EPOCH_COUNT];
        let mut sv = GaussTriangle::ZERO;
        let mut seen_g = [false; TRIANGLE_LEN];
        let mut seen_h = [false; TRIANGLE_LEN];
        let mut rows = 0;
        for (line, row) in lines {
            let fields: Vec<&str> = row.split_whitespace().collect();
            if fields.len() != 3 + EPOCH_COUNT + 1 {
                return Err(err(
                    line,
                    format!(
                        "expected {} fields, found {}",
                        3 + EPOCH_COUNT + 1,
                        fields.len()
                    ),
                ));
            }
            let is_g = match fields[0] {
                "g" => true,
                "h" => false,
                other => return Err(err(line, format!("type {other:?} is neither g nor h"))),
            };
            let n: usize = fields[1]
                .parse()
                .map_err(|_| err(line, format!("degree {:?} is not an integer", fields[1])))?;
            let m: usize = fields[2]
                .parse()
                .map_err(|_| err(line, format!("order {:?} is not an integer", fields[2])))?;
            if !(1..=MAX_DEGREE).contains(&n) || m > n || (!is_g && m == 0) {
                return Err(err(
                    line,
                    format!("no coefficient {}({n},{m}) in IGRF-14", fields[0]),
                ));
            }
            let k = tri_index(n, m);
            let seen = if is_g { &mut seen_g[k] } else { &mut seen_h[k] };
            if std::mem::replace(seen, true) {
                return Err(err(
                    line,
                    format!("coefficient {}({n},{m}) appears twice", fields[0]),
                ));
            }
            for (column, text) in fields[3..].iter().enumerate() {
                let value: f64 = text
                    .parse()
                    .ok()
                    .filter(|v: &f64| v.is_finite())
                    .ok_or_else(|| {
                        err(
                            line,
                            format!("value {text:?} in column {} is not a number", column + 4),
                        )
                    })?;
                let target = match epochs.get_mut(column) {
                    Some(epoch) => epoch,
                    None => &mut sv,
                };
                if is_g {
                    target.g[k] = value;
                } else {
                    target.h[k] = value;
                }
            }
            rows += 1;
        }
        if rows != ROW_COUNT {
            return Err(err(
                0,
                format!("expected {ROW_COUNT} coefficient rows, found {rows}"),
            ));
        }
        Ok(Self {
            epochs,
            secular_variation: sv,
        })
    }
}

fn check_column_names(line: usize, names: &str) -> Result<(), CoefficientError> {
    let fields: Vec<&str> = names.split_whitespace().collect();
    let expected_len = 3 + EPOCH_COUNT + 1;
    if fields.len() != expected_len || fields[..3] != ["g/h", "n", "m"] {
        return Err(err(
            line,
            format!(
                "expected the column names `g/h n m 1900.0 ... 2025.0 2025-30` ({expected_len} columns)"
            ),
        ));
    }
    for (i, name) in fields[3..3 + EPOCH_COUNT].iter().enumerate() {
        let expected = FIRST_EPOCH_YEAR + EPOCH_STEP_YEARS * i as f64;
        if name.parse::<f64>().ok() != Some(expected) {
            return Err(err(
                line,
                format!("column {} is {name:?}, expected epoch {expected:.1}", i + 4),
            ));
        }
    }
    if fields[expected_len - 1] != "2025-30" {
        return Err(err(
            line,
            format!(
                "last column is {:?}, expected the secular variation `2025-30`",
                fields[expected_len - 1]
            ),
        ));
    }
    Ok(())
}

/// One linear piece of the coefficients in time: value at `start_year` and slope per year.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Piece {
    /// Start of the piece, decimal year.
    pub start_year: f64,
    /// Coefficients at `start_year`, nT.
    pub value: GaussTriangle,
    /// Rate of change, nT/yr.
    pub slope: GaussTriangle,
}

/// The 26 linear pieces: [1900, 1905), ..., [2020, 2025), and [2025, 2030] with the SV.
pub(crate) fn pieces(table: &CoefficientTable) -> Vec<Piece> {
    let mut out = Vec::with_capacity(EPOCH_COUNT);
    for (i, start) in table.epochs.iter().enumerate() {
        let slope = match table.epochs.get(i + 1) {
            Some(end) => GaussTriangle {
                g: std::array::from_fn(|k| (end.g[k] - start.g[k]) / EPOCH_STEP_YEARS),
                h: std::array::from_fn(|k| (end.h[k] - start.h[k]) / EPOCH_STEP_YEARS),
            },
            None => table.secular_variation.clone(),
        };
        out.push(Piece {
            start_year: FIRST_EPOCH_YEAR + EPOCH_STEP_YEARS * i as f64,
            value: start.clone(),
            slope,
        });
    }
    out
}

/// Index of the piece that holds `decimal_year`; the caller has checked the validity range.
#[inline]
pub(crate) fn piece_index(decimal_year: f64) -> usize {
    let k = ((decimal_year - FIRST_EPOCH_YEAR) / EPOCH_STEP_YEARS).floor();
    // In range by the caller's check; the clamp keeps 2030.0 in the SV piece.
    (k.max(0.0) as usize).min(EPOCH_COUNT - 1)
}

/// The model coefficients at one decimal year, ready for synthesis.
#[derive(Debug, Clone, PartialEq)]
pub struct CoefficientSet {
    pub(crate) decimal_year: f64,
    pub(crate) gauss: GaussTriangle,
}

impl CoefficientSet {
    /// Interpolates (or extrapolates with the SV) `piece` to `decimal_year`.
    #[inline]
    pub(crate) fn from_piece(piece: &Piece, decimal_year: f64) -> Self {
        let dt = decimal_year - piece.start_year;
        let mut gauss = GaussTriangle::ZERO;
        for k in 0..TRIANGLE_LEN {
            gauss.g[k] = piece.value.g[k] + dt * piece.slope.g[k];
            gauss.h[k] = piece.value.h[k] + dt * piece.slope.h[k];
        }
        Self {
            decimal_year,
            gauss,
        }
    }

    /// The decimal year these coefficients belong to.
    pub fn decimal_year(&self) -> f64 {
        self.decimal_year
    }

    /// The interpolated Gauss coefficients, nT.
    pub fn gauss(&self) -> &GaussTriangle {
        &self.gauss
    }

    /// gₙᵐ in nT, or `None` outside 1 ≤ n ≤ 13, 0 ≤ m ≤ n.
    pub fn g_nt(&self, n: usize, m: usize) -> Option<f64> {
        in_triangle(n, m).then(|| self.gauss.g[tri_index(n, m)])
    }

    /// hₙᵐ in nT (0 for m = 0), or `None` outside 1 ≤ n ≤ 13, 0 ≤ m ≤ n.
    pub fn h_nt(&self, n: usize, m: usize) -> Option<f64> {
        in_triangle(n, m).then(|| self.gauss.h[tri_index(n, m)])
    }
}

fn in_triangle(n: usize, m: usize) -> bool {
    (1..=MAX_DEGREE).contains(&n) && m <= n
}

#[cfg(test)]
mod tests {
    use super::*;

    const TABLE: &str = include_str!("../../data/igrf14coeffs.txt");

    #[test]
    fn the_embedded_table_is_igrf14() {
        let t = CoefficientTable::parse(TABLE).unwrap();
        assert_eq!(t.epochs.len(), EPOCH_COUNT);
        let k10 = tri_index(1, 0);
        assert_eq!(t.epochs[0].g[k10], -31543.0);
        assert_eq!(t.epochs[25].g[k10], -29350.0);
        assert_eq!(t.secular_variation.g[k10], 12.6);
        let k = tri_index(13, 13);
        assert_eq!((t.epochs[25].g[k], t.epochs[25].h[k]), (-0.4, -0.5));
        // Degree 11..13 is zero up to 1995, SV is zero above degree 8.
        assert_eq!(t.epochs[19].g[tri_index(11, 0)], 0.0);
        assert_ne!(t.epochs[20].g[tri_index(11, 0)], 0.0);
        assert_eq!(t.secular_variation.g[tri_index(9, 0)], 0.0);
        assert_eq!(t.epochs[25].h[tri_index(5, 0)], 0.0);
    }

    #[test]
    fn pieces_interpolate_linearly() {
        let t = CoefficientTable::parse(TABLE).unwrap();
        let p = pieces(&t);
        assert_eq!(piece_index(1900.0), 0);
        assert_eq!(piece_index(2024.999), 24);
        assert_eq!(piece_index(2025.0), 25);
        assert_eq!(piece_index(2030.0), 25);
        let k = tri_index(1, 0);
        let mid = CoefficientSet::from_piece(&p[piece_index(2022.5)], 2022.5);
        let expected = 0.5 * (t.epochs[24].g[k] + t.epochs[25].g[k]);
        assert!((mid.g_nt(1, 0).unwrap() - expected).abs() < 1e-9);
        let end = CoefficientSet::from_piece(&p[25], 2030.0);
        assert!((end.g_nt(1, 0).unwrap() - (-29350.0 + 5.0 * 12.6)).abs() < 1e-9);
        assert_eq!(end.g_nt(14, 0), None);
        assert_eq!(end.h_nt(3, 4), None);
    }

    #[test]
    fn malformed_tables_name_the_line() {
        let e = CoefficientTable::parse("").unwrap_err();
        assert_eq!(e.line, 0);
        let lines: Vec<&str> = TABLE.lines().collect();
        let replace = |index: usize, with: &str| {
            let mut l = lines.clone();
            l[index] = with;
            l.join("\n")
        };
        let bad_value = lines[10].replacen("-", "x", 1);
        let e = CoefficientTable::parse(&replace(10, &bad_value)).unwrap_err();
        assert_eq!(e.line, 11, "{e}");
        let e = CoefficientTable::parse(&replace(10, lines[9])).unwrap_err();
        assert!(e.to_string().contains("appears twice"), "{e}");
        let e = CoefficientTable::parse(&replace(3, "g/h n m 1900.0")).unwrap_err();
        assert_eq!(e.line, 4);
        let truncated = lines[..100].join("\n");
        assert!(CoefficientTable::parse(&truncated).is_err());
        let e = CoefficientTable::parse(&replace(4, "h  1  0 0")).unwrap_err();
        assert_eq!(e.line, 5);
    }
}
