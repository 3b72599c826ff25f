//! Unit tests of the vector model's derivatives and sums.

use super::fit::{self, Layout};

fn theta(layout: &Layout) -> Vec<f64> {
    (0..layout.dim())
        .map(|i| 0.01 * ((i as f64 * 1.7).sin() + 0.3))
        .collect()
}

/// ∂M/∂p_a of the model equals central differences of M, for every parameter of the
/// largest layout (symmetric D, two channels, the time shift).
#[test]
fn model_derivatives_match_finite_differences() {
    let layout = Layout {
        base: 9,
        aux: 2,
        time_shift: true,
    };
    let t = theta(&layout);
    let at = fit::model(&layout, &t);
    let nf = layout.features();
    for a in 0..layout.dim() {
        let h = 1e-6;
        let (mut up, mut dn) = (t.clone(), t.clone());
        up[a] += h;
        dn[a] -= h;
        let (mu, md) = (fit::model(&layout, &up), fit::model(&layout, &dn));
        for i in 0..3 {
            for c in 0..nf {
                let fd = (mu.m[i][c] - md.m[i][c]) / (2.0 * h);
                assert!(
                    (fd - at.dm[a][i][c]).abs() < 1e-8,
                    "parameter {a}, M[{i}][{c}]: {fd} vs {}",
                    at.dm[a][i][c]
                );
            }
        }
    }
}

/// The smaller layouts put the parameters where the larger one does, minus what they omit.
#[test]
fn layouts_place_theta_channels_and_time_shift() {
    let layout = Layout {
        base: 6,
        aux: 1,
        time_shift: true,
    };
    assert_eq!(layout.dim(), 6 + 3 + 3 + 1);
    assert_eq!(layout.theta_at(), 6);
    assert_eq!(layout.c_at(0), 9);
    assert_eq!(layout.dt_at(), 12);
    assert!(
        layout.is_field(0) && layout.is_field(9) && !layout.is_field(6) && !layout.is_field(12)
    );
    assert_eq!(layout.features(), 3 + 1 + 1 + 3 + 3);
}

/// The closed-form scores of the diagnostics equal J̃_kᵀ r̃_k from the model's derivatives.
#[test]
fn closed_form_scores_match_the_model_derivatives() {
    use crate::calibration::noise::Levels;
    let layout = Layout {
        base: 9,
        aux: 2,
        time_shift: true,
    };
    let t = theta(&layout);
    let m = fit::model(&layout, &t);
    let mut f: Vec<f64> = (0..layout.features())
        .map(|i| 0.3 + (i as f64 * 0.77).cos())
        .collect();
    f[3] = 1.0; // the constant feature
    let levels = Levels {
        white: 0.5,
        total: 2.0,
    };
    let got = super::assemble::scores_for_tests(&layout, &m, levels, &f);
    let r = fit::residual(&m.m, &f);
    for a in 0..layout.dim() {
        let j = fit::residual(&m.dm[a], &f);
        let want = (j[0] * r[0] + j[1] * r[1] + j[2] * r[2]) / 2.0 - 0.25 * m.kappa[a];
        assert!((got[a] - want).abs() < 1e-12, "{a}: {} vs {want}", got[a]);
    }
}
