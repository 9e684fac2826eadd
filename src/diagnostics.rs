//! What a run reports about itself: each step's report, the stages' wall times (and the one
//! clock that books them), the system's energies and momenta at an instant, and the running
//! measures of conservation over a run (METHOD.md section 7).

use nalgebra::Vector3;
use std::time::{Duration, Instant};

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepReport {
    pub dt: f64,
    /// The material point that limits the stable step (cfl rule).
    pub limiting_point: usize,
    /// Newton iterations of the implicit solve (0 for explicit steps).
    pub newton_iterations: usize,
    /// Conjugate-gradient iterations of the implicit solve, over every attempt of the step
    /// (0 for explicit steps and the direct solver).
    pub linear_iterations: usize,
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
    /// The time each stage took since `earlier` (a copy of these times taken then).
    pub fn since(&self, earlier: &StageTimes) -> StageTimes {
        StageTimes {
            kinematics: self.kinematics - earlier.kinematics,
            constitutive: self.constitutive - earlier.constitutive,
            forces: self.forces - earlier.forces,
            neighbourhoods: self.neighbourhoods - earlier.neighbourhoods,
            shape_functions: self.shape_functions - earlier.shape_functions,
            transfer: self.transfer - earlier.transfer,
            fracture: self.fracture - earlier.fracture,
        }
    }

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

/// The energy the model removes from the motion outside the material points' updates, booked
/// by name and accumulated since t = 0 (J; positive = removed, negative = added). With the
/// plastic work and the stored energy of failed points they make the dissipated energy, so that
/// the energy balance reports only what nobody booked (METHOD.md section 7).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnergyAccounts {
    /// Seizing contact: at each reconnection, the between-body part of the kinetic energy the
    /// transfer's average removes at nodes fed by several bodies,
    /// `sum_a [sum_b |P_ab|^2 / (2 M_ab) - |P_a|^2 / (2 m_a)]` (`M_ab`, `P_ab`: mass and momentum
    /// body `b` gives node `a`): the perfectly inelastic impact of the bodies' velocities there.
    pub contact: f64,
    /// The reconnections' other loss. With inertia, the change of nodal kinetic energy by the
    /// velocity transfers, `K_before - K_after - contact`. In quasi-static steps, the work
    /// `f_k / 2 . (y - x_k)` on the free components of the out-of-balance force `f_k` a
    /// reconnection left, which the next step's equilibration releases (the trapezoidal rule;
    /// zero to Newton's tolerance on unchanged functions) **(ours)**.
    pub transfer: f64,
    /// Thermal coupling: the stored energy the steps' heating removed at fixed deformation,
    /// `-sum_p V_p0 [W(F_{k+1}, T_{k+1}) - W(F_{k+1}, T_k)]` (thermal softening of the moduli;
    /// negative where the equation of state's thermal pressure raises it). The mechanical
    /// energy is not conserved under heating; this is the heat's share of its change.
    pub heating: f64,
    /// Selective mass scaling: the kinetic energy of the mass added to kick a node,
    /// `sum_a (m'_a - m_a) (|v_{k+1}|^2 - |v_k|^2) / 2`.
    pub mass_scaling: f64,
    /// The rigid walls' share of the external work (their impacts' inelastic loss, <= 0).
    pub wall_work: f64,
}

/// Energies and momenta of the whole system at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Diagnostics {
    pub kinetic_energy: f64,
    pub internal_energy: f64,
    /// Everything the model removed from the motion and the stored energy: plastic work,
    /// erosion, and the [`EnergyAccounts`] (without the wall work, which is external work).
    pub dissipated_energy: f64,
    /// Of the dissipated energy: the material points' plastic (dissipated) work.
    pub plastic_work: f64,
    /// Of the dissipated energy: the stored energy failed points had when they failed.
    pub erosion_energy: f64,
    /// Of the dissipated and external energy: the booked model terms.
    pub accounts: EnergyAccounts,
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

