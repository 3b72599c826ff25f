//! A strict reader for headed CSV tables of numbers and times.
//!
//! Every CSV input of magcal (calibration samples, field points, times, state vectors,
//! telemetry) is a header line followed by comma-separated records. This module does the part
//! they share: it finds columns by name, splits records, parses cells, and reports every
//! problem with the 1-based line number and the column name, so a user can find the cell.
//!
//! Rules: fields are trimmed; blank lines and lines starting with `#` are skipped; quoting is
//! not supported (a quoted number is reported as not a number); a record must have exactly as
//! many fields as the header. Column names match case-sensitively after trimming. A line may be
//! at most [`MAX_LINE_BYTES`] long.

#![warn(clippy::string_slice, clippy::indexing_slicing)]

use std::collections::HashSet;
use std::fmt;

use crate::time::Epoch;

/// The longest line accepted, bytes (64 KiB): far beyond any real header or record, and a bound
/// on the memory one line can take while it is split.
pub const MAX_LINE_BYTES: usize = 64 << 10;

/// A problem in a CSV input, with its 1-based line number and, where known, the column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct CsvError {
    /// 1-based line number (0 when the input has no lines at all).
    pub line: usize,
    /// The column name, when the problem is in one cell or a missing column.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.column, self.line) {
            (Some(c), 0) => write!(f, "column {c:?}: {}", self.message),
            (Some(c), line) => write!(f, "line {line}, column {c:?}: {}", self.message),
            (None, 0) => f.write_str(&self.message),
            (None, line) => write!(f, "line {line}: {}", self.message),
        }
    }
}

impl CsvError {
    /// An error about a whole line.
    pub fn at_line(line: usize, message: impl Into<String>) -> Self {
        Self {
            line,
            column: None,
            message: message.into(),
        }
    }

    /// An error about one cell.
    pub fn at_cell(line: usize, column: &str, message: impl Into<String>) -> Self {
        Self {
            line,
            column: Some(column.to_string()),
            message: message.into(),
        }
    }
}

/// The header of a table: column names in order.
#[derive(Debug, Clone)]
pub struct Header {
    names: Vec<String>,
    line: usize,
}

impl Header {
    /// Parses a header line (`line` is its 1-based number, used in errors).
    ///
    /// Duplicate names are found in one pass (a hash set), so a long header costs linear time.
    pub fn parse(text: &str, line: usize) -> Result<Self, CsvError> {
        check_line_length(text, line)?;
        let names: Vec<String> = text.split(',').map(|s| s.trim().to_string()).collect();
        if names.iter().any(|n| n.is_empty()) {
            return Err(CsvError::at_line(line, "header has an empty column name"));
        }
        let mut seen = HashSet::with_capacity(names.len());
        if let Some(n) = names.iter().find(|n| !seen.insert(n.as_str())) {
            return Err(CsvError::at_cell(
                line,
                n,
                "column appears twice in the header",
            ));
        }
        Ok(Self { names, line })
    }

    /// Column names in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Index of a column, if present.
    pub fn position(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Index of a column that must be present.
    pub fn require(&self, name: &str) -> Result<usize, CsvError> {
        self.position(name).ok_or_else(|| {
            CsvError::at_cell(
                self.line,
                name,
                format!(
                    "required column is missing (header has: {})",
                    self.names.join(",")
                ),
            )
        })
    }

    /// Splits one record and checks its field count.
    pub fn record<'a>(&'a self, text: &'a str, line: usize) -> Result<Record<'a>, CsvError> {
        check_line_length(text, line)?;
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if fields.len() != self.names.len() {
            return Err(CsvError::at_line(
                line,
                format!(
                    "expected {} fields, found {}",
                    self.names.len(),
                    fields.len()
                ),
            ));
        }
        Ok(Record {
            header: self,
            fields,
            line,
        })
    }
}

/// One record (data line) of a table.
#[derive(Debug)]
pub struct Record<'a> {
    header: &'a Header,
    fields: Vec<&'a str>,
    line: usize,
}

impl<'a> Record<'a> {
    /// 1-based line number of the record.
    pub fn line(&self) -> usize {
        self.line
    }

