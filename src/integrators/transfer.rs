//! The velocity transfers between material points and nodes (METHOD.md section 4): after a
//! step, the material points take the nodes' new velocities (the FLIP increment, its blend with
//! the interpolation, or the interpolation); at a reconnection the nodes take the material
//! points' velocities on the new shape functions (the mass-weighted average that makes contact
//! seize, or the consistent-mass projection).

use crate::action::projection::{correct_momenta, Constraint};
use crate::action::scatter::deterministic_sum;
use crate::case::VelocityTransfer;
use crate::kinematics::shape_functions::ldlt_inverse;
use crate::simulation::Simulation;
use nalgebra::{Matrix3, Vector3, Vector4};
use rayon::prelude::*;

/// Relative residual of the consistent-mass velocity projection. The warm start (the nodal
/// velocities before reconnection) usually meets it at once; the momentum correction makes
/// conservation independent of it.
pub const PROJECTION_TOLERANCE: f64 = 1e-6;
/// Conjugate gradients decrease the error monotonically in the mass norm, so a capped solve is
/// still a better transfer than the average; near contact the consistent mass of smooth LME
/// functions is ill-conditioned and the cap is what bounds the cost.
pub const PROJECTION_MAX_ITERATIONS: usize = 10;
/// Relative kinetic-energy allowance of a reconnection's velocity transfer: the reshuffled
/// nodal masses move the kinetic energy of an exactly transferred rigid motion by about this
/// much, which must not throw the exact transfer away.
pub const TRANSFER_ENERGY_SLACK: f64 = 1e-6;
/// APIC: eigenvalues of the second moment `D_p` below this share of its largest are left out
/// of its inverse (a point whose nodes lie nearly in a plane carries no affine velocity across
/// it).
pub const MOMENT_CUTOFF: f64 = 1e-8;

/// What a reconnection's velocity transfer did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Transfer {
    /// Conjugate-gradient iterations of the projection (0 for the others).
    pub iterations: usize,
    /// The between-body part of the kinetic energy the average removed at nodes fed by several
    /// bodies (seizing contact; see `EnergyAccounts::contact`).
    pub contact_loss: f64,
}

/// Nodal velocities `p_a / m_a` of nodal momenta (zero at massless nodes).
fn velocities_of(momentum: &[Vector3<f64>], mass: &[f64]) -> Vec<Vector3<f64>> {
    momentum.par_iter().zip(mass).map(|(p, m)| if *m > 0.0 { p / *m } else { Vector3::zeros() }).collect()
}

/// The blend `base + theta (target - base)` of two nodal velocity fields with the largest
/// `theta` in [0, 1] whose kinetic energy (lumped `mass`) stays within `kinetic_energy`
/// (with `TRANSFER_ENERGY_SLACK`): `(theta, blend)`. The base must not exceed it (an average
/// does not, by Jensen's inequality).
fn blend_within(
    mass: &[f64],
    base: &[Vector3<f64>],
    target: &[Vector3<f64>],
    kinetic_energy: f64,
) -> (f64, Vec<Vector3<f64>>) {
    let n = mass.len();
    let k_base = deterministic_sum(n, |a| 0.5 * mass[a] * base[a].norm_squared());
    let b = deterministic_sum(n, |a| mass[a] * base[a].dot(&(target[a] - base[a])));
    let c = deterministic_sum(n, |a| 0.5 * mass[a] * (target[a] - base[a]).norm_squared());
    let allowed = kinetic_energy * (1.0 + TRANSFER_ENERGY_SLACK);
    let theta = if k_base + b + c <= allowed || c <= 0.0 {
        1.0
    } else {
        let disc = (b * b - 4.0 * c * (k_base - allowed)).max(0.0);
        ((-b + disc.sqrt()) / (2.0 * c)).clamp(0.0, 1.0)
    };
    (theta, (0..n).into_par_iter().map(|a| base[a] + (target[a] - base[a]) * theta).collect())
}

