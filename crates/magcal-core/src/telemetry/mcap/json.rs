//! Magnetometer samples in JSON MCAP channels (message encoding `json`).
//!
//! Accepted message shapes: a JSON object with
//! - a time, one of (first present wins): `t_ns` (integer ns since the Unix epoch, UTC; read
//!   as an integer, never through `f64`; a JSON number or a decimal string, protobuf's JSON form
//!   of a 64-bit integer), `time` (RFC 3339 UTC string), or a ROS-style
//!   `header.stamp` object `{sec, nanosec}` (`nsec` is accepted for `nanosec`). The time is
//!   only required when the header time source is used;
//! - a field, exactly one of: `b_nt` (or `b_nT`) `[x, y, z]` in nT, or `magnetic_field`
//!   `{x, y, z}` in tesla (converted to nT).
//!
//! Other members (`temp_C`, `sensor_id`, ...) are ignored. A channel is magnetometer data when
//! its first message is an object with a field member ([`recognise`]); later messages must
//! then decode ([`decode`]).

use serde::Deserialize;

/// Nanotesla per tesla.
const NT_PER_T: f64 = 1e9;

/// `t_ns` as a JSON integer or a decimal string (`"1700000000000000001"`, optionally signed).
fn integer_or_decimal_string<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<i64>, D::Error> {
    let Some(value) = Option::<serde_json::Value>::deserialize(deserializer)? else {
        return Ok(None);
    };
    ns_of(&value).map(Some).map_err(serde::de::Error::custom)
}

/// `t_ns` from a JSON value: an integer, or a decimal string.
fn ns_of(value: &serde_json::Value) -> Result<i64, String> {
    match value {
        serde_json::Value::String(text) => decimal_ns(text),
        serde_json::Value::Number(n) if n.is_f64() => Err(format!(
            "t_ns {n} is a floating point number, not an integer number of ns"
        )),
        other => other
            .as_i64()
            .ok_or_else(|| format!("t_ns {other} is not an integer number of ns")),
    }
}

/// A decimal string of integer ns: digits with an optional sign, nothing else.
fn decimal_ns(text: &str) -> Result<i64, String> {
    let digits = text.strip_prefix(['-', '+']).unwrap_or(text);
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!(
            "t_ns {text:?} is not a decimal integer number of ns"
        ));
    }
    text.parse::<i64>()
        .map_err(|_| format!("t_ns {text:?} is out of the range of 64-bit ns"))
}

#[derive(Deserialize)]
struct Message {
    #[serde(default, deserialize_with = "integer_or_decimal_string")]
    t_ns: Option<i64>,
    time: Option<String>,
    header: Option<Header>,
    #[serde(alias = "b_nT")]
    b_nt: Option<[f64; 3]>,
    magnetic_field: Option<Vector3>,
}

#[derive(Deserialize)]
struct Header {
    stamp: Option<Stamp>,
}

#[derive(Deserialize)]
struct Stamp {
    sec: i64,
    #[serde(alias = "nsec")]
    nanosec: u32,
}

#[derive(Deserialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// The field members that make a JSON object a magnetometer sample.
const FIELD_KEYS: [&str; 3] = ["b_nt", "b_nT", "magnetic_field"];

/// Whether a channel whose first message is `data` carries magnetometer samples; `Err` holds
/// the reason it does not.
pub(super) fn recognise(data: &[u8]) -> Result<(), String> {
    let value: serde_json::Value =
        serde_json::from_slice(data).map_err(|e| format!("its first message is not JSON ({e})"))?;
    let object = value
        .as_object()
        .ok_or("its first message is not a JSON object")?;
    if FIELD_KEYS.iter().any(|k| object.contains_key(*k)) {
        Ok(())
    } else {
        Err(
            "its first message has no field member (b_nt [x, y, z] in nT or magnetic_field {x, y, z} in T)"
                .to_string(),
        )
    }
}

