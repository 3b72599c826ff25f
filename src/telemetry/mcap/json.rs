//! Magnetometer samples in JSON MCAP channels (message encoding `json`).
//!
//! Accepted message shapes: a JSON object with
//! - a time, one of (first present wins): `t_ns` (integer ns since the Unix epoch, UTC; read
//!   as an integer, never through `f64`), `time` (RFC 3339 UTC string), or a ROS-style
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

#[derive(Deserialize)]
struct Message {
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
        let epoch = crate::time::Epoch::parse_rfc3339(&text).map_err(|e| format!("time: {e}"))?;
        Some(epoch.unix_ns())
    } else if let Some(stamp) = m.header.and_then(|h| h.stamp) {
        if stamp.nanosec >= 1_000_000_000 {
            return Err(format!(
                "header.stamp.nanosec {} is not below 1000000000",
                stamp.nanosec
            ));
        }
        let ns = stamp
            .sec
            .checked_mul(1_000_000_000)
            .and_then(|s| s.checked_add(i64::from(stamp.nanosec)))
            .ok_or_else(|| format!("header.stamp.sec {} is out of range", stamp.sec))?;
        Some(ns)
    } else {
        None
    };
    Ok(JsonSample { time_ns, b_nt })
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