/// `D^{-1}` of a symmetric positive semi-definite second moment, without the directions whose
/// eigenvalue is below `MOMENT_CUTOFF` of the largest. The `L D L^T` inverse answers where
/// `tr(D) |D^{-1}|_F < 1 / MOMENT_CUTOFF` (then `lambda_max / lambda_min` is below it, no
/// direction is cut, and the eigen inverse is the full inverse); only the rest (points whose
/// nodes lie nearly in a plane) are decomposed. The eigen decomposition of every point cost
/// as much as the rest of the transfer.
fn moment_inverse(d: &Matrix3<f64>) -> Matrix3<f64> {
    let trace = d.trace();
    if !(trace > 0.0) || !trace.is_finite() {
        return Matrix3::zeros();
    }
    if let Some(inverse) = ldlt_inverse(d, MOMENT_CUTOFF * trace) {
        if trace * inverse.norm() < 1.0 / MOMENT_CUTOFF {
            return inverse;
        }
    }
    let (eigenvalues, eigenvectors) = variational::kinematics::symmetric_eigen3(d);
    let largest = eigenvalues.max();
    if !(largest > 0.0) || !largest.is_finite() {
        return Matrix3::zeros();
    }
    let mut inverse = Matrix3::zeros();
    for i in 0..3 {
        let lambda = eigenvalues[i];
        if lambda > MOMENT_CUTOFF * largest {
            let e = eigenvectors.column(i);
            inverse += e * e.transpose() / lambda;
        }
    }
    inverse
}

impl Simulation {
    /// The material points' velocities after a step whose nodal velocities went from the
    /// current ones to `velocity`: FLIP adds the interpolated increment, blended with a share
    /// `1 - flip_fraction` of the interpolated velocity; PIC, APIC and the projection take the
    /// interpolation (APIC also the velocity moments, at the current positions).
    pub(crate) fn point_velocities_after_step(&mut self, velocity: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let n = self.nodes.len();
        match self.settings.velocity_transfer {
            VelocityTransfer::Flip => {
                let increment: Vec<Vector3<f64>> = (0..n).map(|a| velocity[a] - self.nodes.velocity[a]).collect();
                let dv = self.shape.interpolate(&increment);
                let theta = self.settings.flip_fraction;
                if theta < 1.0 {
                    let pic = self.shape.interpolate(velocity);
                    self.points
                        .velocity
                        .iter()
                        .zip(&dv)
                        .zip(&pic)
                        .map(|((v, d), w)| (v + d) * theta + w * (1.0 - theta))
                        .collect()
                } else {
                    self.points.velocity.iter().zip(&dv).map(|(v, d)| v + d).collect()
                }
            }
            VelocityTransfer::Pic | VelocityTransfer::Projection => self.shape.interpolate(velocity),
            VelocityTransfer::Apic => {
                let (v, moment) = self.velocities_and_moments(velocity);
                self.points.velocity_moment = moment;
                v
            }
        }
    }