/// A decoded JSON sample: the message's own time (when it has one), ns since the Unix epoch,
/// and the field, nT.
pub(super) struct JsonSample {
    pub time_ns: Option<i64>,
    pub b_nt: [f64; 3],
}

/// Decodes one JSON message of a recognised channel.
pub(super) fn decode(data: &[u8]) -> Result<JsonSample, String> {
    let m: Message = serde_json::from_slice(data).map_err(|e| format!("JSON: {e}"))?;
    let b_nt = match (m.b_nt, m.magnetic_field) {
        (Some(b), None) => b,
        (None, Some(v)) => [v.x * NT_PER_T, v.y * NT_PER_T, v.z * NT_PER_T],
        (Some(_), Some(_)) => {
            return Err("both b_nt and magnetic_field are present (ambiguous units)".into());
        }
        (None, None) => {
            return Err(
                "no field member (b_nt [x, y, z] in nT or magnetic_field {x, y, z} in T)".into(),
            );
        }
    };
    let time_ns = if let Some(t) = m.t_ns {
        Some(t)
    } else if let Some(text) = m.time {
        Some(rfc3339_ns(&text)?)
    } else if let Some(stamp) = m.header.and_then(|h| h.stamp) {
        Some(stamp_ns(stamp.sec, stamp.nanosec)?)
    } else {
        None
    };
    Ok(JsonSample { time_ns, b_nt })
}

fn rfc3339_ns(text: &str) -> Result<i64, String> {
    let epoch = crate::time::Epoch::parse_rfc3339(text).map_err(|e| format!("time: {e}"))?;
    Ok(epoch.unix_ns())
}

fn stamp_ns(sec: i64, nanosec: u32) -> Result<i64, String> {
    if nanosec >= 1_000_000_000 {
        return Err(format!(
            "header.stamp.nanosec {nanosec} is not below 1000000000"
        ));
    }
    sec.checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(i64::from(nanosec)))
        .ok_or_else(|| format!("header.stamp.sec {sec} is out of range"))
}

