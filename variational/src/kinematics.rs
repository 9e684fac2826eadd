//! Finite-strain kinematics shared by the models: logarithmic strains and admissibility.

use crate::MaterialError;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// `det F`, or an error when F is not admissible (det F <= 0 or not finite).
pub fn jacobian(f: &Matrix3<f64>) -> Result<f64, MaterialError> {
    let j = f.determinant();
    if j.is_finite() && j > 0.0 {
        Ok(j)
    } else {
        Err(MaterialError::Inadmissible { determinant: j })
    }
}

/// Spectral decomposition of the left Cauchy-Green tensor `b = F F^T = sum lambda_i^2 n_i (x) n_i`:
/// returns the logarithmic principal stretches `ln lambda_i` and the principal directions
/// (columns), so that the Hencky strain is `log V = sum ln(lambda_i) n_i (x) n_i`.
pub fn log_principal_stretches(f: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let b = f * f.transpose();
    let eig = SymmetricEigen::new(b);
    let logs = eig.eigenvalues.map(|l2| 0.5 * l2.max(f64::MIN_POSITIVE).ln());
    (logs, eig.eigenvectors)
}

/// `sum_i s_i n_i (x) n_i` for principal values `s` and directions `n` (columns).
pub fn from_principal(values: &Vector3<f64>, directions: &Matrix3<f64>) -> Matrix3<f64> {
    directions * Matrix3::from_diagonal(values) * directions.transpose()
}
