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

/// Gauss-Legendre points and weights on [-1, 1] (Newton on the Legendre polynomial).
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let legendre = |x: f64| {
        let (mut p0, mut p1) = (1.0, x);
        for k in 2..=n {
            let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
            p0 = p1;
            p1 = p2;
        }
        (p1, n as f64 * (x * p1 - p0) / (x * x - 1.0))
    };
    let mut points = vec![0.0; n];
    let mut weights = vec![0.0; n];
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (p, dp) = legendre(x);
            let dx = p / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let (_, dp) = legendre(x);
        points[i] = x;
        weights[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (points, weights)
}