/// The time of a JSON message already read as a value, by the rules of [`decode`] (`t_ns`,
/// then `time`, then `header.stamp`); `None` when it has none.
pub(super) fn time_of(v: &serde_json::Value) -> Result<Option<i64>, String> {
    if let Some(t) = v.get("t_ns") {
        return ns_of(t).map(Some);
    }
    if let Some(t) = v.get("time") {
        let text = t
            .as_str()
            .ok_or_else(|| format!("time {t} is not a string"))?;
        return rfc3339_ns(text).map(Some);
    }
    let Some(stamp) = v.get("header").and_then(|h| h.get("stamp")) else {
        return Ok(None);
    };
    let sec = stamp.get("sec").and_then(serde_json::Value::as_i64);
    let nanosec = stamp
        .get("nanosec")
        .or_else(|| stamp.get("nsec"))
        .and_then(serde_json::Value::as_u64)
        .and_then(|n| u32::try_from(n).ok());
    match (sec, nanosec) {
        (Some(sec), Some(nanosec)) => stamp_ns(sec, nanosec).map(Some),
        _ => Err(format!(
            "header.stamp {stamp} is not {{sec, nanosec}} integers"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes() {
        let a =
            decode(br#"{"t_ns": 1700000000000000001, "b_nT": [1, 2.5, -3], "temp_C": 2}"#).unwrap();
        assert_eq!(a.time_ns, Some(1_700_000_000_000_000_001));
        assert_eq!(a.b_nt, [1.0, 2.5, -3.0]);
        let b = decode(br#"{"time": "2023-11-14T22:13:20.5Z", "magnetic_field": {"x": 2e-5, "y": 0, "z": -1e-5}}"#)
            .unwrap();
        assert_eq!(b.time_ns, Some(1_700_000_000_500_000_000));
        assert_eq!(b.b_nt, [2e-5 * 1e9, 0.0, -1e-5 * 1e9]);
        let c = decode(
            br#"{"header": {"stamp": {"sec": 3, "nsec": 4}, "frame_id": "m"}, "b_nt": [0, 0, 0]}"#,
        )
        .unwrap();
        assert_eq!(c.time_ns, Some(3_000_000_004));
        assert_eq!(decode(br#"{"b_nt": [1, 2, 3]}"#).unwrap().time_ns, None);
    }

    #[test]
    fn time_of_a_value_follows_the_same_rules() {
        let v = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap();
        assert_eq!(time_of(&v(r#"{"t_ns": 5, "time": "x"}"#)), Ok(Some(5)));
        assert_eq!(
            time_of(&v(r#"{"time": "2023-11-14T22:13:20.5Z"}"#)),
            Ok(Some(1_700_000_000_500_000_000))
        );
        assert_eq!(
            time_of(&v(r#"{"header": {"stamp": {"sec": 3, "nsec": 4}}}"#)),
            Ok(Some(3_000_000_004))
        );
        assert_eq!(time_of(&v(r#"{"temp": 1}"#)), Ok(None));
        assert!(time_of(&v(r#"{"t_ns": 1.5}"#)).is_err());
        // protobuf's JSON form of a 64-bit integer: a decimal string.
        assert_eq!(
            time_of(&v(r#"{"t_ns": "1700000000000000001"}"#)),
            Ok(Some(1_700_000_000_000_000_001))
        );
        assert_eq!(time_of(&v(r#"{"t_ns": "-5"}"#)), Ok(Some(-5)));
        for bad in [
            r#""1.5""#,
            r#""""#,
            r#""12a""#,
            r#""99999999999999999999""#,
            r#"" 1""#,
        ] {
            let err = time_of(&v(&format!(r#"{{"t_ns": {bad}}}"#))).unwrap_err();
            assert!(err.contains("t_ns"), "{bad}: {err}");
        }
        let s = decode(br#"{"t_ns": "1700000000000000001", "b_nt": [1, 2, 3]}"#).unwrap();
        assert_eq!(s.time_ns, Some(1_700_000_000_000_000_001));
        assert!(decode(br#"{"t_ns": "1e9", "b_nt": [1, 2, 3]}"#).is_err());
        assert!(
            time_of(&v(
                r#"{"header": {"stamp": {"sec": 1, "nanosec": 1000000000}}}"#
            ))
            .is_err()
        );
    }

    #[test]
    fn rejections() {
        for (text, needle) in [
            (r#"{"t_ns": 1.7e18, "b_nt": [1, 2, 3]}"#, "floating point"),
            (r#"{"t_ns": 1, "b_nt": [1, 2]}"#, "JSON"),
            (
                r#"{"t_ns": 1, "b_nt": [1, 2, 3], "magnetic_field": {"x": 0, "y": 0, "z": 0}}"#,
                "ambiguous",
            ),
            (r#"{"t_ns": 1}"#, "no field member"),
            (r#"{"time": "yesterday", "b_nt": [1, 2, 3]}"#, "time:"),
            (
                r#"{"header": {"stamp": {"sec": 1, "nanosec": 1000000000}}, "b_nt": [1, 2, 3]}"#,
                "nanosec",
            ),
        ] {
            let e = decode(text.as_bytes()).err().unwrap_or_default();
            assert!(e.contains(needle), "{text}: {e}");
        }
        assert!(recognise(br#"{"b_nT": [1, 2, 3]}"#).is_ok());
        assert!(recognise(br#"{"magnetic_field": {}}"#).is_ok());
        assert!(
            recognise(br#"{"temperature": 3}"#)
                .unwrap_err()
                .contains("no field member")
        );
        assert!(
            recognise(b"[1, 2]")
                .unwrap_err()
                .contains("not a JSON object")
        );
        assert!(recognise(b"{").unwrap_err().contains("not JSON"));
    }
}
