//! Packed telemetry blocks: a run of consecutive samples of one sensor (and their auxiliary
//! channels, by stored channel id) as one little-endian binary value, decoded back bit for bit.
//!
//! Layout (version 1):
//!
//! | bytes | what |
//! |---|---|
//! | 2 | magic `MB` |
//! | 1 | version, 1 |
//! | 1 | flags: bit 0 set when the body is a zstd frame |
//! | varint | samples `n` (at least 1) |
//! | varint | body length (decompressed), bytes |
//! | rest | the body, raw or zstd-compressed |
//!
//! The body: the times (the first as an `i64`, unix ns, then `n - 1` zigzag varints of the
//! delta of the delta, starting from a delta of 0, all in wrapping arithmetic so every
//! sorted sequence of `i64` is representable), the columns `bx`, `by`, `bz` (nT), then a
//! varint channel count and per channel its `u16` id, a presence tag (0: every sample has
//! it; 1: a bitmap of `n` bits follows, bit `k % 8` of byte `k / 8` for sample `k`) and the
//! column of its present values.
//!
//! A column of `m` values is a tag and its data:
//! - 0: raw, 8 bytes each;
//! - 1: XOR with the previous value's bits (the first with 0) as varints;
//! - 2 and 3: *decimal* `k` (a byte, 0 to 9) then zigzag varints of the deltas (2) or the
//!   deltas of the deltas (3) of integers `m_i`, the values being exactly `m_i as f64 / 10^k`
//!   (IEEE division of two exact numbers is correctly rounded, so this reproduces the `f64`
//!   parsed from a text with `k` decimals). The encoder checks that by recomputing, and picks
//!   the smallest applicable encoding per column.
//!
//! Every value is finite (an absent channel value is `NaN` in memory and a clear bit in the
//! bitmap); decoding refuses anything else, and every error names the byte offset. Pure.

use super::TelemetrySample;
use crate::time::Epoch;

/// The most samples a block may hold when decoded (a corrupt count is refused before any
/// allocation).
pub const MAX_BLOCK_SAMPLES: usize = 1 << 20;

const MAGIC: [u8; 2] = *b"MB";
const VERSION: u8 = 1;
const FLAG_ZSTD: u8 = 1;
/// Bodies shorter than this are not worth a zstd attempt, bytes.
const ZSTD_MIN_BODY: usize = 256;
const ZSTD_LEVEL: i32 = 1;
const TWO_POW_53: f64 = 9_007_199_254_740_992.0;
const POW10: [f64; 10] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// Why a block could not be encoded or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("telemetry block, byte {offset}: {message}")]
pub struct BlockError {
    /// Byte offset of the problem: in the block, or in the decompressed body when the
    /// message says so (0 for an encoding error).
    pub offset: usize,
    /// What is wrong.
    pub message: String,
}

fn err(offset: usize, message: impl Into<String>) -> BlockError {
    BlockError {
        offset,
        message: message.into(),
    }
}

/// The decoded content of a block.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Block {
    /// The samples, in strictly increasing time order.
    pub samples: Vec<TelemetrySample>,
    /// The channels with at least one value, in the block's order (increasing id when the
    /// encoder was given them so): one value per sample, `NaN` where the sample lacks it.
    pub channels: Vec<BlockChannel>,
}

/// One auxiliary channel of a block, by the sensor's stored channel id.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BlockChannel {
    /// The channel id in the sensor's dictionary.
    pub id: u16,
    /// One value per sample of the block (in the channel's unit), `NaN` where absent.
    pub values: Vec<f64>,
}

