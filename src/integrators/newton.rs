//! The variational Newton step (METHOD.md section 4): the same discrete action as the explicit
//! step with the alpha-point quadrature `U_q = U((1 - alpha) x_k + alpha y)`, whose discrete
//! Euler-Lagrange equation is
//! `R(y) = M (y - x_k)/h - p_k - h (1 - alpha) f(x_alpha) = 0`, `f = -dU/dx` (internal and
//! external forces, through the same step mapping and force gather as the explicit mode).
//! It is the stationarity condition of the incremental functional
//! `Phi(y) = |y - x_k|^2_M / (2h) - p_k . (y - x_k) + h (1 - alpha)/alpha U(x_alpha)`,
//! on which the line search acts. Newton's matrix is `dR/dy = M/h + h alpha (1 - alpha) K`
//! (see `tangent`), factorised by sparse Cholesky with the symbolic analysis kept while the
//! neighbourhoods are unchanged. Then `p_{k+1} = M (y - x_k)/h + h alpha f(x_alpha)`.

use super::trial::StepKernel;
use crate::action::quadrature::Quadrature;
use crate::action::scatter::deterministic_sum;
use crate::action::tangent::{LinearSolve, MatrixFreeTangent, TangentPattern};
use crate::case::LinearSolver;
use crate::diagnostics::{Stage, StageClock};
use crate::physics::indenter::IndenterContact;
use crate::simulation::Simulation;
use nalgebra::Vector3;
use rayon::prelude::*;
use variational::{Tangent, Update};

/// The largest forcing term, and the first Newton iteration's: the relative residual
/// `|T d + R| / |R|` to which conjugate gradients solve (an inexact Newton method).
pub const FORCING_MAX: f64 = 0.1;

/// Eisenstat and Walker's second forcing term (SIAM J. Sci. Comput. 17, 16-32, 1996),
/// `eta_k = 0.9 (|R_k| / |R_{k-1}|)^2`, kept from falling faster than `0.9 eta_{k-1}^2` while
/// that is above 0.1: early iterations, far from the solution, are solved loosely, and the
/// tolerance tightens as fast as Newton converges, so the iterations stay superlinear without
/// solving the linear model beyond what the next residual can show.
pub fn next_forcing(previous: f64, residual_ratio: f64) -> f64 {
    let eta = 0.9 * residual_ratio * residual_ratio;
    let safeguard = 0.9 * previous * previous;
    if safeguard > 0.1 {
        eta.max(safeguard)
    } else {
        eta
    }
}

/// A Newton step is also converged when its relative residual is below
/// `STAGNATION_FACTOR` times the tolerance and the last two iterations did not halve it: the
/// residual of plastic flow and contact is only piecewise smooth, and at the last digits
/// Newton can cycle between the pieces (the medium default case at cfl 2 stalled at 1.27e-9
/// against 1e-10 at 49.8 us, and no cut of the step got it lower).
pub const STAGNATION_FACTOR: f64 = 100.0;

/// The round-off of the nodal forces, in units of `sqrt(N) max_p m_p c_p^2 / h_p` (the force
/// of a unit strain on a material point's cell, `E h^2`): a residual below it is the
/// stresses' round-off at `F = I` (about `1e-14 E` each), not a load. A quasi-static step of a
/// body that nothing loads yet (an indenter before it touches) has only that residual, which
/// its own force scale, made of the same round-off, cannot call small.
const ROUND_OFF_FORCE: f64 = 1e-13;

/// A quasi-static step's drag **(ours)**: `f(y) = mu M (y - x_k) / h^2` instead of `f(y) = 0`,
/// from `Phi(y) = U(y) + mu |y - x_k|^2_M / (2 h^2)`. Nodal motions that no material point
/// sees (its position and `F` are averages over its nodes) have next to no stiffness, and
/// without inertia a solve sets them to anything: on the coarse Hertz block the surface nodes
/// moved 1.4 mm in one 25 um step, alternating in sign, and the few microns of that motion the
/// points did see, kept in their `F` across reconnections, cost the contact its force and
/// the run its convergence. A drag of `mu = 1e-5` of the mass over the step holds them. It
/// biases the equilibrium by `mu / (h omega)^2` of a mode of frequency `omega`: 3e-4 for the
/// indented plate's first bending mode (6 800 rad/s) at 25 us steps, 1e-8 for the block. What
/// it takes, `mu |y - x_k|^2_M / h^2` a step, is booked as the held motions' work.
pub const QUASI_STATIC_DRAG: f64 = 1e-5;

