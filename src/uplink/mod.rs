//! Uplink export: the flight-table forms of an approved calibration version.
//!
//! A calibration version that a reviewer approved (or that is already on board) is exported as
//! an [`UplinkTable`]: satellite and sensor ids, the version number, the correction matrix
//! `C = I + D` (dimensionless), the bias `b` in nT, a validity window and the provenance of the
//! estimate (method, fit, SHA-256 of the input samples). On board, a raw sample `B` (nT, sensor
//! frame) is calibrated as `C·B − b` (DESIGN.md §3). Only `approved` and `uplinked` versions can
//! be exported: [`UplinkTable::from_version`] refuses every other status.
//!
//! Pure: no I/O, no clock, no store. The HTTP layer reads the stored version, builds the table
//! with [`UplinkTable::from_version`] and serves one of the four [`UplinkFormat`]s:
//!
//! | format | function | media type | what |
//! |---|---|---|---|
//! | `json` | [`to_canonical_json`] | `application/json` | canonical JSON (RFC 8785 form) with its own SHA-256 |
//! | `csv` | [`to_csv`] | `text/csv` | a header line and one record |
//! | `bin` | [`to_binary`] | `application/octet-stream` | the little-endian table below, with a CRC-32 |
//! | `h` | [`to_c_header`] | `text/x-c` | a C header: constants and the binary table as bytes |
//!
//! # Validity window
//!
//! A version is valid from the **end of the data window** it was estimated from (the job's
//! window end, `window.end` of the stored body): the estimate describes the sensor as seen up to
//! then, and nothing later was used. It is **open-ended** (`valid_to = None`): it stays in force
//! until a newer table is loaded. Flight software uses the table with the latest `valid_from`
//! not after the current time. A closed window (`valid_to` set, after `valid_from`) can be given
//! through [`UplinkTable::new`].
//!
//! # Canonical JSON and its hash
//!
//! One object, members sorted by name, no whitespace, numbers in the shortest form that reads
//! back to the same `f64` (the ECMAScript form of RFC 8785, e.g. `1`, `0.05`, `-1.2e-7`):
//!
//! `{"bias_nt":[b1,b2,b3],"correction":[[C11,C12,C13],[C21,C22,C23],[C31,C32,C33]],"fit":…,
//! "format":"magcal-uplink","format_version":1,"input_sha256":…,"method":…,"satellite":…,
//! "sensor":…,"sha256":…,"valid_from":"RFC 3339","valid_to":"RFC 3339" or null,"version":N}`
//!
//! `sha256` is the SHA-256 (lower-case hex) of the UTF-8 bytes of the same canonical object
//! **without** the `sha256` member, i.e. of the document with the substring `,"sha256":"<hex>"`
//! removed. To verify: drop the member, re-serialise canonically (any RFC 8785 implementation),
//! hash.
//!
//! # CSV
//!
//! Line 1 is the header, line 2 the record, each ended by `\n`:
//! `satellite,sensor,version,method,fit,valid_from,valid_to,correction_11,…,correction_33,
//! bias_1_nt,bias_2_nt,bias_3_nt,input_sha256` (`correction_ij`: row i, column j). Times are
//! RFC 3339 UTC; `valid_to` is empty when open-ended; numbers as in the JSON. Ids are slugs
//! (below), so no field needs quoting.
//!
//! # Binary table (format version 1)
//!
//! 292 bytes, little-endian, every `f64` at an offset that is a multiple of 8:
//!
//! | offset | size | type | field |
//! |---:|---:|---|---|
//! | 0 | 4 | bytes | magic `MAGC` (`4D 41 47 43`) |
//! | 4 | 2 | u16 | format version, 1 |
//! | 6 | 2 | u16 | table length in bytes including the CRC, 292 |
//! | 8 | 1 | u8 | method: 1 `centered`, 2 `twostep`, 3 `consistent` |
//! | 9 | 1 | u8 | fit: 1 `bias`, 2 `diagonal`, 3 `symmetric` |
//! | 10 | 2 | u16 | reserved, 0 |
//! | 12 | 4 | u32 | calibration version (≥ 1) |
//! | 16 | 64 | UTF-8 | sensor id, NUL-padded (no terminator when 64 bytes long) |
//! | 80 | 64 | UTF-8 | satellite id, NUL-padded likewise |
//! | 144 | 8 | i64 | valid from, ns since 1970-01-01T00:00:00Z (UTC, no leap seconds) |
//! | 152 | 8 | i64 | valid to, ns likewise; `i64::MAX` = open-ended |
//! | 160 | 72 | 9 × f64 | correction matrix C = I + D, row-major: C11 C12 C13 C21 … C33 |
//! | 232 | 24 | 3 × f64 | bias b1 b2 b3, nT |
//! | 256 | 32 | bytes | SHA-256 of the input samples (raw digest) |
//! | 288 | 4 | u32 | CRC-32 of bytes 0..288 |
//!
//! The CRC is CRC-32/ISO-HDLC (IEEE 802.3, zlib, PNG): polynomial 0x04C11DB7 reflected
//! (0xEDB88320), initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF; `crc32("123456789") =
//! 0xCBF43926`. It is computed by this module's own table-driven [`crc32`].
//!
//! The matrix and bias are `f64`: the table then holds exactly the approved numbers, so the
//! ground record, the export and the bytes on board agree bit for bit. Software that computes
//! in `f32` converts once at load (rounding costs < 0.01 nT at 50 000 nT).
//!
//! Ids are 1 to 64 bytes of ASCII letters, digits, `.`, `_`, `-`, starting with a letter or digit
//! (the service's slug rule), so every id fits its binary field and needs no escaping in CSV,
//! JSON or a C comment. A longer id is refused, never truncated.

