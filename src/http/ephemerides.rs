//! Ephemerides of a satellite: `POST /satellites/{sat}/ephemerides` (CCSDS OEM or TLE as
//! `text/plain`, detected; state vectors as `text/csv` with `?frame=`), `GET` to list them.
//!
//! The text is parsed in full before it is stored, so a stored ephemeris is known to be
//! usable; its usable span is stored beside it for the job's coverage search.

use std::collections::HashMap;

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::get;
use axum::{Json, Router};
use futures_util::StreamExt;
use serde::Serialize;

use super::{ApiError, AppState, blocking, check_content_length, media_type};
use crate::orbit::{Ephemeris, EphemerisKind, Frame, Span};
use crate::store::{EphemerisRecord, NewEphemeris};
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> Router<AppState> {
    Router::new().route("/satellites/{sat}/ephemerides", get(list).post(upload))
}

/// An ephemeris as returned by the API.
#[derive(Debug, Serialize)]
pub struct EphemerisView {
    /// Store id.
    pub id: i64,
    /// `oem`, `tle` or `csv`.
    pub kind: String,
    /// The frame given for a CSV upload.
    pub frame: Option<String>,
    /// OBJECT_NAME or TLE title.
    pub object_name: Option<String>,
    /// First usable instant (null for TLE: SGP4 answers for any instant).
    pub start: Option<String>,
    /// Last usable instant (null for TLE).
    pub end: Option<String>,
    /// SHA-256 of the uploaded text.
    pub sha256: String,
    /// Upload instant.
    pub created: String,
}

/// The answer to an upload: the stored ephemeris plus what parsing found.
#[derive(Debug, Serialize)]
pub struct UploadView {
    /// The stored ephemeris.
    #[serde(flatten)]
    pub ephemeris: EphemerisView,
    /// Gaps between segments, `[start, end]` pairs.
    pub gaps: Vec<[String; 2]>,
    /// Notes of the reader (for example a declared degree larger than a segment supports).
    pub notes: Vec<String>,
}

/// Stored bounds of an unbounded (SGP4) span.
const UNBOUNDED: (i64, i64) = (i64::MIN, i64::MAX);

fn bound(e: Epoch, unbounded: i64) -> Option<String> {
    (e.unix_ns() != unbounded).then(|| e.to_rfc3339())
}

impl From<EphemerisRecord> for EphemerisView {
    fn from(r: EphemerisRecord) -> Self {
        Self {
            id: r.id,
            kind: r.kind,
            frame: r.frame,
            object_name: r.object_name,
            start: bound(r.start, UNBOUNDED.0),
            end: bound(r.end, UNBOUNDED.1),
            sha256: r.sha256,
            created: r.created.to_rfc3339(),
        }
    }
}

async fn list(
    State(state): State<AppState>,
    Path(sat): Path<String>,
) -> Result<Json<Vec<EphemerisView>>, ApiError> {
    Ok(Json(
        state
            .store
            .ephemerides(&sat)
            .await?
            .into_iter()
            .map(Into::into)
            .collect(),
    ))
}

async fn upload(
    State(state): State<AppState>,
    Path(sat): Path<String>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    body: Body,
) -> Result<(StatusCode, Json<UploadView>), ApiError> {
    state.store.satellite(&sat).await?;
    let frame = query.get("frame").map(|f| {
        Frame::from_name(f).ok_or_else(|| {
            ApiError::BadRequest(format!(
                "unknown frame {f:?} (expected EME2000, GCRF, ICRF, ITRF or TEME)"
            ))
        })
    });
    let frame = frame.transpose()?;
    let is_csv = match media_type(&headers).as_deref() {
        Some("text/csv") => true,
        Some("text/plain") => false,
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an ephemeris is text/plain (CCSDS OEM or TLE) or text/csv (state vectors), not {}",
                other.unwrap_or("(none)")
            )));
        }
    };
    check_content_length(&headers, state.config.max_body_bytes)?;
    let text = read_text(body, state.config.max_body_bytes).await?;
    let kind = if is_csv {
        if frame.is_none() {
            return Err(ApiError::BadRequest(
                "state vectors need their frame: add ?frame=EME2000|GCRF|ICRF|ITRF|TEME".into(),
            ));
        }
        EphemerisKind::Csv
    } else {
        match EphemerisKind::detect(&text) {
            Some(k @ (EphemerisKind::Oem | EphemerisKind::Tle)) => k,
            _ => {
                return Err(ApiError::BadRequest(
                    "text/plain body is neither a CCSDS OEM (CCSDS_OEM_VERS) nor a TLE".into(),
                ));
            }
        }
    };
    if frame.is_some() && kind != EphemerisKind::Csv {
        return Err(ApiError::BadRequest(
            "?frame= is only for text/csv state vectors; an OEM states REF_FRAME and a TLE is TEME"
                .into(),
        ));
    }
    let (text, parsed) = blocking(move || {
        let parsed = Ephemeris::parse(&text, kind, frame);
        (text, parsed)
    })
    .await?;
    let ephemeris =
        parsed.map_err(|e| ApiError::BadRequest(format!("{} ephemeris: {e}", kind.name())))?;
    let span = ephemeris.span();
    let (start, end) = match &span {
        Span::Unbounded => (
            Epoch::from_unix_ns(UNBOUNDED.0),
            Epoch::from_unix_ns(UNBOUNDED.1),
        ),
        bounded => match (bounded.first(), bounded.last()) {
            (Some(first), Some(last)) => (first, last),
            _ => {
                return Err(ApiError::Unprocessable(
                    "the ephemeris holds no usable states".into(),
                ));
            }
        },
    };
    let record = state
        .store
        .insert_ephemeris(&NewEphemeris {
            satellite_id: &sat,
            kind: kind.name(),
            frame: frame.map(|f| f.name()),
            object_name: ephemeris.object(),
            start,
            end,
            text: &text,
        })
        .await?;
    let gaps = span
        .gaps()
        .iter()
        .map(|g| [g.start.to_rfc3339(), g.end.to_rfc3339()])
        .collect();
    let view = UploadView {
        ephemeris: record.into(),
        gaps,
        notes: ephemeris.notes().to_vec(),
    };
    Ok((StatusCode::CREATED, Json(view)))
}

async fn read_text(body: Body, limit: u64) -> Result<String, ApiError> {
    let mut stream = body.into_data_stream();
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.next().await {
        let chunk =
            chunk.map_err(|e| ApiError::BadRequest(format!("reading the request body: {e}")))?;
        if (bytes.len() + chunk.len()) as u64 > limit {
            return Err(ApiError::PayloadTooLarge(format!(
                "request body exceeds the limit of {limit} bytes"
            )));
        }
        bytes.extend_from_slice(&chunk);
    }
    String::from_utf8(bytes).map_err(|e| {
        ApiError::BadRequest(format!(
            "ephemeris text is not UTF-8 (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })
}
