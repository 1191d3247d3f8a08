//! Dense linear least squares `min ‖W^{1/2}(A x − b)‖₂` through faer, with a rank report.
//!
//! Two methods:
//! - [`LstsqMethod::Svd`] (default): thin SVD; singular values below `rcond·σ_max` are treated
//!   as zero and the minimum-norm solution is returned, as `numpy.linalg.lstsq` does. Use it
//!   when the system may be rank deficient (collinear targets, unexcited plant modes).
//! - [`LstsqMethod::Qr`]: column-pivoted Householder QR, faster; a rank below the column count
//!   (|R_ii| ≤ rcond·|R_00|) is an error rather than a silently arbitrary solution.
//!
//! `rcond` defaults to `max(m, n)·ε` (LAPACK's and NumPy's choice).
//!
//! ```
//! use nalgebra::{DMatrix, DVector};
//! use core_math::lstsq::Lstsq;
//! // fit y = 1 + 2x through four points
//! let a = DMatrix::from_row_slice(4, 2, &[1., 0., 1., 1., 1., 2., 1., 3.]);
//! let b = DVector::from_row_slice(&[1., 3., 5., 7.]);
//! let sol = Lstsq::default().solve(&a, &b).unwrap();
//! assert_eq!(sol.rank, 2);
//! assert!((sol.x[1] - 2.0).abs() < 1e-12 && sol.residual_norm < 1e-12);
//! ```
use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use nalgebra::{DMatrix, DVector};

use crate::{Error, Result};

/// Which factorisation solves the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LstsqMethod {
    /// Thin SVD, minimum-norm solution for rank-deficient systems.
    #[default]
    Svd,
    /// Column-pivoted QR; rank deficiency is an error.
    Qr,
}

/// Least-squares solver parameters. Defaults: SVD, `rcond = max(m, n)·ε`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lstsq {
    /// The factorisation.
    pub method: LstsqMethod,
    /// Relative threshold for the rank decision; `None` = `max(m, n)·ε`.
    pub rcond: Option<f64>,
}

/// A least-squares solution with its rank report.
#[derive(Debug, Clone, PartialEq)]
pub struct LstsqSolution {
    /// The solution (minimum norm when rank deficient).
    pub x: DVector<f64>,
    /// Numerical rank of the (weighted) system matrix.
    pub rank: usize,
    /// Singular values in decreasing order (SVD), or |R_ii| in pivot order (QR).
    pub singular_values: Vec<f64>,
    /// `σ_max / σ_min` over the full column count (∞ when rank deficient).
    pub condition_number: f64,
    /// ‖W^{1/2}(A x − b)‖₂.
    pub residual_norm: f64,
}

impl Lstsq {
    /// SVD with default `rcond`.
    pub fn svd() -> Self {
        Self::default()
    }
    /// QR with default `rcond`.
    pub fn qr() -> Self {
        Self {
            method: LstsqMethod::Qr,
            rcond: None,
        }
    }
    /// Sets `rcond`.
    pub fn rcond(mut self, rcond: f64) -> Self {
        self.rcond = Some(rcond);
        self
    }

    /// Solves `min ‖A x − b‖`.
    ///
    /// Errors: `b.len() != A.nrows()`, an empty `A`, non-finite entries, invalid `rcond`,
    /// and (QR only) a rank below `A.ncols()` or fewer rows than columns.
    pub fn solve(&self, a: &DMatrix<f64>, b: &DVector<f64>) -> Result<LstsqSolution> {
        self.solve_impl(a, b, None)
    }