mod binary;
mod c_header;
mod text;

use std::fmt;
use std::str::FromStr;

use crate::calibration::{Fit, Method};
use crate::time::Epoch;

pub use binary::{CRC_OFFSET, FORMAT_VERSION, MAGIC, TABLE_BYTES, crc32, from_binary, to_binary};
pub use c_header::{c_identifier_prefix, to_c_header};
pub use text::{CSV_COLUMNS, canonical_json_sha256, format_number, to_canonical_json, to_csv};

/// Why a version cannot be exported or a table cannot be built or decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UplinkError {
    /// The version is not approved or uplinked.
    #[error(
        "calibration version {version} is {status}: only approved or uplinked versions can be exported for uplink"
    )]
    NotExportable {
        /// The version number.
        version: i64,
        /// Its status name.
        status: String,
    },
    /// The stored body of the version lacks a field or has it in the wrong form.
    #[error("calibration version body, field {field}: {reason}")]
    Body {
        /// JSON path of the field, e.g. `correction[1][2]`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A table field is out of range (e.g. an id too long for its binary field).
    #[error("uplink table field {field}: {reason}")]
    Field {
        /// The field name of [`UplinkFields`].
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The binary input ends before the table does.
    #[error("binary uplink table truncated: it ends at byte {offset}, {needed} bytes are needed")]
    Truncated {
        /// The input length (where the data ends).
        offset: usize,
        /// The length needed.
        needed: usize,
    },
    /// The binary input continues after the declared table length.
    #[error("binary uplink table: {extra} unexpected bytes after the table, from byte {offset}")]
    TrailingBytes {
        /// The declared table length (where the extra bytes start).
        offset: usize,
        /// How many bytes follow the table.
        extra: usize,
    },
    /// The binary input does not start with the magic `MAGC`.
    #[error("binary uplink table, byte 0: magic is {found:02X?}, expected \"MAGC\"")]
    BadMagic {
        /// The four bytes found.
        found: [u8; 4],
    },
    /// The binary table has a format version this build does not read.
    #[error("binary uplink table, byte 4: format version {version} is not supported (expected 1)")]
    UnsupportedVersion {
        /// The format version found.
        version: u16,
    },
    /// The stored CRC does not match the bytes.
    #[error(
        "binary uplink table, byte {offset}: CRC-32 mismatch (stored 0x{stored:08X}, computed 0x{computed:08X} over bytes 0..{offset})"
    )]
    Crc {
        /// Offset of the CRC field (the CRC covers all bytes before it).
        offset: usize,
        /// The CRC stored in the table.
        stored: u32,
        /// The CRC of the bytes.
        computed: u32,
    },
    /// A binary field has an invalid value (CRC correct, content not).
    #[error("binary uplink table, byte {offset} ({field}): {reason}")]
    BadField {
        /// Offset of the field.
        offset: usize,
        /// The field name.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An unknown export format name.
    #[error("unknown uplink format {0:?} (expected json, csv, bin or h)")]
    UnknownFormat(String),
}