fn stagnated(history: &[f64], tolerance: f64) -> bool {
    let n = history.len();
    n >= 3 && history[n - 1] <= STAGNATION_FACTOR * tolerance && history[n - 1] > 0.5 * history[n - 3]
}

/// Why a Newton step failed (the caller cuts the step and retries).
#[derive(Clone, Debug)]
pub struct NewtonFailure {
    pub point: Option<usize>,
    pub cause: String,
}

/// What the iterations of one Newton step share.
struct NewtonSetup {
    h: f64,
    /// The quadrature point; 1 for a quasi-static step (forces at `y`).
    alpha: f64,
    /// `solver.inertia`: false for a quasi-static step, `R(y) = mu M (y - x_k)/h^2 - f(y)`,
    /// `T = mu M / h^2 + K` ([`QUASI_STATIC_DRAG`]).
    inertia: bool,
    /// Held dofs (`3 a + i`).
    fixed: Vec<bool>,
    /// `p_k = m_a v_a`.
    momentum: Vec<Vector3<f64>>,
    external: Vec<Vector3<f64>>,
    /// The diagonal of Newton's matrix: `M/h`, or `mu M/h^2` for a quasi-static step.
    mass_over_h: Vec<f64>,
    /// The indenters' time in the step's equations, `t_k + alpha h`.
    indenter_time: f64,
    /// The indenters' nodal forces at the start of the step (the trapezoidal rule of a
    /// quasi-static step's contact work).
    indenter_force_before: Vec<Vector3<f64>>,
}

impl NewtonSetup {
    /// The stiffness's factor in Newton's matrix `M/h + c K`.
    fn stiffness_factor(&self) -> f64 {
        if self.inertia {
            self.h * self.alpha * (1.0 - self.alpha)
        } else {
            1.0
        }
    }
}

/// One evaluation of the step's equations at a trial `y`.
struct Evaluation {
    /// The material points' updates at `F(x_alpha)`.
    updates: Vec<Update>,
    tangents: Vec<Tangent>,
    /// `f(x_alpha)`: internal plus external nodal forces.
    force: Vec<Vector3<f64>>,
    residual: Vec<Vector3<f64>>,
    functional: f64,
    /// `sum_p V_p0 (W_p + D_p)` at `x_alpha`: stored and (step's) dissipated energy.
    material_energy: f64,
    /// The indenters' penalty at `x_alpha` (its forces are in `force`).
    indenters: Option<IndenterContact>,
}

impl Simulation {
    /// The dofs held by the boundary conditions (axis-aligned symmetry planes hold one
    /// component; others are not supported by the Newton mode).
    pub(crate) fn held_dofs(&self) -> Result<Vec<bool>, NewtonFailure> {
        if self.constraints.has_skew_symmetry() {
            return Err(NewtonFailure {
                point: None,
                cause: "variational mode supports symmetry planes normal to x, y or z only".into(),
            });
        }
        Ok(self.constraints.held_components(self.nodes.len()).concat())
    }

    /// What every Newton iteration of a step of size `h` shares: the quadrature point, the held
    /// dofs, `p_k`, the external forces and `M/h`; the direct solver's tangent pattern is built
    /// if missing.
    fn newton_setup(&mut self, h: f64) -> Result<NewtonSetup, NewtonFailure> {
        let inertia = self.settings.inertia;
        let alpha = match self.settings.quadrature {
            _ if !inertia => 1.0,
            Quadrature::AlphaPoint(a) => a,
            Quadrature::Trapezoidal => 0.5,
        };
        let fixed = self.held_dofs()?;
        if self.tangent_pattern.is_none() && self.settings.linear_solver == LinearSolver::Direct {
            let pattern = TangentPattern::new(&self.shape, self.nodes.len())
                .map_err(|cause| NewtonFailure { point: None, cause })?;
            self.tangent_pattern = Some(pattern);
        }
        let (v, m) = (&self.nodes.velocity, &self.nodes.mass);
        let inertial = if inertia { 1.0 } else { 0.0 };
        // Only a quasi-static step's trapezoidal contact work reads the forces at its start.
        let indenter_force_before = match inertia {
            true => Vec::new(),
            false => self.indenter_contact(&self.points.position, self.time).unwrap_or_default().nodal_force,
        };
        Ok(NewtonSetup {
            h,
            alpha,
            inertia,
            fixed,
            momentum: v.iter().zip(m).map(|(v, m)| v * (*m * inertial)).collect(),
            external: self.external_forces(),
            mass_over_h: m.iter().map(|m| if inertia { m / h } else { QUASI_STATIC_DRAG * m / (h * h) }).collect(),
            indenter_time: self.time + alpha * h,
            indenter_force_before,
        })
    }

