//! The consistent-mass velocity projection of a reconnection (conjugate gradients on
//! `M v = sum_p m_p N_a v_p`) and the rigid correction that restores the momenta.

use super::interpolation::ShapeFunctions;
use super::scatter::deterministic_sum;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// A projection of nodal vectors onto the admissible ones (the boundary conditions).
pub type Constraint<'a> = dyn Fn(&mut [Vector3<f64>]) + Sync + 'a;

impl ShapeFunctions {
    /// `(M v)_a = sum_p m_p N_a(x_p) sum_b N_b(x_p) v_b`: the consistent mass matrix applied to
    /// a nodal field (interpolate to the material points, weight by mass, gather).
    pub fn consistent_mass_times(&self, point_mass: &[f64], v: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let at_points = self.interpolate(v);
        self.scatter(v.len(), |p, k| at_points[p] * (point_mass[p] * self.value[k]))
    }

    /// L2 (consistent-mass) projection of material-point velocities onto the nodal basis:
    /// solve `M_c v = sum_p m_p v_p N_a(x_p)` by conjugate gradients preconditioned with the
    /// lumped mass, from the guess `v` (overwritten). Exact for every velocity field the shape
    /// functions reproduce (rigid motions, linear fields). The columns of `M_c` sum to the
    /// lumped masses, so the exact solution conserves linear momentum; since CG stops at a
    /// tolerance, a rigid-body correction (a uniform velocity and a rotation about the nodal
    /// centre of mass) then restores the given linear and angular momentum (the nodal ones
    /// before reconnection) to round-off. With nodal boundary conditions (`constrain`, the
    /// projection onto admissible velocities) the problem is posed on the admissible space
    /// (projected CG), exact for admissible fields, and momenta are not corrected (the
    /// supports change them physically). Returns the iterations taken.
    #[allow(clippy::too_many_arguments)]
    pub fn project(
        &self,
        point_mass: &[f64],
        node_position: &[Vector3<f64>],
        lumped_mass: &[f64],
        point_velocity: &[Vector3<f64>],
        (target_p, target_l): (Vector3<f64>, Vector3<f64>),
        v: &mut [Vector3<f64>],
        tolerance: f64,
        max_iterations: usize,
        constrain: Option<&Constraint<'_>>,
    ) -> usize {
        let iterations =
            self.conjugate_gradients(point_mass, lumped_mass, point_velocity, v, tolerance, max_iterations, constrain);
        if constrain.is_some() {
            return iterations;
        }
        correct_momenta(node_position, lumped_mass, (target_p, target_l), v, None);
        iterations
    }

    #[allow(clippy::too_many_arguments)]
    fn conjugate_gradients(
        &self,
        point_mass: &[f64],
        lumped_mass: &[f64],
        point_velocity: &[Vector3<f64>],
        v: &mut [Vector3<f64>],
        tolerance: f64,
        max_iterations: usize,
        constrain: Option<&Constraint<'_>>,
    ) -> usize {
        let n = v.len();
        let project = |x: &mut [Vector3<f64>]| {
            if let Some(c) = constrain {
                c(x)
            }
        };
        let momentum: Vec<Vector3<f64>> = point_velocity.iter().zip(point_mass).map(|(v, m)| v * *m).collect();
        let mut b = self.gather_vector(&momentum, n);
        // `v` comes in admissible (prescribed values included); the updates stay homogeneous.
        project(&mut b);
        let b_norm = deterministic_sum(n, |a| b[a].norm_squared()).sqrt();
        if b_norm == 0.0 {
            v.iter_mut().for_each(|x| *x = Vector3::zeros());
            return 0;
        }
        let inv_mass: Vec<f64> = lumped_mass.iter().map(|m| crate::state::inverse_mass(*m)).collect();
        let mv = self.consistent_mass_times(point_mass, v);
        let mut r: Vec<Vector3<f64>> = (0..n).map(|a| b[a] - mv[a]).collect();
        project(&mut r);
        let mut z: Vec<Vector3<f64>> = (0..n).map(|a| r[a] * inv_mass[a]).collect();
        let mut p = z.clone();
        let mut rz = deterministic_sum(n, |a| r[a].dot(&z[a]));
        for iteration in 0..max_iterations {
            if deterministic_sum(n, |a| r[a].norm_squared()).sqrt() <= tolerance * b_norm {
                return iteration;
            }
            let ap = self.consistent_mass_times(point_mass, &p);
            let pap = deterministic_sum(n, |a| p[a].dot(&ap[a]));
            if !(pap > 0.0) {
                return iteration;
            }
            let alpha = rz / pap;
            v.par_iter_mut().zip(r.par_iter_mut()).enumerate().for_each(|(a, (va, ra))| {
                *va += p[a] * alpha;
                *ra -= ap[a] * alpha;
            });
            // Projected CG: the residual lives on the admissible space (P commutes with the
            // lumped mass, node by node).
            project(&mut r);
            z.par_iter_mut().zip(r.par_iter()).enumerate().for_each(|(a, (za, ra))| *za = ra * inv_mass[a]);
            let rz_next = deterministic_sum(n, |a| r[a].dot(&z[a]));
            let beta = rz_next / rz;
            rz = rz_next;
            p.par_iter_mut().zip(z.par_iter()).for_each(|(pa, za)| *pa = za + *pa * beta);
        }
        max_iterations
    }
}

/// Add the rigid velocity field `dv + dw x (x_a - c)` to the nodes (those `free`, or all) that
/// restores the lumped-mass momenta `(linear, angular about the origin)` to their targets
/// exactly: the nodal field's momenta are then those of the material points'.
pub fn correct_momenta(
    node_position: &[Vector3<f64>],
    lumped_mass: &[f64],
    (target_p, target_l): (Vector3<f64>, Vector3<f64>),
    v: &mut [Vector3<f64>],
    free: Option<&[bool]>,
) {
    let n = v.len();
    let is_free = |a: usize| free.is_none_or(|f| f[a]);
    let free_mass = |a: usize| if is_free(a) { lumped_mass[a] } else { 0.0 };
    let total_mass = deterministic_sum(n, free_mass);
    if total_mass <= 0.0 {
        return;
    }
    let centre = deterministic_sum(n, |a| node_position[a] * free_mass(a)) / total_mass;
    let dv = (target_p - deterministic_sum(n, |a| v[a] * lumped_mass[a])) / total_mass;
    for (a, x) in v.iter_mut().enumerate() {
        if is_free(a) {
            *x += dv;
        }
    }
    let l = deterministic_sum(n, |a| (node_position[a] - centre).cross(&(v[a] * lumped_mass[a])));
    let target_l_centre = target_l - centre.cross(&target_p);
    let inertia = deterministic_sum(n, |a| {
        let r = node_position[a] - centre;
        (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * free_mass(a)
    });
    if let Some(inv) = inertia.try_inverse() {
        let dw = inv * (target_l_centre - l);
        for (a, (x, xa)) in v.iter_mut().zip(node_position).enumerate() {
            if is_free(a) {
                *x += dw.cross(&(xa - centre));
            }
        }
    }
}