/// The contents of an uplink table, before validation. See the module doc for units and the
/// validity window.
#[derive(Debug, Clone, PartialEq)]
pub struct UplinkFields {
    /// Satellite id (slug, 1 to 64 bytes).
    pub satellite: String,
    /// Sensor id (slug, 1 to 64 bytes).
    pub sensor: String,
    /// Calibration version number, ≥ 1.
    pub version: u32,
    /// The estimator that produced the version.
    pub method: Method,
    /// The fit kind (which parameters were estimated).
    pub fit: Fit,
    /// The correction matrix C = I + D (dimensionless, sensor frame), row-major `[row][col]`.
    pub correction: [[f64; 3]; 3],
    /// The bias b, nT, sensor frame: calibrated = C·B − b.
    pub bias_nt: [f64; 3],
    /// Start of validity (inclusive), UTC.
    pub valid_from: Epoch,
    /// End of validity (exclusive), UTC; `None` = open-ended.
    pub valid_to: Option<Epoch>,
    /// SHA-256 of the input samples, 64 hex digits (stored lower-case).
    pub input_sha256: String,
}

/// A validated uplink table: every id fits and is a slug, every number is finite, the window is
/// ordered. Built by [`UplinkTable::new`], [`UplinkTable::from_version`] or [`from_binary`].
#[derive(Debug, Clone, PartialEq)]
pub struct UplinkTable {
    fields: UplinkFields,
}

