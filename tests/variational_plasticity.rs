//! The variational Newton mode on plastic material (METHOD.md sections 2 and 4): the step's
//! tangent is the derivative of its residual where points flow, and Newton converges
//! quadratically on a plastic step.

use nalgebra::Vector3;
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::Path;

/// The J2 (6061-T6, rate- and temperature-dependent) rod striking the anvil at 200 m/s, in
/// variational mode at a fixed step of four explicit steps.
fn j2_rod(extra: &[&str]) -> Simulation {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/j2-taylor-bar.toml");
    let explicit_step = Simulation::new(&LoadedCase::load(&path, None, &[]).unwrap()).unwrap().stable_step().0;
    let dt = format!("solver.dt={:e}", 4.0 * explicit_step);
    let mut overrides = vec!["run.mode=\"variational\"", "solver.time_step=\"fixed\"", &dt];
    overrides.extend_from_slice(extra);
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    Simulation::new(&LoadedCase::load(&path, None, &overrides).unwrap()).unwrap()
}

/// Material points whose update at the step's quadrature point `x_alpha = (x_k + y) / 2`
/// flows plastically.
fn flowing_points(sim: &Simulation, y: &[Vector3<f64>], h: f64) -> usize {
    let x_alpha: Vec<Vector3<f64>> = sim.nodes.position.iter().zip(y).map(|(x, y)| (x + y) * 0.5).collect();
    let (_, step_gradient) = sim.shape.map_points(&x_alpha);
    let p = &sim.points;
    (0..p.len())
        .filter(|&i| {
            let f = step_gradient[i] * p.deformation_at_reconnection[i];
            let u = sim.materials[p.material[i] as usize].update(&f, &p.internal[i], h).unwrap();
            u.state.plastic_strain > p.internal[i].plastic_strain
        })
        .count()
}

/// The tangent (the operator conjugate gradients use and the assembled matrix the direct
/// solver factorises) against central differences of the residual, `T d` vs
/// `(R(y + d) - R(y - d)) / 2`, at the predictor of the rod's second step, where the points
/// at the anvil flow: to 1e-5 of `|T d|`. A perturbation of 1e-4 of the step's largest nodal
/// displacement keeps the flowing points flowing (the residual is smooth there).
#[test]
fn the_tangent_is_the_derivative_of_the_residual_where_j2_points_flow() {
    // The direct solver: both the assembled tangent and the operator are available.
    let mut sim = j2_rod(&["solver.linear_solver=\"direct\""]);
    sim.advance().unwrap();
    let h = sim.last.dt;
    let y = sim.predictor(h);
    let flowing = flowing_points(&sim, &y, h);
    let largest = sim.nodes.position.iter().zip(&y).map(|(x, y)| (x - y).norm()).fold(0.0, f64::max);
    // A fixed pseudo-random direction, admissible (held components zero).
    let mut d: Vec<Vector3<f64>> = (0..sim.nodes.len())
        .map(|a| Vector3::from_fn(|i, _| ((a as f64 * 12.9898 + i as f64 * 78.233).sin() * 43758.5453).fract()))
        .collect();
    sim.constraints.apply_homogeneous(&mut d);
    let scale = 1e-4 * largest / d.iter().map(|v| v.norm()).fold(0.0, f64::max);
    d.iter_mut().for_each(|v| *v *= scale);
    let (_, operator, assembled) = sim.residual_and_tangent_product(h, &y, &d).unwrap();
    let mut shifted = |sign: f64| -> Vec<Vector3<f64>> {
        let z: Vec<Vector3<f64>> = y.iter().zip(&d).map(|(y, d)| y + d * sign).collect();
        sim.residual_and_tangent_product(h, &z, &d).unwrap().0
    };
    let (plus, minus) = (shifted(1.0), shifted(-1.0));
    let difference: Vec<Vector3<f64>> = plus.iter().zip(&minus).map(|(p, m)| (p - m) * 0.5).collect();
    let norm = |v: &[Vector3<f64>]| v.iter().map(|x| x.norm_squared()).sum::<f64>().sqrt();
    let error = |t: &[Vector3<f64>]| norm(&t.iter().zip(&difference).map(|(t, d)| t - d).collect::<Vec<_>>()) / norm(t);
    let assembled = assembled.expect("the direct solver assembles the tangent");
    println!(
        "{flowing} flowing points; relative error: operator {:.3e}, assembled {:.3e}",
        error(&operator),
        error(&assembled)
    );
    assert!(flowing >= 10, "the check needs flowing points: {flowing}");
    assert!(error(&operator) <= 1e-5, "operator vs differences of the residual: {:e}", error(&operator));
    assert!(error(&assembled) <= 1e-5, "assembled tangent vs differences of the residual: {:e}", error(&assembled));
}

