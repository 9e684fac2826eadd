//! One time step as the recipe of METHOD.md section 4 (`Simulation::advance`), and the set-up
//! that makes the first configuration (`Simulation::new`).

use crate::action::interpolation::ShapeFunctions;
use crate::action::quadrature::Quadrature;
use crate::action::scatter::deterministic_sum;
use crate::case::{CaseError, LoadedCase, Mode, VelocityTransfer};
use crate::diagnostics::{EnergyAccounts, Stage, StageClock, StageTimes, StepReport};
use crate::kinematics::discretisation::Discretisation;
use crate::kinematics::shape_functions::LmeSettings;
use crate::kinematics::verlet_lists::{VerletLists, VERLET_SKIN};
use crate::physics::boundary::Constraints;
use crate::physics::fracture::{fail_points, Eigenerosion};
use crate::simulation::{Settings, Simulation, SolverError};
use crate::state::{MaterialPoints, Nodes};
use nalgebra::{Matrix3, Vector3};

/// A body-level error while setting up: the case error it maps to.
fn setup_error(loaded: &LoadedCase, key: String, reason: String) -> CaseError {
    CaseError { file: loaded.path.display().to_string(), key, line: None, reason }
}

/// The quadrature of the discrete action in each mode (METHOD.md section 4).
pub(crate) fn quadrature_of(mode: Mode) -> Quadrature {
    match mode {
        Mode::Explicit => Quadrature::Trapezoidal,
        Mode::Variational => Quadrature::AlphaPoint(0.5),
    }
}

impl Simulation {
    /// One time step, the recipe of METHOD.md section 4: step size -> kernel (solve the
    /// discrete Euler-Lagrange equation for `x_{k+1}`, step mapping and trial constitutive
    /// updates, forces at `x_{k+1}`, momentum `p_{k+1}`) -> commit -> failure check ->
    /// reconnection (neighbourhoods, shape functions, masses, velocity transfer, forces) when
    /// due.
    pub fn advance(&mut self) -> Result<StepReport, SolverError> {
        let mut clock = StageClock::start();
        let mut size = self.step_size()?;
        let mut distorted = 0;
        if let Some(stiffness) = size.stiffness.as_ref().filter(|_| size.mass_scaled_nodes > 0) {
            // Points too distorted for their nodes fail rather than hold the step down.
            let points = self.distorted_points(stiffness, size.h);
            if !points.is_empty() {
                fail_points(&mut self.points, &points);
                distorted = points.len();
                self.distorted_total += distorted as u64;
                self.update_forces_after_reconnection();
                size = self.step_size()?;
            }
        }
        self.record_added_mass(&size.added_mass);
        clock.book(Stage::Kinematics);
        let (kernel, energy) = self.integrate(&size, &mut clock)?;
        let committed = self.commit(kernel, energy.as_ref())?;
        clock.book(Stage::Kinematics);
        let failures = self.check_failures(&committed.kept_going) + distorted;
        clock.book(Stage::Fracture);
        let reconnect = self.reconnection_due();
        if (failures > 0 || !committed.kept_going.is_empty()) && !reconnect {
            // The failed points' stresses leave the nodal forces of the next step.
            self.update_forces_after_reconnection();
        }
        clock.book(Stage::Forces);
        let reconnection = if reconnect { Some(self.reconnect(committed.h, &mut clock)?) } else { None };
        self.timings.add(&clock.times);
        let r = reconnection.unwrap_or_default();
        self.last = StepReport {
            dt: committed.h,
            limiting_point: size.limiting_point,
            newton_iterations: committed.newton_iterations,
            linear_iterations: self.linear_iterations,
            lme_iterations: r.lme_iterations,
            projection_iterations: r.projection_iterations,
            energy_defect: energy.map(|e| e.defect).unwrap_or(0.0),
            discrete_energy: committed.discrete_energy,
            reconnected: reconnect,
            failures: failures + r.unsupported,
            contact_fallbacks: r.contact_fallbacks,
            kept_going: committed.kept_going.len() + r.orphans,
            mass_scaled_nodes: size.mass_scaled_nodes,
        };
        Ok(self.last)
    }