    /// The raw (trimmed) text of column `index` (empty when the header has no such column).
    pub fn text(&self, index: usize) -> &'a str {
        self.fields.get(index).copied().unwrap_or("")
    }

    /// All fields in header order.
    pub fn fields(&self) -> &[&'a str] {
        &self.fields
    }

    /// Column `index` as a finite `f64`; NaN, infinities and non-numbers are errors.
    pub fn finite(&self, index: usize) -> Result<f64, CsvError> {
        let (text, name) = self.cell(index)?;
        let value: f64 = text
            .parse()
            .map_err(|_| CsvError::at_cell(self.line, name, format!("{text:?} is not a number")))?;
        if !value.is_finite() {
            return Err(CsvError::at_cell(
                self.line,
                name,
                format!("{text:?} is not finite"),
            ));
        }
        Ok(value)
    }

    /// Column `index` as an RFC 3339 UTC instant.
    pub fn epoch(&self, index: usize) -> Result<Epoch, CsvError> {
        let (text, name) = self.cell(index)?;
        Epoch::parse_rfc3339(text).map_err(|e| CsvError::at_cell(self.line, name, e.to_string()))
    }

    /// The text and column name of column `index`; an index the header does not have is an
    /// error naming the line (a caller bug, never a panic).
    fn cell(&self, index: usize) -> Result<(&'a str, &'a str), CsvError> {
        match (self.fields.get(index), self.header.names.get(index)) {
            (Some(text), Some(name)) => Ok((text, name)),
            _ => Err(CsvError::at_line(
                self.line,
                format!("no column {index} in a {}-column table", self.fields.len()),
            )),
        }
    }
}

/// A whole table held as text: the header and an iterator over its records.
#[derive(Debug)]
pub struct Table<'a> {
    header: Header,
    body: Vec<(usize, &'a str)>,
}