/// Newton on a plastic step of the rod converges quadratically: once the relative residual
/// is below 1e-3, each iteration at least squares it (up to a constant of 100: the residual
/// of rate-dependent flow is only piecewise smooth) until round-off, with either solver.
#[test]
fn newton_converges_quadratically_on_a_plastic_step() {
    for solver in ["direct", "cg"] {
        let choice = format!("solver.linear_solver=\"{solver}\"");
        let mut sim = j2_rod(&[&choice, "solver.newton_tolerance=1e-13"]);
        sim.advance().unwrap();
        let plastic_strain_before: Vec<f64> = sim.points.internal.iter().map(|s| s.plastic_strain).collect();
        sim.advance().unwrap();
        let flowed =
            sim.points.internal.iter().zip(&plastic_strain_before).filter(|(s, e)| s.plastic_strain > **e).count();
        let r = sim.newton_residuals.clone();
        println!("{solver}: {flowed} points flowed; relative residuals {r:?}");
        assert!(flowed >= 10, "the step must be plastic: {flowed} points flowed");
        assert!(r.len() >= 3, "a plastic step needs several iterations: {r:?}");
        let mut checked = 0;
        for w in r.windows(2) {
            if w[0] < 1e-3 && w[1] > 1e-12 {
                assert!(w[1] <= 100.0 * w[0] * w[0], "{solver}: not quadratic: {:e} -> {:e} in {r:?}", w[0], w[1]);
                checked += 1;
            }
        }
        assert!(checked >= 1, "{solver}: no iteration in the quadratic range: {r:?}");
    }
}

/// The rod in variational mode at 1.2 times the explicit cfl step books its energy: most of
/// its 11 J is dissipated plastically within 10 us, and the total (kinetic, stored,
/// dissipated and the accounts) stays within 0.5% of the initial energy at every step. The
/// committed internal variables are those of the updates at the step's quadrature point, the
/// functional Newton minimised; with a second return at the end of the step committed
/// instead, the rod gained 0.39 J (3.6%) by 10 us.
#[test]
fn a_plastic_impact_in_variational_mode_books_its_energy() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/j2-taylor-bar.toml");
    let overrides: Vec<Override> = ["run.mode=\"variational\"", "solver.cfl=1.2", "solver.linear_solver=\"cg\""]
        .iter()
        .map(|o| Override::parse(o).unwrap())
        .collect();
    let mut sim = Simulation::new(&LoadedCase::load(&path, None, &overrides).unwrap()).unwrap();
    let initial = sim.diagnostics().total_energy();
    let mut largest: f64 = 0.0;
    while sim.time < 10e-6 {
        sim.advance().unwrap();
        largest = largest.max((sim.diagnostics().total_energy() - initial).abs());
    }
    let d = sim.diagnostics();
    println!(
        "{} steps; initial {initial:.4} J, dissipated plastically {:.4} J; largest |total - initial| {largest:.3e} J",
        sim.step, d.plastic_work
    );
    assert!(d.plastic_work >= 0.5 * initial, "the impact must be mostly plastic: {} of {initial} J", d.plastic_work);
    assert!(largest <= 5e-3 * initial, "energy not booked: {largest:e} J of {initial} J");
}

/// `solver.max_plastic_increment`: after a step whose largest plastic strain increment was
/// `e`, the next variational step is at most the last one times `target / e` (within 0.1 and
/// 2 times the last); on the J2 rod at the anvil at cfl 4 the control binds (the steps are
/// shorter than the `cfl` step) and holds the increments near the target.
#[test]
fn the_plastic_increment_control_cuts_the_step_where_points_flow() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/j2-taylor-bar.toml");
    let target = 0.01;
    let overrides: Vec<Override> =
        ["run.mode=\"variational\"", "solver.cfl=4.0", &format!("solver.max_plastic_increment={target}")]
            .iter()
            .map(|o| Override::parse(o).unwrap())
            .collect();
    let mut sim = Simulation::new(&LoadedCase::load(&path, None, &overrides).unwrap()).unwrap();
    let (mut bound, mut largest_seen) = (0, 0.0_f64);
    for _ in 0..12 {
        let (dt, increment) = (sim.last.dt, sim.largest_plastic_increment);
        let cfl_step = sim.stable_step().0;
        sim.advance().unwrap();
        if dt > 0.0 && increment > 0.0 {
            let allowed = dt * (target / increment).clamp(0.1, 2.0);
            assert!(
                sim.last.dt <= allowed * (1.0 + 1e-12),
                "step {} after {dt:e} s with increment {increment}: {:e} s",
                sim.step,
                sim.last.dt
            );
            if allowed < cfl_step {
                bound += 1;
            }
        }
        largest_seen = largest_seen.max(sim.largest_plastic_increment);
    }
    println!("the control bound {bound} of 12 steps; largest increment {largest_seen:.4}");
    assert!(bound > 0, "the control never bound");
    assert!(largest_seen < 20.0 * target, "largest increment {largest_seen} against the target {target}");
}
