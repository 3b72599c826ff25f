//! The residual series of a calibration version, for the console's plots:
//! `GET /satellites/{sat}/sensors/{sensor}/calibrations/{version}/residuals?points=N`.
//!
//! The job stores the series with the version ([`crate::calibration::residuals`]: 2000 fine
//! time bins over the samples' span, 90 dipole-latitude bins of 2°, two 64-bin histograms);
//! this route re-bins it to at most N entries per array (default [`DEFAULT_POINTS`], 1 to
//! [`TIME_BINS`]). A version without a stored series (stored before series existed, or whose
//! series could not be computed) is a 404.
//!
//! A vector version (method `vector`) also has the residual along each body axis against
//! time ([`crate::calibration::axis_residuals`], member `body_axes`, re-binned the same way;
//! `null` for other versions and for vector versions stored before the per-axis series).

use axum::Json;
use axum::extract::{Path, Query, State};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth;
use super::error::ErrorBody;
use super::{ApiError, AppState};
use crate::calibration::axis_residuals::{AxisResidualSeries, AxisStats};
use crate::calibration::residuals::{
    Bin, Histogram, HistogramBin, ResidualError, ResidualSeries, Stats, TIME_BINS,
};
use crate::store::{Role, StoreError};
use crate::time::Epoch;

/// Points of an answer when `points` is not given.
pub const DEFAULT_POINTS: usize = 400;

/// The routes of this resource.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::default().routes(auth::role(Role::Viewer, routes!(get_residuals)))
}

/// Query of the residual series.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ResidualQuery {
    /// At most this many entries in each array of the answer (default 400; 1 to 2000, the
    /// stored time resolution).
    #[param(minimum = 1, maximum = 2000)]
    pub points: Option<i64>,
}

/// Mean, min and max of a scalar residual over the samples of a bin, nT.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualStats {
    /// Mean, nT (weighted by the samples).
    pub mean: f64,
    /// Smallest value, nT.
    pub min: f64,
    /// Largest value, nT.
    pub max: f64,
}

impl From<Stats> for ResidualStats {
    fn from(s: Stats) -> Self {
        Self {
            mean: s.mean,
            min: s.min,
            max: s.max,
        }
    }
}

/// A time bin: the samples with `start <= time < end`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualTimeBin {
    /// Start of the bin (inclusive), RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub start: String,
    /// End of the bin (exclusive), RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub end: String,
    /// Samples in the bin (at least 1: empty bins are left out).
    pub samples: u64,
    /// Mean dipole (geomagnetic) latitude of the samples, deg.
    pub magnetic_latitude_deg: f64,
    /// |B| − |R| before calibration, nT.
    pub before: ResidualStats,
    /// |(I+D)B − b| − |R| after calibration, nT.
    pub after: ResidualStats,
}

/// A dipole-latitude bin: the samples with `lower_deg <= latitude < upper_deg` (the last bin
/// includes 90°).
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualLatitudeBin {
    /// Lower edge, deg.
    pub lower_deg: f64,
    /// Upper edge, deg.
    pub upper_deg: f64,
    /// Samples in the bin (at least 1: empty bins are left out).
    pub samples: u64,
    /// Mean dipole latitude of the samples, deg.
    pub magnetic_latitude_deg: f64,
    /// |B| − |R| before calibration, nT.
    pub before: ResidualStats,
    /// |(I+D)B − b| − |R| after calibration, nT.
    pub after: ResidualStats,
}

/// A histogram bin: the samples with `lower_nt <= residual < upper_nt`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualHistogramBin {
    /// Lower edge, nT.
    pub lower_nt: f64,
    /// Upper edge, nT.
    pub upper_nt: f64,
    /// Samples in it (zero included).
    pub samples: u64,
}

/// The histogram of one residual over all samples: consecutive equal bins over ±4 times the
/// calibration's residual RMS, and the samples outside that range.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualHistogram {
    /// The bins, ascending, contiguous.
    pub bins: Vec<ResidualHistogramBin>,
    /// Samples below the first bin.
    pub below: u64,
    /// Samples at or above the end of the last bin.
    pub above: u64,
}

/// The histograms before and after calibration.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualHistograms {
    /// Of |B| − |R|.
    pub before: ResidualHistogram,
    /// Of |(I+D)B − b| − |R|.
    pub after: ResidualHistogram,
}