    /// Solves `min Σ wᵢ (aᵢ·x − bᵢ)²` (weights ≥ 0, finite).
    pub fn solve_weighted(
        &self,
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        w: &DVector<f64>,
    ) -> Result<LstsqSolution> {
        if w.len() != a.nrows() {
            return Err(Error::SizeMismatch {
                what: "weights",
                expected: a.nrows(),
                got: w.len(),
            });
        }
        if let Some(i) = w.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(Error::InvalidParameter {
                name: "weight",
                value: w[i],
                reason: "weights must be finite and >= 0",
            });
        }
        self.solve_impl(a, b, Some(w))
    }

    fn solve_impl(
        &self,
        a: &DMatrix<f64>,
        b: &DVector<f64>,
        w: Option<&DVector<f64>>,
    ) -> Result<LstsqSolution> {
        let (m, n) = a.shape();
        if m == 0 || n == 0 {
            return Err(Error::TooFew {
                what: "system matrix",
                min: 1,
                got: m * n,
            });
        }
        if b.len() != m {
            return Err(Error::SizeMismatch {
                what: "right-hand side",
                expected: m,
                got: b.len(),
            });
        }
        if let Some(i) = a.transpose().iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "system matrix",
                index: i,
            });
        }
        if let Some(i) = b.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "right-hand side",
                index: i,
            });
        }
        let rcond = self.rcond.unwrap_or(m.max(n) as f64 * f64::EPSILON);
        if !(rcond.is_finite() && rcond >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "rcond",
                value: rcond,
                reason: "must be finite and >= 0",
            });
        }
        let sw = |i: usize| w.map_or(1.0, |w| w[i].sqrt());
        let fa = Mat::<f64>::from_fn(m, n, |i, j| a[(i, j)] * sw(i));
        let fb = Mat::<f64>::from_fn(m, 1, |i, _| b[i] * sw(i));
        let (x, rank, sv) = match self.method {
            LstsqMethod::Svd => solve_svd(&fa, &fb, rcond)?,
            LstsqMethod::Qr => solve_qr(&fa, &fb, rcond)?,
        };
        let smax = sv.iter().copied().fold(0.0, f64::max);
        let smin = if sv.len() == n {
            sv.iter().copied().fold(f64::INFINITY, f64::min)
        } else {
            0.0
        };
        let condition_number = if rank < n || smin == 0.0 {
            f64::INFINITY
        } else {
            smax / smin
        };
        let r = a * &x - b;
        let residual_norm = r
            .iter()
            .enumerate()
            .map(|(i, v)| v * v * sw(i) * sw(i))
            .sum::<f64>()
            .sqrt();
        Ok(LstsqSolution {
            x,
            rank,
            singular_values: sv,
            condition_number,
            residual_norm,
        })
    }
}

fn solve_svd(a: &Mat<f64>, b: &Mat<f64>, rcond: f64) -> Result<(DVector<f64>, usize, Vec<f64>)> {
    let svd = a.thin_svd().map_err(|_| Error::Singular {
        what: "SVD (no convergence)",
        angle_rad: f64::NAN,
    })?;
    let s = svd.S().column_vector();
    let k = s.nrows();
    let sv: Vec<f64> = (0..k).map(|i| s[i]).collect();
    let smax = sv.iter().copied().fold(0.0, f64::max);
    let tol = rcond * smax;
    let u = svd.U();
    let v = svd.V();
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut rank = 0;
    for (i, &si) in sv.iter().enumerate() {
        if si <= tol || si == 0.0 {
            continue;
        }
        rank += 1;
        let mut ub = 0.0;
        for r in 0..a.nrows() {
            ub += u[(r, i)] * b[(r, 0)];
        }
        let c = ub / si;
        for j in 0..n {
            x[j] += v[(j, i)] * c;
        }
    }
    Ok((x, rank, sv))
}

