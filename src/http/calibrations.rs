//! Calibration versions of a sensor: list (newest first, paged with `limit` and `before`, in
//! full or as `view=summary` digests, see [`CalibrationSummaryView`]), one version with its
//! audit trail,
//! the lifecycle transitions approve, reject and uplinked, and the uplink export of approved
//! versions (`GET .../{version}/uplink?format=json|csv|bin|h`), under
//! `/satellites/{sat}/sensors/{sensor}/calibrations`.

use std::collections::HashMap;

use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::auth::Caller;
use super::error::ErrorBody;
use super::{ApiError, AppState, Gate};
use crate::calibration::{Fit, Method, SampleCounts, WarningCode};
use crate::store::{
    CalibrationEvent, CalibrationRecord, CalibrationStatus, DigestRecord, Page, Role, Sensor,
    StoredVersion, largest_sigma_units,
};
use crate::time::Epoch;
use crate::uplink::{UplinkError, UplinkFormat};

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default()
        .routes(auth::role(Role::Viewer, routes!(list_calibrations)))
        .routes(auth::role(Role::Viewer, routes!(get_calibration)))
        .routes(auth::role(Role::Approver, routes!(approve_calibration)))
        .routes(auth::role(Role::Approver, routes!(reject_calibration)))
        .routes(auth::role(Role::Approver, routes!(mark_uplinked)))
        .routes(auth::role(Role::Approver, routes!(export_uplink)))
}

/// A version as returned by the API: its record members (`version`, `status`, `satellite`,
/// `sensor`, `job_id`, `created`, and `history` for one version) and, at the same level, the
/// stored document ([`StoredVersion`]: parameters in the order b1, b2, b3, D11, D22, D33, D12,
/// D13, D23, covariance, diagnostics, warnings and provenance).
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationView {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// The job that produced it.
    pub job_id: Option<String>,
    /// Computation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// Parameters, covariance, diagnostics and provenance.
    #[serde(flatten)]
    pub body: StoredVersion,
    /// Whether a residual series is stored with the version (`GET …/{version}/residuals`
    /// answers 404 when not: versions stored before series existed, or whose series could
    /// not be computed).
    pub residuals: bool,
    /// The sensor's version in force now (the newest approved or uplinked one), `null` when
    /// none; compare with it for Δ/σ.
    pub in_force: Option<i64>,
    /// The lifecycle changes, oldest first (single-version responses only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub history: Option<Vec<CalibrationEvent>>,
}

fn view(
    sensor: &Sensor,
    r: CalibrationRecord,
    in_force: Option<i64>,
    history: Option<Vec<CalibrationEvent>>,
) -> CalibrationView {
    CalibrationView {
        version: r.version,
        status: r.status,
        satellite: sensor.satellite_id.clone(),
        sensor: sensor.id.clone(),
        job_id: r.job_id,
        created: r.created.to_rfc3339(),
        body: r.body,
        residuals: r.has_residuals,
        in_force,
        history,
    }
}

/// A version in the summary form of the list (`view=summary`): what the console's sensor page
/// shows, about 0.5 kB instead of the full document's 7 kB. Its numbers are single precision
/// (about 7 significant digits, for tables and plots; the full document has them in double).
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationSummaryView {
    /// Version number.
    pub version: i64,
    /// Lifecycle state.
    pub status: CalibrationStatus,
    /// Computation instant, RFC 3339.
    #[schema(format = DateTime)]
    pub created: String,
    /// The estimator used.
    pub method: Method,
    /// The fit kind.
    pub fit: Fit,
    /// Whether it was computed with a flight model (extra parameters in the full document).
    pub flight_model: bool,
    /// The job's window.
    pub window: SummaryWindow,
    /// Samples given, used and rejected.
    pub samples: SampleCounts,
    /// Bias b (b1, b2, b3), nT, sensor frame.
    pub bias: [f32; 3],
    /// 3σ of b, nT (0 where not estimated).
    pub bias_sigma3: [f32; 3],
    /// The diagonal of D (D11, D22, D33), dimensionless.
    pub d_diagonal: [f32; 3],
    /// 3σ of diag(D) (0 where not estimated).
    pub d_diagonal_sigma3: [f32; 3],
    /// The codes of its warnings (the messages are in the full document).
    pub warnings: Vec<WarningCode>,
    /// The largest |Δ/σ| over the nine parameters to the version in force now (σ =
    /// sqrt(σ² + σ_in force²)); `null` for the version in force itself, when there is none, or
    /// when neither estimated any parameter.
    pub max_abs_sigma_units_to_in_force: Option<f32>,
}