/// Encodes samples (strictly increasing times, finite field values) with their channels
/// (`(id, values)`, one value per sample, `NaN` where absent, otherwise finite; distinct ids;
/// a channel without any value is left out) into a block.
pub fn encode(
    samples: &[TelemetrySample],
    channels: &[(u16, &[f64])],
) -> Result<Vec<u8>, BlockError> {
    let n = samples.len();
    if n == 0 {
        return Err(err(0, "a block needs at least one sample"));
    }
    if n > MAX_BLOCK_SAMPLES {
        return Err(err(
            0,
            format!("{n} samples, more than {MAX_BLOCK_SAMPLES}"),
        ));
    }
    let mut body = Vec::with_capacity(n * 12 + 16);
    encode_times(samples, &mut body)?;
    let mut column = Vec::with_capacity(n);
    for axis in 0..3 {
        column.clear();
        column.extend(
            samples
                .iter()
                .map(|s| s.b_nt.get(axis).copied().unwrap_or(0.0)),
        );
        if let Some(k) = column.iter().position(|v| !v.is_finite()) {
            return Err(err(
                0,
                format!("sample {k}: field component {axis} is not finite"),
            ));
        }
        encode_column(&column, &mut body);
    }
    let present: Vec<&(u16, &[f64])> = channels
        .iter()
        .filter(|(_, v)| v.iter().any(|x| !x.is_nan()))
        .collect();
    for (i, (id, values)) in present.iter().enumerate() {
        if values.len() != n {
            return Err(err(
                0,
                format!("channel {id}: {} values for {n} samples", values.len()),
            ));
        }
        if present.iter().take(i).any(|(o, _)| o == id) {
            return Err(err(0, format!("channel {id} given twice")));
        }
        if let Some(k) = values.iter().position(|v| v.is_infinite()) {
            return Err(err(0, format!("channel {id}, sample {k}: not finite")));
        }
    }
    put_varint(&mut body, present.len() as u64);
    for (id, values) in present {
        body.extend_from_slice(&id.to_le_bytes());
        column.clear();
        column.extend(values.iter().copied().filter(|v| !v.is_nan()));
        if column.len() == n {
            body.push(0);
        } else {
            body.push(1);
            let mut bitmap = vec![0u8; n.div_ceil(8)];
            for (k, v) in values.iter().enumerate() {
                if !v.is_nan()
                    && let Some(byte) = bitmap.get_mut(k / 8)
                {
                    *byte |= 1 << (k % 8);
                }
            }
            body.extend_from_slice(&bitmap);
        }
        encode_column(&column, &mut body);
    }
    let mut out = Vec::with_capacity(body.len() + 16);
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    let compressed = (body.len() >= ZSTD_MIN_BODY)
        .then(|| zstd::bulk::compress(&body, ZSTD_LEVEL).ok())
        .flatten()
        .filter(|c| c.len() + c.len() / 16 < body.len());
    out.push(if compressed.is_some() { FLAG_ZSTD } else { 0 });
    put_varint(&mut out, n as u64);
    put_varint(&mut out, body.len() as u64);
    out.extend_from_slice(compressed.as_deref().unwrap_or(&body));
    Ok(out)
}

fn encode_times(samples: &[TelemetrySample], out: &mut Vec<u8>) -> Result<(), BlockError> {
    let mut prev: Option<i64> = None;
    let mut prev_delta: i64 = 0;
    for (k, s) in samples.iter().enumerate() {
        let t = s.time.unix_ns();
        match prev {
            None => out.extend_from_slice(&t.to_le_bytes()),
            Some(p) => {
                if t <= p {
                    return Err(err(
                        0,
                        format!("sample {k}: time not after the previous one"),
                    ));
                }
                let delta = t.wrapping_sub(p);
                put_varint(out, zigzag(delta.wrapping_sub(prev_delta)));
                prev_delta = delta;
            }
        }
        prev = Some(t);
    }
    Ok(())
}

/// The smallest `k` and the integers `m` with `values[i] == m[i] as f64 / 10^k` bit for bit.
fn decimal(values: &[f64]) -> Option<(u8, Vec<i64>)> {
    let mut ms = Vec::with_capacity(values.len());
    'scale: for (k, p) in POW10.iter().enumerate() {
        ms.clear();
        for &v in values {
            let m = (v * p).round();
            if m.is_nan() || m.abs() >= TWO_POW_53 {
                continue 'scale;
            }
            let mi = m as i64;
            if (mi as f64 / p).to_bits() != v.to_bits() {
                continue 'scale;
            }
            ms.push(mi);
        }
        return Some((k as u8, ms));
    }
    None
}