    /// Discretise the case's bodies, set initial conditions and build the first shape functions.
    pub fn new(loaded: &LoadedCase) -> Result<Self, anyhow::Error> {
        let case = &loaded.case;
        let mut materials = Vec::new();
        let split = crate::physics::materials::crack_split(case.fracture.energy);
        for (i, card) in case.materials.iter().enumerate() {
            materials.push(
                crate::physics::materials::build(card, split)
                    .map_err(|r| setup_error(loaded, format!("materials[{i}]"), r))?,
            );
        }
        let d = Discretisation::from_case(loaded)?;
        let constraints = Constraints::from_case(loaded, &d)?;
        let s = &case.solver;
        let settings = Settings {
            mode: case.run.mode,
            quadrature: quadrature_of(case.run.mode),
            time_step: s.time_step,
            cfl: s.cfl,
            fixed_dt: s.dt,
            lme: LmeSettings { gamma: s.gamma, ..LmeSettings::default() },
            lme_tolerance: s.lme_tolerance,
            reconnect_every: s.reconnect_every,
            contact_radius: case.contact.radius,
            contact_reach: case.contact.reach,
            gravity: Vector3::from(case.run.gravity),
            backend: s.search,
            end_time: case.run.end_time,
            velocity_transfer: s.velocity_transfer,
            linear_solver: s.linear_solver,
            inertia: s.inertia,
            flip_fraction: s.flip_fraction,
            keep_nodal_remainder: s.keep_nodal_remainder,
            fracture: Eigenerosion::from_case(case),
            keep_going: false,
            newton_tolerance: s.newton_tolerance,
            max_newton_iterations: s.max_newton_iterations as usize,
            max_plastic_increment: s.max_plastic_increment,
        };

        let n_points = d.point_count();
        let mut point_material = vec![0u16; n_points];
        let mut internal = Vec::with_capacity(n_points);
        let mut wave_speed = Vec::with_capacity(n_points);
        for (card, range) in case.bodies.iter().zip(&d.bodies) {
            let m = loaded.material_of(card);
            let temperature = card.temperature.or(case.materials[m].reference_temperature).unwrap_or(298.0);
            point_material[range.points.clone()].fill(m as u16);
            internal.extend(std::iter::repeat_n(materials[m].initial_state(temperature), range.points.len()));
            wave_speed.extend(std::iter::repeat_n(materials[m].reference_wave_speed(temperature), range.points.len()));
        }
        let points = MaterialPoints {
            reference_position: d.point_position.clone(),
            velocity: vec![Vector3::zeros(); n_points],
            mass: d.point_mass.clone(),
            reference_volume: d.point_volume.clone(),
            volume: d.point_volume.clone(),
            deformation: vec![Matrix3::identity(); n_points],
            deformation_at_reconnection: vec![Matrix3::identity(); n_points],
            internal,
            cauchy_stress: vec![Matrix3::zeros(); n_points],
            first_piola_stress: vec![Matrix3::zeros(); n_points],
            stored_energy: vec![0.0; n_points],
            tensile_energy: vec![0.0; n_points],
            velocity_moment: Vec::new(),
            affine_energy: Vec::new(),
            dissipated_energy: vec![0.0; n_points],
            eroded_energy: vec![0.0; n_points],
            dissipation_potential: vec![0.0; n_points],
            wave_speed,
            spacing: d.point_spacing.clone(),
            thickness: d.point_thickness.clone(),
            multiplier: vec![Vector3::zeros(); n_points],
            material: point_material,
            body: d.point_body.clone(),
            failed: vec![false; n_points],
            position: d.point_position,
        };
        let n_nodes = d.node_position.len();
        let nodes = Nodes {
            reference_position: d.node_position.clone(),
            velocity: vec![Vector3::zeros(); n_nodes],
            mass: vec![0.0; n_nodes],
            force: vec![Vector3::zeros(); n_nodes],
            external_force: vec![Vector3::zeros(); n_nodes],
            body: d.node_body,
            position: d.node_position,
        };
        let min_spacing = d.point_spacing.iter().map(|h| h.min()).fold(f64::INFINITY, f64::min);
        let mut sim = Self {
            settings,
            materials,
            bodies: d.bodies,
            nodes,
            points,
            shape: ShapeFunctions::default(),
            verlet: VerletLists::new(VERLET_SKIN * min_spacing),
            constraints,
            step: 0,
            time: 0.0,
            external_work: 0.0,
            energy_accounts: EnergyAccounts::default(),
            last: StepReport::default(),
            timings: StageTimes::default(),
            last_transfer_blend: 1.0,
            kept_going_total: 0,
            melted_total: 0,
            distorted_total: 0,
            unsupported_total: 0,
            peak_added_mass: vec![0.0; case.bodies.len()],
            tangent_pattern: None,
            newton_residuals: Vec::new(),
            linear_iterations: 0,
            energy_target: None,
            energy_root_failures: 0,
            largest_plastic_increment: 0.0,
            indenter_force: Vec::new(),
        };
        sim.shape = sim.build_shape_functions()?;
        sim.nodes.mass = sim.shape.gather_scalar(&sim.points.mass, n_nodes);
        // Initial velocities are a field per body: the material points take it exactly, the
        // nodes take it as the start of the velocity transfer (exact for rigid motions, and an
        // average where bodies already share nodes).
        for (card, range) in case.bodies.iter().zip(&sim.bodies) {
            let com = sim.centre_of_mass(range.points.clone());
            let (v0, omega) = (Vector3::from(card.velocity), Vector3::from(card.angular_velocity));
            let gradient = card.velocity_gradient.map(|rows| Matrix3::from_fn(|i, j| rows[i][j])).unwrap_or_default();
            let field = |x: &Vector3<f64>| v0 + omega.cross(&(x - com)) + gradient * (x - com);
            for a in range.nodes.clone() {
                sim.nodes.velocity[a] = field(&sim.nodes.position[a]);
            }
            for p in range.points.clone() {
                sim.points.velocity[p] = field(&sim.points.position[p]);
            }
            if let Some(region) = &card.initially_failed {
                let failed: Vec<usize> = range
                    .points
                    .clone()
                    .filter(|&p| region.contains(&sim.points.reference_position[p].into()))
                    .collect();
                fail_points(&mut sim.points, &failed);
            }
        }
        let (mass, position, velocity) = (&sim.points.mass, &sim.points.position, &sim.points.velocity);
        let momenta = (
            deterministic_sum(mass.len(), |p| velocity[p] * mass[p]),
            deterministic_sum(mass.len(), |p| position[p].cross(&(velocity[p] * mass[p]))),
        );
        let mut kinetic = deterministic_sum(mass.len(), |p| 0.5 * mass[p] * velocity[p].norm_squared());
        if sim.settings.velocity_transfer == VelocityTransfer::Apic {
            // The nodes hold the initial (affine per body) field: its moments give it exactly,
            // with the nodal kinetic energy of the field (above the points' where it rotates
            // or strains: the nodes' second moment of mass is the larger).
            let (_, moment, energy) = sim.velocities_and_moments(&sim.nodes.velocity);
            (sim.points.velocity_moment, sim.points.affine_energy) = (moment, energy);
            kinetic = kinetic.max(sim.nodal_kinetics().0);
        }
        sim.transfer_velocities(momenta, kinetic, None);
        match sim.settings.velocity_transfer {
            VelocityTransfer::Flip => {}
            VelocityTransfer::Apic => {
                let velocity = sim.nodes.velocity.clone();
                sim.points.velocity = sim.point_velocities_after_step(&velocity);
            }
            _ => sim.points.velocity = sim.shape.interpolate(&sim.nodes.velocity),
        }
        sim.update_forces_after_reconnection();
        Ok(sim)
    }
}