/// The window of a version's job, in the summary form.
#[derive(Debug, Serialize, ToSchema)]
pub struct SummaryWindow {
    /// Window start (inclusive), RFC 3339.
    #[schema(value_type = String, format = DateTime)]
    pub start: Epoch,
    /// Window end (exclusive), RFC 3339.
    #[schema(value_type = String, format = DateTime)]
    pub end: Epoch,
}

/// The version list: full documents (`view=full`, the default) or digests (`view=summary`).
///
/// Its schema is an `anyOf` of the two arrays, not a `oneOf`: an empty list `[]` is an array
/// of either form, so under `oneOf` (exactly one branch) it would be invalid.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum CalibrationList {
    /// `view=full`: every version's record and document.
    Full(Vec<CalibrationView>),
    /// `view=summary`: every version's digest.
    Summary(Vec<CalibrationSummaryView>),
}

impl utoipa::PartialSchema for CalibrationList {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{AnyOf, ArrayBuilder, Ref};
        let array = |item: &str, description: &str| {
            ArrayBuilder::new()
                .items(Ref::from_schema_name(item))
                .description(Some(description))
                .build()
        };
        let any = AnyOf::builder()
            .item(array(
                "CalibrationView",
                "`view=full`: every version's record and document.",
            ))
            .item(array(
                "CalibrationSummaryView",
                "`view=summary`: every version's digest.",
            ))
            .description(Some(
                "The version list: full documents (`view=full`, the default) or digests \
                 (`view=summary`). An empty list is an array of either form.",
            ))
            .build();
        utoipa::openapi::schema::Schema::AnyOf(any).into()
    }
}

impl ToSchema for CalibrationList {
    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        use utoipa::PartialSchema;
        schemas.push((CalibrationView::name().into(), CalibrationView::schema()));
        <CalibrationView as ToSchema>::schemas(schemas);
        schemas.push((
            CalibrationSummaryView::name().into(),
            CalibrationSummaryView::schema(),
        ));
        <CalibrationSummaryView as ToSchema>::schemas(schemas);
    }
}

/// The form of the version list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ListForm {
    /// The full documents.
    Full,
    /// The digests of [`CalibrationSummaryView`].
    Summary,
}

/// The most versions one list answer holds (`limit`).
pub const MAX_LIST_LIMIT: u32 = 10_000;

/// The list query: `view`, `limit` and `before`; an unknown parameter or a bad value is a 400
/// naming it.
fn list_query(q: &HashMap<String, String>) -> Result<(ListForm, Page), ApiError> {
    if let Some(unknown) = q
        .keys()
        .find(|k| !["view", "limit", "before"].contains(&k.as_str()))
    {
        return Err(ApiError::BadRequest(format!(
            "unknown query parameter {unknown:?} (known: view, limit, before)"
        )));
    }
    let form = match q.get("view").map(String::as_str) {
        None | Some("full") => ListForm::Full,
        Some("summary") => ListForm::Summary,
        Some(other) => {
            return Err(ApiError::BadRequest(format!(
                "view must be full or summary, not {other:?}"
            )));
        }
    };
    let limit = q
        .get("limit")
        .map(|l| {
            l.parse::<u32>()
                .ok()
                .filter(|l| (1..=MAX_LIST_LIMIT).contains(l))
                .ok_or_else(|| {
                    ApiError::BadRequest(format!(
                        "limit must be an integer from 1 to {MAX_LIST_LIMIT}, not {l:?}"
                    ))
                })
        })
        .transpose()?;
    let before = q
        .get("before")
        .map(|b| {
            b.parse::<i64>().ok().filter(|b| *b >= 1).ok_or_else(|| {
                ApiError::BadRequest(format!(
                    "before must be a version number (an integer of at least 1), not {b:?}"
                ))
            })
        })
        .transpose()?;
    Ok((form, Page { before, limit }))
}

