//! The step's kernel as the case chose it: explicit or variational Newton, at the given step
//! or at the energy-conserving one (KMOW, METHOD.md section 4), with failing variational steps
//! halved and retried.

use super::energy_step::{self, EnergyStep, ENERGY_STEP_CEILING, ENERGY_STEP_FLOOR, ENERGY_TOLERANCE};
use super::newton::NewtonFailure;
use super::step_size::{StepSize, MIN_STEP_FRACTION};
use super::trial::StepKernel;
use crate::case::{Mode, TimeStepRule};
use crate::diagnostics::StageClock;
use crate::simulation::{Simulation, SolverError};

/// Halvings of a variational step before its failure is reported (1/1024 of the step tried).
pub const MAX_STEP_CUTS: usize = 10;

/// Why a step kernel failed: a located error, or a Newton failure (the step is cut and
/// retried).
pub enum StepFailure {
    Fatal(SolverError),
    Newton(NewtonFailure),
}

impl Simulation {
    /// Carry the rest of the run in `mode` with steps of `cfl` stable steps
    /// (`run.mode_after_exit`): the quadrature of the action changes; positions, velocities
    /// and the material points' state carry over (both modes step from `x_k` and `v_k`).
    pub fn switch_mode(&mut self, mode: Mode, cfl: f64) {
        self.settings.mode = mode;
        self.settings.quadrature = super::step::quadrature_of(mode);
        self.settings.cfl = cfl;
        self.tangent_pattern = None;
    }

    /// The kernel of this step from the chosen step `size`: energy-conserving when the case
    /// asks for it, and for variational steps halved while Newton fails (at most
    /// `MAX_STEP_CUTS` times). Returns the kernel and, for energy-conserving steps, the root.
    pub(crate) fn integrate(
        &mut self,
        size: &StepSize,
        clock: &mut StageClock,
    ) -> Result<(StepKernel, Option<EnergyStep>), SolverError> {
        let explicit = self.settings.quadrature.is_explicit();
        let kick_mass = size.kick_mass.as_deref();
        let (mut h, mut cuts) = (size.h, 0);
        self.linear_iterations = 0;
        loop {
            let attempt = if self.settings.time_step == TimeStepRule::Energy {
                self.energy_conserving_step(h, kick_mass, clock)
            } else if explicit {
                self.explicit_step(h, kick_mass, clock).map(|k| (k, None)).map_err(StepFailure::Fatal)
            } else {
                self.newton_step(h, clock).map(|k| (k, None)).map_err(StepFailure::Newton)
            };
            match attempt {
                Ok(done) => return Ok(done),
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
        }
    }

    /// The step of the energy equation `E_k(h) = E_{k-1}` (METHOD.md section 4, see
    /// `energy_step`) with `h` in `[ENERGY_STEP_FLOOR h_max, h_max]`; the first step takes
    /// `h_max` and sets the energy the run conserves.
    fn energy_conserving_step(
        &mut self,
        h_max: f64,
        kick_mass: Option<&[f64]>,
        clock: &mut StageClock,
    ) -> Result<(StepKernel, Option<EnergyStep>), StepFailure> {
        let kernel_at = |sim: &mut Self, h: f64, clock: &mut StageClock| -> Result<StepKernel, StepFailure> {
            if sim.settings.quadrature.is_explicit() {
                sim.explicit_step(h, kick_mass, clock).map_err(StepFailure::Fatal)
            } else {
                sim.newton_step(h, clock).map_err(StepFailure::Newton)
            }
        };
        let Some(target) = self.energy_target else {
            return Ok((kernel_at(self, h_max, clock)?, None));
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
            let kernel = kernel_at(self, h, clock)?;
            Ok((kernel.discrete_energy - target, kernel))
        })?;
        Ok((kernel, Some(step)))
    }
}
