//! A simulation: the state, the model it was built from, and the time step, which reads top to
//! bottom as the recipe of METHOD.md section 4 (see `Simulation::step`).

use crate::action::{deterministic_sum, Connectivity, Quadrature, ShapeFunctionFailure, ShapeFunctions};
use crate::boundary::Constraints;
use crate::case::{CaseError, LoadedCase, Mode, TimeStepRule, VelocityTransfer};
use crate::discretisation::{BodyRange, Discretisation};
use crate::energy_step::{self, EnergyStep, ENERGY_STEP_CEILING, ENERGY_STEP_FLOOR, ENERGY_TOLERANCE};
use crate::fracture::{fail_points, Eigenerosion};
use crate::neighbourhoods::SearchBackend;
use crate::shape_functions::LmeSettings;
use crate::state::{MaterialPoints, Nodes};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use std::fmt;
use variational::{Material, Update};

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

/// Halvings of a variational step before its failure is reported (1/1024 of the step tried).
pub const MAX_STEP_CUTS: usize = 10;

/// A step below this fraction of the end time is a collapse (the run could not finish).
pub const MIN_STEP_FRACTION: f64 = 1e-12;

/// Solver settings resolved from the case.
#[derive(Clone, Debug)]
pub struct Settings {
    pub mode: Mode,
    pub quadrature: Quadrature,
    pub time_step: TimeStepRule,
    pub cfl: f64,
    pub fixed_dt: Option<f64>,
    pub lme: LmeSettings,
    pub lme_tolerance: f64,
    pub reconnect_every: u64,
    pub contact_radius: f64,
    pub gravity: Vector3<f64>,
    pub backend: SearchBackend,
    pub end_time: f64,
    pub velocity_transfer: VelocityTransfer,
    /// The variational mode's linear solver.
    pub linear_solver: crate::case::LinearSolver,
    /// FLIP's share of the points' velocities with the `flip` transfer (1: pure FLIP).
    pub flip_fraction: f64,
    /// Eigenerosion (METHOD.md section 6), when the case has a fracture model.
    pub fracture: Option<Eigenerosion>,
    /// Variational mode: relative residual of Newton, and its iteration limit.
    pub newton_tolerance: f64,
    pub max_newton_iterations: usize,
    /// `--keep-going`: a material point whose constitutive update fails (det F <= 0,
    /// non-finite values, no plastic return) is failed instead of stopping the run.
    pub keep_going: bool,
}

/// A numerical failure, located: step, time, body, material point and cause.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverError {
    pub step: u64,
    pub time: f64,
    pub body: String,
    pub point: Option<usize>,
    pub cause: String,
}

impl fmt::Display for SolverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "step {}, t = {:.6e} s, body `{}`", self.step, self.time, self.body)?;
        if let Some(p) = self.point {
            write!(f, ", material point {p}")?;
        }
        write!(f, ": {}", self.cause)
    }
}

impl std::error::Error for SolverError {}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepReport {
    pub dt: f64,
    /// The material point that limits the stable step (cfl rule).
    pub limiting_point: usize,
    /// Newton iterations of the implicit solve (0 for explicit steps).
    pub newton_iterations: usize,
    /// Max-ent Newton iterations summed over material points (reconnection steps).
    pub lme_iterations: usize,
    /// Conjugate-gradient iterations of the velocity projection (reconnection steps).
    pub projection_iterations: usize,
    /// Energy-conserving steps: `E_k - E_{k-1}` left by the step (zero to the root's
    /// tolerance, or the defect of the largest admissible step where the energy equation has
    /// no root).
    pub energy_defect: f64,
    /// The step's discrete energy `E_k` (METHOD.md section 4).
    pub discrete_energy: f64,
    pub reconnected: bool,
    /// Material points that failed in this step (eigenerosion).
    pub failures: usize,
    /// Material points interpolating from their own body only (see `ShapeFunctions`).
    pub contact_fallbacks: usize,
    /// Material points failed by `--keep-going` in this step.
    pub kept_going: usize,
    /// Nodes kicked with a scaled mass in this step (see `step_size`).
    pub mass_scaled_nodes: usize,
}

/// Accumulated wall time per stage of the step (s), in the order of the recipe.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    pub kinematics: f64,
    pub constitutive: f64,
    pub forces: f64,
    pub neighbourhoods: f64,
    pub shape_functions: f64,
    pub transfer: f64,
    /// The eigenerosion failure check.
    pub fracture: f64,
}

impl StageTimes {
    pub fn total(&self) -> f64 {
        self.kinematics
            + self.constitutive
            + self.forces
            + self.neighbourhoods
            + self.shape_functions
            + self.transfer
            + self.fracture
    }
}

/// Energies and momenta of the whole system at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Diagnostics {
    pub kinetic_energy: f64,
    pub internal_energy: f64,
    pub dissipated_energy: f64,
    pub external_work: f64,
    pub momentum: Vector3<f64>,
    /// About the origin.
    pub angular_momentum: Vector3<f64>,
}

impl Diagnostics {
    /// `kinetic + internal + dissipated - external work`.
    pub fn total_energy(&self) -> f64 {
        self.kinetic_energy + self.internal_energy + self.dissipated_energy - self.external_work
    }
}

/// Safety factor on the nodal (Gershgorin) stable step.
pub const NODAL_STEP_SAFETY: f64 = 0.9;
/// The explicit step is never cut below this fraction of the material points' `cfl` step
/// for the sake of a few nodes: those get a larger kick mass instead (see `step_size`).
pub const NODAL_STEP_FLOOR: f64 = 0.25;

