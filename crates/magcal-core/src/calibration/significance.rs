//! Whether a group of parameters is distinguishable from zero: the Wald test under the
//! reported covariance (`docs/estimators.md#fit-selection`).
//!
//! For the parameters x_A of a group and their covariance block P_AA, `W = x_Aᵀ P_AA⁻¹ x_A` is
//! χ²-distributed with |A| degrees of freedom when the true x_A is zero. The group is
//! significant when W exceeds the 99.9 % quantile (16.27 for the three parameters a larger fit
//! adds): at most one false "significant" in a thousand fits of a smaller true model.

use std::ops::Range;

use super::linalg;

/// The 99.9 % quantile of χ² with 3 degrees of freedom.
pub const CHI2_3_999: f64 = 16.266;

/// The Wald statistic of a group of three parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Wald {
    /// The parameters tested, in order.
    pub parameters: Vec<String>,
    /// W = xᵀ P⁻¹ x.
    pub statistic: f64,
    /// The threshold W must exceed (the 99.9 % quantile of χ²₃).
    pub threshold: f64,
}

impl Wald {
    /// Whether the group is significant.
    pub fn significant(&self) -> bool {
        self.statistic > self.threshold
    }
}

/// The Wald test of the three parameters `group` of `values` under `covariance` (9×9, the
/// parameter order). A singular block counts as not significant (W = 0).
pub(crate) fn wald(values: &[f64; 9], covariance: &[[f64; 9]; 9], group: Range<usize>) -> Wald {
    let idx: Vec<usize> = group.collect();
    debug_assert_eq!(idx.len(), 3);
    let block: [[f64; 3]; 3] =
        std::array::from_fn(|i| std::array::from_fn(|j| covariance[idx[i]][idx[j]]));
    let x: [f64; 3] = std::array::from_fn(|i| values[idx[i]]);
    let statistic = linalg::EquilibratedCholesky::factor(&block)
        .map_or(0.0, |chol| linalg::dot(&x, &chol.solve(&x)));
    Wald {
        parameters: idx
            .iter()
            .map(|&i| super::PARAMETER_NAMES[i].to_string())
            .collect(),
        statistic,
        threshold: CHI2_3_999,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wald_statistic_is_the_sum_of_squared_z_for_a_diagonal_block() {
        let mut cov = [[0.0; 9]; 9];
        for (i, row) in cov.iter_mut().enumerate() {
            row[i] = 4.0;
        }
        let mut values = [0.0; 9];
        values[6] = 2.0;
        values[7] = -4.0;
        values[8] = 6.0;
        let w = wald(&values, &cov, 6..9);
        assert!((w.statistic - (1.0 + 4.0 + 9.0)).abs() < 1e-12);
        assert!(!w.significant());
        values[8] = 8.0;
        assert!(wald(&values, &cov, 6..9).significant());
        assert_eq!(w.parameters, ["D12", "D13", "D23"]);
    }
}
