//! Small dense symmetric matrices of run-time size (the extended parameter vector of the
//! flight model has 9 to a few tens of entries): row-major `Vec<f64>`, equilibrated Cholesky,
//! inverse and a Jacobi eigensolver.

/// A square matrix of size `n`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Matrix {
    pub n: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    /// The n×n zero matrix.
    pub fn zeros(n: usize) -> Self {
        Self {
            n,
            data: vec![0.0; n * n],
        }
    }

    /// Entry (i, j).
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.data[i * self.n + j]
    }

    /// Mutable entry (i, j).
    #[inline(always)]
    pub fn at_mut(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.data[i * self.n + j]
    }

    /// Copies the upper triangle into the lower one.
    pub fn mirror_upper(&mut self) {
        for i in 0..self.n {
            for j in 0..i {
                self.data[i * self.n + j] = self.data[j * self.n + i];
            }
        }
    }

    /// vᵀ M v.
    pub fn quad_form(&self, v: &[f64]) -> f64 {
        (0..self.n)
            .map(|i| v[i] * (0..self.n).map(|j| self.at(i, j) * v[j]).sum::<f64>())
            .sum()
    }

    /// A M B for square matrices of equal size.
    pub fn mul(&self, other: &Matrix) -> Matrix {
        let n = self.n;
        let mut out = Matrix::zeros(n);
        for i in 0..n {
            for k in 0..n {
                let a = self.at(i, k);
                for j in 0..n {
                    out.data[i * n + j] += a * other.at(k, j);
                }
            }
        }
        out
    }

    /// The matrix scaled entrywise by `f(i) f(j)`.
    pub fn scaled(&self, f: impl Fn(usize) -> f64) -> Matrix {
        let n = self.n;
        let mut out = self.clone();
        for i in 0..n {
            for j in 0..n {
                out.data[i * n + j] *= f(i) * f(j);
            }
        }
        out
    }
}

/// Cholesky factor of the equilibrated matrix `S M S`, S = diag(1/sqrt(M_ii)).
pub(crate) struct Cholesky {
    l: Matrix,
    scale: Vec<f64>,
}

impl Cholesky {
    /// Factors a symmetric positive definite matrix; `None` if it is not (numerically) PD.
    pub fn factor(m: &Matrix) -> Option<Self> {
        let n = m.n;
        let scale: Vec<f64> = (0..n)
            .map(|i| {
                let d = m.at(i, i);
                if d > 0.0 && d.is_finite() {
                    Some(1.0 / d.sqrt())
                } else {
                    None
                }
            })
            .collect::<Option<_>>()?;
        let mut l = m.scaled(|i| scale[i]);
        for j in 0..n {
            let mut d = l.at(j, j);
            for k in 0..j {
                d -= l.at(j, k) * l.at(j, k);
            }
            if !(d > 1e-15) {
                return None;
            }
            let d = d.sqrt();
            *l.at_mut(j, j) = d;
            for i in j + 1..n {
                let mut v = l.at(i, j);
                for k in 0..j {
                    v -= l.at(i, k) * l.at(j, k);
                }
                *l.at_mut(i, j) = v / d;
            }
        }
        Some(Self { l, scale })
    }

    /// Solves M x = b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = self.l.n;
        let mut y: Vec<f64> = (0..n).map(|i| b[i] * self.scale[i]).collect();
        for i in 0..n {
            let mut v = y[i];
            for k in 0..i {
                v -= self.l.at(i, k) * y[k];
            }
            y[i] = v / self.l.at(i, i);
        }
        for i in (0..n).rev() {
            let mut v = y[i];
            for k in i + 1..n {
                v -= self.l.at(k, i) * y[k];
            }
            y[i] = v / self.l.at(i, i);
        }
        y.iter().zip(&self.scale).map(|(v, s)| v * s).collect()
    }

    /// M⁻¹ (symmetrised).
    pub fn inverse(&self) -> Matrix {
        let n = self.l.n;
        let mut out = Matrix::zeros(n);
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            let col = self.solve(&e);
            for i in 0..n {
                *out.at_mut(i, j) = col[i];
            }
        }
        for i in 0..n {
            for j in 0..i {
                let v = 0.5 * (out.at(i, j) + out.at(j, i));
                *out.at_mut(i, j) = v;
                *out.at_mut(j, i) = v;
            }
        }
        out
    }
}

/// Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix, cyclic Jacobi.
pub(crate) fn symmetric_eigen(m: &Matrix) -> (Vec<f64>, Matrix) {
    let n = m.n;
    let mut a = m.clone();
    let mut v = Matrix::zeros(n);
    for i in 0..n {
        *v.at_mut(i, i) = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a.at(i, j).powi(2))
            .sum();
        let diag: f64 = (0..n).map(|i| a.at(i, i).powi(2)).sum();
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a.at(p, q);
                if apq == 0.0 {
                    continue;
                }
                let theta = (a.at(q, q) - a.at(p, p)) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a.at(k, p);
                    let akq = a.at(k, q);
                    *a.at_mut(k, p) = c * akp - s * akq;
                    *a.at_mut(k, q) = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a.at(p, k);
                    let aqk = a.at(q, k);
                    *a.at_mut(p, k) = c * apk - s * aqk;
                    *a.at_mut(q, k) = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v.at(k, p);
                    let vkq = v.at(k, q);
                    *v.at_mut(k, p) = c * vkp - s * vkq;
                    *v.at_mut(k, q) = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| a.at(i, i).total_cmp(&a.at(j, j)));
    let values = order.iter().map(|&i| a.at(i, i)).collect();
    let mut vectors = Matrix::zeros(n);
    for (col, &i) in order.iter().enumerate() {
        for k in 0..n {
            *vectors.at_mut(k, col) = v.at(k, i);
        }
    }
    (values, vectors)
}

/// Equilibrated condition number of a symmetric PD matrix, with the eigenvectors of the
/// equilibrated matrix (weakest first).
pub(crate) fn equilibrated_condition(m: &Matrix) -> (f64, Matrix) {
    let scale: Vec<f64> = (0..m.n)
        .map(|i| {
            let d = m.at(i, i);
            if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }
        })
        .collect();
    let e = m.scaled(|i| scale[i]);
    let (values, vectors) = symmetric_eigen(&e);
    let lo = values.first().copied().unwrap_or(0.0);
    let hi = values.last().copied().unwrap_or(0.0);
    let cond = if lo > 0.0 { hi / lo } else { f64::INFINITY };
    (cond, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_inverse_and_eigen_agree() {
        let n = 4;
        let mut m = Matrix::zeros(n);
        let a = [
            4.0, 1.0, 0.5, 0.2, 1.0, 3.0, 0.3, 0.1, 0.5, 0.3, 2.0, 0.4, 0.2, 0.1, 0.4, 1.5,
        ];
        m.data.copy_from_slice(&a);
        let inv = Cholesky::factor(&m).unwrap().inverse();
        let id = m.mul(&inv);
        for i in 0..n {
            for j in 0..n {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (id.at(i, j) - want).abs() < 1e-10,
                    "{i},{j}: {}",
                    id.at(i, j)
                );
            }
        }
        let (values, vectors) = symmetric_eigen(&m);
        for c in 0..n {
            for i in 0..n {
                let mv: f64 = (0..n).map(|k| m.at(i, k) * vectors.at(k, c)).sum();
                assert!((mv - values[c] * vectors.at(i, c)).abs() < 1e-10);
            }
        }
        assert!(values.windows(2).all(|w| w[0] <= w[1]));
        let mut bad = m.clone();
        *bad.at_mut(3, 3) = -1.0;
        assert!(Cholesky::factor(&bad).is_none());
    }
}
