//! The text forms: canonical JSON with its SHA-256, and CSV (both described in the module doc of
//! [`crate::uplink`]).

use sha2::{Digest, Sha256};

use super::UplinkTable;

/// The shortest decimal text that reads back as the same `f64`, in the ECMAScript / RFC 8785
/// form: plain notation for decimal exponents −6 ..= 20 (`1`, `0.05`, `1200.5`), otherwise
/// `d.ddde±x` (`1.5e-7`, `1e+21`); `-0` is written `0`. Non-finite values (which a validated
/// table never holds) are written `null`.
pub fn format_number(x: f64) -> String {
    if !x.is_finite() {
        return "null".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    // `{:e}` gives the shortest round-trip digits: "d.ddd" or "d", then "e" and the exponent.
    let sci = format!("{:e}", x.abs());
    let Some((mantissa, exponent)) = sci.split_once('e') else {
        return format!("{x}");
    };
    let Ok(exponent) = exponent.parse::<i32>() else {
        return format!("{x}");
    };
    let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
    let k = digits.len() as i32;
    // x = 0.digits × 10^n
    let n = exponent + 1;
    let body = if k <= n && n <= 21 {
        format!("{digits}{}", "0".repeat((n - k) as usize))
    } else if 0 < n && n <= 21 {
        let (int, frac) = digits.split_at(n as usize);
        format!("{int}.{frac}")
    } else if -6 < n && n <= 0 {
        format!("0.{}{digits}", "0".repeat((-n) as usize))
    } else {
        let sign = if n - 1 < 0 { '-' } else { '+' };
        let (first, rest) = digits.split_at(1);
        let dot = if rest.is_empty() { "" } else { "." };
        format!("{first}{dot}{rest}e{sign}{}", (n - 1).abs())
    };
    if x < 0.0 { format!("-{body}") } else { body }
}

/// A JSON string literal as RFC 8785 writes it.
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn json_numbers(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|&v| format_number(v)).collect();
    format!("[{}]", items.join(","))
}

/// The members of the canonical object except `sha256`, as (name, JSON text).
fn members(table: &UplinkTable) -> Vec<(&'static str, String)> {
    let f = table.fields();
    let rows: Vec<String> = f.correction.iter().map(|r| json_numbers(r)).collect();
    let mut out = vec![
        ("bias_nt", json_numbers(&f.bias_nt)),
        ("correction", format!("[{}]", rows.join(","))),
        ("fit", json_string(f.fit.as_str())),
        ("format", json_string("magcal-uplink")),
        ("format_version", table.format_version().to_string()),
        ("input_sha256", json_string(&f.input_sha256)),
        ("method", json_string(f.method.as_str())),
        ("satellite", json_string(&f.satellite)),
        ("sensor", json_string(&f.sensor)),
        ("valid_from", json_string(&f.valid_from.to_rfc3339())),
        (
            "valid_to",
            f.valid_to
                .map_or_else(|| "null".into(), |t| json_string(&t.to_rfc3339())),
        ),
        ("version", f.version.to_string()),
    ];
    if let Some(theta) = &f.misalignment_deg {
        out.push(("misalignment_deg", json_numbers(theta)));
    }
    if !f.aux.is_empty() || f.misalignment_deg.is_some() {
        // Each entry's members in name order: bias_nt_per_unit, name, reference.
        let entries: Vec<String> = f
            .aux
            .iter()
            .map(|a| {
                format!(
                    "{{\"bias_nt_per_unit\":{},\"name\":{},\"reference\":{}}}",
                    json_numbers(&a.bias_nt_per_unit),
                    json_string(&a.name),
                    format_number(a.reference)
                )
            })
            .collect();
        out.push(("aux", format!("[{}]", entries.join(","))));
    }
    out
}

/// Members sorted by name (byte order = UTF-16 order for these ASCII names), joined.
fn object(mut members: Vec<(&'static str, String)>) -> String {
    members.sort_by(|a, b| a.0.cmp(b.0));
    let parts: Vec<String> = members
        .iter()
        .map(|(k, v)| format!("{}:{v}", json_string(k)))
        .collect();
    format!("{{{}}}", parts.join(","))
}

/// SHA-256 (lower-case hex) of the canonical JSON without its `sha256` member: the value of
/// that member in [`to_canonical_json`].
pub fn canonical_json_sha256(table: &UplinkTable) -> String {
    let payload = object(members(table));
    Sha256::digest(payload.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The canonical JSON of `table` with its `sha256` member (no trailing newline): the same input
/// gives the same bytes.
pub fn to_canonical_json(table: &UplinkTable) -> String {
    let mut all = members(table);
    all.push(("sha256", json_string(&canonical_json_sha256(table))));
    object(all)
}

/// The CSV column names, in order.
pub const CSV_COLUMNS: [&str; 20] = [
    "satellite",
    "sensor",
    "version",
    "method",
    "fit",
    "valid_from",
    "valid_to",
    "correction_11",
    "correction_12",
    "correction_13",
    "correction_21",
    "correction_22",
    "correction_23",
    "correction_31",
    "correction_32",
    "correction_33",
    "bias_1_nt",
    "bias_2_nt",
    "bias_3_nt",
    "input_sha256",
];

/// The columns of the misalignment that follow [`CSV_COLUMNS`] in a vector table (format
/// version 3), before the channels' columns.
pub const CSV_MISALIGNMENT_COLUMNS: [&str; 3] = [
    "misalignment_1_deg",
    "misalignment_2_deg",
    "misalignment_3_deg",
];

/// The columns of auxiliary channel j (1-based) that follow [`CSV_COLUMNS`] in a table with
/// auxiliary channels.
pub fn csv_aux_columns(j: usize) -> [String; 5] {
    [
        format!("aux_{j}_name"),
        format!("aux_{j}_reference"),
        format!("aux_{j}_bias_1_nt_per_unit"),
        format!("aux_{j}_bias_2_nt_per_unit"),
        format!("aux_{j}_bias_3_nt_per_unit"),
    ]
}

/// The CSV form of `table`: the header line of [`CSV_COLUMNS`] (then [`csv_aux_columns`] of
/// each auxiliary channel, if any; a vector table has [`CSV_MISALIGNMENT_COLUMNS`] before them)
/// and one record, each ended by `\n`.
pub fn to_csv(table: &UplinkTable) -> String {
    let f = table.fields();
    let mut row: Vec<String> = vec![
        f.satellite.clone(),
        f.sensor.clone(),
        f.version.to_string(),
        f.method.as_str().into(),
        f.fit.as_str().into(),
        f.valid_from.to_rfc3339(),
        f.valid_to.map(|t| t.to_rfc3339()).unwrap_or_default(),
    ];
    row.extend(f.correction.iter().flatten().map(|&v| format_number(v)));
    row.extend(f.bias_nt.iter().map(|&v| format_number(v)));
    row.push(f.input_sha256.clone());
    debug_assert_eq!(row.len(), CSV_COLUMNS.len());
    let mut header: Vec<String> = CSV_COLUMNS.iter().map(|c| c.to_string()).collect();
    if let Some(theta) = &f.misalignment_deg {
        header.extend(CSV_MISALIGNMENT_COLUMNS.iter().map(|c| c.to_string()));
        row.extend(theta.iter().map(|&v| format_number(v)));
    }
    for (j, a) in f.aux.iter().enumerate() {
        header.extend(csv_aux_columns(j + 1));
        row.push(a.name.clone());
        row.push(format_number(a.reference));
        row.extend(a.bias_nt_per_unit.iter().map(|&v| format_number(v)));
    }
    format!("{}\n{}\n", header.join(","), row.join(","))
}