impl UplinkTable {
    /// Validates `fields` (ids, version ≥ 1, finite numbers, `valid_to` after `valid_from` and
    /// not `i64::MAX` ns, which the binary form reserves for open-ended; `input_sha256` is 64 hex
    /// digits, stored lower-case).
    pub fn new(mut fields: UplinkFields) -> Result<Self, UplinkError> {
        let bad = |field, reason: String| UplinkError::Field { field, reason };
        check_id("satellite", &fields.satellite)?;
        check_id("sensor", &fields.sensor)?;
        if fields.version == 0 {
            return Err(bad("version", "must be at least 1".into()));
        }
        if let Some((i, j)) = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .find(|&(i, j)| !fields.correction[i][j].is_finite())
        {
            return Err(bad(
                "correction",
                format!("element [{i}][{j}] is not finite"),
            ));
        }
        if let Some(i) = (0..3).find(|&i| !fields.bias_nt[i].is_finite()) {
            return Err(bad("bias_nt", format!("element [{i}] is not finite")));
        }
        if let Some(to) = fields.valid_to {
            if to.unix_ns() == i64::MAX {
                return Err(bad(
                    "valid_to",
                    "i64::MAX ns is reserved for open-ended; use None".into(),
                ));
            }
            if to <= fields.valid_from {
                return Err(bad(
                    "valid_to",
                    format!("{to} is not after valid_from {}", fields.valid_from),
                ));
            }
        }
        let hex = &fields.input_sha256;
        if hex.len() != 64 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad(
                "input_sha256",
                format!("expected 64 hex digits, got {hex:?}"),
            ));
        }
        fields.input_sha256.make_ascii_lowercase();
        Ok(Self { fields })
    }

    /// The table of a stored calibration version.
    ///
    /// `status` is the stored status name; anything but `approved` or `uplinked` is refused
    /// ([`UplinkError::NotExportable`]) before the body is read. `version` is the stored number
    /// (1 ..= u32::MAX). From `body` (the version's JSON, as written by the job pipeline) it reads
    /// `method`, `fit`, `bias` [3] (nT), `correction` [3][3] (I + D), `window.end` (RFC 3339,
    /// becomes `valid_from`) and `input_sha256`; `valid_to` is open-ended.
    pub fn from_version(
        satellite: &str,
        sensor: &str,
        version: i64,
        status: &str,
        body: &serde_json::Value,
    ) -> Result<Self, UplinkError> {
        if !matches!(status, "approved" | "uplinked") {
            return Err(UplinkError::NotExportable {
                version,
                status: status.to_string(),
            });
        }
        let version = u32::try_from(version)
            .ok()
            .filter(|&v| v >= 1)
            .ok_or_else(|| UplinkError::Field {
                field: "version",
                reason: format!("{version} is outside 1..={}", u32::MAX),
            })?;
        let method = body_str(body, &["method"])?;
        let method = method
            .parse::<Method>()
            .map_err(|reason| body_error("method", reason))?;
        let fit = body_str(body, &["fit"])?;
        let fit = fit
            .parse::<Fit>()
            .map_err(|reason| body_error("fit", reason))?;
        let bias = body_numbers(body.get("bias"), "bias")?;
        let mut correction = [[0.0; 3]; 3];
        let rows = body_array(body.get("correction"), "correction")?;
        for (i, row) in rows.iter().enumerate() {
            correction[i] = body_numbers(Some(row), &format!("correction[{i}]"))?;
        }
        let end = body_str(body, &["window", "end"])?;
        let valid_from =
            Epoch::parse_rfc3339(end).map_err(|e| body_error("window.end", e.to_string()))?;
        let input_sha256 = body_str(body, &["input_sha256"])?;
        Self::new(UplinkFields {
            satellite: satellite.to_string(),
            sensor: sensor.to_string(),
            version,
            method,
            fit,
            correction,
            bias_nt: bias,
            valid_from,
            valid_to: None,
            input_sha256: input_sha256.to_string(),
        })
    }

    /// The validated contents.
    pub fn fields(&self) -> &UplinkFields {
        &self.fields
    }

    /// The contents, consuming the table.
    pub fn into_fields(self) -> UplinkFields {
        self.fields
    }
}

/// The longest id, in bytes (the size of the binary id fields).
pub const MAX_ID_BYTES: usize = 64;

/// Checks an id against the slug rule of the module doc.
fn check_id(field: &'static str, id: &str) -> Result<(), UplinkError> {
    let bad = |reason: String| Err(UplinkError::Field { field, reason });
    if id.is_empty() {
        return bad("is empty".into());
    }
    if id.len() > MAX_ID_BYTES {
        return bad(format!(
            "{id:?} is {} bytes; at most {MAX_ID_BYTES} fit the table",
            id.len()
        ));
    }
    let bytes = id.as_bytes();
    let ok_byte = |b: &u8| b.is_ascii_alphanumeric() || b"._-".contains(b);
    if !bytes.iter().all(ok_byte) || !bytes.first().is_some_and(u8::is_ascii_alphanumeric) {
        return bad(format!(
            "{id:?}: use letters, digits, '.', '_' or '-', starting with a letter or digit"
        ));
    }
    Ok(())
}

fn body_error(field: &str, reason: impl Into<String>) -> UplinkError {
    UplinkError::Body {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// The string at `path` in `body`.
fn body_str<'a>(body: &'a serde_json::Value, path: &[&str]) -> Result<&'a str, UplinkError> {
    let name = path.join(".");
    let mut value = body;
    for key in path {
        value = value.get(key).ok_or_else(|| body_error(&name, "missing"))?;
    }
    value
        .as_str()
        .ok_or_else(|| body_error(&name, format!("expected a string, got {value}")))
}

