//! Finite-strain kinematics shared by the models: logarithmic strains and admissibility.

use crate::MaterialError;
use nalgebra::{Matrix3, Vector3};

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
    let (squares, directions) = symmetric_eigen3(&(f * f.transpose()));
    (squares.map(|l2| 0.5 * l2.max(f64::MIN_POSITIVE).ln()), directions)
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

/// Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations: eigenvalues and
/// orthonormal eigenvectors (columns), `a = Q diag(l) Q^T` to round-off. Robust for repeated
/// eigenvalues (where closed forms lose their eigenvectors) and several times faster than a
/// general-size iterative solver for this size.
pub fn symmetric_eigen3(a: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    // The rotations act on the symmetric storage (Numerical Recipes' update: the diagonal moves
    // by -+t a_pr, the rotated pair's off-diagonal vanishes, the other two rotate), a third of
    // the work of forming J^T m J, and the iterate stays exactly symmetric.
    let mut diagonal = [a[(0, 0)], a[(1, 1)], a[(2, 2)]];
    let mut off = [a[(0, 1)], a[(0, 2)], a[(1, 2)]];
    let mut q = Matrix3::identity();
    let scale = a.norm().max(f64::MIN_POSITIVE);
    // (p, r, slot of a_pr, slot of a_pk, slot of a_rk) with k the third index.
    const ROTATIONS: [(usize, usize, usize, usize, usize); 3] = [(0, 1, 0, 1, 2), (0, 2, 1, 0, 2), (1, 2, 2, 0, 1)];
    for _sweep in 0..12 {
        let sum = off[0] * off[0] + off[1] * off[1] + off[2] * off[2];
        if sum <= (1e-17 * scale).powi(2) {
            break;
        }
        for (p, r, pr, pk, rk) in ROTATIONS {
            let apr = off[pr];
            if apr == 0.0 {
                continue;
            }
            // Rotation angle annihilating a_pr (Numerical Recipes' stable form).
            let theta = (diagonal[r] - diagonal[p]) / (2.0 * apr);
            let t = if theta == 0.0 { 1.0 } else { theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt()) };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            diagonal[p] -= t * apr;
            diagonal[r] += t * apr;
            off[pr] = 0.0;
            let (apk, ark) = (off[pk], off[rk]);
            off[pk] = c * apk - s * ark;
            off[rk] = s * apk + c * ark;
            for k in 0..3 {
                let (qkp, qkr) = (q[(k, p)], q[(k, r)]);
                q[(k, p)] = c * qkp - s * qkr;
                q[(k, r)] = s * qkp + c * qkr;
            }
        }
    }
    (Vector3::from(diagonal), q)
}

#[cfg(test)]
mod tests {
    use super::symmetric_eigen3;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn jacobi_eigen_reconstructs_and_is_orthonormal() {
        let mut seed = 7u64;
        let mut rand = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut cases: Vec<Matrix3<f64>> = (0..200)
            .map(|_| {
                let f = Matrix3::from_fn(|_, _| rand()) + Matrix3::identity();
                f * f.transpose()
            })
            .collect();
        // Repeated and nearly repeated eigenvalues.
        cases.push(Matrix3::identity());
        cases.push(Matrix3::from_diagonal(&Vector3::new(2.0, 2.0, 1.0)));
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        cases.push(r * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0 + 1e-12, 3.0)) * r.transpose());
        for a in cases {
            let (l, q) = symmetric_eigen3(&a);
            let back = q * Matrix3::from_diagonal(&l) * q.transpose();
            assert!((back - a).norm() <= 1e-14 * a.norm(), "{:e}", (back - a).norm() / a.norm());
            assert!((q.transpose() * q - Matrix3::identity()).norm() < 1e-14);
        }
    }
}
