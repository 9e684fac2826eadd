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

use crate::action::{deterministic_sum, Quadrature};
use crate::boundary::Constraint;
use crate::simulation::{Simulation, StepKernel};
use crate::tangent::TangentPattern;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use variational::{Tangent, Update};

/// Why a Newton step failed (the caller cuts the step and retries).
#[derive(Clone, Debug)]
pub struct NewtonFailure {
    pub point: Option<usize>,
    pub cause: String,
}

/// One evaluation of the step's equations at a trial `y`.
struct Evaluation {
    tangents: Vec<Tangent>,
    /// `f(x_alpha)`: internal plus external nodal forces.
    force: Vec<Vector3<f64>>,
    residual: Vec<Vector3<f64>>,
    functional: f64,
}

impl Simulation {
    /// The dofs held by the boundary conditions (axis-aligned symmetry planes hold one
    /// component; others are not supported by the Newton mode).
    fn held_dofs(&self) -> Result<Vec<bool>, NewtonFailure> {
        let mut fixed = vec![false; 3 * self.nodes.len()];
        for (&a, c) in self.constraints.node.iter().zip(&self.constraints.constraint) {
            match c {
                Constraint::Fixed(mask, _) => {
                    for i in 0..3 {
                        fixed[3 * a as usize + i] |= mask[i];
                    }
                }
                Constraint::Symmetry(n) => match (0..3).find(|&i| (n[i].abs() - 1.0).abs() < 1e-12) {
                    Some(i) => fixed[3 * a as usize + i] = true,
                    None => {
                        return Err(NewtonFailure {
                            point: None,
                            cause: "variational mode supports symmetry planes normal to x, y or z only".into(),
                        })
                    }
                },
            }
        }
        Ok(fixed)
    }

    fn evaluate_step(
        &self,
        y: &[Vector3<f64>],
        alpha: f64,
        h: f64,
        momentum: &[Vector3<f64>],
        external: &[Vector3<f64>],
        fixed: &[bool],
    ) -> Result<Evaluation, NewtonFailure> {
        let (x, m, n) = (&self.nodes.position, &self.nodes.mass, self.nodes.len());
        let x_alpha: Vec<Vector3<f64>> = (0..n).into_par_iter().map(|a| x[a] * (1.0 - alpha) + y[a] * alpha).collect();
        let (_, step_gradient) = self.shape.map_points(&x_alpha);
        let p = &self.points;
        let results: Vec<Result<(Update, Tangent), NewtonFailure>> = (0..p.len())
            .into_par_iter()
            .map(|i| {
                let mut tangent = Tangent::zeros();
                if p.failed[i] {
                    let inert = Update {
                        first_piola: Matrix3::zeros(),
                        cauchy: Matrix3::zeros(),
                        state: p.internal[i],
                        stored_energy: 0.0,
                        dissipated_energy: 0.0,
                        plastic_power: 0.0,
                        wave_speed: p.wave_speed[i],
                    };
                    return Ok((inert, tangent));
                }
                let f = step_gradient[i] * p.deformation_at_reconnection[i];
                let update = self.materials[p.material[i] as usize]
                    .update_with_tangent(&f, &p.internal[i], h, &mut tangent)
                    .map_err(|e| NewtonFailure { point: Some(i), cause: e.to_string() })?;
                Ok((update, tangent))
            })
            .collect();
        let (updates, tangents): (Vec<Update>, Vec<Tangent>) =
            results.into_iter().collect::<Result<Vec<_>, _>>()?.into_iter().unzip();
        let first_piola: Vec<Matrix3<f64>> = updates.iter().map(|u| u.first_piola).collect();
        let internal = self.shape.internal_force(&self.force_stress(&first_piola), n);
        let force: Vec<Vector3<f64>> = internal.iter().zip(external).map(|(fi, fe)| fi + fe).collect();
        let mut residual: Vec<Vector3<f64>> = (0..n)
            .into_par_iter()
            .map(|a| (y[a] - x[a]) * (m[a] / h) - momentum[a] - force[a] * (h * (1.0 - alpha)))
            .collect();
        for (d, held) in fixed.iter().enumerate() {
            if *held {
                residual[d / 3][d % 3] = 0.0;
            }
        }
        let energy = deterministic_sum(p.len(), |i| {
            p.reference_volume[i] * (updates[i].stored_energy + updates[i].dissipated_energy)
        }) - deterministic_sum(n, |a| external[a].dot(&x_alpha[a]));
        let functional =
            deterministic_sum(n, |a| 0.5 * m[a] * (y[a] - x[a]).norm_squared() / h - momentum[a].dot(&(y[a] - x[a])))
                + h * (1.0 - alpha) / alpha * energy;
        Ok(Evaluation { tangents, force, residual, functional })
    }