fn encode_column(values: &[f64], out: &mut Vec<u8>) {
    let mut xor_len = 0;
    let mut prev = 0u64;
    for v in values {
        xor_len += varint_len(v.to_bits() ^ prev);
        prev = v.to_bits();
    }
    let raw_len = values.len() * 8;
    let decimal = decimal(values).map(|(k, ms)| {
        let (mut d_len, mut dd_len, mut pm, mut pd) = (0, 0, 0i64, 0i64);
        for &m in &ms {
            let d = m.wrapping_sub(pm);
            d_len += varint_len(zigzag(d));
            dd_len += varint_len(zigzag(d.wrapping_sub(pd)));
            (pm, pd) = (m, d);
        }
        (k, ms, d_len, dd_len)
    });
    match decimal {
        Some((k, ms, d_len, dd_len)) if d_len.min(dd_len) + 1 < xor_len.min(raw_len) => {
            let dod = dd_len < d_len;
            out.push(if dod { 3 } else { 2 });
            out.push(k);
            let (mut pm, mut pd) = (0i64, 0i64);
            for m in ms {
                let d = m.wrapping_sub(pm);
                put_varint(out, zigzag(if dod { d.wrapping_sub(pd) } else { d }));
                (pm, pd) = (m, d);
            }
        }
        _ if xor_len < raw_len => {
            out.push(1);
            let mut prev = 0u64;
            for v in values {
                put_varint(out, v.to_bits() ^ prev);
                prev = v.to_bits();
            }
        }
        _ => {
            out.push(0);
            for v in values {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
}

/// Decodes a block written by [`encode`]: the same samples and channel values, bit for bit.
/// A malformed or truncated block is an error naming the byte offset (never a panic).
pub fn decode(bytes: &[u8]) -> Result<Block, BlockError> {
    let mut r = Reader::new(bytes, "");
    let magic = r.take(2)?;
    if magic != MAGIC {
        return Err(err(0, "not a telemetry block (bad magic)"));
    }
    let version = r.byte()?;
    if version != VERSION {
        return Err(err(2, format!("unknown block version {version}")));
    }
    let flags_at = r.pos;
    let flags = r.byte()?;
    if flags & !FLAG_ZSTD != 0 {
        return Err(err(flags_at, format!("unknown flags {flags:#04x}")));
    }
    let n_at = r.pos;
    let n = r.varint()?;
    let n = usize::try_from(n)
        .ok()
        .filter(|&n| (1..=MAX_BLOCK_SAMPLES).contains(&n))
        .ok_or_else(|| err(n_at, format!("sample count {n} out of range")))?;
    let len_at = r.pos;
    let body_len = r.varint()?;
    let body_len = usize::try_from(body_len)
        .ok()
        .filter(|&l| l <= n.saturating_mul(64).saturating_add(1 << 20))
        .ok_or_else(|| err(len_at, format!("body length {body_len} out of range")))?;
    let rest = bytes.get(r.pos..).unwrap_or_default();
    if flags & FLAG_ZSTD != 0 {
        let body = zstd::bulk::decompress(rest, body_len)
            .map_err(|e| err(r.pos, format!("zstd body: {e}")))?;
        if body.len() != body_len {
            return Err(err(
                r.pos,
                format!("zstd body of {} bytes, header says {body_len}", body.len()),
            ));
        }
        decode_body(&mut Reader::new(&body, " of the decompressed body"), n)
    } else {
        if rest.len() != body_len {
            return Err(err(
                r.pos,
                format!("body of {} bytes, header says {body_len}", rest.len()),
            ));
        }
        decode_body(&mut r, n)
    }
}

fn decode_body(r: &mut Reader<'_>, n: usize) -> Result<Block, BlockError> {
    let mut samples = Vec::with_capacity(n);
    let first = i64::from_le_bytes(r.array()?);
    samples.push(TelemetrySample {
        time: Epoch::from_unix_ns(first),
        b_nt: [0.0; 3],
    });
    let (mut prev, mut prev_delta) = (first, 0i64);
    for _ in 1..n {
        let at = r.pos;
        let delta = prev_delta.wrapping_add(unzigzag(r.varint()?));
        let t = prev.wrapping_add(delta);
        if t <= prev {
            return Err(r.err_at(at, "time not after the previous one"));
        }
        samples.push(TelemetrySample {
            time: Epoch::from_unix_ns(t),
            b_nt: [0.0; 3],
        });
        (prev, prev_delta) = (t, delta);
    }
    let mut column = Vec::with_capacity(n);
    for axis in 0..3 {
        decode_column(r, n, &mut column)?;
        for (s, v) in samples.iter_mut().zip(&column) {
            if let Some(slot) = s.b_nt.get_mut(axis) {
                *slot = *v;
            }
        }
    }
    let count_at = r.pos;
    let count = r.varint()?;
    if count > u64::from(u16::MAX) + 1 {
        return Err(r.err_at(count_at, format!("{count} channels")));
    }
    let mut channels: Vec<BlockChannel> = Vec::new();
    for _ in 0..count {
        let id_at = r.pos;
        let id = u16::from_le_bytes(r.array()?);
        if channels.iter().any(|c| c.id == id) {
            return Err(r.err_at(id_at, format!("channel {id} appears twice")));
        }
        let tag_at = r.pos;
        let presence: Option<&[u8]> = match r.byte()? {
            0 => None,
            1 => Some(r.take(n.div_ceil(8))?),
            t => return Err(r.err_at(tag_at, format!("unknown presence tag {t}"))),
        };
        let present = presence.map_or(n, |bits| (0..n).filter(|k| bit(bits, *k)).count());
        if present == 0 {
            return Err(r.err_at(tag_at, format!("channel {id} has no value")));
        }
        decode_column(r, present, &mut column)?;
        let values = match presence {
            None => column.clone(),
            Some(bits) => {
                let mut it = column.iter();
                (0..n)
                    .map(|k| {
                        if bit(bits, k) {
                            it.next().copied().unwrap_or(f64::NAN)
                        } else {
                            f64::NAN
                        }
                    })
                    .collect()
            }
        };
        channels.push(BlockChannel { id, values });
    }
    if r.pos != r.bytes.len() {
        return Err(r.err_at(
            r.pos,
            format!("{} bytes after the last column", r.bytes.len() - r.pos),
        ));
    }
    Ok(Block { samples, channels })
}

fn bit(bits: &[u8], k: usize) -> bool {
    bits.get(k / 8).is_some_and(|b| b & (1 << (k % 8)) != 0)
}

fn decode_column(r: &mut Reader<'_>, m: usize, out: &mut Vec<f64>) -> Result<(), BlockError> {
    out.clear();
    let tag_at = r.pos;
    let tag = r.byte()?;
    let scale = if matches!(tag, 2 | 3) {
        let k_at = r.pos;
        let k = r.byte()?;
        Some(
            *POW10
                .get(usize::from(k))
                .ok_or_else(|| r.err_at(k_at, format!("decimal scale {k}")))?,
        )
    } else {
        None
    };
    let (mut prev_bits, mut pm, mut pd) = (0u64, 0i64, 0i64);
    for _ in 0..m {
        let at = r.pos;
        let v = match (tag, scale) {
            (0, _) => f64::from_le_bytes(r.array()?),
            (1, _) => {
                prev_bits ^= r.varint()?;
                f64::from_bits(prev_bits)
            }
            (2 | 3, Some(p)) => {
                let z = unzigzag(r.varint()?);
                let d = if tag == 3 { pd.wrapping_add(z) } else { z };
                let mi = pm.wrapping_add(d);
                (pm, pd) = (mi, d);
                mi as f64 / p
            }
            _ => return Err(r.err_at(tag_at, format!("unknown column tag {tag}"))),
        };
        if !v.is_finite() {
            return Err(r.err_at(at, "value not finite"));
        }
        out.push(v);
    }
    Ok(())
}

/// A cursor over bytes; errors name the offset (`suffix` says in what).
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    suffix: &'static str,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], suffix: &'static str) -> Self {
        Self {
            bytes,
            pos: 0,
            suffix,
        }
    }

    fn err_at(&self, offset: usize, message: impl Into<String>) -> BlockError {
        err(offset, format!("{}{}", message.into(), self.suffix))
    }

    fn take(&mut self, len: usize) -> Result<&'a [u8], BlockError> {
        let end = self.pos.checked_add(len);
        let Some(slice) = end.and_then(|e| self.bytes.get(self.pos..e)) else {
            return Err(self.err_at(self.pos, format!("truncated: {len} bytes expected")));
        };
        self.pos += len;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], BlockError> {
        let at = self.pos;
        self.take(N)?
            .try_into()
            .map_err(|_| self.err_at(at, "truncated"))
    }

    fn byte(&mut self) -> Result<u8, BlockError> {
        let [b] = self.array::<1>()?;
        Ok(b)
    }

    fn varint(&mut self) -> Result<u64, BlockError> {
        let at = self.pos;
        let mut value = 0u64;
        for i in 0..10 {
            let b = self.byte()?;
            if i == 9 && b > 1 {
                break;
            }
            value |= u64::from(b & 0x7f) << (7 * i);
            if b & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(self.err_at(at, "varint longer than 64 bits"))
    }
}

fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

fn unzigzag(z: u64) -> i64 {
    ((z >> 1) as i64) ^ -((z & 1) as i64)
}

fn varint_len(v: u64) -> usize {
    (64 - v.leading_zeros() as usize).max(1).div_ceil(7)
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

#[cfg(test)]
#[path = "block_tests.rs"]
mod tests;