/// Three values in single precision (the summary's).
fn single(v: [f64; 3]) -> [f32; 3] {
    v.map(|x| x as f32)
}

fn summary(d: DigestRecord, in_force: Option<&CalibrationRecord>) -> CalibrationSummaryView {
    let g = &d.digest;
    let p = g.parameters();
    let s = g.sigma3;
    let max_abs_sigma_units_to_in_force = in_force
        .filter(|f| f.version != d.version)
        .and_then(|f| largest_sigma_units(&p, &s, &f.body.parameters(), &f.body.sigma3));
    CalibrationSummaryView {
        version: d.version,
        status: d.status,
        created: d.created.to_rfc3339(),
        method: g.method,
        fit: g.fit,
        flight_model: g.model.is_some(),
        window: SummaryWindow {
            start: g.window.start,
            end: g.window.end,
        },
        samples: g.samples,
        bias: single([p[0], p[1], p[2]]),
        bias_sigma3: single([s[0], s[1], s[2]]),
        d_diagonal: single([p[3], p[4], p[5]]),
        d_diagonal_sigma3: single([s[3], s[4], s[5]]),
        warnings: g.warnings.iter().map(|w| w.code).collect(),
        max_abs_sigma_units_to_in_force: max_abs_sigma_units_to_in_force.map(|m| m as f32),
    }
}

/// Lists the calibration versions of a sensor, newest first, in full or as summaries.
///
/// Without their history; `view=summary` gives the digests of `CalibrationSummaryView`;
/// `limit` and `before` page the list. The next page of an answer that holds `limit` versions
/// is `before=` the smallest version number in it; an answer with fewer is the last page.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("view" = Option<String>, Query, pattern = "^(full|summary)$", description = "`full` (default): the documents; `summary`: the digests of `CalibrationSummaryView`."),
        ("limit" = Option<u32>, Query, minimum = 1, maximum = 10000, description = "At most this many versions (default: all)."),
        ("before" = Option<i64>, Query, minimum = 1, description = "Only versions numbered below this one (the next page)."),
    ),
    responses(
        (status = 200, description = "The versions, newest first: `CalibrationView`s, or `CalibrationSummaryView`s with `view=summary`.", body = CalibrationList),
        (status = 400, description = "An unknown query parameter, `view` not `full` or `summary`, `limit` not an integer from 1 to 10000, or `before` not an integer of at least 1.", body = ErrorBody),
        (status = 404, description = "No such satellite or sensor.", body = ErrorBody),
    )
)]
async fn list_calibrations(
    State(state): State<AppState>,
    Path((sat, sensor)): Path<(String, String)>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Json<CalibrationList>, ApiError> {
    let (form, page) = list_query(&q)?;
    let sensor = state.store.sensor(&sat, &sensor).await?;
    Ok(Json(match form {
        // The full form names the version in force; only the summary compares with it.
        ListForm::Full => {
            let in_force_version = state.store.in_force_version(sensor.key).await?;
            CalibrationList::Full(
                state
                    .store
                    .calibrations(sensor.key, page)
                    .await?
                    .into_iter()
                    .map(|r| view(&sensor, r, in_force_version, None))
                    .collect(),
            )
        }
        ListForm::Summary => {
            let in_force = state.store.current_calibration(sensor.key).await?;
            CalibrationList::Summary(
                state
                    .store
                    .calibration_digests(sensor.key, page)
                    .await?
                    .into_iter()
                    .map(|d| summary(d, in_force.as_ref()))
                    .collect(),
            )
        }
    }))
}

/// One calibration version with its lifecycle history.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    responses(
        (status = 200, description = "The version, with `history`.", body = CalibrationView),
        (status = 400, description = "`version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
    )
)]
async fn get_calibration(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
) -> Result<Json<CalibrationView>, ApiError> {
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let record = state.store.calibration(sensor.key, version).await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    let in_force = state.store.in_force_version(sensor.key).await?;
    Ok(Json(view(&sensor, record, in_force, Some(history))))
}