impl<'a> Table<'a> {
    /// Reads the header of `text`; records are split lazily by [`Table::records`].
    pub fn parse(text: &'a str) -> Result<Self, CsvError> {
        let mut lines = content_lines(text);
        let Some((header_line, header_text)) = lines.next() else {
            return Err(CsvError::at_line(0, "empty input: expected a header line"));
        };
        let header = Header::parse(header_text, header_line)?;
        Ok(Self {
            header,
            body: lines.collect(),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Number of records (data lines).
    pub fn len(&self) -> usize {
        self.body.len()
    }

    /// Whether the table has no records.
    pub fn is_empty(&self) -> bool {
        self.body.is_empty()
    }

    /// The records in order, each checked for its field count.
    pub fn records(&self) -> impl Iterator<Item = Result<Record<'_>, CsvError>> {
        self.body
            .iter()
            .map(|&(line, text)| self.header.record(text, line))
    }
}

/// Exact powers of ten, `10^k` for `k` in 0..=22 (all exactly representable in `f64`).
const POW10_F64: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The fast path of `str::parse::<f64>` for short plain decimals: an optional sign, digits,
/// optionally a `.` and more digits (at least one digit on each side of the point), at most 19
/// digits in all, no exponent, as ASCII bytes without surrounding whitespace.
///
/// The digits form an integer mantissa `m` and the fraction a power of ten `10^k`. When
/// `m <= 2^53` both are exact in `f64`, so `m / 10^k`, one correctly rounded division, is the
/// correctly rounded value (Clinger's fast path). A longer mantissa (full-precision `f64`
/// output has 17 digits) is divided exactly in integers instead ([`divide_rounded`]). Either
/// way the result is bit for bit what `str::parse` gives. `None` for any other text (then
/// `str::parse` decides).
pub fn parse_short_decimal(text: &[u8]) -> Option<f64> {
    match parse_short_decimal_prefix(text) {
        Some((value, len)) if len == text.len() => Some(value),
        _ => None,
    }
}

/// The short plain decimal (as [`parse_short_decimal`] reads it) that `text` begins with, and
/// its length in bytes: the longest prefix of the form sign, digits, point, digits; `None`
/// when that prefix is not a short plain decimal (no digit, a point without a digit after
/// it, more than 19 digits). A reader of delimited text parses a cell and finds its end in one
/// pass with it: the cell is that number when the byte after the prefix is the delimiter.
pub fn parse_short_decimal_prefix(text: &[u8]) -> Option<(f64, usize)> {
    let (negative, digits) = match text {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        _ => (false, text),
    };
    let sign_len = text.len() - digits.len();
    let mut mantissa: u64 = 0;
    let mut count = 0_usize;
    let mut fraction: Option<usize> = None;
    let mut len = 0;
    for &b in digits {
        let d = b.wrapping_sub(b'0');
        if d <= 9 {
            count += 1;
            if count > 19 {
                return None;
            }
            mantissa = mantissa * 10 + u64::from(d);
        } else if b == b'.' && fraction.is_none() && count > 0 {
            fraction = Some(count);
        } else {
            break;
        }
        len += 1;
    }
    let scale = match fraction {
        None if count > 0 => 0,
        Some(before) if count > before => count - before,
        _ => return None,
    };
    let value = if mantissa <= 1 << 53 {
        mantissa as f64 / *POW10_F64.get(scale)?
    } else {
        divide_rounded(mantissa, scale)?
    };
    Some((if negative { -value } else { value }, sign_len + len))
}

/// `m / 10^scale` correctly rounded to `f64` (ties to even), for `2^53 < m < 2^64` and
/// `scale <= 19`, by integer division: with a shift `s` chosen so that the quotient
/// `q = floor(m·2^s / 10^scale)` has exactly 54 bits, the top 53 bits of `q` are the
/// significand, its last bit and the remainder decide the rounding, and the value is the
/// significand times `2^(1−s)` (exact). `None` outside that domain.
fn divide_rounded(m: u64, scale: usize) -> Option<f64> {
    if m <= 1 << 53 || scale > 19 {
        return None;
    }
    let m = u128::from(m);
    let divisor = 10_u128.pow(u32::try_from(scale).ok()?);
    let log2 = |x: u128| 127 - i32::try_from(x.leading_zeros()).unwrap_or(127);
    // m / divisor lies in [2^(e−1), 2^(e+1)) for e = log2(m) − log2(divisor).
    let mut shift = 53 - (log2(m) - log2(divisor));
    let quotient = |shift: i32| -> Option<(u128, bool)> {
        let (numerator, denominator) = if shift >= 0 {
            (m.checked_shl(shift.unsigned_abs())?, divisor)
        } else {
            (m, divisor.checked_shl(shift.unsigned_abs())?)
        };
        Some((numerator / denominator, numerator % denominator != 0))
    };
    let (mut q, mut inexact) = quotient(shift)?;
    if q < 1 << 53 {
        shift += 1;
        (q, inexact) = quotient(shift)?;
    }
    if !(1 << 53..1 << 54).contains(&q) {
        return None;
    }
    let mut significand = q >> 1;
    if q & 1 == 1 && (inexact || significand & 1 == 1) {
        significand += 1;
    }
    // 2^(1−s) is a normal power of two here: m/10^scale lies in (9·10^−4, 2^64).
    let exponent = u64::try_from(1023 + 1 - shift).ok()?;
    let scale_factor = f64::from_bits(exponent << 52);
    // `significand` <= 2^53 is exact in f64, and the product by a power of two is exact.
    Some(significand as f64 * scale_factor)
}

/// Whether `b` is an ASCII character that `str::trim` removes (Unicode `White_Space`).
pub fn is_trimmed_ascii(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\x0B' | b'\x0C' | b'\r')
}

/// `text` without the leading and trailing bytes [`is_trimmed_ascii`] names: `str::trim` for
/// ASCII text.
pub fn trim_ascii_cell(text: &[u8]) -> &[u8] {
    let start = text.iter().position(|&b| !is_trimmed_ascii(b));
    let Some(start) = start else { return &[] };
    let end = text
        .iter()
        .rposition(|&b| !is_trimmed_ascii(b))
        .map_or(start, |e| e + 1);
    text.get(start..end).unwrap_or_default()
}

/// An error naming `line` when `text` is longer than [`MAX_LINE_BYTES`].
pub fn check_line_length(text: &str, line: usize) -> Result<(), CsvError> {
    if text.len() > MAX_LINE_BYTES {
        return Err(CsvError::at_line(
            line,
            format!(
                "line is {} bytes long, more than the limit of {MAX_LINE_BYTES} bytes",
                text.len()
            ),
        ));
    }
    Ok(())
}

/// Non-blank, non-comment lines of `text` with their 1-based numbers; `\r\n` is accepted.
pub fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n').enumerate().filter_map(|(i, raw)| {
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        let t = line.trim();
        (!t.is_empty() && !t.starts_with('#')).then_some((i + 1, line))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_columns_by_name() {
        let t = Table::parse("# comment\ntime, a ,b\r\n\n2026-01-01T00:00:00Z,1.5,-2e3\n").unwrap();
        let a = t.header().require("a").unwrap();
        let rec = t.records().next().unwrap().unwrap();
        assert_eq!(rec.line(), 4);
        assert_eq!(rec.finite(a).unwrap(), 1.5);
        assert_eq!(rec.epoch(0).unwrap().unix_ns(), 1_767_225_600_000_000_000);
    }

    #[test]
    fn ascii_trimming_is_str_trim() {
        for b in 0_u8..128 {
            assert_eq!(
                is_trimmed_ascii(b),
                char::from(b).is_whitespace(),
                "byte {b}"
            );
        }
        for text in ["", " ", " a ", "\t1,2\x0B", "ab", " \x0Cx y\r"] {
            assert_eq!(
                trim_ascii_cell(text.as_bytes()),
                text.trim().as_bytes(),
                "{text:?}"
            );
        }
    }

    #[test]
    fn short_decimals_take_the_fast_path_and_others_do_not() {
        for (text, value) in [("1", 1.0), ("-0.000", -0.0), ("+12.5", 12.5), ("0.1", 0.1)] {
            let fast = parse_short_decimal(text.as_bytes()).unwrap();
            assert_eq!(fast.to_bits(), f64::to_bits(value), "{text}");
        }
        for text in [
            "",
            "-",
            ".5",
            "5.",
            "1e3",
            "1.2.3",
            "nan",
            "inf",
            "12345678901234567890",
        ] {
            assert_eq!(parse_short_decimal(text.as_bytes()), None, "{text}");
        }
    }

    #[test]
    fn long_mantissas_are_divided_exactly_as_str_parse_rounds() {
        // Ties to even at 2^53 + 1 and 2^53 + 3, a 19-digit mantissa, values below 1 (a leading
        // zero counts as a digit).
        for text in [
            "9007199254740993",
            "9007199254740995",
            "-9007199254740993.0",
            "9999999999999999999",
            "0.09007199254740993",
            "0.999999999999999999",
            "25552.678146994378",
            "-15256.638663940797",
        ] {
            let fast = parse_short_decimal(text.as_bytes()).unwrap();
            let std: f64 = text.parse().unwrap();
            assert_eq!(fast.to_bits(), std.to_bits(), "{text}");
        }
        // Shortest round-trip output (up to 17 digits) of many values over many magnitudes.
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        for _ in 0..200_000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let unit = (state >> 11) as f64 / (1_u64 << 53) as f64;
            let value = (unit - 0.5) * 10_f64.powi(i32::try_from(state % 12).unwrap() - 3);
            let text = format!("{value}");
            if text.contains('e') {
                continue;
            }
            if let Some(fast) = parse_short_decimal(text.as_bytes()) {
                assert_eq!(fast.to_bits(), value.to_bits(), "{text}");
            }
        }
    }