/// The whole simulation state.
pub struct Simulation {
    pub settings: Settings,
    pub materials: Vec<Box<dyn Material>>,
    pub bodies: Vec<BodyRange>,
    pub nodes: Nodes,
    pub points: MaterialPoints,
    pub shape: ShapeFunctions,
    pub constraints: Constraints,
    pub step: u64,
    pub time: f64,
    /// Work of the external forces since t = 0.
    pub external_work: f64,
    pub last: StepReport,
    pub timings: StageTimes,
    /// Weight of the projection in the last velocity transfer (1 = pure projection).
    pub last_transfer_blend: f64,
    /// Material points failed by `--keep-going` since t = 0.
    pub kept_going_total: u64,
    /// Variational mode: the tangent's pattern and symbolic factorisation (rebuilt after each
    /// reconnection), and the relative residuals of the last step's Newton iterations.
    pub tangent_pattern: Option<crate::tangent::TangentPattern>,
    pub newton_residuals: Vec<f64>,
    /// Energy-conserving steps: the discrete energy the next step must have (the last step's,
    /// plus the kinetic energy the velocity transfer changed), and the steps whose energy
    /// equation had no root.
    pub energy_target: Option<f64>,
    pub energy_root_failures: u64,
}

/// Why a step kernel failed: a located error, or a Newton failure (the step is cut and
/// retried).
pub(crate) enum StepFailure {
    Fatal(SolverError),
    Newton(crate::implicit::NewtonFailure),
}

/// The step size chosen by `Simulation::step_size`.
struct StepSize {
    h: f64,
    /// The material point that limits the `cfl` step.
    limiting_point: usize,
    /// Explicit steps: the nodes' kick masses, when some node needs more than its own mass.
    kick_mass: Option<Vec<f64>>,
    mass_scaled_nodes: usize,
}

/// What one step's integrator produced, before it is committed.
pub(crate) struct StepKernel {
    /// The step size the kernel was computed with.
    pub h: f64,
    /// Explicit kernels: clock readings after kinematics, constitutive updates and forces.
    pub clock_readings: Option<(f64, f64, f64)>,
    pub next_position: Vec<Vector3<f64>>,
    pub point_position: Vec<Vector3<f64>>,
    pub deformation: Vec<Matrix3<f64>>,
    pub updates: Vec<Update>,
    pub kept_going: Vec<usize>,
    pub first_piola: Vec<Matrix3<f64>>,
    pub force: Vec<Vector3<f64>>,
    pub external: Vec<Vector3<f64>>,
    pub velocity: Vec<Vector3<f64>>,
    pub newton_iterations: usize,
    /// Work of the external forces (and of the reactions holding prescribed velocities) over
    /// the step.
    pub external_work: f64,
    /// The step's discrete energy `E_k = |x_{k+1} - x_k|^2_M / (2 h^2) + U_q` (METHOD.md
    /// section 4), `U` = stored + dissipated energy - external work.
    pub discrete_energy: f64,
}

/// A body-level error while setting up: the case error it maps to.
fn setup_error(loaded: &LoadedCase, key: String, reason: String) -> CaseError {
    CaseError { file: loaded.path.display().to_string(), key, line: None, reason }
}

