//! Column-major reading of the CSV inputs of the commands: selected number columns and an
//! optional time column of a headed table, with the line number of every row.
//!
//! Two readers give the same result. The fast one cuts the body into pieces of about
//! [`PIECE_BYTES`] at line ends and parses them in parallel (rayon): `memchr` splitting, the
//! short-decimal and fixed-layout time fast paths of the core (`tabular::parse_short_decimal`,
//! `Epoch::parse_rfc3339_fixed_on`, which reads a date once for the rows of its day), `str::parse` for longer numbers. It declines (returns `None`)
//! at the first line that is not plain: a blank or comment line, a cell with surrounding
//! whitespace, a wrong field count, a cell that is not a finite number or a time of the fixed
//! layout. The general reader ([`crate::tabular::Table`]) then reads the whole input, and
//! either accepts it (its rules are wider) or names the line and column of the first problem.

use rayon::prelude::*;

use crate::tabular::{
    CsvError, Header, Table, content_lines, is_trimmed_ascii, parse_short_decimal,
    parse_short_decimal_prefix,
};
use crate::time::Epoch;

/// The size a piece of the body is cut at for the parallel reader, bytes.
pub const PIECE_BYTES: usize = 1 << 20;

/// What to read: number columns (by header index) and an optional time column.
#[derive(Debug, Clone, Copy)]
pub struct Selection<'s> {
    /// Header indices of the number columns, in the order of [`Columns::numbers`].
    pub numbers: &'s [usize],
    /// Header index of the time column (RFC 3339 UTC), if read.
    pub time: Option<usize>,
    /// Keep the text of every row (its line without the line end), for commands that copy it.
    pub keep_rows: bool,
}

/// The columns read, row by row in input order.
#[derive(Debug, Default)]
pub struct Columns<'a> {
    /// `numbers[c][k]`: selected number column `c` at row `k`, finite.
    pub numbers: Vec<Vec<f64>>,
    /// The time of row `k`, when a time column was selected.
    pub times: Vec<Epoch>,
    /// The 1-based line number of row `k`.
    pub lines: Vec<usize>,
    /// The text of row `k`'s line (fields trimmed and joined by `,` when the general reader
    /// read it), when [`Selection::keep_rows`].
    pub rows: Vec<std::borrow::Cow<'a, str>>,
}

impl Columns<'_> {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.lines.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }
}

/// The header of `text` (first content line) and the byte offset where the body starts.
pub fn header(text: &str) -> Result<(Header, usize), CsvError> {
    let Some((line, header_text)) = content_lines(text).next() else {
        return Err(CsvError::at_line(0, "empty input: expected a header line"));
    };
    let header = Header::parse(header_text, line)?;
    let start = header_text.as_ptr() as usize - text.as_ptr() as usize + header_text.len();
    let body = text.get(start..).unwrap_or_default();
    let skip = match body.find('\n') {
        Some(p) => p + 1,
        None => body.len(),
    };
    Ok((header, start + skip))
}

/// Reads the selected columns of the text whose consecutive `segments` (runs of whole lines,
/// the first holding the header `header` with its body at `body_start`; one segment for a
/// file, several for standard input read in blocks, see [`Text`]), by the fast reader when it
/// can and by the general one otherwise.
pub fn read<'a>(
    segments: &[&'a str],
    header: &Header,
    body_start: usize,
    selection: Selection<'_>,
) -> Result<Columns<'a>, CsvError> {
    let first = segments.first().copied().unwrap_or_default();
    let header_line = content_lines(first).next().map_or(1, |(l, _)| l);
    let mut body = Vec::with_capacity(segments.len());
    body.push(first.get(body_start..).unwrap_or_default());
    body.extend(segments.iter().skip(1).copied());
    // The first body line's number: the header line plus the line ends between them.
    let first_line = header_line + 1;
    if let Some(columns) = fast(&body, first_line, header.names().len(), selection) {
        return Ok(columns);
    }
    match segments {
        [one] => general(one, selection),
        _ => general(&segments.concat(), selection),
    }
}

