//! Rigid indenters (**ours**): a frictionless sphere moving at a prescribed velocity and
//! pressed into one body by a penalty, for quasi-static indentation in the variational mode
//! (#20).
//!
//! Seizing contact (METHOD 5) couples bodies through the material points whose
//! neighbourhoods hold nodes of both and through the nodal masses they share; without inertia
//! only the first remains, and it cannot hold a rigid surface. The indenter is instead a
//! unilateral condition on the body's material points, where the body's geometry is: a point
//! stands for its cell, whose face lies `delta_p` (half the point's spacing along the
//! indenter's motion) ahead of it, so the point meets the sphere moved on by `delta_p`,
//! centre `c_p(t) = c_0 + v t + delta_p v / |v|` (same radius `R`: the contact's curvature is
//! the sphere's). The penalty energy is `Phi = sum_p kappa / 2 g_p^2`,
//! `g_p = max(0, R - |x_p - c_p|)` with `x_p = sum_a N_a(X_p) y_a`. Its force on node `a` is
//! `f_a = sum_p N_a(X_p) kappa g_p n_p`, `n_p = (x_p - c_p) / |x_p - c_p|` (normal to the
//! sphere: frictionless), and Newton's tangent takes
//! `sum_p N_a N_b kappa n_p n_p^T`: the Hessian without the sphere's curvature term
//! `-kappa g_p / |x_p - c_p| (I - n_p n_p^T)`, which is negative across the normal and, with
//! `kappa` a hundred times a node's own stiffness, can make the tangent indefinite. A
//! penalty on the nodes instead (tried first) pushed a corner node of the block's surface,
//! held by little material, out of the sphere without loading the block. The force on the
//! indenter is `-sum_p kappa g_p n_p`.

use nalgebra::{Matrix3, Vector3};

/// One rigid sphere moving at a prescribed velocity, pressing on the material points `points`.
#[derive(Clone, Debug, PartialEq)]
pub struct Indenter {
    /// Centre at t = 0.
    pub center: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub radius: f64,
    /// The penalty stiffness `kappa` of a material point inside it (N/m).
    pub stiffness: f64,
    /// The body's material points.
    pub points: std::ops::Range<usize>,
}

impl Indenter {
    /// `c(t) = c_0 + v t`.
    pub fn center_at(&self, time: f64) -> Vector3<f64> {
        self.center + self.velocity * time
    }

    /// The direction of motion (down the z axis for an indenter at rest).
    fn direction(&self) -> Vector3<f64> {
        self.velocity.try_normalize(0.0).unwrap_or(-Vector3::z())
    }

    /// Depth `g` and outward normal `n` of a material point at `x` with cell half-extent
    /// `delta` along the motion, against the sphere centred at `c` (`None` outside). A point
    /// at the centre itself is pushed along the motion.
    fn penetration(&self, x: &Vector3<f64>, delta: f64, c: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let d = x - (c + self.direction() * delta);
        let distance = d.norm();
        if distance >= self.radius {
            return None;
        }
        let normal = if distance > 1e-12 * self.radius { d / distance } else { self.direction() };
        Some((self.radius - distance, normal))
    }

    /// The half-extent of a point's cell along the motion, from its spacing per axis.
    fn half_extent(&self, spacing: &Vector3<f64>) -> f64 {
        0.5 * spacing.component_mul(&self.direction()).abs().sum()
    }
}

/// The indenters' penalty at the material points' positions `x` and time `time`.
#[derive(Clone, Debug, Default)]
pub struct IndenterContact {
    /// `kappa g_p n_p` of every material point (zero outside every indenter); the nodes' share
    /// is `N_a(X_p)` of it.
    pub point_force: Vec<Vector3<f64>>,
    /// `Phi`.
    pub energy: f64,
    /// `kappa n_p n_p^T` of every material point.
    pub point_stiffness: Vec<Matrix3<f64>>,
    /// The force on each indenter.
    pub on_indenters: Vec<Vector3<f64>>,
    /// `f_a = sum_p N_a(X_p) kappa g_p n_p` of every node, once gathered (empty until then).
    pub nodal_force: Vec<Vector3<f64>>,
}

