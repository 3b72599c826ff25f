//! Uplink export: the flight-table forms of an approved calibration version.
//!
//! A calibration version that a reviewer approved (or that is already on board) is exported as
//! an [`UplinkTable`]: satellite and sensor ids, the version number, the correction matrix
//! `C = I + D` (dimensionless), the bias `b` in nT, a validity window and the provenance of the
//! estimate (method, fit, SHA-256 of the input samples). On board, a raw sample `B` (nT, sensor
//! frame) is calibrated as `C·B − b` (`docs/estimators.md#model`; the table layout is in
//! `docs/formats.md#uplink`). Only `approved` and `uplinked` versions are exported: the service
//! checks the status ([`UplinkError::NotExportable`]) before it builds the table from the typed
//! stored version.
//!
//! Pure: no I/O, no clock, no store. The service reads the stored version, builds the table
//! with [`UplinkTable::new`] and serves one of the four [`UplinkFormat`]s:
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
//! A table with auxiliary channels (a flight-model calibration whose bias is linear in, say, a
//! temperature) has `"format_version":2` and one more member, `"aux":[{"bias_nt_per_unit":
//! [c1,c2,c3],"name":…,"reference":x_ref},…]` in the model's channel order; on board the bias at
//! channel values x is `b + Σ_j c_j (x_j − x_j,ref)` (nT; c_j in nT per channel unit). Without
//! auxiliary channels the member is absent and the format version is 1, so such exports are
//! unchanged.
//!
//! A table of a vector calibration (method `vector`) has `"format_version":3`, the member
//! `"misalignment_deg":[θ1,θ2,θ3]` (the rotation vector from the sensor to the body frame, deg)
//! and always an `aux` member (`[]` without channels). Its `correction` is C = Q (I + D),
//! `bias_nt` is Q b and each `bias_nt_per_unit` is Q c_j (Q = exp([θ]×)): the same on-board
//! formula `C·B − b − Σ_j c_j (x_j − x_j,ref)` then gives the field in the **body** frame. The
//! version's own b and c_j (sensor frame, as the scalar fit states them) are Qᵀ times these.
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
//! (below), so no field needs quoting. Each auxiliary channel j = 1, 2, … adds five columns at
//! the end: `aux_j_name,aux_j_reference,aux_j_bias_1_nt_per_unit,aux_j_bias_2_nt_per_unit,
//! aux_j_bias_3_nt_per_unit`. A vector table (format version 3) has three more columns
//! after `input_sha256` and before the channels' columns:
//! `misalignment_1_deg,misalignment_2_deg,misalignment_3_deg`.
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
//! | 8 | 1 | u8 | method: 1 `centered`, 2 `twostep`, 3 `consistent`, 4 `vector` |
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
//! # Binary table (format version 2: with auxiliary channels)
//!
//! 300 + 64 n bytes for n = 1 to 8 channels: bytes 0..288 as in version 1 (with format version
//! 2 and the table length 300 + 64 n), then
//!
//! | offset | size | type | field |
//! |---:|---:|---|---|
//! | 288 | 1 | u8 | n, the number of auxiliary channels (1 to 8) |
//! | 289 | 7 | bytes | reserved, 0 |
//! | 296 + 64 j | 32 | UTF-8 | channel j's name, NUL-padded (a slug of at most 32 bytes) |
//! | 328 + 64 j | 8 | f64 | its reference value x_j,ref (channel unit) |
//! | 336 + 64 j | 24 | 3 × f64 | its bias coefficients c_j1 c_j2 c_j3, nT per channel unit |
//! | 296 + 64 n | 4 | u32 | CRC-32 of bytes 0..296 + 64 n |
//!
//! The bias to apply at channel values x is `b + Σ_j c_j (x_j − x_j,ref)`.
//!
//! # Binary table (format version 3: a vector calibration)
//!
//! 324 + 64 n bytes for n = 0 to 8 channels: bytes 0..288 as in version 1 (with format version
//! 3, the table length 324 + 64 n and method 4 `vector`), then
//!
//! | offset | size | type | field |
//! |---:|---:|---|---|
//! | 288 | 1 | u8 | n, the number of auxiliary channels (0 to 8) |
//! | 289 | 7 | bytes | reserved, 0 |
//! | 296 | 24 | 3 × f64 | misalignment θ1 θ2 θ3, deg (sensor to body, Q = exp([θ]×)) |
//! | 320 + 64 j | 64 | | channel j as in version 2 (name, reference, 3 coefficients) |
//! | 320 + 64 n | 4 | u32 | CRC-32 of bytes 0..320 + 64 n |
//!
//! As in the JSON, C, b and the coefficients give the field in the body frame.
//!
//! The CRC is CRC-32/ISO-HDLC (IEEE 802.3, zlib, PNG): polynomial 0x04C11DB7 reflected
//! (0xEDB88320), initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF; `crc32("123456789") =
//! 0xCBF43926`. [`crc32`] computes it with the `crc32fast` crate.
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