/// Mean, min, max and RMS of one body axis' residual over the samples of a bin, nT.
#[derive(Debug, Serialize, ToSchema)]
pub struct AxisResidualStats {
    /// Mean, nT (weighted by the samples).
    pub mean: f64,
    /// Smallest value, nT.
    pub min: f64,
    /// Largest value, nT.
    pub max: f64,
    /// Root mean square, nT: over all bins, sqrt(Σ samples·rms² / Σ samples) is the RMS over
    /// every sample (the version's `vector.residual_rms_nt`).
    pub rms: f64,
}

impl From<AxisStats> for AxisResidualStats {
    fn from(s: AxisStats) -> Self {
        Self {
            mean: s.mean,
            min: s.min,
            max: s.max,
            rms: s.rms,
        }
    }
}

/// A time bin of the per-axis residuals: the samples with `start <= time < end`.
#[derive(Debug, Serialize, ToSchema)]
pub struct AxisResidualTimeBin {
    /// Start of the bin (inclusive), RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub start: String,
    /// End of the bin (exclusive), RFC 3339 UTC.
    #[schema(format = DateTime)]
    pub end: String,
    /// Samples in the bin (at least 1: empty bins are left out).
    pub samples: u64,
    /// Residual along the body x axis, nT.
    pub x: AxisResidualStats,
    /// Residual along the body y axis, nT.
    pub y: AxisResidualStats,
    /// Residual along the body z axis, nT.
    pub z: AxisResidualStats,
}

/// The residual of a vector version along each body axis against time: the calibrated field
/// in the body frame minus the reference, `C E − Q b − Σ_j Q c_j (x_j − reference_j) −
/// (R + δt Ṙ)` (the version's `vector` member), over the samples the fit used (its rejected
/// outliers left out).
#[derive(Debug, Serialize, ToSchema)]
pub struct BodyAxisResiduals {
    /// Samples binned.
    pub samples: u64,
    /// Samples left out because a value was not finite.
    pub skipped: u64,
    /// The time bins, in time order (the same bin edges as `bins` when no sample is an
    /// outlier).
    pub bins: Vec<AxisResidualTimeBin>,
}

/// The scalar residuals of a version before and after calibration, binned by time, by dipole
/// latitude and as histograms; every array has at most `points` entries.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResidualSeriesView {
    /// Satellite id.
    pub satellite: String,
    /// Sensor id.
    pub sensor: String,
    /// Version number.
    pub version: i64,
    /// The `points` the answer was binned to.
    pub points: usize,
    /// Samples binned (every sample of the version's window, outliers included).
    pub samples: u64,
    /// Samples left out because a value was not finite.
    pub skipped: u64,
    /// The time bins, in time order (for residual against time).
    pub bins: Vec<ResidualTimeBin>,
    /// The dipole-latitude bins, south to north (for residual against magnetic latitude).
    pub latitude_bins: Vec<ResidualLatitudeBin>,
    /// Histograms of both residuals over all samples.
    pub histogram: ResidualHistograms,
    /// A vector version's residual along each body axis against time; `null` for other
    /// methods (and vector versions stored before the per-axis series).
    pub body_axes: Option<BodyAxisResiduals>,
}