    /// `sqrt(N) max_p m_p c_p^2 / h_p` over the unfailed material points: the scale of the
    /// nodal forces' round-off ([`ROUND_OFF_FORCE`]).
    fn unit_strain_force(&self) -> f64 {
        let p = &self.points;
        let largest = (0..p.len())
            .filter(|&i| !p.failed[i])
            .map(|i| p.mass[i] * p.wave_speed[i].powi(2) / p.spacing[i].min())
            .fold(0.0, f64::max);
        (p.len() as f64).sqrt() * largest
    }

    /// The predictor `y = x_k + h v_k` (admissible: `v_k` is).
    pub fn predictor(&self, h: f64) -> Vec<Vector3<f64>> {
        self.nodes.position.iter().zip(&self.nodes.velocity).map(|(x, v)| x + v * h).collect()
    }

    fn evaluate_step(&self, y: &[Vector3<f64>], setup: &NewtonSetup) -> Result<Evaluation, NewtonFailure> {
        let NewtonSetup { h, alpha, inertia, ref fixed, ref momentum, ref external, .. } = *setup;
        let (x, m, n) = (&self.nodes.position, &self.nodes.mass, self.nodes.len());
        let x_alpha: Vec<Vector3<f64>> = (0..n).into_par_iter().map(|a| x[a] * (1.0 - alpha) + y[a] * alpha).collect();
        let (point_position, deformation) = self.step_mapping(&x_alpha);
        let p = &self.points;
        let results: Vec<Result<(Update, Tangent), NewtonFailure>> = (0..p.len())
            .into_par_iter()
            .map(|i| {
                let mut tangent = Tangent::zeros();
                if p.failed[i] {
                    return Ok((self.inert_update(i), tangent));
                }
                let update = self.materials[p.material[i] as usize]
                    .update_with_tangent(&deformation[i], &p.internal[i], h, &mut tangent)
                    .map_err(|e| NewtonFailure { point: Some(i), cause: e.to_string() })?;
                Ok((update, tangent))
            })
            .collect();
        let (updates, tangents): (Vec<Update>, Vec<Tangent>) =
            results.into_iter().collect::<Result<Vec<_>, _>>()?.into_iter().unzip();
        let (_, mut force) = self.forces_of(&updates, external);
        let indenters = self.indenter_contact(&point_position, setup.indenter_time);
        if let Some(c) = &indenters {
            force.iter_mut().zip(&c.nodal_force).for_each(|(f, c)| *f += c);
        }
        let mut residual: Vec<Vector3<f64>> = if inertia {
            (0..n)
                .into_par_iter()
                .map(|a| (y[a] - x[a]) * (m[a] / h) - momentum[a] - force[a] * (h * (1.0 - alpha)))
                .collect()
        } else {
            (0..n).map(|a| (y[a] - x[a]) * setup.mass_over_h[a] - force[a]).collect()
        };
        for (d, held) in fixed.iter().enumerate() {
            if *held {
                residual[d / 3][d % 3] = 0.0;
            }
        }
        let material_energy = self.material_energy(&updates);
        let energy = material_energy - deterministic_sum(n, |a| external[a].dot(&x_alpha[a]))
            + indenters.as_ref().map_or(0.0, |c| c.energy);
        // A quasi-static step minimises the potential energy itself.
        let functional = if inertia {
            deterministic_sum(n, |a| 0.5 * m[a] * (y[a] - x[a]).norm_squared() / h - momentum[a].dot(&(y[a] - x[a])))
                + h * (1.0 - alpha) / alpha * energy
        } else {
            energy + deterministic_sum(n, |a| 0.5 * setup.mass_over_h[a] * (y[a] - x[a]).norm_squared())
        };
        Ok(Evaluation { updates, tangents, force, residual, functional, material_energy, indenters })
    }

