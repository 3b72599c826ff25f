//! The little-endian binary table (layout in the module doc of [`crate::uplink`]) and CRC-32.

use super::{
    AUX_NAME_BYTES, MAX_AUX, MAX_ID_BYTES, UplinkAux, UplinkError, UplinkFields, UplinkTable,
};
use crate::calibration::{Fit, Method};
use crate::time::Epoch;

/// The first four bytes of a table.
pub const MAGIC: [u8; 4] = *b"MAGC";
/// The format version of a table without auxiliary channels.
pub const FORMAT_VERSION: u16 = 1;
/// The format version of a table with auxiliary-channel bias coefficients.
pub const FORMAT_VERSION_AUX: u16 = 2;
/// The format version of a vector calibration's table (with the misalignment).
pub const FORMAT_VERSION_VECTOR: u16 = 3;
/// Bytes per auxiliary channel in a format-version-2 or -3 table.
pub const AUX_ENTRY_BYTES: usize = AUX_NAME_BYTES + 4 * 8;
/// Length of a format-version-1 table in bytes, CRC included.
pub const TABLE_BYTES: usize = 292;
/// Offset of the CRC-32 of a format-version-1 table (and of the channel count of a version-2
/// one); the CRC covers bytes `0..CRC_OFFSET`.
pub const CRC_OFFSET: usize = 288;

const METHOD: usize = 8;
const FIT: usize = 9;
const RESERVED: usize = 10;
const VERSION: usize = 12;
const SENSOR: usize = 16;
const SATELLITE: usize = SENSOR + MAX_ID_BYTES;
const VALID_FROM: usize = SATELLITE + MAX_ID_BYTES;
const VALID_TO: usize = VALID_FROM + 8;
const CORRECTION: usize = VALID_TO + 8;
const BIAS: usize = CORRECTION + 9 * 8;
const INPUT_SHA256: usize = BIAS + 3 * 8;
const _: () = assert!(INPUT_SHA256 + 32 == CRC_OFFSET && CRC_OFFSET + 4 == TABLE_BYTES);
/// Format version 2: the channel count (u8), 7 reserved bytes, then the entries.
const AUX_COUNT: usize = CRC_OFFSET;
const AUX_RESERVED: usize = AUX_COUNT + 1;
const AUX_ENTRIES: usize = AUX_COUNT + 8;
const _: () = assert!(AUX_ENTRIES.is_multiple_of(8) && AUX_ENTRY_BYTES.is_multiple_of(8));
/// Format version 3: the channel count and reserved bytes as in version 2, the misalignment
/// (3 × f64, deg), then the entries.
const MISALIGNMENT: usize = AUX_ENTRIES;
const VECTOR_ENTRIES: usize = MISALIGNMENT + 3 * 8;

/// The length of a table of format `version` with `aux` auxiliary channels, CRC included.
pub(crate) fn table_len(version: u16, aux: usize) -> usize {
    match version {
        FORMAT_VERSION_VECTOR => VECTOR_ENTRIES + AUX_ENTRY_BYTES * aux + 4,
        _ if aux == 0 => TABLE_BYTES,
        _ => AUX_ENTRIES + AUX_ENTRY_BYTES * aux + 4,
    }
}
const _: () =
    assert!(VALID_FROM.is_multiple_of(8) && CORRECTION.is_multiple_of(8) && BIAS.is_multiple_of(8));

/// `valid_to` of an open-ended table.
const OPEN_ENDED_NS: i64 = i64::MAX;

/// CRC-32/ISO-HDLC (IEEE 802.3, zlib): reflected polynomial 0xEDB88320, initial value
/// 0xFFFFFFFF, final XOR 0xFFFFFFFF. `crc32(b"123456789") == 0xCBF43926`. Computed by
/// `crc32fast`.
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

fn method_code(m: Method) -> u8 {
    match m {
        Method::Centered => 1,
        Method::TwoStep => 2,
        Method::Consistent => 3,
        Method::Vector => 4,
    }
}