/// The residual series of a version, re-binned to at most `points` entries per array.
///
/// `before` is |B| − |R| (raw sensor magnitude minus the IGRF-14 magnitude at the sample),
/// `after` is |(I+D)B − b| − |R| with the version's estimate; for a flight model, with its
/// (b, D) alone (b0 at the channels' reference values and D0: the channel terms and the
/// external field are not applied). Re-binning merges consecutive stored bins: the mean is
/// weighted by the samples, min and max are those of the merged bins, samples are summed.
/// A vector version also has `body_axes`: the residual along each body axis against time
/// (mean, min, max and RMS per bin; the RMS over the bins is its `vector.residual_rms_nt`),
/// `null` for every other version.
#[utoipa::path(
    get,
    path = "/satellites/{sat}/sensors/{sensor}/calibrations/{version}/residuals",
    tag = "calibrations",
    params(
        ("sat" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Satellite id."),
        ("sensor" = String, Path, pattern = "^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", max_length = 64, description = "Sensor id."),
        ("version" = i64, Path, minimum = 1, description = "Version number (1, 2, 3, … per sensor)."),
        ResidualQuery,
    ),
    responses(
        (status = 200, description = "The binned residuals (with `body_axes` for a vector version).", body = ResidualSeriesView),
        (status = 400, description = "`version` or `points` is not an integer.", body = ErrorBody),
        (status = 404, description = "No such satellite, sensor or version, or the version has no residual series (stored before series were computed).", body = ErrorBody),
        (status = 422, description = "`points` is below 1 or above 2000.", body = ErrorBody),
    )
)]
async fn get_residuals(
    State(state): State<AppState>,
    Path((sat, sensor, version)): Path<(String, String, i64)>,
    Query(q): Query<ResidualQuery>,
) -> Result<Json<ResidualSeriesView>, ApiError> {
    let points = match q.points {
        None => DEFAULT_POINTS,
        Some(n) if (1..=TIME_BINS as i64).contains(&n) => n as usize,
        Some(n) => {
            return Err(ApiError::Unprocessable(format!(
                "points: {n}, must be 1 to {TIME_BINS} (the stored resolution)"
            )));
        }
    };
    let sensor = state.store.sensor(&sat, &sensor).await?;
    // A stored series implies its version (foreign key): the version document is read only
    // to tell "no such version" from "no series".
    let Some(stored) = state
        .store
        .calibration_residuals(sensor.key, version)
        .await?
    else {
        state.store.calibration(sensor.key, version).await?;
        return Err(ApiError::NotFound(format!(
            "calibration version {version} of {}/{} has no residual series (it was stored before \
             the jobs computed them, or they could not be computed); run a new job over its window",
            sensor.satellite_id, sensor.id
        )));
    };
    let corrupt = |e: ResidualError| StoreError::Corrupt(format!("version {version}: {e}"));
    let series = ResidualSeries::from_bytes(&stored.series).map_err(corrupt)?;
    let axes = stored
        .axes
        .as_deref()
        .map(AxisResidualSeries::from_bytes)
        .transpose()
        .map_err(corrupt)?;
    let unprocessable = |e: ResidualError| ApiError::Unprocessable(e.to_string());
    let mut view =
        build(&series, points, (sensor.satellite_id, sensor.id, version)).map_err(unprocessable)?;
    view.body_axes = axes
        .map(|a| body_axes(&a, points))
        .transpose()
        .map_err(unprocessable)?;
    Ok(Json(view))
}

/// The per-axis answer from its stored series.
fn body_axes(
    series: &AxisResidualSeries,
    points: usize,
) -> Result<BodyAxisResiduals, ResidualError> {
    let rfc3339 = |ns: i64| Epoch::from_unix_ns(ns).to_rfc3339();
    let bins = series
        .time_bins(points)?
        .into_iter()
        .map(|t| {
            let [x, y, z] = t.bin.axes.map(AxisResidualStats::from);
            AxisResidualTimeBin {
                start: rfc3339(t.start_ns),
                end: rfc3339(t.end_ns),
                samples: t.bin.samples,
                x,
                y,
                z,
            }
        })
        .collect();
    Ok(BodyAxisResiduals {
        samples: series.samples(),
        skipped: series.skipped,
        bins,
    })
}

/// The answer for version `version` of `satellite`/`sensor` from its stored series.
fn build(
    series: &ResidualSeries,
    points: usize,
    (satellite, sensor, version): (String, String, i64),
) -> Result<ResidualSeriesView, ResidualError> {
    let rfc3339 = |ns: i64| Epoch::from_unix_ns(ns).to_rfc3339();
    let bins = series
        .time_bins(points)?
        .into_iter()
        .map(|t| ResidualTimeBin {
            start: rfc3339(t.start_ns),
            end: rfc3339(t.end_ns),
            samples: t.bin.samples,
            magnetic_latitude_deg: t.bin.latitude_deg,
            before: t.bin.before.into(),
            after: t.bin.after.into(),
        })
        .collect();
    let latitude_bins = series
        .latitude_bins(points)?
        .into_iter()
        .map(|l| {
            let Bin {
                samples,
                latitude_deg,
                before,
                after,
                ..
            } = l.bin;
            ResidualLatitudeBin {
                lower_deg: l.lower_deg,
                upper_deg: l.upper_deg,
                samples,
                magnetic_latitude_deg: latitude_deg,
                before: before.into(),
                after: after.into(),
            }
        })
        .collect();
    let (before, after) = series.histograms(points)?;
    let histogram = |bins: Vec<HistogramBin>, h: &Histogram| ResidualHistogram {
        bins: bins
            .into_iter()
            .map(|b| ResidualHistogramBin {
                lower_nt: b.lower_nt,
                upper_nt: b.upper_nt,
                samples: b.samples,
            })
            .collect(),
        below: h.below,
        above: h.above,
    };
    Ok(ResidualSeriesView {
        satellite,
        sensor,
        version,
        points,
        samples: series.samples(),
        skipped: series.skipped,
        bins,
        latitude_bins,
        histogram: ResidualHistograms {
            before: histogram(before, &series.histogram_before),
            after: histogram(after, &series.histogram_after),
        },
        body_axes: None,
    })
}