/// Reads the selected columns of a text arriving in blocks of whole lines: `first` holds the
/// header `header` with its body at `body_start`, `rest` yields batches of the following
/// blocks (an item that is an error ends the read with it). Each batch is parsed by the fast
/// reader as it comes (its blocks in parallel), its text handed back (`give_back`) and its
/// rows handed to `consume` (an error from it ends the read), so neither the whole text nor
/// the columns of the whole text are ever held. From the first batch the fast reader declines
/// on, the blocks are kept and read at the end by the general reader (with the header before
/// them and their true line numbers), which accepts them (one last part) or names the line of
/// the first problem. Rows are not kept ([`Selection::keep_rows`] is ignored).
pub fn read_stream<E>(
    first: &str,
    header: &Header,
    body_start: usize,
    rest: impl Iterator<Item = Result<Vec<String>, E>>,
    selection: Selection<'_>,
    mut give_back: impl FnMut(Vec<String>),
    consume: &mut dyn FnMut(Columns<'static>) -> Result<(), Result<CsvError, E>>,
) -> Result<(), Result<CsvError, E>> {
    let selection = Selection {
        keep_rows: false,
        ..selection
    };
    let (header_line, header_text) = content_lines(first).next().unwrap_or((1, ""));
    let fields = header.names().len();
    // The line number of the next block's first line.
    let mut line = header_line + 1;
    // Blocks from the first batch the fast reader declined, and that batch's first line.
    let mut declined: Option<(usize, String)> = None;
    let mut take = |blocks: &[&str], declined: &mut Option<(usize, String)>| {
        if let Some((_, kept)) = declined.as_mut() {
            blocks.iter().for_each(|b| kept.push_str(b));
            return Ok(());
        }
        match fast(blocks, line, fields, selection) {
            // Every line of an accepted batch is a row.
            Some(c) => {
                line += c.len();
                consume(Columns {
                    numbers: c.numbers,
                    times: c.times,
                    lines: c.lines,
                    rows: Vec::new(),
                })
            }
            None => {
                *declined = Some((line, blocks.concat()));
                Ok(())
            }
        }
    };
    take(
        &[first.get(body_start..).unwrap_or_default()],
        &mut declined,
    )?;
    for batch in rest {
        let batch = batch.map_err(Err)?;
        let blocks: Vec<&str> = batch.iter().map(String::as_str).collect();
        let taken = take(&blocks, &mut declined);
        give_back(batch);
        taken?;
    }
    if let Some((from_line, kept)) = declined {
        // The general reader on the header and the kept blocks; its line 2 is `from_line`.
        let text = format!("{header_text}\n{kept}");
        let shift = |l: usize| if l >= 2 { l + from_line - 2 } else { l };
        let mut tail = general(&text, selection).map_err(|mut e| {
            e.line = shift(e.line);
            Ok(e)
        })?;
        for l in &mut tail.lines {
            *l = shift(*l);
        }
        consume(tail)?;
    }
    Ok(())
}

/// The general reader: the table's rules and its errors (its rows are owned, so the result
/// does not borrow `text`).
fn general<'a>(text: &str, selection: Selection<'_>) -> Result<Columns<'a>, CsvError> {
    let table = Table::parse(text)?;
    let mut out = Columns {
        numbers: vec![Vec::with_capacity(table.len()); selection.numbers.len()],
        ..Columns::default()
    };
    for record in table.records() {
        let record = record?;
        for (column, &index) in out.numbers.iter_mut().zip(selection.numbers) {
            column.push(record.finite(index)?);
        }
        if let Some(t) = selection.time {
            out.times.push(record.epoch(t)?);
        }
        out.lines.push(record.line());
        if selection.keep_rows {
            out.rows.push(record.fields().join(",").into());
        }
    }
    Ok(out)
}

/// The output slices one piece of the fast reader fills: its rows of every column.
struct Slots<'o, 'a> {
    count: usize,
    numbers: Vec<&'o mut [f64]>,
    times: &'o mut [Epoch],
    rows: &'o mut [std::borrow::Cow<'a, str>],
}

