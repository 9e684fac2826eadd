//! Reconnection (METHOD.md section 4): new neighbourhoods by range search, new max-ent shape
//! functions and gradients at the material points' positions, the lumped masses of the new
//! configuration, the nodal velocities transferred onto it and its nodal forces. No state is
//! remapped: the material points keep theirs.

use crate::action::interpolation::{Connectivity, ShapeFunctionFailure, ShapeFunctions};
use crate::diagnostics::{Stage, StageClock};
use crate::physics::fracture::fail_points;
use crate::simulation::{Simulation, SolverError};
use nalgebra::Vector3;

/// What a reconnection did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Reconnection {
    /// Max-ent Newton iterations summed over the material points.
    pub lme_iterations: usize,
    /// Conjugate-gradient iterations of the velocity projection.
    pub projection_iterations: usize,
    /// Points failed because they had no max-ent functions (`--keep-going`).
    pub orphans: usize,
    /// Points of fracturing material eroded because they had no max-ent functions.
    pub unsupported: usize,
    /// Points interpolating from their own body's nodes only.
    pub contact_fallbacks: usize,
}

impl Simulation {
    /// Reconnect when due: every `reconnect_every` steps (never with 0: frozen shape
    /// functions, total Lagrangian).
    pub fn reconnection_due(&self) -> bool {
        self.settings.reconnect_every > 0 && self.step.is_multiple_of(self.settings.reconnect_every)
    }

    /// The reconnection stage: shape functions of the current configuration (`r = k`),
    /// `F_{p,r} = F_p`, masses `m_a = sum_p m_p N_a(x_p)`, the velocity transfer (keeping the
    /// nodal momenta and booking its change of kinetic energy in the energy-conserving
    /// target) and the forces `f_{k+1}`.
    pub fn reconnect(&mut self, h: f64, clock: &mut StageClock) -> Result<Reconnection, SolverError> {
        let (kinetic_before, momentum_before, angular_before) = self.nodal_kinetics();
        if !self.settings.inertia {
            self.nodes_onto_point_motion(h);
        }
        let remainder = self.nodal_remainder();
        self.shape = self.build_shape_functions()?;
        self.tangent_pattern = None;
        // Points already failed that again have no max-ent functions are not counted again.
        let orphans: Vec<usize> =
            std::mem::take(&mut self.shape.orphans).into_iter().filter(|&p| !self.points.failed[p]).collect();
        fail_points(&mut self.points, &orphans);
        self.kept_going_total += orphans.len() as u64;
        let unsupported = std::mem::take(&mut self.shape.unsupported);
        fail_points(&mut self.points, &unsupported);
        self.unsupported_total += unsupported.len() as u64;
        self.points.deformation_at_reconnection.clone_from(&self.points.deformation);
        self.nodes.mass = self.shape.gather_scalar(&self.points.mass, self.nodes.len());
        clock.book_measured(Stage::Neighbourhoods, self.shape.search_seconds);
        clock.book_measured(Stage::ShapeFunctions, self.shape.lme_seconds);
        clock.book(Stage::Transfer);
        let transfer =
            self.transfer_velocities((momentum_before, angular_before), kinetic_before, remainder.as_deref());
        let kinetic_after = self.nodal_kinetics().0;
        // A quasi-static step's nodal velocities are displacement rates, not motion: their
        // change is no energy (its reconnections' loss is booked by the next step instead).
        if self.settings.inertia {
            self.energy_accounts.contact += transfer.contact_loss;
            self.energy_accounts.transfer += kinetic_before - kinetic_after - transfer.contact_loss;
        }
        if let Some(target) = self.energy_target {
            // The transfer's change of kinetic energy is booked, not chased by the step.
            self.energy_target = Some(target + kinetic_after - kinetic_before);
        }
        clock.book(Stage::Transfer);
        self.update_forces_after_reconnection();
        clock.book(Stage::Forces);
        Ok(Reconnection {
            lme_iterations: self.shape.newton_iterations,
            projection_iterations: transfer.iterations,
            orphans: orphans.len(),
            unsupported: unsupported.len(),
            contact_fallbacks: self.shape.contact_fallbacks,
        })
    }

