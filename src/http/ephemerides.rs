//! Ephemerides of a satellite: `POST /satellites/{sat}/ephemerides` (CCSDS OEM or TLE as
//! `text/plain`, detected; state vectors as `text/csv` with `?frame=`), `GET` to list them.
//!
//! The text is parsed in full before it is stored, so a stored ephemeris is known to be
//! usable; its usable span is stored beside it for the job's coverage search.

use std::collections::HashMap;

use axum::Json;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate, blocking, check_content_length, media_type, read_body};
use crate::orbit::{Ephemeris, EphemerisKind, Frame, Span};
use crate::store::Role;
use crate::store::{EphemerisRecord, NewEphemeris};
use crate::time::Epoch;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_ephemerides)))
        .routes(auth::role(Role::Operator, routes!(upload_ephemeris)))
}

/// An ephemeris as `text/plain`: a CCSDS OEM in KVN form (recognised by
/// `CCSDS_OEM_VERS`) or NDM/XML form (recognised by a leading `<`), `REF_FRAME` and
/// `TIME_SYSTEM` taken from its metadata, or a TLE (two
/// lines, optionally after a title line; propagated with SGP4 in TEME).
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct EphemerisText(pub String);

/// A CCSDS OEM in NDM/XML form (`<oem id="CCSDS_OEM_VERS" version="2.0|3.0">`): the same
/// content as the KVN form, covariance blocks accepted and skipped; errors name the line and the
/// element.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct OemXml(pub String);

/// Positions as `text/csv`: a header naming `time` (RFC 3339),
/// `x_km`, `y_km`, `z_km` and optionally all of `vx_km_s`, `vy_km_s`, `vz_km_s`, then one
/// state per line, times strictly increasing, in the frame given by `?frame=`; or a header
/// naming `time`, `lat_deg`, `lon_deg`, `alt_km` (WGS84 geodetic, Earth-fixed: no frame), one
/// position per line, as GPS receivers and on-board logs give them.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, example = "time,x_km,y_km,z_km,vx_km_s,vy_km_s,vz_km_s\n2026-06-01T00:00:00Z,6878.137,0,0,0,1.0,7.5\n")]
pub struct StateVectorCsv(pub String);

/// The forms of an uploaded ephemeris.
// Documentation type (never built): `kind` travels as a string.
#[derive(ToSchema)]
#[schema(rename_all = "lowercase")]
pub enum KindName {
    /// CCSDS OEM (KVN).
    Oem,
    /// Two- or three-line element set.
    Tle,
    /// State-vector CSV.
    Csv,
}

/// The frame names of a stored state-vector ephemeris.
// Documentation type (never built): `frame` travels as a string.
#[derive(ToSchema)]
pub enum FrameName {
    /// Mean equator and equinox of J2000.0.
    #[schema(rename = "EME2000")]
    Eme2000,
    /// Geocentric celestial reference frame.
    #[schema(rename = "GCRF")]
    Gcrf,
    /// International celestial reference frame.
    #[schema(rename = "ICRF")]
    Icrf,
    /// International terrestrial reference frame.
    #[schema(rename = "ITRF")]
    Itrf,
    /// True equator, mean equinox (SGP4).
    #[schema(rename = "TEME")]
    Teme,
}

/// An ephemeris as returned by the API.
#[derive(Debug, Serialize, ToSchema)]
pub struct EphemerisView {
    /// Store id.
    pub id: i64,
    /// `oem`, `tle` or `csv`.
    #[schema(value_type = KindName, example = "oem")]
    pub kind: String,
    /// The frame given for a CSV upload (`EME2000`, `GCRF`, `ICRF`, `ITRF` or `TEME`); null
    /// for OEM (its `REF_FRAME` applies) and TLE (TEME).
    #[schema(value_type = Option<FrameName>)]
    pub frame: Option<String>,
    /// OBJECT_NAME or TLE title.
    pub object_name: Option<String>,
    /// First usable instant, RFC 3339 (null for TLE: SGP4 answers for any instant).
    #[schema(format = DateTime)]
    pub start: Option<String>,
    /// Last usable instant, RFC 3339 (null for TLE).
    #[schema(format = DateTime)]
    pub end: Option<String>,
    /// SHA-256 (lower-case hex) of the uploaded text.
    pub sha256: String,
    /// Upload instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
}