/// The penalty of all `indenters` on the material points at `x` (spacings `spacing`; failed
/// points take no part) at `time`; `None` without indenters. Summed over the points in
/// order: independent of the thread count.
pub fn contact(
    indenters: &[Indenter],
    x: &[Vector3<f64>],
    spacing: &[Vector3<f64>],
    failed: &[bool],
    time: f64,
) -> Option<IndenterContact> {
    if indenters.is_empty() {
        return None;
    }
    let mut c = IndenterContact {
        point_force: vec![Vector3::zeros(); x.len()],
        point_stiffness: vec![Matrix3::zeros(); x.len()],
        ..Default::default()
    };
    for indenter in indenters {
        let centre = indenter.center_at(time);
        let mut on_indenter = Vector3::zeros();
        for p in indenter.points.clone().filter(|&p| !failed[p]) {
            let delta = indenter.half_extent(&spacing[p]);
            if let Some((g, n)) = indenter.penetration(&x[p], delta, &centre) {
                let f = n * (indenter.stiffness * g);
                c.point_force[p] += f;
                c.point_stiffness[p] += n * n.transpose() * indenter.stiffness;
                on_indenter -= f;
                c.energy += 0.5 * indenter.stiffness * g * g;
            }
        }
        c.on_indenters.push(on_indenter);
    }
    Some(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The force is minus the energy's gradient, and the force's Jacobian is the tangent
    /// block plus the curvature term `-kappa g / |d| (I - n n^T)`, by central differences
    /// (1e-6 relative), for a point inside, off the axis; the cell's half-extent moves the
    /// sphere on along its motion.
    #[test]
    fn the_force_and_tangent_are_the_energys_derivatives() {
        let indenter = Indenter {
            center: Vector3::new(0.0, 0.0, 1.0),
            velocity: Vector3::new(0.0, 0.0, -1.0),
            radius: 1.0,
            stiffness: 3.0,
            points: 0..1,
        };
        let spacing = [Vector3::new(0.2, 0.2, 0.1)];
        let at = |x: Vector3<f64>| contact(std::slice::from_ref(&indenter), &[x], &spacing, &[false], 0.1).unwrap();
        let x = Vector3::new(0.3, -0.2, 0.15);
        let here = at(x);
        let step = 1e-6;
        // The sphere's centre at t = 0.1, moved on (down) by half the cell's height.
        let d = x - Vector3::new(0.0, 0.0, 0.9 - 0.05);
        let (n, g) = (d.normalize(), 1.0 - d.norm());
        assert!((here.energy - 1.5 * g * g).abs() < 1e-15);
        let jacobian = here.point_stiffness[0] - (Matrix3::identity() - n * n.transpose()) * (3.0 * g / d.norm());
        for i in 0..3 {
            let (mut plus, mut minus) = (x, x);
            plus[i] += step;
            minus[i] -= step;
            let gradient = (at(plus).energy - at(minus).energy) / (2.0 * step);
            assert!((gradient + here.point_force[0][i]).abs() < 1e-6 * here.point_force[0].norm(), "component {i}");
            let column = -(at(plus).point_force[0] - at(minus).point_force[0]) / (2.0 * step);
            assert!((column - jacobian.column(i)).norm() < 1e-6 * jacobian.norm(), "column {i}");
        }
        assert!((here.on_indenters[0] + here.point_force[0]).norm() < 1e-15);
        // Outside the sphere, or failed, nothing acts.
        assert_eq!(at(Vector3::new(0.0, 0.0, -0.5)).energy, 0.0);
        assert_eq!(contact(std::slice::from_ref(&indenter), &[x], &spacing, &[true], 0.1).unwrap().energy, 0.0);
    }
}