/// The fast reader; `None` when any line is not plain (then the general reader decides).
///
/// The lines of each piece are counted first, so the columns are allocated once at their
/// size and every piece parses straight into its own rows of them (no per-piece buffers, no
/// copy to join them).
fn fast<'a>(
    body: &[&'a str],
    first_line: usize,
    fields: usize,
    selection: Selection<'_>,
) -> Option<Columns<'a>> {
    // What each field of a line is for: a number column's slot, the time, or nothing.
    let mut roles = vec![Role::Skip; fields];
    for (slot, &index) in selection.numbers.iter().enumerate() {
        let role = roles.get_mut(index)?;
        if *role != Role::Skip {
            return None;
        }
        *role = Role::Number(slot);
    }
    if let Some(t) = selection.time {
        let role = roles.get_mut(t)?;
        if *role != Role::Skip {
            return None;
        }
        *role = Role::Time;
    }
    // Pieces of about PIECE_BYTES, each a run of whole lines of one segment. Only the last
    // segment may end without a line end (every other one ends where a block was cut).
    if body
        .split_last()
        .is_some_and(|(_, rest)| rest.iter().any(|s| !s.is_empty() && !s.ends_with('\n')))
    {
        return None;
    }
    let pieces: Vec<&'a str> = body
        .iter()
        .flat_map(|segment| {
            cut(segment.as_bytes())
                .into_iter()
                .filter_map(|(start, end)| segment.get(start..end))
        })
        .collect();
    let counts: Vec<usize> = pieces
        .par_iter()
        .map(|piece| {
            let bytes = piece.as_bytes();
            let ends = memchr::memchr_iter(b'\n', bytes).count();
            ends + usize::from(bytes.last().is_some_and(|&b| b != b'\n'))
        })
        .collect();
    let rows: usize = counts.iter().sum();
    let mut out = Columns {
        // Each column allocated zeroed on its own (`vec![column; n]` would copy the first).
        numbers: (0..selection.numbers.len())
            .map(|_| vec![0.0; rows])
            .collect(),
        times: if selection.time.is_some() {
            filled(Epoch::from_unix_ns(0), rows)
        } else {
            Vec::new()
        },
        lines: (first_line..first_line + rows).into_par_iter().collect(),
        rows: if selection.keep_rows {
            filled(std::borrow::Cow::Borrowed(""), rows)
        } else {
            Vec::new()
        },
    };
    // Cut every output column at the pieces' row counts.
    let mut slots: Vec<Slots<'_, 'a>> = Vec::with_capacity(pieces.len());
    let mut numbers: Vec<&mut [f64]> = out.numbers.iter_mut().map(Vec::as_mut_slice).collect();
    let mut times: &mut [Epoch] = &mut out.times;
    let mut kept: &mut [std::borrow::Cow<'a, str>] = &mut out.rows;
    for &count in &counts {
        let mut piece_numbers = Vec::with_capacity(numbers.len());
        for column in &mut numbers {
            let (head, tail) = std::mem::take(column).split_at_mut(count);
            piece_numbers.push(head);
            *column = tail;
        }
        let (t, rest) = std::mem::take(&mut times).split_at_mut(if selection.time.is_some() {
            count
        } else {
            0
        });
        times = rest;
        let (r, rest) =
            std::mem::take(&mut kept).split_at_mut(if selection.keep_rows { count } else { 0 });
        kept = rest;
        slots.push(Slots {
            count,
            numbers: piece_numbers,
            times: t,
            rows: r,
        });
    }
    let steps = steps(&roles, selection.keep_rows);
    let parsed = pieces
        .into_par_iter()
        .zip(slots)
        .all(|(text, slots)| parse_piece(text, &steps, fields, selection, slots).is_some());
    parsed.then_some(out)
}

/// `n` copies of `value`, written in parallel: the first touch of a large column's pages
/// (their zeroing by the system) is shared by the threads instead of done on one.
fn filled<T: Clone + Send>(value: T, n: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(n);
    out.par_extend(rayon::iter::repeat_n(value, n));
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Skip,
    Number(usize),
    Time,
}

