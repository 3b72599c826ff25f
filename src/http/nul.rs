//! NUL characters (U+0000) in input: PostgreSQL's `TEXT` cannot hold them (nor take them as a
//! query parameter), so the service refuses them in every text it could store or look up,
//! the same way on both backends: 422 with a message that says where. The URL (a `%00` in
//! the path or the query), JSON bodies (a `\u0000` escape; a raw NUL is malformed JSON, 400)
//! and the text uploads (ephemerides, Earth-orientation tables, index series) are checked
//! here; a NUL that reaches PostgreSQL anyway (SQLSTATE 22021) is answered the same 422 by
//! [`ApiError`]'s mapping of store errors.

use axum::extract::Request;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::ApiError;

/// What every refusal of a NUL says.
pub const NUL_REFUSED: &str = "text may not contain NUL characters (U+0000)";

/// Middleware: a request whose path or query holds a percent-encoded NUL (`%00`) answers 422
/// (every path and query parameter is text the store would look up or keep).
pub async fn reject_nul_in_url(request: Request, next: Next) -> Response {
    let uri = request.uri();
    let in_path = uri.path().contains("%00");
    let in_query = uri.query().is_some_and(|q| q.contains("%00"));
    if in_path || in_query {
        let part = if in_path { "path" } else { "query" };
        return ApiError::Unprocessable(format!("the URL's {part} holds %00: {NUL_REFUSED}"))
            .into_response();
    }
    next.run(request).await
}

/// The byte offset of the first `\u0000` escape in a JSON text (a NUL in one of its strings),
/// if any. A backslash is only valid inside a string, where it starts an escape of two bytes
/// or, for `\u`, six; so skipping every escape whole finds exactly the escapes that are NUL
/// (`\\u0000` is a backslash followed by the text `u0000`).
pub fn json_nul_escape(json: &[u8]) -> Option<usize> {
    let mut from = 0;
    while let Some(rest) = json.get(from..) {
        let at = from + memchr::memchr(b'\\', rest)?;
        if json.get(at + 1) == Some(&b'u') && json.get(at + 2..at + 6) == Some(b"0000") {
            return Some(at);
        }
        from = at + 2;
    }
    None
}

/// 422 when the JSON body holds a NUL in one of its strings.
pub fn check_json(body: &[u8]) -> Result<(), ApiError> {
    match json_nul_escape(body) {
        Some(at) => Err(ApiError::Unprocessable(format!(
            "the JSON body holds \\u0000 at byte {at}: {NUL_REFUSED}"
        ))),
        None => Ok(()),
    }
}

/// 422 when the uploaded `text` (named by `what`, e.g. "ephemeris text") holds a NUL; the
/// message names its line (1-based).
pub fn check_text(what: &str, text: &str) -> Result<(), ApiError> {
    match memchr::memchr(0, text.as_bytes()) {
        Some(at) => {
            let line = 1 + memchr::memchr_iter(b'\n', &text.as_bytes()[..at]).count();
            Err(ApiError::Unprocessable(format!(
                "{what}: line {line} holds a NUL byte: {NUL_REFUSED}"
            )))
        }
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_nul_escapes_and_only_them() {
        assert_eq!(json_nul_escape(br#"{"name":"a\u0000b"}"#), Some(10));
        assert_eq!(json_nul_escape(br#"{"name":"a\\u0000b"}"#), None);
        assert_eq!(json_nul_escape(br#"{"name":"a\\\u0000"}"#), Some(12));
        assert_eq!(json_nul_escape(br#"{"name":"\u00001"}"#), Some(9));
        assert_eq!(json_nul_escape(br#"{"name":"\u0001 \"x\""}"#), None);
        assert_eq!(json_nul_escape(br#"{"name":"ends with \"#), None);
        assert_eq!(json_nul_escape(b"\\"), None);
    }

    #[test]
    fn text_with_nul_is_refused_with_its_line() {
        assert!(check_text("ephemeris text", "a\nb\n").is_ok());
        let e = check_text("ephemeris text", "a\nb\0\n").unwrap_err();
        assert_eq!(e.status().as_u16(), 422);
        assert!(e.to_string().contains("line 2"), "{e}");
    }
}