fn solve_qr(a: &Mat<f64>, b: &Mat<f64>, rcond: f64) -> Result<(DVector<f64>, usize, Vec<f64>)> {
    let (m, n) = (a.nrows(), a.ncols());
    if m < n {
        return Err(Error::TooFew {
            what: "rows for a QR least squares (use the SVD method)",
            min: n,
            got: m,
        });
    }
    let qr = a.col_piv_qr();
    let r = qr.R();
    let diag: Vec<f64> = (0..n).map(|i| r[(i, i)].abs()).collect();
    let tol = rcond * diag[0];
    let rank = diag.iter().filter(|d| **d > tol && **d > 0.0).count();
    if rank < n {
        return Err(Error::InvalidParameter {
            name: "rank",
            value: rank as f64,
            reason: "system is rank deficient: QR needs full column rank (use the SVD method)",
        });
    }
    let sol = qr.solve_lstsq(b);
    let x = DVector::from_fn(n, |i, _| sol[(i, 0)]);
    Ok((x, rank, diag))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Naïve reference: normal equations by nalgebra's LU (fine for well-conditioned data).
    fn normal_equations(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
        (a.transpose() * a)
            .lu()
            .solve(&(a.transpose() * b))
            .unwrap()
    }

    #[test]
    fn rank_deficient_gives_minimum_norm() {
        // Two identical columns: x1 + x2 = 2 has minimum-norm solution (1, 1).
        let a = DMatrix::from_row_slice(3, 2, &[1., 1., 2., 2., 3., 3.]);
        let b = DVector::from_row_slice(&[2., 4., 6.]);
        let s = Lstsq::svd().solve(&a, &b).unwrap();
        assert_eq!(s.rank, 1);
        assert!(s.condition_number.is_infinite());
        assert!((s.x[0] - 1.0).abs() < 1e-12 && (s.x[1] - 1.0).abs() < 1e-12);
        assert!(matches!(
            Lstsq::qr().solve(&a, &b),
            Err(Error::InvalidParameter { name: "rank", .. })
        ));
    }

    #[test]
    fn bad_input_is_typed() {
        let a = DMatrix::from_row_slice(2, 1, &[1., f64::NAN]);
        let b = DVector::from_row_slice(&[1., 2.]);
        assert_eq!(
            Lstsq::svd().solve(&a, &b).unwrap_err(),
            Error::NonFinite {
                what: "system matrix",
                index: 1
            }
        );
        let a = DMatrix::from_row_slice(2, 1, &[1., 2.]);
        assert!(matches!(
            Lstsq::svd().solve(&a, &DVector::from_row_slice(&[1.])),
            Err(Error::SizeMismatch { .. })
        ));
        assert!(matches!(
            Lstsq::svd().solve_weighted(&a, &b, &DVector::from_row_slice(&[1., -1.])),
            Err(Error::InvalidParameter { name: "weight", .. })
        ));
    }

    #[test]
    fn weights_equal_row_scaling() {
        let a = DMatrix::from_row_slice(4, 2, &[1., 0., 1., 1., 1., 2., 1., 3.]);
        let b = DVector::from_row_slice(&[1., 2.5, 5., 8.]);
        let w = DVector::from_row_slice(&[1., 4., 9., 0.]);
        let s = Lstsq::svd().solve_weighted(&a, &b, &w).unwrap();
        let aw = DMatrix::from_fn(4, 2, |i, j| a[(i, j)] * w[i].sqrt());
        let bw = DVector::from_fn(4, |i, _| b[i] * w[i].sqrt());
        assert!((s.x.clone() - normal_equations(&aw, &bw)).norm() < 1e-10);
        let q = Lstsq::qr().solve_weighted(&a, &b, &w).unwrap();
        assert!((s.x - q.x).norm() < 1e-10);
    }

    proptest! {
        #[test]
        fn svd_and_qr_match_normal_equations(
            vals in prop::collection::vec(-10.0f64..10.0, 24),
            rhs in prop::collection::vec(-10.0f64..10.0, 8),
        ) {
            let a = DMatrix::from_row_slice(8, 3, &vals);
            let b = DVector::from_row_slice(&rhs);
            let s = Lstsq::svd().solve(&a, &b).unwrap();
            prop_assume!(s.condition_number < 1e6);
            let r = normal_equations(&a, &b);
            prop_assert!((&s.x - &r).norm() < 1e-6 * (1.0 + r.norm()));
            let q = Lstsq::qr().solve(&a, &b).unwrap();
            prop_assert!((&q.x - &r).norm() < 1e-6 * (1.0 + r.norm()));
            prop_assert_eq!(s.rank, 3);
            // residual is orthogonal to the column space
            let res = &a * &s.x - &b;
            prop_assert!((a.transpose() * res).norm() < 1e-8 * (1.0 + b.norm()) * a.norm());
        }
    }
}