/// What the fast reader does at a field, or at a run of fields, of each line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Field `index`, read (or, unselected, checked) on its own.
    Field { index: usize, role: Role },
    /// `count` consecutive unselected fields after the first, only counted: when rows are not
    /// kept their text does not matter (the general reader ignores them too). `to_end`: they
    /// end the line.
    Skip { count: usize, to_end: bool },
}

/// The steps of a line whose fields have `roles`.
fn steps(roles: &[Role], keep_rows: bool) -> Vec<Step> {
    let mut out = Vec::with_capacity(roles.len());
    let mut run = 0;
    for (index, &role) in roles.iter().enumerate() {
        if role == Role::Skip && index > 0 && !keep_rows {
            run += 1;
            continue;
        }
        if run > 0 {
            out.push(Step::Skip {
                count: run,
                to_end: false,
            });
            run = 0;
        }
        out.push(Step::Field { index, role });
    }
    if run > 0 {
        out.push(Step::Skip {
            count: run,
            to_end: true,
        });
    }
    out
}

/// The offset just after the `m`-th comma (`m` ≥ 1) of `bytes`, read eight bytes at a time;
/// `None` when there are fewer.
fn after_commas(bytes: &[u8], m: usize) -> Option<usize> {
    const ONES: u64 = 0x0101_0101_0101_0101;
    let mut left = m;
    let mut base = 0;
    let mut words = bytes.chunks_exact(8);
    for word in &mut words {
        let word = u64::from_le_bytes(word.try_into().ok()?);
        // The top bit of each lane that is a comma (exact: no lane borrows from another).
        let z = word ^ (u64::from(b',') * ONES);
        let mut commas = !(((z & (0x7F * ONES)).wrapping_add(0x7F * ONES)) | z) & (0x80 * ONES);
        let n = commas.count_ones() as usize;
        if n >= left {
            for _ in 1..left {
                commas &= commas - 1;
            }
            return Some(base + (commas.trailing_zeros() / 8) as usize + 1);
        }
        left -= n;
        base += 8;
    }
    for (i, &b) in words.remainder().iter().enumerate() {
        if b == b',' {
            left -= 1;
            if left == 0 {
                return Some(base + i + 1);
            }
        }
    }
    None
}

/// Byte ranges of the pieces of `body`, each a run of whole lines.
fn cut(body: &[u8]) -> Vec<(usize, usize)> {
    let mut pieces = Vec::with_capacity(body.len() / PIECE_BYTES + 1);
    let mut start = 0;
    while start < body.len() {
        let target = (start + PIECE_BYTES).min(body.len());
        let end = match body.get(target..).and_then(|t| memchr::memchr(b'\n', t)) {
            Some(p) if target < body.len() => target + p + 1,
            _ => body.len(),
        };
        pieces.push((start, end));
        start = end;
    }
    pieces
}

