//! The little-endian binary table (layout in the module doc of [`crate::uplink`]) and CRC-32.

use super::{MAX_ID_BYTES, UplinkError, UplinkFields, UplinkTable};
use crate::calibration::{Fit, Method};
use crate::time::Epoch;

/// The first four bytes of a table.
pub const MAGIC: [u8; 4] = *b"MAGC";
/// The format version written (and the only one read).
pub const FORMAT_VERSION: u16 = 1;
/// Length of a format-version-1 table in bytes, CRC included.
pub const TABLE_BYTES: usize = 292;
/// Offset of the CRC-32; the CRC covers bytes `0..CRC_OFFSET`.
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
const _: () =
    assert!(VALID_FROM.is_multiple_of(8) && CORRECTION.is_multiple_of(8) && BIAS.is_multiple_of(8));

/// `valid_to` of an open-ended table.
const OPEN_ENDED_NS: i64 = i64::MAX;

/// The CRC-32 lookup table of the reflected polynomial 0xEDB88320, built at compile time.
const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 == 1 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            bit += 1;
        }
        table[n] = c;
        n += 1;
    }
    table
};

/// CRC-32/ISO-HDLC (IEEE 802.3, zlib): reflected polynomial 0xEDB88320, initial value
/// 0xFFFFFFFF, final XOR 0xFFFFFFFF. `crc32(b"123456789") == 0xCBF43926`.
pub fn crc32(bytes: &[u8]) -> u32 {
    !bytes.iter().fold(!0u32, |c, &b| {
        CRC_TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

fn method_code(m: Method) -> u8 {
    match m {
        Method::Centered => 1,
        Method::TwoStep => 2,
        Method::Consistent => 3,
    }
}

fn fit_code(f: Fit) -> u8 {
    match f {
        Fit::Bias => 1,
        Fit::Diagonal => 2,
        Fit::Symmetric => 3,
    }
}

/// The binary table of `table` ([`TABLE_BYTES`] bytes, layout in the module doc).
pub fn to_binary(table: &UplinkTable) -> Vec<u8> {
    let f = table.fields();
    let mut out = Vec::with_capacity(TABLE_BYTES);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(TABLE_BYTES as u16).to_le_bytes());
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
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len(), TABLE_BYTES);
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
    if version != FORMAT_VERSION {
        return Err(UplinkError::UnsupportedVersion { version });
    }
    let declared = usize::from(u16::from_le_bytes(take(bytes, 6)?));
    if declared != TABLE_BYTES {
        return Err(UplinkError::BadField {
            offset: 6,
            field: "table length",
            reason: format!("{declared} bytes declared; format version 1 tables are {TABLE_BYTES}"),
        });
    }
    if bytes.len() < TABLE_BYTES {
        return Err(UplinkError::Truncated {
            offset: bytes.len(),
            needed: TABLE_BYTES,
        });
    }
    if bytes.len() > TABLE_BYTES {
        return Err(UplinkError::TrailingBytes {
            offset: TABLE_BYTES,
            extra: bytes.len() - TABLE_BYTES,
        });
    }
    let stored = u32::from_le_bytes(take(bytes, CRC_OFFSET)?);
    let computed = crc32(bytes.get(..CRC_OFFSET).unwrap_or_default());
    if stored != computed {
        return Err(UplinkError::Crc {
            offset: CRC_OFFSET,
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
                _ => (INPUT_SHA256, "input sha256"),
            };
            bad(offset, name, reason)
        }
        other => other,
    })
}

/// A NUL-padded UTF-8 id field at `offset`: text up to the first NUL, zeros after it.
fn read_id(bytes: &[u8], offset: usize, field: &'static str) -> Result<String, UplinkError> {
    let raw: [u8; MAX_ID_BYTES] = take(bytes, offset)?;
    let len = raw.iter().position(|&b| b == 0).unwrap_or(MAX_ID_BYTES);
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