fn body_array<'a>(
    value: Option<&'a serde_json::Value>,
    name: &str,
) -> Result<&'a [serde_json::Value; 3], UplinkError> {
    let value = value.ok_or_else(|| body_error(name, "missing"))?;
    let array = value
        .as_array()
        .ok_or_else(|| body_error(name, format!("expected an array, got {value}")))?;
    <&[serde_json::Value; 3]>::try_from(array.as_slice())
        .map_err(|_| body_error(name, format!("expected 3 elements, got {}", array.len())))
}

fn body_numbers(value: Option<&serde_json::Value>, name: &str) -> Result<[f64; 3], UplinkError> {
    let array = body_array(value, name)?;
    let mut out = [0.0; 3];
    for (i, v) in array.iter().enumerate() {
        out[i] = v.as_f64().ok_or_else(|| {
            body_error(
                &format!("{name}[{i}]"),
                format!("expected a number, got {v}"),
            )
        })?;
    }
    Ok(out)
}

/// An export format of an uplink table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum UplinkFormat {
    /// Canonical JSON with its SHA-256 ([`to_canonical_json`]).
    #[default]
    Json,
    /// Header and one record ([`to_csv`]).
    Csv,
    /// The little-endian binary table with CRC-32 ([`to_binary`]).
    Binary,
    /// A C header with the constants and the binary table ([`to_c_header`]).
    CHeader,
}

impl UplinkFormat {
    /// All formats.
    pub const ALL: [UplinkFormat; 4] = [
        UplinkFormat::Json,
        UplinkFormat::Csv,
        UplinkFormat::Binary,
        UplinkFormat::CHeader,
    ];

    /// The query-parameter name: `json`, `csv`, `bin`, `h`.
    pub fn as_str(self) -> &'static str {
        match self {
            UplinkFormat::Json => "json",
            UplinkFormat::Csv => "csv",
            UplinkFormat::Binary => "bin",
            UplinkFormat::CHeader => "h",
        }
    }

    /// The media type for `Content-Type`.
    pub fn media_type(self) -> &'static str {
        match self {
            UplinkFormat::Json => "application/json",
            UplinkFormat::Csv => "text/csv",
            UplinkFormat::Binary => "application/octet-stream",
            UplinkFormat::CHeader => "text/x-c",
        }
    }

    /// The file-name extension, without the dot (the same as [`UplinkFormat::as_str`]).
    pub fn extension(self) -> &'static str {
        self.as_str()
    }

    /// A file name for the export: `<satellite>_<sensor>_v<version>.<extension>` (ids are
    /// slugs, so the name is safe in a `Content-Disposition` header).
    pub fn file_name(self, table: &UplinkTable) -> String {
        let f = table.fields();
        format!(
            "{}_{}_v{}.{}",
            f.satellite,
            f.sensor,
            f.version,
            self.extension()
        )
    }

    /// The export in this format, as bytes (text formats are UTF-8).
    pub fn encode(self, table: &UplinkTable) -> Vec<u8> {
        match self {
            UplinkFormat::Json => to_canonical_json(table).into_bytes(),
            UplinkFormat::Csv => to_csv(table).into_bytes(),
            UplinkFormat::Binary => to_binary(table),
            UplinkFormat::CHeader => to_c_header(table).into_bytes(),
        }
    }
}

impl fmt::Display for UplinkFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for UplinkFormat {
    type Err = UplinkError;
    fn from_str(s: &str) -> Result<Self, UplinkError> {
        UplinkFormat::ALL
            .into_iter()
            .find(|f| f.as_str() == s)
            .ok_or_else(|| UplinkError::UnknownFormat(s.to_string()))
    }
}