    proptest::proptest! {
        /// Bit for bit `str::parse` wherever the fast path answers; and it answers for every
        /// plain decimal of at most 19 digits.
        #[test]
        fn the_short_decimal_fast_path_is_str_parse(
            sign in proptest::sample::select(vec!["", "-", "+"]),
            int in "[0-9]{1,12}",
            frac in proptest::option::of("[0-9]{1,12}"),
        ) {
            let text = match &frac {
                Some(f) => format!("{sign}{int}.{f}"),
                None => format!("{sign}{int}"),
            };
            let std: f64 = text.parse().unwrap();
            let fast = parse_short_decimal(text.as_bytes());
            if let Some(v) = fast {
                proptest::prop_assert_eq!(v.to_bits(), std.to_bits(), "{}", text);
            }
            let digits = int.len() + frac.as_ref().map_or(0, String::len);
            proptest::prop_assert!(digits > 19 || fast.is_some(), "{} declined", text);
        }

        /// Any short ASCII text: the fast path answers only what `str::parse` answers.
        #[test]
        fn the_short_decimal_fast_path_never_disagrees(text in "[-+0-9.eE]{0,24}") {
            if let Some(v) = parse_short_decimal(text.as_bytes()) {
                let std: f64 = text.parse().unwrap();
                proptest::prop_assert_eq!(v.to_bits(), std.to_bits(), "{}", text);
            }
        }

        /// Values written the way `magcal simulate` and the read-back write them.
        #[test]
        fn printed_values_parse_bit_for_bit(v in -1e6_f64..1e6, places in 0_usize..10) {
            let text = format!("{v:.places$}");
            let std: f64 = text.parse().unwrap();
            if let Some(fast) = parse_short_decimal(text.as_bytes()) {
                proptest::prop_assert_eq!(fast.to_bits(), std.to_bits(), "{}", text);
            }
        }
    }

    #[test]
    fn errors_name_line_and_column() {
        let t = Table::parse("a,b\n1,2\n3,x\n4,nan\n5\n").unwrap();
        let recs: Vec<_> = t.records().collect();
        let r2 = recs[1].as_ref().unwrap();
        let e = r2.finite(1).unwrap_err();
        assert_eq!(e.to_string(), "line 3, column \"b\": \"x\" is not a number");
        let e = recs[2].as_ref().unwrap().finite(1).unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (4, Some("b")));
        assert!(
            recs[3]
                .as_ref()
                .unwrap_err()
                .to_string()
                .starts_with("line 5:")
        );
        let e = t.header().require("c").unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (1, Some("c")));
        assert!(Table::parse("").is_err());
        assert!(Table::parse("a,a\n").is_err());
    }
}
