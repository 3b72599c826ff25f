//! What the data can see (`docs/estimators.md#observability`): the bias direction determined
//! worst, and how the field direction spreads along its principal axes in the sensor frame.
//!
//! A spacecraft that holds a fixed attitude to its orbit (the ISS flies LVLH) sees the field
//! turn mostly in one plane of the sensor frame; the bias and scale along the plane's normal
//! are then seen only through the variation of |R|. Both figures go into the result, and a
//! planar field is a warning naming the normal.

use super::linalg::{self, Vec3};
use super::model::Params;
use super::problem::Problem;
use super::quality::{Warning, WarningCode};

/// Observability figures of a calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Observability {
    /// Unit vector, sensor axes: the bias direction with the largest reported variance.
    pub weakest_bias_direction: [f64; 3],
    /// 3σ of the bias along that direction, field units (nT in the service).
    pub weakest_bias_sigma3: f64,
    /// Principal axes of the spread of the calibrated field direction, unit vectors in sensor
    /// axes, in ascending order of spread (the first is the normal of a planar field).
    pub field_direction_axes: [[f64; 3]; 3],
    /// RMS of the unit field direction about its mean along each axis (dimensionless; about
    /// 0.58 each for a full sphere of directions), ascending.
    pub field_direction_rms: [f64; 3],
}

/// Ratio of the smallest to the largest direction spread below which the field counts as
/// planar.
pub(crate) const PLANAR_RATIO: f64 = 0.25;

/// At most this many samples enter the direction spread (a strided subsample).
const SPREAD_SAMPLES: usize = 65_536;

/// The figures at `params` over the included samples; `covariance` is the reported 9×9
/// covariance in the caller's units.
pub(crate) fn analyse(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
    covariance: &[[f64; 9]; 9],
) -> Observability {
    let bias: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| covariance[i][j]));
    let (weakest_bias_direction, weakest_bias_sigma3) = weakest_bias(&bias);
    let (axes, rms) = direction_spread(problem, included, params);
    Observability {
        weakest_bias_direction,
        weakest_bias_sigma3,
        field_direction_axes: axes,
        field_direction_rms: rms,
    }
}

/// The weakest-determined direction of the bias (sensor axes, unit) and its 3σ, from the
/// bias block of a covariance: its largest eigenvalue's eigenvector and 3·√λ.
pub(crate) fn weakest_bias(bias_covariance: &[[f64; 3]; 3]) -> ([f64; 3], f64) {
    let (values, vectors) = linalg::symmetric_eigen(bias_covariance);
    (
        [vectors[0][2], vectors[1][2], vectors[2][2]],
        3.0 * values[2].max(0.0).sqrt(),
    )
}

/// Principal axes and RMS of the calibrated unit directions u_k about their mean.
fn direction_spread(
    problem: &Problem<'_>,
    included: &[bool],
    params: &Params,
) -> ([[f64; 3]; 3], [f64; 3]) {
    let stride = included.len().div_ceil(SPREAD_SAMPLES).max(1);
    let (mut sum, mut outer, mut n) = ([0.0; 3], [[0.0; 3]; 3], 0.0);
    for k in (0..included.len()).step_by(stride).filter(|&k| included[k]) {
        let a = params.apply(&problem.sample(k).0);
        let rho = linalg::norm3(&a);
        if !(rho > 0.0) {
            continue;
        }
        let u: Vec3 = a.map(|v| v / rho);
        for i in 0..3 {
            sum[i] += u[i];
            for j in 0..3 {
                outer[i][j] += u[i] * u[j];
            }
        }
        n += 1.0;
    }
    let n = f64::max(n, 1.0);
    let cov: [[f64; 3]; 3] = std::array::from_fn(|i| {
        std::array::from_fn(|j| outer[i][j] / n - sum[i] * sum[j] / (n * n))
    });
    let (values, vectors) = linalg::symmetric_eigen(&cov);
    let axes = std::array::from_fn(|c| [vectors[0][c], vectors[1][c], vectors[2][c]]);
    (axes, values.map(|v| v.max(0.0).sqrt()))
}

/// The `planar_field` warning when the direction spread along one axis is below
/// [`PLANAR_RATIO`] of the largest.
pub(crate) fn planar_warning(o: &Observability) -> Option<Warning> {
    let rms = o.field_direction_rms;
    if !(rms[2] > 0.0) || rms[0] >= PLANAR_RATIO * rms[2] {
        return None;
    }
    let normal = o.field_direction_axes[0];
    let nearest = (0..3)
        .max_by(|&a, &b| normal[a].abs().total_cmp(&normal[b].abs()))
        .unwrap_or(2);
    let sign = if normal[nearest] < 0.0 { "-" } else { "+" };
    Some(Warning::new(
        WarningCode::PlanarField,
        format!(
            "the field turns mostly in one plane of the sensor frame: its direction spreads {:.3} along the normal ({:.3}, {:.3}, {:.3}) (nearest the sensor {sign}{} axis) against {:.3} in the plane; the bias and scale along that axis are seen only through |R| (the weakest bias direction has 3-sigma {:.1}); prefer a bias or diagonal fit, a longer window, or attitude slews out of the plane",
            rms[0],
            normal[0],
            normal[1],
            normal[2],
            ["x", "y", "z"][nearest],
            rms[2],
            o.weakest_bias_sigma3
        ),
    ))
}