pub use binary::{
    AUX_ENTRY_BYTES, CRC_OFFSET, FORMAT_VERSION, FORMAT_VERSION_AUX, FORMAT_VERSION_VECTOR, MAGIC,
    TABLE_BYTES, crc32, from_binary, to_binary,
};
pub use c_header::{c_identifier_prefix, to_c_header};
pub use text::{
    CSV_COLUMNS, CSV_MISALIGNMENT_COLUMNS, canonical_json_sha256, csv_aux_columns, format_number,
    to_canonical_json, to_csv,
};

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
    #[error(
        "binary uplink table, byte 4: format version {version} is not supported (expected 1, 2 or 3)"
    )]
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
    /// Bias coefficients of auxiliary channels (at most [`MAX_AUX`]): on board the bias at
    /// channel values x is `bias_nt + Σ_j c_j (x_j − reference_j)`. Empty for a 9-parameter
    /// calibration (the table is then format version 1).
    pub aux: Vec<UplinkAux>,
    /// The misalignment θ of a vector calibration (rotation vector from the sensor to the body
    /// frame, deg; Q = exp([θ]×)); the table is then format version 3 and `correction`,
    /// `bias_nt` and the auxiliary coefficients give the field in the **body** frame:
    /// `correction` = C = Q (I + D), `bias_nt` = Q b and each c_j = Q c_j,sensor, so the
    /// on-board formula is the same for every table. `None` for the scalar methods.
    pub misalignment_deg: Option<[f64; 3]>,
}

/// The bias coefficient of one auxiliary channel (e.g. a temperature).
#[derive(Debug, Clone, PartialEq)]
pub struct UplinkAux {
    /// The channel name: 1 to [`AUX_NAME_BYTES`] bytes of the slug rule (below).
    pub name: String,
    /// The channel value at which `bias_nt` holds, channel unit.
    pub reference: f64,
    /// c_j, nT per channel unit, sensor axes.
    pub bias_nt_per_unit: [f64; 3],
}

/// The most auxiliary channels a table carries.
pub const MAX_AUX: usize = 8;

/// The longest auxiliary channel name, bytes (the size of its binary field).
pub const AUX_NAME_BYTES: usize = 32;

/// A validated uplink table: every id fits and is a slug, every number is finite, the window is
/// ordered. Built by [`UplinkTable::new`] or [`from_binary`].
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
        if fields.aux.len() > MAX_AUX {
            return Err(bad(
                "aux",
                format!(
                    "{} channels; at most {MAX_AUX} fit the table",
                    fields.aux.len()
                ),
            ));
        }
        for (j, a) in fields.aux.iter().enumerate() {
            check_slug("aux", &a.name, AUX_NAME_BYTES)?;
            if fields.aux[..j].iter().any(|b| b.name == a.name) {
                return Err(bad("aux", format!("channel {:?} is listed twice", a.name)));
            }
            if !a.reference.is_finite() || a.bias_nt_per_unit.iter().any(|v| !v.is_finite()) {
                return Err(bad(
                    "aux",
                    format!("channel {:?}: a value is not finite", a.name),
                ));
            }
        }
        if let Some(theta) = fields.misalignment_deg
            && let Some(i) = (0..3).find(|&i| !theta[i].is_finite())
        {
            return Err(bad(
                "misalignment_deg",
                format!("element [{i}] is not finite"),
            ));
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

    /// The format version of the table: 3 with a misalignment (a vector calibration), else 1
    /// without auxiliary channels and 2 with them.
    pub fn format_version(&self) -> u16 {
        if self.fields.misalignment_deg.is_some() {
            FORMAT_VERSION_VECTOR
        } else if self.fields.aux.is_empty() {
            FORMAT_VERSION
        } else {
            FORMAT_VERSION_AUX
        }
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
    check_slug(field, id, MAX_ID_BYTES)
}

/// Checks a name against the slug rule, at most `max` bytes.
fn check_slug(field: &'static str, id: &str, max: usize) -> Result<(), UplinkError> {
    let bad = |reason: String| Err(UplinkError::Field { field, reason });
    if id.is_empty() {
        return bad("is empty".into());
    }
    if id.len() > max {
        return bad(format!(
            "{id:?} is {} bytes; at most {max} fit the table",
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