/// The answer to an upload: the stored ephemeris plus what parsing found.
#[derive(Debug, Serialize, ToSchema)]
pub struct UploadView {
    /// The stored ephemeris.
    #[serde(flatten)]
    pub ephemeris: EphemerisView,
    /// Gaps between segments, `[start, end]` pairs of RFC 3339 instants.
    #[schema(value_type = Vec<Vec<String>>)]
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

/// Lists the ephemerides of a satellite, newest first.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/ephemerides",
    tag = "ephemerides",
    params(("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id.")),
    responses(
        (status = 200, description = "The ephemerides, newest first.", body = Vec<EphemerisView>),
        (status = 404, description = "No such satellite.", body = ErrorBody),
    )
)]
async fn list_ephemerides(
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

/// Uploads an ephemeris of a satellite.
///
/// The text is parsed in full before it is stored, so a stored ephemeris is usable; its span is
/// what jobs search when they look for an ephemeris covering their window.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/ephemerides",
    tag = "ephemerides",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("frame" = Option<String>, Query, pattern = "^(EME2000|GCRF|ICRF|ITRF|TEME)$", description = "The frame of `text/csv` state vectors (required for them, refused otherwise): `EME2000`, `GCRF`, `ICRF`, `ITRF` or `TEME`. A CSV of geodetic positions needs none (it is ITRF; `ITRF` is accepted, any other frame refused)."),
    ),
    request_body(
        description = "UTF-8 text: a CCSDS OEM (KVN or NDM/XML) or a TLE as `text/plain` (detected), an NDM/XML OEM as `application/xml`, or as `text/csv` either state vectors `time,x_km,y_km,z_km[,vx_km_s,vy_km_s,vz_km_s]` or WGS84 geodetic positions `time,lat_deg,lon_deg,alt_km` (told by the header; stored as kind `csv`, frame `ITRF`; other columns ignored).",
        content(
            (EphemerisText = "text/plain"),
            (OemXml = "application/xml"),
            (StateVectorCsv = "text/csv"),
        ),
    ),
    responses(
        (status = 201, description = "Stored: the ephemeris, its usable span, gaps and reader notes.", body = UploadView),
        (status = 400, description = "The text does not parse (the message names the line and field), is not UTF-8, is neither OEM nor TLE, or `frame` is missing (state vectors), unknown, given for OEM/TLE, or other than ITRF for geodetic positions.", body = ErrorBody),
        (status = 404, description = "No such satellite.", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
        (status = 415, description = "Not `text/plain`, `application/xml` or `text/csv`.", body = ErrorBody),
        (status = 422, description = "The ephemeris holds no usable states.", body = ErrorBody),
    )
)]
async fn upload_ephemeris(
    State(state): State<AppState>,
    gate: Gate,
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
    let media = media_type(&headers);
    let (is_csv, is_xml) = match media.as_deref() {
        Some("text/csv") => (true, false),
        Some("text/plain") => (false, false),
        Some("application/xml" | "text/xml") => (false, true),
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "an ephemeris is text/plain (CCSDS OEM or TLE), application/xml (CCSDS OEM in NDM/XML) or text/csv (state vectors), not {}",
                other.unwrap_or("(none)")
            )));
        }
    };
    check_content_length(&headers, state.config.max_body_bytes)?;
    let text = read_text(body, state.config.max_body_bytes).await?;
    // A CSV of geodetic positions (time,lat_deg,lon_deg,alt_km) is Earth-fixed: it is stored
    // with the frame ITRF, the one it is in.
    let geodetic = is_csv && !Ephemeris::csv_needs_frame(&text);
    let frame = match (geodetic, frame) {
        (true, None) => Some(Frame::Itrf),
        (_, frame) => frame,
    };
    let kind = if is_csv {
        if frame.is_none() {
            return Err(ApiError::BadRequest(
                "state vectors need their frame: add ?frame=EME2000|GCRF|ICRF|ITRF|TEME (a CSV of geodetic positions time,lat_deg,lon_deg,alt_km needs none)".into(),
            ));
        }
        EphemerisKind::Csv
    } else if is_xml {
        EphemerisKind::Oem
    } else {
        match EphemerisKind::detect(&text) {
            Some(k @ (EphemerisKind::Oem | EphemerisKind::Tle)) => k,
            _ => {
                return Err(ApiError::BadRequest(
                    "text/plain body is neither a CCSDS OEM (CCSDS_OEM_VERS, or NDM/XML) nor a TLE"
                        .into(),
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
    gate.commit()?;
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
    let text = String::from_utf8(read_body(body, limit).await?).map_err(|e| {
        ApiError::BadRequest(format!(
            "ephemeris text is not UTF-8 (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })?;
    super::nul::check_text("ephemeris text", &text)?;
    Ok(text)
}