fn fit_code(f: Fit) -> u8 {
    match f {
        // A result names the fit `auto` chose; `auto` itself never reaches a table.
        Fit::Bias | Fit::Auto => 1,
        Fit::Diagonal => 2,
        Fit::Symmetric => 3,
    }
}

/// The binary table of `table` (layout in the module doc): format version 1, [`TABLE_BYTES`]
/// bytes, without auxiliary channels; format version 2, 300 + 64 n bytes, with n of them;
/// format version 3 (a vector calibration), 324 + 64 n bytes.
pub fn to_binary(table: &UplinkTable) -> Vec<u8> {
    let f = table.fields();
    let len = table_len(table.format_version(), f.aux.len());
    let mut out = Vec::with_capacity(len);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&table.format_version().to_le_bytes());
    // Validated: at most MAX_AUX channels, so the length fits.
    out.extend_from_slice(&(len as u16).to_le_bytes());
    out.push(method_code(f.method));
    out.push(fit_code(f.fit));
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&f.version.to_le_bytes());
    for id in [&f.sensor, &f.satellite] {
        // Validated: at most MAX_ID_BYTES bytes.
        let mut field = [0u8; MAX_ID_BYTES];
        for (slot, b) in field.iter_mut().zip(id.bytes()) {
            *slot = b;
        }
        out.extend_from_slice(&field);
    }
    out.extend_from_slice(&f.valid_from.unix_ns().to_le_bytes());
    let to = f.valid_to.map_or(OPEN_ENDED_NS, Epoch::unix_ns);
    out.extend_from_slice(&to.to_le_bytes());
    for v in f.correction.iter().flatten().chain(&f.bias_nt) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&sha256_bytes(&f.input_sha256));
    if !f.aux.is_empty() || f.misalignment_deg.is_some() {
        out.push(f.aux.len() as u8);
        out.extend_from_slice(&[0u8; 7]);
        if let Some(theta) = &f.misalignment_deg {
            for v in theta {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for a in &f.aux {
            let mut name = [0u8; AUX_NAME_BYTES];
            for (slot, b) in name.iter_mut().zip(a.name.bytes()) {
                *slot = b;
            }
            out.extend_from_slice(&name);
            for v in std::iter::once(&a.reference).chain(&a.bias_nt_per_unit) {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len(), len);
    out
}

/// The 32 bytes of a validated 64-hex-digit digest.
fn sha256_bytes(hex: &str) -> [u8; 32] {
    let mut out = [0u8; 32];
    for (slot, pair) in out.iter_mut().zip(hex.as_bytes().chunks(2)) {
        let digit = |c: u8| (c as char).to_digit(16).unwrap_or(0) as u8;
        if let [hi, lo] = pair {
            *slot = digit(*hi) << 4 | digit(*lo);
        }
    }
    out
}

/// `N` bytes at `offset`; the caller has checked the length.
fn take<const N: usize>(bytes: &[u8], offset: usize) -> Result<[u8; N], UplinkError> {
    bytes
        .get(offset..offset + N)
        .and_then(|s| <[u8; N]>::try_from(s).ok())
        .ok_or(UplinkError::Truncated {
            offset: bytes.len(),
            needed: offset + N,
        })
}

/// Decodes and validates a binary table: length, magic, format version, declared length, CRC,
/// then every field. Each error names the byte offset of the problem.
pub fn from_binary(bytes: &[u8]) -> Result<UplinkTable, UplinkError> {
    let magic: [u8; 4] = take(bytes, 0)?;
    if magic != MAGIC {
        return Err(UplinkError::BadMagic { found: magic });
    }
    let version = u16::from_le_bytes(take(bytes, 4)?);
    if ![FORMAT_VERSION, FORMAT_VERSION_AUX, FORMAT_VERSION_VECTOR].contains(&version) {
        return Err(UplinkError::UnsupportedVersion { version });
    }
    let declared = usize::from(u16::from_le_bytes(take(bytes, 6)?));
    let entries = if version == FORMAT_VERSION_VECTOR {
        VECTOR_ENTRIES
    } else {
        AUX_ENTRIES
    };
    let aux_count = if version == FORMAT_VERSION {
        if declared != TABLE_BYTES {
            return Err(UplinkError::BadField {
                offset: 6,
                field: "table length",
                reason: format!(
                    "{declared} bytes declared; format version 1 tables are {TABLE_BYTES}"
                ),
            });
        }
        0
    } else if version == FORMAT_VERSION_VECTOR {
        let n = declared.saturating_sub(VECTOR_ENTRIES + 4) / AUX_ENTRY_BYTES;
        if n > MAX_AUX || declared < VECTOR_ENTRIES + 4 || table_len(version, n) != declared {
            return Err(UplinkError::BadField {
                offset: 6,
                field: "table length",
                reason: format!(
                    "{declared} bytes declared; format version 3 tables are {} + {AUX_ENTRY_BYTES} n bytes for n = 0 to {MAX_AUX} channels",
                    VECTOR_ENTRIES + 4
                ),
            });
        }
        n
    } else {
        let n = declared.saturating_sub(AUX_ENTRIES + 4) / AUX_ENTRY_BYTES;
        if !(1..=MAX_AUX).contains(&n) || table_len(version, n) != declared {
            return Err(UplinkError::BadField {
                offset: 6,
                field: "table length",
                reason: format!(
                    "{declared} bytes declared; format version 2 tables are {} + {AUX_ENTRY_BYTES} n bytes for n = 1 to {MAX_AUX} channels",
                    AUX_ENTRIES + 4
                ),
            });
        }
        n
    };
    if bytes.len() < declared {
        return Err(UplinkError::Truncated {
            offset: bytes.len(),
            needed: declared,
        });
    }
    if bytes.len() > declared {
        return Err(UplinkError::TrailingBytes {
            offset: declared,
            extra: bytes.len() - declared,
        });
    }
    let crc_offset = declared - 4;
    let stored = u32::from_le_bytes(take(bytes, crc_offset)?);
    let computed = crc32(bytes.get(..crc_offset).unwrap_or_default());
    if stored != computed {
        return Err(UplinkError::Crc {
            offset: crc_offset,
            stored,
            computed,
        });
    }
    let bad = |offset, field, reason: String| UplinkError::BadField {
        offset,
        field,
        reason,
    };
    let [method] = take::<1>(bytes, METHOD)?;
    let method = match method {
        1 => Method::Centered,
        2 => Method::TwoStep,
        3 => Method::Consistent,
        4 => Method::Vector,
        other => return Err(bad(METHOD, "method", format!("unknown code {other}"))),
    };
    let [fit] = take::<1>(bytes, FIT)?;
    let fit = match fit {
        1 => Fit::Bias,
        2 => Fit::Diagonal,
        3 => Fit::Symmetric,
        other => return Err(bad(FIT, "fit", format!("unknown code {other}"))),
    };
    let reserved = u16::from_le_bytes(take(bytes, RESERVED)?);
    if reserved != 0 {
        return Err(bad(RESERVED, "reserved", format!("{reserved}, expected 0")));
    }
    let cal_version = u32::from_le_bytes(take(bytes, VERSION)?);
    let sensor = read_id(bytes, SENSOR, "sensor id")?;
    let satellite = read_id(bytes, SATELLITE, "satellite id")?;
    let valid_from = Epoch::from_unix_ns(i64::from_le_bytes(take(bytes, VALID_FROM)?));
    let to = i64::from_le_bytes(take(bytes, VALID_TO)?);
    let valid_to = (to != OPEN_ENDED_NS).then(|| Epoch::from_unix_ns(to));
    let mut correction = [[0.0; 3]; 3];
    for (k, v) in correction.iter_mut().flatten().enumerate() {
        *v = f64::from_le_bytes(take(bytes, CORRECTION + 8 * k)?);
    }
    let mut bias_nt = [0.0; 3];
    for (k, v) in bias_nt.iter_mut().enumerate() {
        *v = f64::from_le_bytes(take(bytes, BIAS + 8 * k)?);
    }
    let digest: [u8; 32] = take(bytes, INPUT_SHA256)?;
    let input_sha256 = digest.iter().map(|b| format!("{b:02x}")).collect();
    let mut aux = Vec::with_capacity(aux_count);
    let mut misalignment_deg = None;
    if version == FORMAT_VERSION_VECTOR {
        let mut theta = [0.0; 3];
        for (k, v) in theta.iter_mut().enumerate() {
            *v = f64::from_le_bytes(take(bytes, MISALIGNMENT + 8 * k)?);
        }
        misalignment_deg = Some(theta);
    }
    if version != FORMAT_VERSION {
        let [n] = take::<1>(bytes, AUX_COUNT)?;
        if usize::from(n) != aux_count {
            return Err(bad(
                AUX_COUNT,
                "aux count",
                format!("{n}, but the table length is for {aux_count} channels"),
            ));
        }
        let reserved: [u8; 7] = take(bytes, AUX_RESERVED)?;
        if let Some(k) = reserved.iter().position(|&b| b != 0) {
            return Err(bad(AUX_RESERVED + k, "reserved", "non-zero byte".into()));
        }
        for j in 0..aux_count {
            let at = entries + AUX_ENTRY_BYTES * j;
            let name = read_text::<AUX_NAME_BYTES>(bytes, at, "aux name")?;
            let value = |k: usize| -> Result<f64, UplinkError> {
                Ok(f64::from_le_bytes(take(
                    bytes,
                    at + AUX_NAME_BYTES + 8 * k,
                )?))
            };
            aux.push(UplinkAux {
                name,
                reference: value(0)?,
                bias_nt_per_unit: [value(1)?, value(2)?, value(3)?],
            });
        }
    }
    UplinkTable::new(UplinkFields {
        satellite,
        sensor,
        version: cal_version,
        method,
        fit,
        correction,
        bias_nt,
        valid_from,
        valid_to,
        input_sha256,
        aux,
        misalignment_deg,
    })
    .map_err(|e| match e {
        UplinkError::Field { field, reason } => {
            let (offset, name) = match field {
                "satellite" => (SATELLITE, "satellite id"),
                "sensor" => (SENSOR, "sensor id"),
                "version" => (VERSION, "calibration version"),
                "correction" => (CORRECTION, "correction"),
                "bias_nt" => (BIAS, "bias"),
                "valid_to" => (VALID_TO, "valid to"),
                "aux" => (entries, "aux"),
                "misalignment_deg" => (MISALIGNMENT, "misalignment"),
                _ => (INPUT_SHA256, "input sha256"),
            };
            bad(offset, name, reason)
        }
        other => other,
    })
}

/// A NUL-padded UTF-8 id field at `offset`: text up to the first NUL, zeros after it.
fn read_id(bytes: &[u8], offset: usize, field: &'static str) -> Result<String, UplinkError> {
    read_text::<MAX_ID_BYTES>(bytes, offset, field)
}

/// A NUL-padded UTF-8 field of `N` bytes at `offset`.
fn read_text<const N: usize>(
    bytes: &[u8],
    offset: usize,
    field: &'static str,
) -> Result<String, UplinkError> {
    let raw: [u8; N] = take(bytes, offset)?;
    let len = raw.iter().position(|&b| b == 0).unwrap_or(N);
    if let Some(k) = raw.iter().skip(len).position(|&b| b != 0) {
        return Err(UplinkError::BadField {
            offset: offset + len + k,
            field,
            reason: "non-zero byte in the NUL padding".into(),
        });
    }
    let text = raw.get(..len).unwrap_or_default();
    String::from_utf8(text.to_vec()).map_err(|e| UplinkError::BadField {
        offset: offset + e.utf8_error().valid_up_to(),
        field,
        reason: "not UTF-8".into(),
    })
}
