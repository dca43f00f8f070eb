//! Leading singular subspaces and principal angles between subspaces.

use faer::{Mat, MatRef};

use crate::TensorError;

/// The left singular vectors (columns, by decreasing singular value) and the
/// singular values of `m`, from faer's thin SVD.
///
/// # Errors
/// [`TensorError::NoConvergence`] if the SVD fails; `mode` only labels the error.
pub fn left_singular(m: MatRef<'_, f64>, mode: usize) -> Result<(Mat<f64>, Vec<f64>), TensorError> {
    let k = m.nrows().min(m.ncols());
    if k == 0 {
        return Ok((Mat::zeros(m.nrows(), 0), Vec::new()));
    }
    let svd = m.thin_svd().map_err(|_| TensorError::NoConvergence { what: "SVD", mode })?;
    let s = svd.S().column_vector();
    let values = (0..k).map(|i| s[i]).collect();
    Ok((svd.U().to_owned(), values))
}

/// The eigenvectors (columns, by decreasing eigenvalue) and eigenvalues of a
/// symmetric matrix, from faer's self-adjoint eigendecomposition (which sorts
/// them increasingly; they are reversed here).
///
/// # Errors
/// [`TensorError::NoConvergence`] if the eigendecomposition fails; `mode` only
/// labels the error.
///
/// # Panics
/// If `m` is not square.
#[track_caller]
pub fn symmetric_eigen_descending(m: MatRef<'_, f64>, mode: usize) -> Result<(Mat<f64>, Vec<f64>), TensorError> {
    assert_eq!(m.nrows(), m.ncols(), "an eigendecomposition needs a square matrix");
    let n = m.nrows();
    let evd = m
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|_| TensorError::NoConvergence { what: "self-adjoint eigendecomposition", mode })?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let values = (0..n).rev().map(|i| s[i]).collect();
    let vectors = Mat::from_fn(n, n, |i, j| u[(i, n - 1 - j)]);
    Ok((vectors, values))
}

/// The principal angles (radians, increasing) between the column spaces of `a`
/// and `b`, from orthonormal bases `Q_a`, `Q_b` (thin QR): the cosines are the
/// singular values of `Q_a^T Q_b` and, for subspaces of equal dimension, the
/// sines those of `Q_b - Q_a Q_a^T Q_b`; `atan2` of the pair keeps small angles
/// accurate (an arccosine alone resolves nothing below about 1e-8). Factors of
/// a Tucker model are defined up to sign and rotation, so comparing them means
/// comparing these angles.
///
/// # Panics
/// If `a` and `b` have different numbers of rows.
#[track_caller]
pub fn principal_angles(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Vec<f64> {
    assert_eq!(a.nrows(), b.nrows(), "subspaces of different ambient dimensions");
    let qa = a.qr().compute_thin_Q();
    let qb = b.qr().compute_thin_Q();
    let cross = qa.transpose() * &qb;
    let k = cross.nrows().min(cross.ncols());
    let singular = |m: &Mat<f64>| -> Option<Vec<f64>> {
        let svd = m.thin_svd().ok()?;
        let s = svd.S().column_vector();
        Some((0..m.nrows().min(m.ncols())).map(|i| s[i]).collect())
    };
    let Some(cosines) = singular(&cross) else {
        return vec![f64::NAN; k];
    };
    let mut angles: Vec<f64> = if qa.ncols() == qb.ncols() {
        let residual = &qb - &qa * &cross;
        match singular(&residual) {
            // Cosines decrease while sines increase: pair the i-th largest cosine
            // with the i-th smallest sine.
            Some(sines) => cosines.iter().zip(sines.iter().rev()).map(|(c, s)| s.atan2(*c)).collect(),
            None => cosines.iter().map(|c| c.clamp(-1.0, 1.0).acos()).collect(),
        }
    } else {
        cosines.iter().map(|c| c.clamp(-1.0, 1.0).acos()).collect()
    };
    angles.sort_by(f64::total_cmp);
    angles
}