/// Optional body of a lifecycle transition (empty, `null` or this object); the actor recorded
/// is the caller's token name.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    /// A comment for the audit trail.
    pub note: Option<String>,
}

async fn transition(
    state: AppState,
    gate: Gate,
    caller: Caller,
    (sat, sensor, version): (String, String, i64),
    body: Bytes,
    to: CalibrationStatus,
) -> Result<Json<CalibrationView>, ApiError> {
    let request: Transition = if body.iter().all(u8::is_ascii_whitespace) {
        Transition::default()
    } else {
        let request = serde_json::from_slice::<Option<Transition>>(&body)
            .map_err(|e| ApiError::BadRequest(format!("transition body: {e}")))?
            .unwrap_or_default();
        super::nul::check_json(&body)?;
        request
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    gate.commit()?;
    let actor = caller.name;
    let record = state
        .store
        .transition_calibration(sensor.key, version, to, &actor, request.note.as_deref())
        .await?;
    let history = state.store.calibration_events(sensor.key, version).await?;
    let in_force = state.store.in_force_version(sensor.key).await?;
    tracing::info!(sensor = %sensor.id, version, to = %to, %actor, "calibration lifecycle change");
    Ok(Json(view(&sensor, record, in_force, Some(history))))
}

/// Approves a version for uplink; the sensor's other approved version becomes `superseded`.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/approve",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `approved` (only a `candidate` can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn approve_calibration(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Approved).await
}

/// Rejects a version.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/reject",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `rejected` (only a `candidate` or an `approved` version can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn reject_calibration(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Rejected).await
}

/// Records that a version is loaded on board; the sensor's other uplinked version becomes `superseded`.
#[utoipa::path(
    post,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplinked",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
    ),
    request_body(
        description = "Optional: an empty body or `null` records no note; the content type is not checked.",
        content = Option<Transition>,
    ),
    responses(
        (status = 200, description = "Done: the version with its history.", body = CalibrationView),
        (status = 400, description = "The body is not a valid `Transition`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version's state cannot become `uplinked` (only an `approved` version can).", body = ErrorBody),
        (status = 413, description = "The body exceeds the configured limit.", body = ErrorBody),
    )
)]
async fn mark_uplinked(
    State(s): State<AppState>,
    gate: Gate,
    Extension(caller): Extension<Caller>,
    Path(p): Path<(String, String, i64)>,
    body: Bytes,
) -> Result<Json<CalibrationView>, ApiError> {
    transition(s, gate, caller, p, body, CalibrationStatus::Uplinked).await
}

/// The `json` uplink table: canonical JSON (RFC 8785 form: members sorted,
/// no whitespace) `{bias_nt: [3] (nT), correction: [[3×3]] (C = I + D), fit, format:
/// "magcal-uplink", format_version: 1, input_sha256, method, satellite, sensor, sha256,
/// valid_from (RFC 3339), valid_to (RFC 3339 or null: open-ended), version}`; `sha256` is the
/// SHA-256 of the same canonical object without the `sha256` member.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = Object)]
pub struct UplinkJson(pub serde_json::Value);

/// The `csv` uplink table: a header line and one record, each ended by
/// `\n`: `satellite,sensor,version,method,fit,valid_from,valid_to,correction_11,…,correction_33,
/// bias_1_nt,bias_2_nt,bias_3_nt,input_sha256` (`valid_to` empty when open-ended).
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct UplinkCsv(pub String);