impl Simulation {
    /// Discretise the case's bodies, set initial conditions and build the first shape functions.
    pub fn new(loaded: &LoadedCase) -> Result<Self, anyhow::Error> {
        let case = &loaded.case;
        let mut materials = Vec::new();
        for (i, card) in case.materials.iter().enumerate() {
            materials
                .push(crate::materials::build(card).map_err(|r| setup_error(loaded, format!("materials[{i}]"), r))?);
        }
        let d = Discretisation::from_case(loaded)?;
        let constraints = Constraints::from_case(loaded, &d)?;
        let s = &case.solver;
        let settings = Settings {
            mode: case.run.mode,
            quadrature: match case.run.mode {
                Mode::Explicit => Quadrature::Trapezoidal,
                Mode::Variational => Quadrature::AlphaPoint(0.5),
            },
            time_step: s.time_step,
            cfl: s.cfl,
            fixed_dt: s.dt,
            lme: LmeSettings { gamma: s.gamma, ..LmeSettings::default() },
            lme_tolerance: s.lme_tolerance,
            reconnect_every: s.reconnect_every,
            contact_radius: case.contact.radius,
            gravity: Vector3::from(case.run.gravity),
            backend: s.search,
            end_time: case.run.end_time,
            velocity_transfer: s.velocity_transfer,
            linear_solver: s.linear_solver,
            flip_fraction: s.flip_fraction,
            fracture: Eigenerosion::from_case(case),
            keep_going: false,
            newton_tolerance: s.newton_tolerance,
            max_newton_iterations: s.max_newton_iterations as usize,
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
            dissipated_energy: vec![0.0; n_points],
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
        let mut sim = Self {
            settings,
            materials,
            bodies: d.bodies,
            nodes,
            points,
            shape: ShapeFunctions::default(),
            constraints,
            step: 0,
            time: 0.0,
            external_work: 0.0,
            last: StepReport::default(),
            timings: StageTimes::default(),
            last_transfer_blend: 1.0,
            kept_going_total: 0,
            tangent_pattern: None,
            newton_residuals: Vec::new(),
            energy_target: None,
            energy_root_failures: 0,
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
        let kinetic = deterministic_sum(mass.len(), |p| 0.5 * mass[p] * velocity[p].norm_squared());
        sim.transfer_velocities(momenta, kinetic);
        if sim.settings.velocity_transfer != VelocityTransfer::Flip {
            sim.points.velocity = sim.shape.interpolate(&sim.nodes.velocity);
        }
        sim.update_forces_after_reconnection();
        Ok(sim)
    }

    fn centre_of_mass(&self, points: std::ops::Range<usize>) -> Vector3<f64> {
        let m: f64 = self.points.mass[points.clone()].iter().sum();
        points.map(|p| self.points.position[p] * self.points.mass[p]).sum::<Vector3<f64>>() / m
    }

    /// Body name of a material point.
    pub fn body_of_point(&self, p: usize) -> &str {
        &self.bodies[self.points.body[p] as usize].name
    }

    fn error(&self, point: Option<usize>, cause: String) -> SolverError {
        let body = point.map(|p| self.body_of_point(p).to_string()).unwrap_or_else(|| "-".into());
        SolverError { step: self.step, time: self.time, body, point, cause }
    }

    fn build_shape_functions(&mut self) -> Result<ShapeFunctions, SolverError> {
        let connectivity = Connectivity {
            node_position: &self.nodes.position,
            node_body: &self.nodes.body,
            point_position: &self.points.position,
            point_body: &self.points.body,
            point_spacing: &self.points.spacing,
            contact_radius: self.settings.contact_radius,
            lme_tolerance: self.settings.lme_tolerance,
            backend: self.settings.backend,
            keep_going: self.settings.keep_going,
            point_failed: &self.points.failed,
        };
        let mut multiplier = std::mem::take(&mut self.points.multiplier);
        let result = ShapeFunctions::reconnect(&connectivity, &self.settings.lme, &mut multiplier);
        self.points.multiplier = multiplier;
        result.map_err(|ShapeFunctionFailure { point, error }| {
            self.error(Some(point), format!("shape functions: {error}"))
        })
    }

    /// Stable step `cfl * min_p l_p / c_p` with `l_p = min(min_i h_{p,i}, t_p) det(F_p)^(1/3)`,
    /// `t_p` the cell's thickness (volume over largest face: a sliver's true length), and its
    /// limiting point.
    pub fn stable_step(&self) -> (f64, usize) {
        let p = &self.points;
        let (ratio, limiting) = (0..p.len())
            .into_par_iter()
            .filter(|&i| !p.failed[i])
            .map(|i| {
                let length = p.spacing[i].min().min(p.thickness[i]);
                (length * p.deformation[i].determinant().max(0.0).cbrt() / p.wave_speed[i], i)
            })
            .reduce(|| (f64::INFINITY, usize::MAX), |a, b| if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) { b } else { a });
        (self.settings.cfl * ratio, limiting)
    }

    /// The Gershgorin row sums of the stiffness at the nodes, `R_a = sum_p m_p c_p^2
    /// |grad N_a(x_p)| S_p` with `S_p = sum_b |grad N_b(x_p)|`: `omega_max^2 <= max_a R_a / m_a`,
    /// and central differences are stable at node `a` for `h <= 2 sqrt(m_a / R_a)`.
    pub fn nodal_stiffness(&self) -> Vec<f64> {
        let p = &self.points;
        let shape = &self.shape;
        let h = &shape.neighbourhoods;
        let row_sum: Vec<f64> = (0..p.len())
            .into_par_iter()
            .map(|i| if p.failed[i] { 0.0 } else { h.pairs(i).map(|k| shape.gradient[k].norm()).sum() })
            .collect();
        shape.scatter(self.nodes.len(), |i, k| {
            p.mass[i] * p.wave_speed[i] * p.wave_speed[i] * shape.gradient[k].norm() * row_sum[i]
        })
    }

    /// The smallest nodal stable step `NODAL_STEP_SAFETY 2 sqrt(m_a / R_a)` of the row sums
    /// `stiffness` ([`Self::nodal_stiffness`]).
    fn nodal_stable_step(&self, stiffness: &[f64]) -> f64 {
        (0..self.nodes.len())
            .into_par_iter()
            .filter(|&a| stiffness[a] > 0.0 && self.nodes.mass[a] > 0.0)
            .map(|a| NODAL_STEP_SAFETY * 2.0 * (self.nodes.mass[a] / stiffness[a]).sqrt())
            .reduce(|| f64::INFINITY, f64::min)
    }

    /// `T_p = V_p0 P_p F_{p,r}^T`: the stress measure that the force gather needs.
    pub(crate) fn force_stress(&self, first_piola: &[Matrix3<f64>]) -> Vec<Matrix3<f64>> {
        let p = &self.points;
        (0..p.len())
            .into_par_iter()
            .map(|i| {
                if p.failed[i] {
                    Matrix3::zeros()
                } else {
                    first_piola[i] * p.deformation_at_reconnection[i].transpose() * p.reference_volume[i]
                }
            })
            .collect()
    }

    /// Body forces `m_a g` at the nodes.
    pub(crate) fn external_forces(&self) -> Vec<Vector3<f64>> {
        let g = self.settings.gravity;
        self.nodes.mass.iter().map(|m| g * *m).collect()
    }

    /// Nodal forces of the current configuration with the current shape functions.
    fn update_forces_after_reconnection(&mut self) {
        let stress = self.force_stress(&self.points.first_piola_stress);
        let internal = self.shape.internal_force(&stress, self.nodes.len());
        self.nodes.external_force = self.external_forces();
        self.nodes.force = internal.iter().zip(&self.nodes.external_force).map(|(fi, fe)| fi + fe).collect();
    }

    /// The update of a failed material point: no stress, and its state no longer evolves.
    pub(crate) fn inert_update(&self, i: usize) -> Update {
        let p = &self.points;
        Update {
            first_piola: Matrix3::zeros(),
            cauchy: Matrix3::zeros(),
            state: p.internal[i],
            stored_energy: 0.0,
            dissipated_energy: 0.0,
            plastic_power: 0.0,
            wave_speed: p.wave_speed[i],
        }
    }

    /// The step mapping to nodal positions `x`: material-point positions and
    /// `F_p = (sum_a x_a (x) grad N_a) F_{p,r}`.
    pub(crate) fn step_mapping(&self, x: &[Vector3<f64>]) -> (Vec<Vector3<f64>>, Vec<Matrix3<f64>>) {
        let (point_position, step_gradient) = self.shape.map_points(x);
        let deformation =
            step_gradient.par_iter().zip(&self.points.deformation_at_reconnection).map(|(g, fr)| g * fr).collect();
        (point_position, deformation)
    }

    /// First Piola stresses of `updates` and the nodal forces they give with `external`:
    /// `f_a = -sum_p V_p0 P_p F_{p,r}^T grad N_a + f_ext,a`.
    pub(crate) fn forces_of(
        &self,
        updates: &[Update],
        external: &[Vector3<f64>],
    ) -> (Vec<Matrix3<f64>>, Vec<Vector3<f64>>) {
        let first_piola: Vec<Matrix3<f64>> = updates.par_iter().map(|u| u.first_piola).collect();
        let internal = self.shape.internal_force(&self.force_stress(&first_piola), self.nodes.len());
        let force = internal.par_iter().zip(external).map(|(fi, fe)| fi + fe).collect();
        (first_piola, force)
    }

    /// Constitutive updates at trial deformation gradients (nothing is committed), and the
    /// points that `--keep-going` fails because their update failed.
    pub(crate) fn constitutive_updates(
        &self,
        deformation: &[Matrix3<f64>],
        h: f64,
    ) -> Result<(Vec<Update>, Vec<usize>), SolverError> {
        let p = &self.points;
        let inert = |i: usize| self.inert_update(i);
        let results: Vec<Result<Update, (usize, String)>> = (0..p.len())
            .into_par_iter()
            .map(|i| {
                if p.failed[i] {
                    return Ok(inert(i));
                }
                if !deformation[i].iter().all(|c| c.is_finite()) {
                    return Err((i, "non-finite deformation gradient (NaN or infinite nodal positions)".into()));
                }
                let update = self.materials[p.material[i] as usize]
                    .update(&deformation[i], &p.internal[i], h)
                    .map_err(|e| (i, e.to_string()))?;
                let finite = update.first_piola.iter().all(|c| c.is_finite()) && update.stored_energy.is_finite();
                if finite {
                    Ok(update)
                } else {
                    Err((i, "non-finite stress or energy from the constitutive update".into()))
                }
            })
            .collect();
        let mut updates = Vec::with_capacity(results.len());
        let mut kept_going = Vec::new();
        for (i, r) in results.into_iter().enumerate() {
            match r {
                Ok(u) => updates.push(u),
                Err(_) if self.settings.keep_going => {
                    kept_going.push(i);
                    updates.push(inert(i));
                }
                Err((i, cause)) => return Err(self.error(Some(i), cause)),
            }
        }
        Ok((updates, kept_going))
    }

    /// The step size, its limiting material point, and for explicit steps the nodes' kick
    /// masses. The step is the material points' `cfl` step, cut to the nodal (Gershgorin)
    /// bound `NODAL_STEP_SAFETY 2 sqrt(m_a / R_a)` but not below `NODAL_STEP_FLOOR` of it. A
    /// node whose bound is still shorter has little mass and some stiffness (a node held by a
    /// few unfailed points at the edges of their supports, near cracks): it is kicked with the
    /// mass that makes it stable, `R_a (h / (2 NODAL_STEP_SAFETY))^2` (selective mass
    /// scaling, counted in `mass_scaled_nodes`; linear momentum is then conserved only to the
    /// measured error) **(ours)**. In the bulk the nodal bound is 1.7-10x looser than the
    /// `cfl` step, so it changes nothing there.
    fn step_size(&self) -> Result<StepSize, SolverError> {
        let (stable, limiting) = self.stable_step();
        // A fixed step is the user's: no nodal bound, and no mass is added to make it stable.
        let fixed = self.settings.time_step == TimeStepRule::Fixed;
        let stiffness = (self.settings.quadrature.is_explicit() && !fixed).then(|| self.nodal_stiffness());
        let nodal = stiffness.as_ref().map(|r| self.nodal_stable_step(r)).unwrap_or(f64::INFINITY);
        let h = match self.settings.time_step {
            TimeStepRule::Fixed => self.settings.fixed_dt.expect("validated"),
            // Every material point has failed: nothing limits the step but the last one
            // (the fragments fly freely).
            _ if limiting == usize::MAX && self.last.dt > 0.0 => self.last.dt,
            _ => stable.min(nodal.max(NODAL_STEP_FLOOR * stable)),
        };
        if !(h.is_finite() && h > MIN_STEP_FRACTION * self.settings.end_time) {
            let point = (limiting != usize::MAX).then_some(limiting);
            return Err(self.error(
                point,
                format!(
                    "time step collapsed to {h:e} s (below {MIN_STEP_FRACTION:e} of the end time: more than 1e12 steps to go){}",
                    point.map(|p| format!("; wave speed {:.3e} m/s, det F {:.3e}", self.points.wave_speed[p], self.points.deformation[p].determinant())).unwrap_or_default()
                ),
            ));
        }
        // Land exactly on the end time.
        let remaining = self.settings.end_time - self.time;
        let h = if remaining < 1.5 * h && remaining > 0.0 { remaining.min(h) } else { h };
        // Kick masses only when some node needs more than its own.
        let scale = (h / (2.0 * NODAL_STEP_SAFETY)).powi(2);
        let mass_scaled_nodes = stiffness
            .as_ref()
            .map(|r| r.par_iter().zip(&self.nodes.mass).filter(|(r, m)| **r * scale > **m).count())
            .unwrap_or(0);
        let kick_mass = stiffness
            .filter(|_| mass_scaled_nodes > 0)
            .map(|r| r.par_iter().zip(&self.nodes.mass).map(|(r, m)| m.max(r * scale)).collect());
        Ok(StepSize { h, limiting_point: limiting, kick_mass, mass_scaled_nodes })
    }

    /// The explicit kernel: `p_k = -D1 L_k` solved exactly with the lumped mass, the step
    /// mapping, trial updates and forces at `x_{k+1}`, `p_{k+1} = D2 L_k`. Returns the kernel
    /// and the clock readings after kinematics, constitutive updates and forces.
    fn explicit_step(
        &self,
        h: f64,
        kick_mass: Option<&[f64]>,
        clock: &std::time::Instant,
    ) -> Result<StepKernel, SolverError> {
        let quadrature = self.settings.quadrature;
        let n = self.nodes.len();
        let inv_mass: Vec<f64> =
            kick_mass.unwrap_or(&self.nodes.mass).par_iter().map(|m| if *m > 0.0 { 1.0 / m } else { 0.0 }).collect();

        // p_k = -D1 L_k(x_k, y): m (y - x_k) / h = p_k + h w_0 f_k (diagonal, exact).
        let w0 = quadrature.start_weight();
        let mut velocity_mid: Vec<Vector3<f64>> = (0..n)
            .into_par_iter()
            .map(|a| self.nodes.velocity[a] + self.nodes.force[a] * (h * w0 * inv_mass[a]))
            .collect();
        let prescribed = self.constraints.has_prescribed_velocity();
        let unconstrained_mid = if prescribed { velocity_mid.clone() } else { Vec::new() };
        self.constraints.apply(&mut velocity_mid);
        let kick = kick_mass.unwrap_or(&self.nodes.mass);
        let wall_work = -self.constraints.apply_walls_to_step(&self.nodes.position, h, kick, &mut velocity_mid);
        let next_position: Vec<Vector3<f64>> =
            (0..n).into_par_iter().map(|a| self.nodes.position[a] + velocity_mid[a] * h).collect();

        // Step mapping and constitutive updates at x_{k+1} (trial).
        let (point_position, deformation) = self.step_mapping(&next_position);
        let t_kinematics = clock.elapsed().as_secs_f64();
        let (updates, kept_going) = self.constitutive_updates(&deformation, h)?;
        let t_constitutive = clock.elapsed().as_secs_f64();

        // p_{k+1} = D2 L_k: m v_{k+1} = m (x_{k+1} - x_k) / h + h w_1 f(x_{k+1}).
        let external = self.external_forces();
        let (first_piola, force) = self.forces_of(&updates, &external);
        let w1 = quadrature.end_weight();
        let mut velocity: Vec<Vector3<f64>> =
            (0..n).into_par_iter().map(|a| velocity_mid[a] + force[a] * (h * w1 * inv_mass[a])).collect();
        let unconstrained = if prescribed { velocity.clone() } else { Vec::new() };
        self.constraints.apply(&mut velocity);
        self.constraints.apply_walls_at(&next_position, &mut velocity);
        let t_forces = clock.elapsed().as_secs_f64();
        // The walls' impulses do the work of the kinetic energy their impacts take.
        let mut external_work = wall_work
            + deterministic_sum(n, |a| {
                (self.nodes.external_force[a] + external[a]).dot(&(next_position[a] - self.nodes.position[a])) * 0.5
            });
        if prescribed {
            // Work of the reactions that hold prescribed velocities: the impulses of both
            // half-steps times the step's velocity (trapezoidal in the reaction force).
            let mass = &self.nodes.mass;
            external_work += deterministic_sum(n, |a| {
                let impulse = (velocity_mid[a] - unconstrained_mid[a] + velocity[a] - unconstrained[a]) * mass[a];
                impulse.dot(&velocity_mid[a])
            });
        }
        // E_k = |y - x_k|^2_M / (2 h^2) + (U(x_k) + U(y)) / 2 with the masses of the kick.
        let kinetic = deterministic_sum(n, |a| 0.5 * kick[a] * velocity_mid[a].norm_squared());
        let p = &self.points;
        let stored_now = deterministic_sum(p.len(), |i| p.reference_volume[i] * p.stored_energy[i]);
        let stored_next = self.material_energy(&updates);
        let discrete_energy = kinetic + self.potential_offset() + 0.5 * (stored_now + stored_next - external_work);

        Ok(StepKernel {
            h,
            clock_readings: Some((t_kinematics, t_constitutive, t_forces)),
            next_position,
            point_position,
            deformation,
            updates,
            kept_going,
            first_piola,
            force,
            external,
            velocity,
            newton_iterations: 0,
            external_work,
            discrete_energy,
        })
    }

    /// The step of the energy equation `E_k(h) = E_{k-1}` (METHOD.md section 4, see
    /// `energy_step`) with `h` in `[ENERGY_STEP_FLOOR h_max, h_max]`; the first step takes
    /// `h_max` and sets the energy the run conserves.
    fn energy_conserving_step(
        &mut self,
        h_max: f64,
        kick_mass: Option<&[f64]>,
        clock: &std::time::Instant,
    ) -> Result<(StepKernel, Option<EnergyStep>), StepFailure> {
        let kernel_at = |sim: &mut Self, h: f64| -> Result<StepKernel, StepFailure> {
            if sim.settings.quadrature.is_explicit() {
                sim.explicit_step(h, kick_mass, clock).map_err(StepFailure::Fatal)
            } else {
                sim.newton_step(h).map_err(StepFailure::Newton)
            }
        };
        let Some(target) = self.energy_target else {
            return Ok((kernel_at(self, h_max)?, None));
        };
        let d = self.diagnostics();
        let scale = d.kinetic_energy + d.internal_energy + d.dissipated_energy + d.external_work.abs();
        let remaining = self.settings.end_time - self.time;
        let ceiling = if self.settings.quadrature.is_explicit() {
            ENERGY_STEP_CEILING.min(1.0 / self.settings.cfl)
        } else {
            ENERGY_STEP_CEILING
        };
        let range = ((ENERGY_STEP_FLOOR * h_max).min(remaining), (ceiling * h_max).min(remaining));
        let start = if self.last.dt > 0.0 { self.last.dt } else { h_max };
        let (step, kernel) = energy_step::solve(start, range, ENERGY_TOLERANCE * scale, |h| {
            let kernel = kernel_at(self, h)?;
            Ok((kernel.discrete_energy - target, kernel))
        })?;
        Ok((kernel, Some(step)))
    }

    /// One time step. The recipe of METHOD.md section 4:
    /// step size -> solve the discrete Euler-Lagrange equation for x_{k+1} -> step mapping and
    /// constitutive updates (trial) -> forces at x_{k+1} -> momentum p_{k+1} -> commit ->
    /// reconnect (neighbourhoods, shape functions, mass and momentum transfer) when due.
    pub fn advance(&mut self) -> Result<StepReport, SolverError> {
        let clock = std::time::Instant::now();
        let StepSize { h, limiting_point, kick_mass, mass_scaled_nodes } = self.step_size()?;
        let explicit = self.settings.quadrature.is_explicit();
        // The variational step is halved and retried while Newton fails.
        let (mut h, mut cuts) = (h, 0);
        let (kernel, energy) = loop {
            let attempt = if self.settings.time_step == TimeStepRule::Energy {
                self.energy_conserving_step(h, kick_mass.as_deref(), &clock)
            } else if explicit {
                self.explicit_step(h, kick_mass.as_deref(), &clock).map(|k| (k, None)).map_err(StepFailure::Fatal)
            } else {
                self.newton_step(h).map(|k| (k, None)).map_err(StepFailure::Newton)
            };
            match attempt {
                Ok(done) => break done,
                Err(StepFailure::Fatal(e)) => return Err(e),
                Err(StepFailure::Newton(failure)) => {
                    cuts += 1;
                    if cuts > MAX_STEP_CUTS || !(0.5 * h > MIN_STEP_FRACTION * self.settings.end_time) {
                        return Err(self.error(
                            failure.point,
                            format!(
                                "the variational step does not converge even cut {} times to h = {h:.3e} s: {}",
                                cuts - 1,
                                failure.cause
                            ),
                        ));
                    }
                    h *= 0.5;
                }
            }
        };
        let (t_kinematics, t_constitutive, t_forces) = kernel.clock_readings.unwrap_or_else(|| {
            let t = clock.elapsed().as_secs_f64();
            (0.0, t, t)
        });
        let StepKernel {
            h,
            clock_readings: _,
            next_position,
            point_position,
            deformation,
            updates,
            kept_going,
            first_piola,
            force,
            external,
            velocity,
            newton_iterations,
            external_work,
            discrete_energy,
        } = kernel;
        self.external_work += external_work;
        if self.settings.time_step == TimeStepRule::Energy {
            // KMOW: the next step conserves this step's discrete energy (with its defect).
            self.energy_target = Some(discrete_energy);
            if energy.is_some_and(|e| !e.root_found) {
                self.energy_root_failures += 1;
            }
        }
        let n = self.nodes.len();

        // Commit.
        if let Some(a) = next_position.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
            let h = &self.shape.neighbourhoods;
            let p = h.pair_node.iter().position(|&b| b as usize == a).map(|k| h.point_of_pair(k));
            return Err(self.error(p, format!("node {a} has a non-finite position")));
        }
        self.nodes.position = next_position;
        self.nodes.force = force;
        self.nodes.external_force = external;
        let p = &mut self.points;
        p.volume
            .par_iter_mut()
            .zip(&p.reference_volume)
            .zip(&deformation)
            .for_each(|((v, v0), f)| *v = v0 * f.determinant());
        p.internal.par_iter_mut().zip(&updates).for_each(|(s, u)| *s = u.state);
        p.cauchy_stress.par_iter_mut().zip(&updates).zip(&p.failed).for_each(|((c, u), failed)| {
            *c = if *failed { Matrix3::zeros() } else { u.cauchy };
        });
        p.first_piola_stress = first_piola;
        p.stored_energy.par_iter_mut().zip(&updates).for_each(|(w, u)| *w = u.stored_energy);
        p.dissipated_energy.par_iter_mut().zip(&updates).for_each(|(d, u)| *d += u.dissipated_energy);
        p.wave_speed.par_iter_mut().zip(&updates).for_each(|(c, u)| *c = u.wave_speed);
        p.position = point_position;
        p.deformation = deformation;
        self.points.velocity = match self.settings.velocity_transfer {
            VelocityTransfer::Flip => {
                let increment: Vec<Vector3<f64>> = (0..n).map(|a| velocity[a] - self.nodes.velocity[a]).collect();
                let dv = self.shape.interpolate(&increment);
                let theta = self.settings.flip_fraction;
                if theta < 1.0 {
                    let pic = self.shape.interpolate(&velocity);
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
            VelocityTransfer::Pic | VelocityTransfer::Projection => self.shape.interpolate(&velocity),
        };
        self.nodes.velocity = velocity;
        self.step += 1;
        self.time += h;

        let reconnect = self.settings.reconnect_every > 0 && self.step % self.settings.reconnect_every == 0;
        let (mut lme_iterations, mut projection_iterations, mut orphan_count) = (0, 0, 0);
        let t_commit = clock.elapsed().as_secs_f64();
        self.timings.kinematics += t_kinematics + (t_commit - t_forces);
        self.timings.constitutive += t_constitutive - t_kinematics;
        self.timings.forces += t_forces - t_constitutive;

        // Failure check on the committed state (METHOD.md section 6).
        fail_points(&mut self.points, &kept_going);
        self.kept_going_total += kept_going.len() as u64;
        let failures = match &self.settings.fracture {
            Some(erosion) => {
                let check = erosion.check(&self.points);
                fail_points(&mut self.points, &check.failed);
                check.failed.len()
            }
            None => 0,
        };
        let t_fracture = clock.elapsed().as_secs_f64();
        self.timings.fracture += t_fracture - t_commit;
        if (failures > 0 || !kept_going.is_empty()) && !reconnect {
            // The failed points' stresses leave the nodal forces of the next step.
            self.update_forces_after_reconnection();
        }
        let t_commit = clock.elapsed().as_secs_f64();
        self.timings.forces += t_commit - t_fracture;
        if reconnect {
            let (kinetic_before, momentum_before, angular_before) = self.nodal_kinetics();
            self.shape = self.build_shape_functions()?;
            self.tangent_pattern = None;
            // Points already failed that again have no max-ent functions are not counted again.
            let orphans: Vec<usize> =
                std::mem::take(&mut self.shape.orphans).into_iter().filter(|&p| !self.points.failed[p]).collect();
            fail_points(&mut self.points, &orphans);
            self.kept_going_total += orphans.len() as u64;
            orphan_count = orphans.len();
            lme_iterations = self.shape.newton_iterations;
            self.points.deformation_at_reconnection.clone_from(&self.points.deformation);
            self.nodes.mass = self.shape.gather_scalar(&self.points.mass, n);
            let t_shape = clock.elapsed().as_secs_f64();
            projection_iterations = self.transfer_velocities((momentum_before, angular_before), kinetic_before);
            if let Some(target) = self.energy_target {
                // The transfer's change of kinetic energy is booked, not chased by the step.
                self.energy_target = Some(target + self.nodal_kinetics().0 - kinetic_before);
            }
            let t_transfer = clock.elapsed().as_secs_f64();
            self.update_forces_after_reconnection();
            self.timings.neighbourhoods += self.shape.search_seconds;
            self.timings.shape_functions += self.shape.lme_seconds;
            self.timings.transfer +=
                (t_shape - t_commit - self.shape.search_seconds - self.shape.lme_seconds) + (t_transfer - t_shape);
            self.timings.forces += clock.elapsed().as_secs_f64() - t_transfer;
        }
        self.last = StepReport {
            dt: h,
            limiting_point,
            newton_iterations,
            lme_iterations,
            projection_iterations,
            energy_defect: energy.map(|e| e.defect).unwrap_or(0.0),
            discrete_energy,
            reconnected: reconnect,
            failures,
            contact_fallbacks: if reconnect { self.shape.contact_fallbacks } else { 0 },
            kept_going: kept_going.len() + orphan_count,
            mass_scaled_nodes,
        };
        Ok(self.last)
    }

    /// Nodal velocities on the new shape functions from the material points' velocities;
    /// returns the projection's iterations (0 for the averaging transfers). The projection
    /// keeps the nodal `momenta` = (linear, angular) of before the reconnection and never
    /// raises the nodal kinetic energy above `kinetic_energy` (that of before).
    fn transfer_velocities(&mut self, momenta: (Vector3<f64>, Vector3<f64>), kinetic_energy: f64) -> usize {
        let n = self.nodes.len();
        // v_a = sum_p m_p v_p N_a / m_a: linear momentum exactly (partition of unity), angular
        // momentum exactly (linear reproduction), and by Jensen's inequality no more kinetic
        // energy than the material points carry.
        let momentum: Vec<Vector3<f64>> =
            self.points.mass.par_iter().zip(&self.points.velocity).map(|(m, v)| v * *m).collect();
        let nodal = self.shape.gather_vector(&momentum, n);
        let mut average: Vec<Vector3<f64>> = nodal
            .par_iter()
            .zip(&self.nodes.mass)
            .map(|(p, m)| if *m > 0.0 { p / *m } else { Vector3::zeros() })
            .collect();
        self.constraints.apply(&mut average);
        let iterations = match self.settings.velocity_transfer {
            VelocityTransfer::Pic | VelocityTransfer::Flip => {
                self.nodes.velocity = average;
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
                    constrain.as_ref().map(|c| c as &crate::action::Constraint<'_>),
                );
                // Seizing contact is the averaging (METHOD.md section 5); the projection would
                // keep the velocity jump between bodies that meet. Nodes shared by two bodies
                // therefore take the average, and the other nodes restore the momenta **(ours)**.
                let shared = self.shape.shared_nodes(&self.points.body, &self.nodes.body, n);
                if shared.iter().any(|s| *s) {
                    for a in 0..n {
                        if shared[a] {
                            v[a] = average[a];
                        }
                    }
                    if constraints.is_empty() {
                        let free: Vec<bool> = shared.iter().map(|s| !s).collect();
                        crate::action::correct_momenta(
                            &self.nodes.position,
                            &self.nodes.mass,
                            momenta,
                            &mut v,
                            Some(&free),
                        );
                    }
                }
                // The projection is exact for rigid and linear fields but, unlike the average,
                // can overshoot near velocity jumps (bodies meeting): blend back towards the
                // average as far as needed to keep K <= K_before, so that the transfer never
                // feeds energy into the motion.
                let mass = &self.nodes.mass;
                let k_average = deterministic_sum(n, |a| 0.5 * mass[a] * average[a].norm_squared());
                let b = deterministic_sum(n, |a| mass[a] * average[a].dot(&(v[a] - average[a])));
                let c = deterministic_sum(n, |a| 0.5 * mass[a] * (v[a] - average[a]).norm_squared());
                let allowed = kinetic_energy * (1.0 + TRANSFER_ENERGY_SLACK);
                let theta = if k_average + b + c <= allowed || c <= 0.0 {
                    1.0
                } else {
                    let disc = (b * b - 4.0 * c * (k_average - allowed)).max(0.0);
                    ((-b + disc.sqrt()) / (2.0 * c)).clamp(0.0, 1.0)
                };
                self.last_transfer_blend = theta;
                self.nodes.velocity =
                    (0..n).into_par_iter().map(|a| average[a] + (v[a] - average[a]) * theta).collect();
                it
            }
        };
        self.constraints.apply(&mut self.nodes.velocity);
        self.constraints.apply_walls_at(&self.nodes.position, &mut self.nodes.velocity);
        iterations
    }

    /// Energies and momenta now (nodal kinetic energy and momenta: the integrator's own).
    pub fn diagnostics(&self) -> Diagnostics {
        let points = &self.points;
        let (kinetic_energy, momentum, angular_momentum) = self.nodal_kinetics();
        Diagnostics {
            kinetic_energy,
            internal_energy: deterministic_sum(points.len(), |p| points.reference_volume[p] * points.stored_energy[p]),
            dissipated_energy: deterministic_sum(points.len(), |p| {
                points.reference_volume[p] * points.dissipated_energy[p]
            }),
            external_work: self.external_work,
            momentum,
            angular_momentum,
        }
    }

    /// `sum_p V_p0 (W_p + D_p)` of trial updates: the stored energy and the step's dissipation.
    pub(crate) fn material_energy(&self, updates: &[Update]) -> f64 {
        let p = &self.points;
        deterministic_sum(p.len(), |i| {
            p.reference_volume[i] * (updates[i].stored_energy + updates[i].dissipated_energy)
        })
    }

    /// The part of the potential `U` that a step does not change: the energy dissipated
    /// before it minus the external work done before it.
    pub(crate) fn potential_offset(&self) -> f64 {
        let p = &self.points;
        deterministic_sum(p.len(), |i| p.reference_volume[i] * p.dissipated_energy[i]) - self.external_work
    }

    /// Nodal kinetic energy, linear momentum and angular momentum about the origin.
    fn nodal_kinetics(&self) -> (f64, Vector3<f64>, Vector3<f64>) {
        let nodes = &self.nodes;
        (
            deterministic_sum(nodes.len(), |a| 0.5 * nodes.mass[a] * nodes.velocity[a].norm_squared()),
            deterministic_sum(nodes.len(), |a| nodes.velocity[a] * nodes.mass[a]),
            deterministic_sum(nodes.len(), |a| nodes.position[a].cross(&(nodes.velocity[a] * nodes.mass[a]))),
        )
    }

    /// Bytes held by the persistent arrays and the shape functions (capacity, not length).
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let v3 = size_of::<Vector3<f64>>();
        let m3 = size_of::<Matrix3<f64>>();
        let n = &self.nodes;
        let p = &self.points;
        let h = &self.shape.neighbourhoods;
        let nodes = (n.position.capacity()
            + n.reference_position.capacity()
            + n.velocity.capacity()
            + n.force.capacity()
            + n.external_force.capacity())
            * v3
            + (n.mass.capacity()) * 8
            + n.body.capacity() * 4;
        let points =
            (p.position.capacity() + p.reference_position.capacity() + p.velocity.capacity() + p.multiplier.capacity())
                * v3
                + (p.deformation.capacity()
                    + p.deformation_at_reconnection.capacity()
                    + p.cauchy_stress.capacity()
                    + p.first_piola_stress.capacity())
                    * m3
                + p.internal.capacity() * size_of::<variational::InternalState>()
                + (p.mass.capacity()
                    + p.reference_volume.capacity()
                    + p.volume.capacity()
                    + p.stored_energy.capacity()
                    + p.dissipated_energy.capacity()
                    + p.wave_speed.capacity()
                    + p.thickness.capacity())
                    * 8
                + p.material.capacity() * 2
                + p.body.capacity() * 4
                + p.failed.capacity();
        let shape = self.shape.value.capacity() * 8
            + self.shape.gradient.capacity() * v3
            + (h.point_offsets.capacity() + h.pair_node.capacity()) * 4;
        nodes + points + shape
    }

    /// Per body: mass, centre of mass and mass-averaged velocity of its material points, and its
    /// failed points.
    pub fn body_summary(&self, b: usize) -> (f64, Vector3<f64>, Vector3<f64>, usize) {
        let r = self.bodies[b].points.clone();
        let p = &self.points;
        let mass: f64 = p.mass[r.clone()].iter().sum();
        let com = r.clone().map(|i| p.position[i] * p.mass[i]).sum::<Vector3<f64>>() / mass;
        let velocity = r.clone().map(|i| p.velocity[i] * p.mass[i]).sum::<Vector3<f64>>() / mass;
        let failed = p.failed[r].iter().filter(|f| **f).count();
        (mass, com, velocity, failed)
    }
}