/// The stages of the step whose wall time is booked (the fields of [`StageTimes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Kinematics,
    Constitutive,
    Forces,
    Neighbourhoods,
    ShapeFunctions,
    Transfer,
    Fracture,
}

impl StageTimes {
    fn of(&mut self, stage: Stage) -> &mut f64 {
        match stage {
            Stage::Kinematics => &mut self.kinematics,
            Stage::Constitutive => &mut self.constitutive,
            Stage::Forces => &mut self.forces,
            Stage::Neighbourhoods => &mut self.neighbourhoods,
            Stage::ShapeFunctions => &mut self.shape_functions,
            Stage::Transfer => &mut self.transfer,
            Stage::Fracture => &mut self.fracture,
        }
    }

    /// Add another record stage by stage.
    pub fn add(&mut self, other: &StageTimes) {
        self.kinematics += other.kinematics;
        self.constitutive += other.constitutive;
        self.forces += other.forces;
        self.neighbourhoods += other.neighbourhoods;
        self.shape_functions += other.shape_functions;
        self.transfer += other.transfer;
        self.fracture += other.fracture;
    }
}

/// The step's stopwatch: each booking charges the wall time since the previous one to a stage,
/// so the stages of the recipe are timed without clock arithmetic inside them.
pub struct StageClock {
    last: Instant,
    pub times: StageTimes,
}

impl StageClock {
    pub fn start() -> Self {
        Self { last: Instant::now(), times: StageTimes::default() }
    }

    /// Charge the time since the last booking to `stage`.
    pub fn book(&mut self, stage: Stage) {
        let now = Instant::now();
        *self.times.of(stage) += now.duration_since(self.last).as_secs_f64();
        self.last = now;
    }

    /// Charge `seconds`, measured by the stage itself within the interval not yet booked, to
    /// `stage`; the rest of that interval goes to the next booking.
    pub fn book_measured(&mut self, stage: Stage, seconds: f64) {
        *self.times.of(stage) += seconds;
        self.last += Duration::from_secs_f64(seconds.max(0.0));
    }
}

/// Running measures of conservation over a run.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Conservation {
    pub initial: Diagnostics,
    /// Largest `|E - E_0|` seen.
    pub max_energy_error: f64,
    /// Largest energy scale seen: kinetic + internal + dissipated + |external work|.
    pub energy_scale: f64,
    /// Momentum scale: `sum_a m_a |v_a|` at t = 0 (or the largest |p| seen, if larger).
    pub momentum_scale: f64,
    pub final_momentum_error: f64,
}

impl Conservation {
    /// The measures of a run that starts at `d`, whose momentum scale is at least
    /// `momentum_scale` (`sum_a m_a |v_a|` at t = 0).
    pub fn new(d: &Diagnostics, momentum_scale: f64) -> Self {
        Self { initial: *d, momentum_scale: momentum_scale.max(d.momentum.norm()), ..Self::default() }
    }

    pub fn record(&mut self, d: &Diagnostics) {
        self.max_energy_error = self.max_energy_error.max((d.total_energy() - self.initial.total_energy()).abs());
        self.energy_scale =
            self.energy_scale.max(d.kinetic_energy + d.internal_energy + d.dissipated_energy + d.external_work.abs());
        self.momentum_scale = self.momentum_scale.max(d.momentum.norm());
        self.final_momentum_error = (d.momentum - self.initial.momentum).norm();
    }

    /// `max |E - E_0| / max(energy scale)`.
    pub fn relative_energy_error(&self) -> f64 {
        if self.energy_scale > 0.0 {
            self.max_energy_error / self.energy_scale
        } else {
            0.0
        }
    }

    /// `|p_final - p_0| / momentum scale` (only meaningful without boundary conditions and
    /// body forces, which change the momentum physically).
    pub fn relative_momentum_error(&self) -> f64 {
        if self.momentum_scale > 0.0 {
            self.final_momentum_error / self.momentum_scale
        } else {
            0.0
        }
    }
}