/// Parses one piece into its slots: every line must be plain (see the module documentation)
/// and the piece must have exactly as many lines as its slots have rows.
fn parse_piece<'a>(
    text: &'a str,
    steps: &[Step],
    fields: usize,
    selection: Selection<'_>,
    mut slots: Slots<'_, 'a>,
) -> Option<()> {
    let last = fields.checked_sub(1)?;
    let mut rest = text.as_bytes();
    let mut offset = 0;
    let mut k = 0;
    // Consecutive rows are mostly of one day: their dates are read once.
    let mut day = crate::time::LastDay::default();
    while !rest.is_empty() {
        let (raw, next) = match memchr::memchr(b'\n', rest) {
            Some(p) => (rest.get(..p)?, rest.get(p + 1..)?),
            None => (rest, &[][..]),
        };
        let line_start = offset;
        offset += rest.len() - next.len();
        rest = next;
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        if line.len() > crate::tabular::MAX_LINE_BYTES {
            return None;
        }
        // Each cell begins at `at`; a number cell is parsed and its end found in one pass
        // when it is a short plain decimal, every other cell is found first.
        let mut at = 0;
        for &step in steps {
            let (c, role) = match step {
                Step::Field { index, role } => (index, role),
                Step::Skip { count, to_end } => {
                    let rest = line.get(at..)?;
                    if to_end {
                        if rest.iter().filter(|&&b| b == b',').count() != count - 1 {
                            return None;
                        }
                        at = line.len() + 1;
                    } else {
                        at += after_commas(rest, count)?;
                    }
                    continue;
                }
            };
            let is_last = c == last;
            let rest = line.get(at..)?;
            if let Role::Number(slot) = role
                && let Some((value, len)) = parse_short_decimal_prefix(rest)
                && (if is_last {
                    len == rest.len()
                } else {
                    rest.get(len) == Some(&b',')
                })
            {
                *slots.numbers.get_mut(slot)?.get_mut(k)? = value;
                at += len + 1;
                continue;
            }
            let len = if is_last {
                (!rest.contains(&b',')).then_some(rest.len())?
            } else {
                rest.iter().position(|&b| b == b',')?
            };
            let cell = rest.get(..len)?;
            at += len + 1;
            let (&first, &end) = (cell.first()?, cell.last()?);
            if is_trimmed_ascii(first) || is_trimmed_ascii(end) || first == b'#' && c == 0 {
                return None;
            }
            match role {
                Role::Skip => {}
                Role::Number(slot) => *slots.numbers.get_mut(slot)?.get_mut(k)? = number(cell)?,
                Role::Time => {
                    *slots.times.get_mut(k)? = Epoch::parse_rfc3339_fixed_on(cell, &mut day)?;
                }
            }
        }
        if selection.keep_rows {
            *slots.rows.get_mut(k)? = text.get(line_start..line_start + line.len())?.into();
        }
        k += 1;
    }
    (k == slots.count).then_some(())
}