    /// APIC's node-to-point velocities `v_p = sum_a N_a v_a` and moments
    /// `B_p = sum_a N_a v_a (x_a - x_p)^T` of nodal velocities `velocity` at the current
    /// positions, in one pass over the pairs.
    pub(crate) fn velocities_and_moments(&self, velocity: &[Vector3<f64>]) -> (Vec<Vector3<f64>>, Vec<Matrix3<f64>>) {
        let h = &self.shape.neighbourhoods;
        let (x, xp) = (&self.nodes.position, &self.points.position);
        (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .map(|p| {
                let (mut v, mut b) = (Vector3::zeros(), Matrix3::zeros());
                for k in h.pairs(p) {
                    let a = h.pair_node[k] as usize;
                    let weighted = velocity[a] * self.shape.value[k];
                    v += weighted;
                    b += weighted * (x[a] - xp[p]).transpose();
                }
                (v, b)
            })
            .unzip()
    }

    /// APIC's affine velocity gradients `C_p = B_p D_p^{-1}` on the current shape functions.
    fn affine_gradients(&self) -> Vec<Matrix3<f64>> {
        let h = &self.shape.neighbourhoods;
        let (x, xp) = (&self.nodes.position, &self.points.position);
        (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .map(|p| {
                let d: Matrix3<f64> = h
                    .pairs(p)
                    .map(|k| {
                        let r = x[h.pair_node[k] as usize] - xp[p];
                        r * r.transpose() * self.shape.value[k]
                    })
                    .sum();
                self.points.velocity_moment[p] * moment_inverse(&d)
            })
            .collect()
    }

    /// The kinetic energy the average removes between bodies at shared nodes:
    /// `sum_a [sum_b |P_ab|^2 / (2 M_ab) - |P_a|^2 / (2 m_a)]`, `M_ab` and `P_ab` the mass and
    /// momentum body `b` gives node `a` with the pairs' velocities `u(p, k)`.
    fn contact_loss(&self, shared: &[bool], u: &(impl Fn(usize, usize) -> Vector3<f64> + Sync)) -> f64 {
        let h = &self.shape.neighbourhoods;
        let (mass, body) = (&self.points.mass, &self.points.body);
        // Only the pairs at shared nodes count (the contact zone: a few percent of the pairs),
        // gathered in point order and summed in that order: deterministic, and two full nodal
        // scatters per body cheaper.
        let pairs: Vec<(u32, u32)> = (0..self.points.len())
            .into_par_iter()
            .flat_map_iter(|p| {
                h.pairs(p).filter(|&k| shared[h.pair_node[k] as usize]).map(move |k| (p as u32, k as u32))
            })
            .collect();
        let n_bodies = self.bodies.len();
        let mut slot = vec![u32::MAX; self.nodes.len()];
        let mut gathered: Vec<Vector4<f64>> = Vec::new();
        for &(p, k) in &pairs {
            let (p, k) = (p as usize, k as usize);
            let a = h.pair_node[k] as usize;
            if slot[a] == u32::MAX {
                slot[a] = (gathered.len() / n_bodies) as u32;
                gathered.resize(gathered.len() + n_bodies, Vector4::zeros());
            }
            let w = mass[p] * self.shape.value[k];
            let v = u(p, k) * w;
            gathered[slot[a] as usize * n_bodies + body[p] as usize] += Vector4::new(w, v.x, v.y, v.z);
        }
        gathered
            .chunks(n_bodies)
            .map(|by_body| {
                let (mut m, mut momentum, mut separate) = (0.0, Vector3::zeros(), 0.0);
                for g in by_body {
                    if g[0] > 0.0 {
                        let pb = Vector3::new(g[1], g[2], g[3]);
                        separate += 0.5 * pb.norm_squared() / g[0];
                        m += g[0];
                        momentum += pb;
                    }
                }
                if m > 0.0 {
                    separate - 0.5 * momentum.norm_squared() / m
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// Nodal velocities on the new shape functions from the material points' velocities
    /// (APIC: their affine fields), and the seizing contact's loss. The projection keeps the
    /// nodal `momenta` = (linear, angular) of before the reconnection and never raises the
    /// nodal kinetic energy above `kinetic_energy` (that of before).
    pub(crate) fn transfer_velocities(
        &mut self,
        momenta: (Vector3<f64>, Vector3<f64>),
        kinetic_energy: f64,
    ) -> Transfer {
        let n = self.nodes.len();
        // v_a = sum_p m_p u_pa N_a / m_a, u_pa = v_p (APIC: v_p + C_p (x_a - x_p)): linear
        // momentum exactly (partition of unity), angular momentum exactly (linear
        // reproduction; APIC: with C_p = B_p D_p^{-1} of these functions), and by Jensen's
        // inequality no more kinetic energy than the u_pa carry.
        let affine = if self.settings.velocity_transfer == VelocityTransfer::Apic {
            self.affine_gradients()
        } else {
            Vec::new()
        };
        let h = &self.shape.neighbourhoods;
        let (x, xp, vp) = (&self.nodes.position, &self.points.position, &self.points.velocity);
        let u = |p: usize, k: usize| -> Vector3<f64> {
            if affine.is_empty() {
                vp[p]
            } else {
                vp[p] + affine[p] * (x[h.pair_node[k] as usize] - xp[p])
            }
        };
        let mass = &self.points.mass;
        let nodal = self.shape.scatter(n, |p, k| u(p, k) * (mass[p] * self.shape.value[k]));
        let shared = self.shape.shared_nodes(&self.points.body, &self.nodes.body, n);
        let contact_loss = if shared.iter().any(|s| *s) { self.contact_loss(&shared, &u) } else { 0.0 };
        let mut average = velocities_of(&nodal, &self.nodes.mass);
        self.constraints.apply(&mut average);
        let iterations = match self.settings.velocity_transfer {
            VelocityTransfer::Pic | VelocityTransfer::Flip => {
                self.nodes.velocity = average;
                0
            }
            VelocityTransfer::Apic => {
                // The affine parts are consistent only where the functions' second moments are
                // unchanged; where they changed (contact, cracks, orphaned neighbourhoods) they
                // can overshoot, so the affine share is cut back towards the plain average as
                // far as needed to keep K <= K_before, and the rigid correction restores the
                // momenta the cut changed **(ours)**.
                // Most reconnections need no cut: the plain average is scattered only for those
                // that do.
                let m = &self.nodes.mass;
                let affine_kinetic = deterministic_sum(n, |a| 0.5 * m[a] * average[a].norm_squared());
                let (theta, mut v) = if affine_kinetic <= kinetic_energy * (1.0 + TRANSFER_ENERGY_SLACK) {
                    (1.0, average)
                } else {
                    let plain_momentum = self.shape.scatter(n, |p, k| vp[p] * (mass[p] * self.shape.value[k]));
                    let mut plain = velocities_of(&plain_momentum, m);
                    self.constraints.apply(&mut plain);
                    blend_within(m, &plain, &average, kinetic_energy)
                };
                if theta < 1.0 && self.constraints.is_empty() {
                    correct_momenta(&self.nodes.position, &self.nodes.mass, momenta, &mut v, None);
                }
                self.last_transfer_blend = theta;
                self.nodes.velocity = v;
                0
            }
            VelocityTransfer::Projection => {
                let mut v = std::mem::take(&mut self.nodes.velocity);
                let constraints = &self.constraints;
                constraints.apply(&mut v);
                let constrain =
                    (!constraints.is_empty()).then_some(|x: &mut [Vector3<f64>]| constraints.apply_homogeneous(x));
                let it = self.shape.project(
                    &self.points.mass,
                    &self.nodes.position,
                    &self.nodes.mass,
                    &self.points.velocity,
                    momenta,
                    &mut v,
                    PROJECTION_TOLERANCE,
                    PROJECTION_MAX_ITERATIONS,
                    constrain.as_ref().map(|c| c as &Constraint<'_>),
                );
                // Seizing contact is the averaging (METHOD.md section 5); the projection would
                // keep the velocity jump between bodies that meet. Nodes shared by two bodies
                // therefore take the average, and the other nodes restore the momenta **(ours)**.
                if shared.iter().any(|s| *s) {
                    for a in 0..n {
                        if shared[a] {
                            v[a] = average[a];
                        }
                    }
                    if constraints.is_empty() {
                        let free: Vec<bool> = shared.iter().map(|s| !s).collect();
                        correct_momenta(&self.nodes.position, &self.nodes.mass, momenta, &mut v, Some(&free));
                    }
                }
                // The projection is exact for rigid and linear fields but, unlike the average,
                // can overshoot near velocity jumps (bodies meeting): blend back towards the
                // average as far as needed to keep K <= K_before, so that the transfer never
                // feeds energy into the motion.
                let (theta, v) = blend_within(&self.nodes.mass, &average, &v, kinetic_energy);
                self.last_transfer_blend = theta;
                self.nodes.velocity = v;
                it
            }
        };
        self.constraints.apply(&mut self.nodes.velocity);
        self.constraints.apply_walls_at(&self.nodes.position, &mut self.nodes.velocity);
        Transfer { iterations, contact_loss }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The second moment of a neighbourhood in a plane has no inverse across it: the
    /// eigen route leaves that direction out, and a well-conditioned moment takes the
    /// `L D L^T` route to its full inverse.
    #[test]
    fn moment_inverse_is_the_full_inverse_or_leaves_the_flat_direction_out() {
        let q = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let round = q * Matrix3::from_diagonal(&Vector3::new(2.0, 0.5, 0.1)) * q.transpose();
        let error = (moment_inverse(&round) * round - Matrix3::identity()).norm();
        assert!(error < 1e-13, "well-conditioned moment: |D^-1 D - I| = {error:e}");
        let flat = q * Matrix3::from_diagonal(&Vector3::new(2.0, 0.5, 1e-12)) * q.transpose();
        let inverse = moment_inverse(&flat);
        let normal = q.column(2).into_owned();
        assert!((inverse * normal).norm() < 1e-6, "the flat direction is left out: {:e}", (inverse * normal).norm());
        let in_plane = q.column(0).into_owned();
        assert!((inverse * in_plane - in_plane / 2.0).norm() < 1e-10, "in the plane it is the inverse");
        assert_eq!(moment_inverse(&Matrix3::zeros()), Matrix3::zeros());
    }
}