    /// Quasi-static steps only **(ours)**: before the new functions are built, every node
    /// supported by unfailed material points is put where their affine motions place it,
    /// `x_a = sum_p m_p N_a(x_p) (x_p + F_p (X_a - X_p)) / sum_p m_p N_a(x_p)` (reference
    /// positions `X`, the points' deformation gradients `F_p`); held components stay. Without
    /// inertia, nodal motions the material points cannot see (their positions and `F` are
    /// interpolated averages) are held by nothing but their tiny stiffness, and Newton's
    /// solves set them large: on the coarse indented plate nodes of the coarse outer cells
    /// moved 2.2 mm in one 25 um step, alternating in sign through the thickness, while no
    /// point moved more than 12 um, and the functions rebuilt on them made the plate 2.8 times
    /// too soft. Affine motions are kept exactly, and the points keep all their state; with
    /// inertia those modes are held by the nodal masses and the nodes are left where the step
    /// put them. The displacement rates of a quasi-static step `h` (the next predictor's
    /// extrapolation) lose what the nodes were moved by, `(x_a,new - x_a) / h`.
    fn nodes_onto_point_motion(&mut self, h: f64) {
        let p = &self.points;
        let n = self.nodes.len();
        let weight: Vec<f64> = (0..p.len()).map(|i| if p.failed[i] { 0.0 } else { p.mass[i] }).collect();
        let offset: Vec<Vector3<f64>> =
            (0..p.len()).map(|i| (p.position[i] - p.deformation[i] * p.reference_position[i]) * weight[i]).collect();
        let column =
            |j: usize| -> Vec<Vector3<f64>> { (0..p.len()).map(|i| p.deformation[i].column(j) * weight[i]).collect() };
        let mass = self.shape.gather_scalar(&weight, n);
        let offset = self.shape.gather_vector(&offset, n);
        let columns = [0, 1, 2].map(|j| self.shape.gather_vector(&column(j), n));
        let held = self.held_dofs().unwrap_or_else(|_| vec![false; 3 * n]);
        let smallest = 1e-12 * mass.iter().fold(0.0, |m: f64, &x| m.max(x));
        for a in 0..n {
            if mass[a] <= smallest {
                continue;
            }
            let reference = self.nodes.reference_position[a];
            let affine = offset[a] + (0..3).map(|j| columns[j][a] * reference[j]).sum::<Vector3<f64>>();
            let placed = affine / mass[a];
            for i in (0..3).filter(|&i| !held[3 * a + i]) {
                self.nodes.velocity[a][i] += (placed[i] - self.nodes.position[a][i]) / h;
                self.nodes.position[a][i] = placed[i];
            }
        }
    }

    pub(crate) fn build_shape_functions(&mut self) -> Result<ShapeFunctions, SolverError> {
        // In the initial configuration (step 0) no point erodes: a point its nodes do not
        // enclose there is a discretisation error, and stops the set-up.
        let fracture = self.settings.fracture.as_ref().filter(|_| self.step > 0);
        let (material, failed) = (&self.points.material, &self.points.failed);
        let erodible = |p: usize| {
            fracture.is_some_and(|f| !failed[p] && f.critical_energy_release_rate[material[p] as usize].is_some())
        };
        let connectivity = Connectivity {
            node_position: &self.nodes.position,
            node_body: &self.nodes.body,
            point_position: &self.points.position,
            point_body: &self.points.body,
            point_spacing: &self.points.spacing,
            contact_radius: self.settings.contact_radius,
            contact_reach: self.settings.contact_reach,
            lme_tolerance: self.settings.lme_tolerance,
            backend: self.settings.backend,
            keep_going: self.settings.keep_going,
            point_failed: &self.points.failed,
            point_erodible: &erodible,
            previous: Some(&self.shape.neighbourhoods),
        };
        let mut multiplier = std::mem::take(&mut self.points.multiplier);
        let result =
            ShapeFunctions::reconnect_with(&connectivity, &self.settings.lme, &mut multiplier, Some(&mut self.verlet));
        self.points.multiplier = multiplier;
        result.map_err(|ShapeFunctionFailure { point, error }| {
            self.error(Some(point), format!("shape functions: {error}"))
        })
    }

    /// Nodal forces of the current configuration with the current shape functions, the
    /// indenters' penalty included (as in a committed step's force).
    pub(crate) fn update_forces_after_reconnection(&mut self) {
        let stress = self.force_stress(&self.points.first_piola_stress);
        let mut force = self.shape.internal_force(&stress, self.nodes.len());
        self.nodes.external_force = self.external_forces();
        force.iter_mut().zip(&self.nodes.external_force).for_each(|(f, fe)| *f += fe);
        if let Some(c) = self.indenter_contact(&self.points.position, self.time) {
            force.iter_mut().zip(&c.nodal_force).for_each(|(f, fc)| *f += fc);
        }
        self.nodes.force = force;
    }
}
