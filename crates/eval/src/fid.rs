//! The Fréchet distance between two sets of embeddings (FID):
//! `|μ₁ − μ₂|² + tr Σ₁ + tr Σ₂ − 2 tr √(Σ₁Σ₂)`, with `Σ` the sample covariance (ddof 1).
//! `tr √(Σ₁Σ₂)` is taken by the symmetric route `Σ √λ(Σ₁^½ Σ₂ Σ₁^½)`, eigenvalues clipped at 0,
//! which needs no inverse and stays finite when the covariances are rank-deficient (fewer
//! samples than dimensions), where SciPy's `sqrtm` of the product can fail.

use nalgebra::{DMatrix, DVector};

use crate::error::{MetricError, Result, same_len};

/// Mean `[D]` and covariance `[D, D]` (ddof 1) of `rows` (`N ≥ 2` rows of width `D`).
fn statistics(what: &'static str, rows: &[Vec<f32>]) -> Result<(DVector<f64>, DMatrix<f64>)> {
    if rows.len() < 2 {
        return Err(MetricError::Empty { what });
    }
    let d = rows[0].len();
    let mut x = DMatrix::<f64>::zeros(rows.len(), d);
    for (i, r) in rows.iter().enumerate() {
        same_len(what, r.len(), d)?;
        for (j, v) in r.iter().enumerate() {
            x[(i, j)] = *v as f64;
        }
    }
    let mu = x.row_mean().transpose();
    for mut row in x.row_iter_mut() {
        row -= mu.transpose();
    }
    let cov = x.transpose() * &x / (rows.len() - 1) as f64;
    Ok((mu, cov))
}

/// `Σ^½` of a symmetric positive semi-definite matrix (negative eigenvalues clipped at 0).
fn sqrt_psd(m: &DMatrix<f64>) -> DMatrix<f64> {
    let e = m.clone().symmetric_eigen();
    let roots = e.eigenvalues.map(|l| l.max(0.0).sqrt());
    &e.eigenvectors * DMatrix::from_diagonal(&roots) * e.eigenvectors.transpose()
}

/// FID between the rows of `real` and of `generated` (`[N, D]` each, `N ≥ 2`).
pub fn fid(real: &[Vec<f32>], generated: &[Vec<f32>]) -> Result<f64> {
    let (mu1, s1) = statistics("fid real rows", real)?;
    let (mu2, s2) = statistics("fid generated rows", generated)?;
    same_len("fid widths (real, generated)", mu1.len(), mu2.len())?;
    let root = sqrt_psd(&s1);
    let mut inner = &root * &s2 * &root;
    inner = (&inner + inner.transpose()) * 0.5;
    let tr_covmean: f64 = inner
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .map(|l| l.max(0.0).sqrt())
        .sum();
    Ok((&mu1 - &mu2).norm_squared() + s1.trace() + s2.trace() - 2.0 * tr_covmean)
}