/// A finite number: the short-decimal fast path, else `str::parse` (any text it accepts).
fn number(cell: &[u8]) -> Option<f64> {
    let value = match parse_short_decimal(cell) {
        Some(v) => v,
        None => std::str::from_utf8(cell).ok()?.parse::<f64>().ok()?,
    };
    value.is_finite().then_some(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn both<'a>(
        text: &'a str,
        numbers: &[usize],
        time: Option<usize>,
    ) -> (Columns<'a>, Columns<'a>) {
        let (h, start) = header(text).unwrap();
        let selection = Selection {
            numbers,
            time,
            keep_rows: true,
        };
        let fast = read(&[text], &h, start, selection).unwrap();
        (fast, general(text, selection).unwrap())
    }

    #[test]
    fn commas_are_found_eight_bytes_at_a_time_as_one_by_one() {
        let text = b"a,,bc,def,ghij,,klmnopqrstu,v,w,,,xyz,";
        let commas: Vec<usize> = (0..text.len()).filter(|&i| text[i] == b',').collect();
        for start in 0..text.len() {
            let rest = &text[start..];
            let in_rest: Vec<usize> = commas
                .iter()
                .filter(|&&i| i >= start)
                .map(|i| i - start)
                .collect();
            for m in 1..=in_rest.len() + 1 {
                assert_eq!(
                    after_commas(rest, m),
                    in_rest.get(m - 1).map(|i| i + 1),
                    "{start} {m}"
                );
            }
        }
    }

    #[test]
    fn unselected_fields_after_the_first_run_together_unless_rows_are_kept() {
        use Role::{Number, Skip, Time};
        let roles = [Skip, Number(0), Skip, Skip, Time, Skip];
        assert_eq!(
            steps(&roles, false),
            vec![
                Step::Field {
                    index: 0,
                    role: Skip
                },
                Step::Field {
                    index: 1,
                    role: Number(0)
                },
                Step::Skip {
                    count: 2,
                    to_end: false
                },
                Step::Field {
                    index: 4,
                    role: Time
                },
                Step::Skip {
                    count: 1,
                    to_end: true
                },
            ]
        );
        assert_eq!(steps(&roles, true).len(), roles.len());
        // Unselected cells are not checked: spaces and empty cells in them are read as the
        // general reader reads them.
        let text = "t,a,b,c\n2026-01-01T00:00:00Z, x ,,1.5\n2026-01-01T00:00:01Z,y,z,2\n";
        let (h, start) = header(text).unwrap();
        let s = Selection {
            numbers: &[3],
            time: Some(0),
            keep_rows: false,
        };
        let body = [&text[start..]];
        let fast = fast(&body, 2, 4, s).expect("the fast reader reads it");
        assert_eq!(fast.numbers, vec![vec![1.5, 2.0]]);
        assert_eq!(fast.numbers, general(text, s).unwrap().numbers);
        assert_eq!(read(&[text], &h, start, s).unwrap().times, fast.times);
        // A wrong field count in a run is still the general reader's to name.
        let short = "t,a,b,c\n2026-01-01T00:00:00Z,x,1.5\n";
        let (h, start) = header(short).unwrap();
        let e = read(&[short], &h, start, s).unwrap_err();
        assert!(
            e.to_string().starts_with("line 2: expected 4 fields"),
            "{e}"
        );
    }

    #[test]
    fn the_fast_reader_agrees_with_the_general_one() {
        let mut text = String::from("time,a,b,c\n");
        for k in 0..50_000 {
            text.push_str(&format!(
                "2026-01-01T00:00:{:02}.{k:05}Z,{},-0.{k},{}e-3\n",
                k % 60,
                k as f64 * 1.234_567_890_123_4,
                k
            ));
        }
        let (fast, general) = both(&text, &[3, 1], Some(0));
        assert_eq!(fast.len(), 50_000);
        assert_eq!(fast.numbers, general.numbers);
        assert_eq!(fast.times, general.times);
        assert_eq!(fast.lines, general.lines);
        assert_eq!(fast.rows, general.rows);
        assert_eq!(fast.lines[0], 2);

        // The same text in blocks of whole lines (as standard input is read) reads the same.
        let (h, start) = header(&text).unwrap();
        let selection = Selection {
            numbers: &[3, 1],
            time: Some(0),
            keep_rows: true,
        };
        let mut blocks = Vec::new();
        let mut begin = 0;
        for at in [start, 200_003, 1_500_000] {
            let end = text[at..].find('\n').map_or(text.len(), |p| at + p + 1);
            blocks.push(&text[begin..end]);
            begin = end;
        }
        blocks.push(&text[begin..]);
        assert_eq!(blocks.concat(), text);
        let blocked = read(&blocks, &h, start, selection).unwrap();
        assert_eq!(blocked.numbers, fast.numbers);
        assert_eq!(blocked.times, fast.times);
        assert_eq!(blocked.lines, fast.lines);
        assert_eq!(blocked.rows, fast.rows);
    }

    /// [`read_stream`] of `blocks` (the first holding the header), in batches of `per`.
    fn streamed(
        blocks: &[&str],
        per: usize,
        numbers: &[usize],
    ) -> Result<Vec<Columns<'static>>, CsvError> {
        let (h, start) = header(blocks[0]).unwrap();
        let s = Selection {
            numbers,
            time: None,
            keep_rows: false,
        };
        let rest: Vec<Result<Vec<String>, ()>> = blocks[1..]
            .chunks(per)
            .map(|c| Ok(c.iter().map(|b| b.to_string()).collect()))
            .collect();
        let mut parts = Vec::new();
        read_stream(blocks[0], &h, start, rest.into_iter(), s, drop, &mut |c| {
            parts.push(c);
            Ok(())
        })
        .map_err(|e| e.unwrap())?;
        Ok(parts)
    }

    #[test]
    fn a_stream_of_blocks_reads_as_the_whole_text_in_parts() {
        let mut blocks = vec![String::from("# a comment\na,b,c\n1,2,3\n")];
        for k in 0..9 {
            blocks.push(format!("{k},{}.5,-{k}e3\n{k}1,7,8\n", 2 * k));
        }
        let refs: Vec<&str> = blocks.iter().map(String::as_str).collect();
        let whole = blocks.concat();
        let (h, start) = header(&whole).unwrap();
        let s = Selection {
            numbers: &[2, 0],
            time: None,
            keep_rows: false,
        };
        let want = read(&[&whole], &h, start, s).unwrap();
        for per in [1, 2, 4, 9] {
            let parts = streamed(&refs, per, &[2, 0]).unwrap();
            assert_eq!(parts.len(), 1 + 9_usize.div_ceil(per));
            let numbers: Vec<Vec<f64>> = (0..2)
                .map(|c| parts.iter().flat_map(|p| p.numbers[c].clone()).collect())
                .collect();
            let lines: Vec<usize> = parts.iter().flat_map(|p| p.lines.clone()).collect();
            assert_eq!(numbers, want.numbers);
            assert_eq!(lines, want.lines);
            assert_eq!(lines[0], 3);
        }
        // A failed read ends the stream with its error.
        let (h, start) = header(refs[0]).unwrap();
        let rest = vec![Ok(vec![refs[1].to_string()]), Err("gone")];
        let e = read_stream(refs[0], &h, start, rest.into_iter(), s, drop, &mut |_| {
            Ok(())
        })
        .unwrap_err();
        assert!(matches!(e, Err("gone")), "{e:?}");
    }

    #[test]
    fn a_streamed_block_the_fast_reader_declines_is_read_by_the_general_one_at_its_lines() {
        let blocks = ["a,b\n1,2\n", "3,4\n", "\n5, 6\n", "7,8\n"];
        let parts = streamed(&blocks, 1, &[1, 0]).unwrap();
        let lines: Vec<usize> = parts.iter().flat_map(|p| p.lines.clone()).collect();
        let b: Vec<f64> = parts.iter().flat_map(|p| p.numbers[0].clone()).collect();
        assert_eq!(b, vec![2.0, 4.0, 6.0, 8.0]);
        assert_eq!(lines, vec![2, 3, 5, 6]);
        let bad = ["a,b\n1,2\n", "3,4\n", "\n5, 6\n", "7,x\n"];
        let e = streamed(&bad, 1, &[1, 0]).unwrap_err();
        assert_eq!(e.to_string(), "line 6, column \"b\": \"x\" is not a number");
    }

    #[test]
    fn blocks_the_fast_reader_declines_are_read_whole_by_the_general_one() {
        let blocks = ["a,b\n1,2\n", "3,4\n", "\n5, 6\n", "7,x\n"];
        let (h, start) = header(blocks[0]).unwrap();
        let s = Selection {
            numbers: &[1, 0],
            time: None,
            keep_rows: false,
        };
        let c = read(&blocks[..3], &h, start, s).unwrap();
        assert_eq!(c.numbers, vec![vec![2.0, 4.0, 6.0], vec![1.0, 3.0, 5.0]]);
        assert_eq!(c.lines, vec![2, 3, 5]);
        let e = read(&blocks, &h, start, s).unwrap_err();
        assert_eq!(e.to_string(), "line 6, column \"b\": \"x\" is not a number");
    }

    #[test]
    fn lines_the_fast_reader_declines_are_read_or_named_by_the_general_one() {
        let spaced = "# c\na, b\n1, 2\n\n3,4\n";
        let (h, start) = header(spaced).unwrap();
        let s = Selection {
            numbers: &[1, 0],
            time: None,
            keep_rows: false,
        };
        let c = read(&[spaced], &h, start, s).unwrap();
        assert_eq!(c.numbers, vec![vec![2.0, 4.0], vec![1.0, 3.0]]);
        assert_eq!(c.lines, vec![3, 5]);
        let bad = "a,b\n1,2\n3,x\n";
        let (h, start) = header(bad).unwrap();
        let e = read(&[bad], &h, start, s).unwrap_err();
        assert_eq!(e.to_string(), "line 3, column \"b\": \"x\" is not a number");
        let short = "a,b\n1,2\n3\n";
        let (h, start) = header(short).unwrap();
        let e = read(&[short], &h, start, s).unwrap_err();
        assert!(
            e.to_string().starts_with("line 3: expected 2 fields"),
            "{e}"
        );
        let inf = "a,b\n1,inf\n";
        let (h, start) = header(inf).unwrap();
        assert!(read(&[inf], &h, start, s).is_err());
    }
}