    /// The tangent at an evaluation as an operator (conjugate gradients').
    fn matrix_free_tangent<'a>(&'a self, setup: &'a NewtonSetup, e: &'a Evaluation) -> MatrixFreeTangent<'a> {
        MatrixFreeTangent {
            shape: &self.shape,
            deformation_at_reconnection: &self.points.deformation_at_reconnection,
            reference_volume: &self.points.reference_volume,
            material_tangent: &e.tangents,
            mass_over_h: &setup.mass_over_h,
            point_stiffness: e.indenters.as_ref().map_or(&[], |c| &c.point_stiffness),
            c: setup.stiffness_factor(),
            fixed: &setup.fixed,
        }
    }

    /// The tangent's values at an evaluation, assembled on `pattern`.
    fn assembled_tangent(&self, pattern: &TangentPattern, setup: &NewtonSetup, e: &Evaluation) -> Vec<f64> {
        pattern.assemble(
            &self.shape,
            &self.points.deformation_at_reconnection,
            &self.points.reference_volume,
            &e.tangents,
            &setup.mass_over_h,
            e.indenters.as_ref().map_or(&[], |c| &c.point_stiffness),
            setup.stiffness_factor(),
            &setup.fixed,
        )
    }

    /// The Newton direction at an evaluation: `T d = -R` with `T = M/h + h alpha (1 - alpha)
    /// K`, assembled, factorised and solved (direct), or by conjugate gradients on the
    /// operator to `|T d + R| <= forcing |R|`.
    fn newton_direction(
        &self,
        setup: &NewtonSetup,
        e: &Evaluation,
        forcing: f64,
    ) -> Result<(Vec<Vector3<f64>>, LinearSolve), NewtonFailure> {
        let mut delta: Vec<f64> = e.residual.iter().flat_map(|r| [-r.x, -r.y, -r.z]).collect();
        let solve = match self.settings.linear_solver {
            LinearSolver::Direct => {
                let pattern = self.tangent_pattern.as_ref().expect("built by newton_setup");
                pattern.solve(&self.assembled_tangent(pattern, setup, e), &mut delta)
            }
            LinearSolver::Cg => {
                let rhs = delta.clone();
                self.matrix_free_tangent(setup, e).solve(&mut delta, forcing).or_else(|_| {
                    // An indefinite tangent (softening, buckling) or no convergence: this
                    // iteration by the factorisation (LU where Cholesky fails).
                    delta = rhs;
                    let pattern = TangentPattern::new(&self.shape, self.nodes.len())?;
                    pattern.solve(&self.assembled_tangent(&pattern, setup, e), &mut delta)
                })
            }
        }
        .map_err(|cause| NewtonFailure { point: None, cause })?;
        Ok((delta.chunks(3).map(|c| Vector3::new(c[0], c[1], c[2])).collect(), solve))
    }

    /// The step's residual `R(y)` and the tangent's product `T(y) d`, the operator's and (with
    /// the direct solver) the assembled matrix's, at a step of size `h`: for checking the
    /// tangent against differences of the residual.
    #[allow(clippy::type_complexity)]
    pub fn residual_and_tangent_product(
        &mut self,
        h: f64,
        y: &[Vector3<f64>],
        d: &[Vector3<f64>],
    ) -> Result<(Vec<Vector3<f64>>, Vec<Vector3<f64>>, Option<Vec<Vector3<f64>>>), NewtonFailure> {
        let setup = self.newton_setup(h)?;
        let e = self.evaluate_step(y, &setup)?;
        let flat: Vec<f64> = d.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let to_vectors = |f: Vec<f64>| f.chunks(3).map(|c| Vector3::new(c[0], c[1], c[2])).collect::<Vec<_>>();
        let operator = to_vectors(self.matrix_free_tangent(&setup, &e).apply(&flat));
        let assembled = self
            .tangent_pattern
            .as_ref()
            .map(|pattern| to_vectors(pattern.multiply(&self.assembled_tangent(pattern, &setup, &e), &flat)));
        Ok((e.residual, operator, assembled))
    }

    /// Work of the reactions that hold prescribed velocities over a converged step: on each
    /// held component, the impulse of the first half `m (y - x_k)/h - p_k - h (1 - alpha) f`
    /// (the held row of the residual) and of the second `m v_{k+1} - m (y - x_k)/h - h alpha
    /// f` (the constrained velocity's), times the step's velocity `(y - x_k)/h`.
    fn reaction_work(
        &self,
        setup: &NewtonSetup,
        y: &[Vector3<f64>],
        force: &[Vector3<f64>],
        velocity: &[Vector3<f64>],
    ) -> f64 {
        let NewtonSetup { h, alpha, ref fixed, ref momentum, .. } = *setup;
        let (x, m) = (&self.nodes.position, &self.nodes.mass);
        deterministic_sum(self.nodes.len(), |a| {
            (0..3)
                .filter(|&i| fixed[3 * a + i])
                .map(|i| {
                    let step_velocity = (y[a][i] - x[a][i]) / h;
                    let first = m[a] * step_velocity - momentum[a][i] - h * (1.0 - alpha) * force[a][i];
                    let second = m[a] * (velocity[a][i] - step_velocity) - h * alpha * force[a][i];
                    (first + second) * step_velocity
                })
                .sum::<f64>()
        })
    }

    /// A quasi-static step's works from `f_k`, the nodal force at its start (after a
    /// reconnection, on the new functions): `(reactions, equilibration, drag)`. By the
    /// trapezoidal rule (exact for a linear response) the reactions holding prescribed motions
    /// do `-(f_k + f_{k+1}) / 2 . (y - x_k)` on the held components, and on the free ones the
    /// step releases `f_k / 2 . (y - x_k)`, the out-of-balance force a reconnection left (zero
    /// to Newton's tolerance on unchanged functions), which no inertia turns into motion; the
    /// drag does `-mu |y - x_k|^2_M / h^2` on the free components.
    fn quasi_static_works(&self, setup: &NewtonSetup, y: &[Vector3<f64>], force: &[Vector3<f64>]) -> (f64, f64, f64) {
        let (x, before) = (&self.nodes.position, &self.nodes.force);
        let works = deterministic_sum(self.nodes.len(), |a| {
            (0..3)
                .map(|i| {
                    let d = y[a][i] - x[a][i];
                    match setup.fixed[3 * a + i] {
                        true => Vector3::new(-0.5 * (before[a][i] + force[a][i]) * d, 0.0, 0.0),
                        false => Vector3::new(0.0, 0.5 * before[a][i] * d, -setup.mass_over_h[a] * d * d),
                    }
                })
                .sum::<Vector3<f64>>()
        });
        (works.x, works.y, works.z)
    }

    /// One Newton iteration from the predictor, for benchmarks: evaluation with tangents, then
    /// assembly, numeric factorisation and solve (direct) or conjugate gradients to 1e-10 on
    /// the operator. Returns the tangent's stored entries (0 unassembled) and what the
    /// linear solve did.
    pub fn newton_iteration(&mut self, h: f64) -> Result<(usize, LinearSolve), NewtonFailure> {
        let setup = self.newton_setup(h)?;
        let e = self.evaluate_step(&self.predictor(h), &setup)?;
        let (_, solve) = self.newton_direction(&setup, &e, 0.0)?;
        Ok((self.tangent_pattern.as_ref().map_or(0, |p| p.nonzeros()), solve))
    }

    /// Newton on `R(y) = 0` for one step of size `h` with a line search on `Phi`. Returns the
    /// kernel of the step (positions, velocities, committed updates); the relative residuals
    /// of its iterations are left in `newton_residuals`; its time is booked as constitutive.
    pub(crate) fn newton_step(&mut self, h: f64, clock: &mut StageClock) -> Result<StepKernel, NewtonFailure> {
        debug_assert!(!self.settings.quadrature.is_explicit(), "explicit quadrature");
        let setup = self.newton_setup(h)?;
        let alpha = setup.alpha;
        let n = self.nodes.len();
        let mut y = self.predictor(h);
        let mut current = self.evaluate_step(&y, &setup)?;
        let (x, v, m) = (&self.nodes.position, &self.nodes.velocity, &self.nodes.mass);
        let momentum = &setup.momentum;
        // The residual's scale: momenta and impulses, or (quasi-static) forces.
        let impulse_time = if setup.inertia { h } else { 1.0 };
        let scale = deterministic_sum(n, |a| momentum[a].norm_squared()).sqrt()
            + impulse_time * deterministic_sum(n, |a| current.force[a].norm_squared()).sqrt()
            + f64::MIN_POSITIVE;
        let norm = |r: &[Vector3<f64>]| deterministic_sum(n, |a| r[a].norm_squared()).sqrt();
        let tolerance = self.settings.newton_tolerance;
        let round_off = impulse_time * ROUND_OFF_FORCE * self.unit_strain_force();
        let mut history = vec![norm(&current.residual) / scale];
        let mut forcing = FORCING_MAX;
        loop {
            let done = *history.last().unwrap() <= tolerance || stagnated(&history, tolerance);
            if done || norm(&current.residual) <= round_off {
                break;
            }
            if history.len() > self.settings.max_newton_iterations {
                return Err(NewtonFailure {
                    point: None,
                    cause: format!(
                        "Newton did not converge in {} iterations (relative residual {:.3e})",
                        self.settings.max_newton_iterations,
                        history.last().unwrap()
                    ),
                });
            }
            let r = history.len();
            if r >= 2 {
                forcing = next_forcing(forcing, history[r - 1] / history[r - 2]);
            }
            // No solve finer than the last iteration needs to reach the tolerance.
            let forcing_used = forcing.max(0.5 * tolerance / history[r - 1]).min(FORCING_MAX);
            let (direction, solve) = self.newton_direction(&setup, &current, forcing_used)?;
            self.linear_iterations += solve.iterations;
            let slope = deterministic_sum(n, |a| current.residual[a].dot(&direction[a]));
            // Backtracking on Phi; near convergence Phi's decrease drowns in round-off, and a
            // step that lowers the residual is taken.
            let mut s = 1.0;
            let accepted = loop {
                let trial: Vec<Vector3<f64>> = (0..n).map(|a| y[a] + direction[a] * s).collect();
                let evaluation = self.evaluate_step(&trial, &setup);
                if let Ok(e) = evaluation {
                    let armijo = e.functional <= current.functional + 1e-4 * s * slope;
                    let flat = (e.functional - current.functional).abs()
                        <= 1e-12 * current.functional.abs().max(1e-300)
                        && norm(&e.residual) < norm(&current.residual);
                    if armijo || flat {
                        break Some((trial, e));
                    }
                }
                s *= 0.5;
                if s < 1e-3 {
                    break None;
                }
            };
            let Some((trial, evaluation)) = accepted else {
                return Err(NewtonFailure {
                    point: None,
                    cause: format!(
                        "the line search found no decrease (relative residual {:.3e})",
                        history.last().unwrap()
                    ),
                });
            };
            y = trial;
            current = evaluation;
            history.push(norm(&current.residual) / scale);
        }
        // p_{k+1} = M (y - x)/h + h alpha f(x_alpha); a quasi-static step's velocity is its
        // displacement rate (the next step's predictor extrapolates it).
        let mut velocity: Vec<Vector3<f64>> = (0..n)
            .map(|a| match m[a] > 0.0 {
                true if setup.inertia => (y[a] - x[a]) / h + current.force[a] * (h * alpha / m[a]),
                true => (y[a] - x[a]) / h,
                false => v[a],
            })
            .collect();
        self.constraints.apply(&mut velocity);
        let (reaction_work, equilibration_loss, drag_work) = match setup.inertia {
            true if self.constraints.has_prescribed_velocity() => {
                (self.reaction_work(&setup, &y, &current.force, &velocity), 0.0, 0.0)
            }
            true => (0.0, 0.0, 0.0),
            false => self.quasi_static_works(&setup, &y, &current.force),
        };
        // The committed internal variables are those of the updates at x_alpha, the functional
        // that was minimised (what they dissipated is what the step booked); the stress and
        // stored energy are their response at the end of the step, F(x_{k+1}), with them held.
        // A return at F(x_{k+1}) instead (the earlier choice) is a second, different update
        // of the same step: on the default case it gained 0.3 J over the run, 0.0035 J a step.
        let (point_position, deformation) = self.step_mapping(&y);
        let p = &self.points;
        let at_alpha = current.updates;
        let updates: Vec<Update> = (0..p.len())
            .into_par_iter()
            .map(|i| {
                if p.failed[i] {
                    return Ok(self.inert_update(i));
                }
                let flowed = &at_alpha[i];
                let end = self.materials[p.material[i] as usize]
                    .frozen_response(&deformation[i], &flowed.state, h)
                    .map_err(|e| NewtonFailure { point: Some(i), cause: format!("at the end of the step: {e}") })?;
                Ok(Update {
                    state: flowed.state,
                    dissipated_energy: flowed.dissipated_energy,
                    dissipation_potential: flowed.dissipation_potential,
                    heating_energy: flowed.heating_energy,
                    plastic_power: flowed.plastic_power,
                    tensile_energy: flowed.tensile_energy,
                    ..end
                })
            })
            .collect::<Result<_, NewtonFailure>>()?;
        let kept_going = Vec::new();
        let NewtonSetup { external, .. } = setup;
        let (first_piola, mut force) = self.forces_of(&updates, &external);
        // The indenters' penalty at the end of the step belongs to its total nodal force.
        let end_contact = self.indenter_contact(&point_position, self.time + h);
        if let Some(c) = &end_contact {
            force.iter_mut().zip(&c.nodal_force).for_each(|(f, c)| *f += c);
        }
        let external_work = deterministic_sum(n, |a| external[a].dot(&(y[a] - x[a])));
        // E_k = |y - x_k|^2_M / (2 h^2) + U(x_alpha), the external work counted to x_alpha.
        let kinetic = match setup.inertia {
            true => deterministic_sum(n, |a| 0.5 * m[a] * (y[a] - x[a]).norm_squared() / (h * h)),
            false => 0.0,
        };
        let discrete_energy = kinetic + self.potential_offset() + current.material_energy - alpha * external_work;
        // The indenters' work on the nodes: at x_alpha as the external forces' (the midpoint
        // of a dynamic step), by the trapezoidal rule over a quasi-static one.
        let indenter_work = current.indenters.as_ref().map_or(0.0, |c| {
            deterministic_sum(n, |a| {
                let f = match setup.inertia {
                    true => c.nodal_force[a],
                    false => (c.nodal_force[a] + setup.indenter_force_before[a]) * 0.5,
                };
                f.dot(&(y[a] - x[a]))
            })
        });
        let external_work = external_work + reaction_work + indenter_work + drag_work;
        let newton_iterations = history.len() - 1;
        self.newton_residuals = history;
        clock.book(Stage::Constitutive);
        Ok(StepKernel {
            h,
            next_position: y,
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
            wall_work: 0.0,
            mass_scaling_energy: 0.0,
            equilibration_loss,
            discrete_energy,
            indenter_force: end_contact.map(|c| c.on_indenters).unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Convergence by stagnation needs a residual near the tolerance that stopped falling;
    /// a residual still halving, or far above the tolerance, is not converged.
    #[test]
    fn a_stalled_residual_near_the_tolerance_is_converged_and_no_other() {
        let tolerance = 1e-10;
        assert!(stagnated(&[1e-3, 1.3e-9, 1.2e-9, 1.27e-9], tolerance));
        assert!(!stagnated(&[1e-3, 4e-9, 1.27e-9], tolerance), "still falling faster than halving");
        assert!(!stagnated(&[1e-3, 2e-8, 2e-8, 2e-8], tolerance), "stalled, but 200 times the tolerance");
        assert!(!stagnated(&[1e-9, 1e-9], tolerance), "too few iterations to tell");
    }

    /// The forcing term follows the residual's contraction squared, held up while the
    /// previous one was large (Eisenstat and Walker's safeguard).
    #[test]
    fn the_forcing_term_tightens_as_newton_converges() {
        assert!((next_forcing(1e-3, 0.01) - 0.9e-4).abs() < 1e-18);
        assert_eq!(next_forcing(0.5, 0.01), 0.9 * 0.25, "safeguard: 0.9 eta^2 while above 0.1");
    }
}