    /// One Newton iteration from the predictor, for benchmarks: evaluation with tangents,
    /// assembly, numeric factorisation and solve. Returns the tangent's stored entries.
    pub fn newton_iteration(&mut self, h: f64) -> Result<usize, NewtonFailure> {
        let alpha = match self.settings.quadrature {
            Quadrature::AlphaPoint(a) => a,
            Quadrature::Trapezoidal => 0.5,
        };
        let n = self.nodes.len();
        let fixed = self.held_dofs()?;
        if self.tangent_pattern.is_none() {
            self.tangent_pattern =
                Some(TangentPattern::new(&self.shape, n).map_err(|cause| NewtonFailure { point: None, cause })?);
        }
        let (x, v, m) = (&self.nodes.position, &self.nodes.velocity, &self.nodes.mass);
        let momentum: Vec<Vector3<f64>> = (0..n).map(|a| v[a] * m[a]).collect();
        let external = self.external_forces();
        let y: Vec<Vector3<f64>> = (0..n).map(|a| x[a] + v[a] * h).collect();
        let e = self.evaluate_step(&y, alpha, h, &momentum, &external, &fixed)?;
        let mass_over_h: Vec<f64> = m.iter().map(|m| m / h).collect();
        let pattern = self.tangent_pattern.as_ref().expect("built above");
        let values = pattern.assemble(
            &self.shape,
            &self.points.deformation_at_reconnection,
            &self.points.reference_volume,
            &e.tangents,
            &mass_over_h,
            h * alpha * (1.0 - alpha),
            &fixed,
        );
        let mut delta: Vec<f64> = e.residual.iter().flat_map(|r| [-r.x, -r.y, -r.z]).collect();
        pattern.solve(&values, &mut delta).map_err(|cause| NewtonFailure { point: None, cause })?;
        Ok(pattern.nonzeros())
    }

    /// Newton on `R(y) = 0` for one step of size `h` with a line search on `Phi`. Returns the
    /// kernel of the step (positions, velocities, committed updates) and the residual norms
    /// of its iterations.
    pub(crate) fn newton_step(&mut self, h: f64) -> Result<(StepKernel, Vec<f64>), NewtonFailure> {
        let alpha = match self.settings.quadrature {
            Quadrature::AlphaPoint(a) => a,
            Quadrature::Trapezoidal => unreachable!("explicit quadrature"),
        };
        let n = self.nodes.len();
        let fixed = self.held_dofs()?;
        if self.tangent_pattern.is_none() {
            let pattern = TangentPattern::new(&self.shape, n).map_err(|cause| NewtonFailure { point: None, cause })?;
            self.tangent_pattern = Some(pattern);
        }
        let (x, v, m) = (&self.nodes.position, &self.nodes.velocity, &self.nodes.mass);
        let momentum: Vec<Vector3<f64>> = (0..n).map(|a| v[a] * m[a]).collect();
        let external = self.external_forces();
        let mass_over_h: Vec<f64> = m.iter().map(|m| m / h).collect();
        // Predictor: the motion at the current velocity (admissible: v is).
        let mut y: Vec<Vector3<f64>> = (0..n).map(|a| x[a] + v[a] * h).collect();
        let mut current = self.evaluate_step(&y, alpha, h, &momentum, &external, &fixed)?;
        let scale = deterministic_sum(n, |a| momentum[a].norm_squared()).sqrt()
            + h * deterministic_sum(n, |a| current.force[a].norm_squared()).sqrt()
            + f64::MIN_POSITIVE;
        let norm = |r: &[Vector3<f64>]| deterministic_sum(n, |a| r[a].norm_squared()).sqrt();
        let tolerance = self.settings.newton_tolerance;
        let mut history = vec![norm(&current.residual) / scale];
        loop {
            if *history.last().unwrap() <= tolerance {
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
            let pattern = self.tangent_pattern.as_ref().expect("built above");
            let values = pattern.assemble(
                &self.shape,
                &self.points.deformation_at_reconnection,
                &self.points.reference_volume,
                &current.tangents,
                &mass_over_h,
                h * alpha * (1.0 - alpha),
                &fixed,
            );
            let mut delta: Vec<f64> = current.residual.iter().flat_map(|r| [-r.x, -r.y, -r.z]).collect();
            pattern.solve(&values, &mut delta).map_err(|cause| NewtonFailure { point: None, cause })?;
            let direction: Vec<Vector3<f64>> = delta.chunks(3).map(|c| Vector3::new(c[0], c[1], c[2])).collect();
            let slope = deterministic_sum(n, |a| current.residual[a].dot(&direction[a]));
            // Backtracking on Phi; near convergence Phi's decrease drowns in round-off, and a
            // step that lowers the residual is taken.
            let mut s = 1.0;
            let accepted = loop {
                let trial: Vec<Vector3<f64>> = (0..n).map(|a| y[a] + direction[a] * s).collect();
                let evaluation = self.evaluate_step(&trial, alpha, h, &momentum, &external, &fixed);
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
        // p_{k+1} = M (y - x)/h + h alpha f(x_alpha).
        let mut velocity: Vec<Vector3<f64>> = (0..n)
            .map(|a| if m[a] > 0.0 { (y[a] - x[a]) / h + current.force[a] * (h * alpha / m[a]) } else { v[a] })
            .collect();
        self.constraints.apply(&mut velocity);
        // The committed state: the return at the end-of-step deformation (exact for elastic
        // materials; the midpoint rule governs the mechanical potential).
        let (point_position, step_gradient) = self.shape.map_points(&y);
        let deformation: Vec<Matrix3<f64>> =
            step_gradient.par_iter().zip(&self.points.deformation_at_reconnection).map(|(g, fr)| g * fr).collect();
        let (updates, kept_going) =
            self.constitutive_updates(&deformation, h).map_err(|e| NewtonFailure { point: e.point, cause: e.cause })?;
        let first_piola: Vec<Matrix3<f64>> = updates.iter().map(|u| u.first_piola).collect();
        let internal = self.shape.internal_force(&self.force_stress(&first_piola), n);
        let force: Vec<Vector3<f64>> = internal.iter().zip(&external).map(|(fi, fe)| fi + fe).collect();
        self.external_work += deterministic_sum(n, |a| external[a].dot(&(y[a] - x[a])));
        Ok((
            StepKernel {
                next_position: y,
                point_position,
                deformation,
                updates,
                kept_going,
                first_piola,
                force,
                external,
                velocity,
                newton_iterations: history.len() - 1,
            },
            history,
        ))
    }
}