/// The `bin` uplink table: 292 bytes, little-endian, format version 1:
/// magic `MAGC`, version, length, method, fit, calibration version, sensor and satellite ids
/// (64 bytes each, NUL-padded), valid from/to (i64 ns since the Unix epoch; `i64::MAX`:
/// open-ended), C = I + D (9 × f64, row-major), b (3 × f64, nT), SHA-256 of the input samples,
/// and a CRC-32 (ISO-HDLC) of bytes 0..288.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct UplinkBinary(pub Vec<u8>);

/// The `h` uplink table: a C header with the table's constants and the
/// `bin` table as a byte array.
// Documentation type (never built): the schema of a body the handler writes or reads as bytes.
#[derive(ToSchema)]
#[schema(value_type = String)]
pub struct UplinkCHeader(pub String);

/// Query of the uplink export.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct UplinkQuery {
    /// `json` (default), `csv`, `bin` or `h`.
    #[param(pattern = "^(json|csv|bin|h)$")]
    pub format: Option<String>,
}

/// Exports an approved or uplinked version as a flight table.
///
/// The table holds the correction matrix C = I + D, the bias b (nT), the validity window (from
/// the end of the data window, open-ended) and the provenance (method, fit, SHA-256 of the
/// input samples). On board a raw sample B is calibrated as C·B − b.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/uplink",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
        UplinkQuery,
    ),
    responses(
        (status = 200, description = "The table in the requested format, as an attachment.", content(
            (UplinkJson = "application/json"),
            (UplinkCsv = "text/csv"),
            (UplinkBinary = "application/octet-stream"),
            (UplinkCHeader = "text/x-c"),
        ), headers(
            ("Content-Disposition" = String, description = "`attachment; filename=\"...\"`."),
        )),
        (status = 400, description = "An unknown `format`, or `version` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version.", body = ErrorBody),
        (status = 409, description = "The version is not `approved` or `uplinked`.", body = ErrorBody),
        (status = 422, description = "The stored version lacks a field the table needs.", body = ErrorBody),
    )
)]
async fn export_uplink(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
    Query(q): Query<UplinkQuery>,
) -> Result<Response, ApiError> {
    let format: UplinkFormat = match q.format.as_deref() {
        Some(f) => f
            .parse()
            .map_err(|e: UplinkError| ApiError::BadRequest(e.to_string()))?,
        None => UplinkFormat::default(),
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    let record = state.store.calibration(sensor.key, version).await?;
    let table = record.uplink_table(&sat, &sensor.id).map_err(|e| match e {
        UplinkError::NotExportable { .. } => ApiError::Conflict(e.to_string()),
        UplinkError::Field { .. } => ApiError::Unprocessable(e.to_string()),
        other => ApiError::Internal(other.to_string()),
    })?;
    let disposition = format!("attachment; filename=\"{}\"", format.file_name(&table));
    let headers = [
        (header::CONTENT_TYPE, format.media_type().to_string()),
        (header::CONTENT_DISPOSITION, disposition),
    ];
    Ok((headers, format.encode(&table)).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_repeats_no_member_of_the_stored_body() {
        let sensor = Sensor {
            key: 1,
            satellite_id: "sat".into(),
            id: "mag".into(),
            noise_sigma_nt: None,
            created: Epoch::from_unix_ns(0),
        };
        let stored: StoredVersion =
            serde_json::from_str(include_str!("../../tests/data/store-v0/v1.json")).unwrap();
        let record = CalibrationRecord {
            sensor_key: 1,
            version: 3,
            status: CalibrationStatus::Candidate,
            job_id: None,
            start: Epoch::from_unix_ns(0),
            end: Epoch::from_unix_ns(1),
            body: stored,
            created: Epoch::from_unix_ns(0),
            has_residuals: false,
        };
        let text = serde_json::to_string(&view(&sensor, record, Some(2), None)).unwrap();
        // (`noise` has a `method` of its own: the top-level one is the estimator's.)
        for member in [
            "\"method\":\"consistent\"",
            "\"fit\"",
            "\"status\"",
            "\"bias\"",
        ] {
            assert_eq!(text.matches(member).count(), 1, "{member} in {text}");
        }
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["version"], 3, "the record's version: {text}");
        assert_eq!(v["method"], "consistent");
    }
}
