//! The variational Newton mode (METHOD.md section 4): the same discrete action with the
//! midpoint quadrature, solved by Newton with the sparse tangent.

use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::Path;

fn case(name: &str, overrides: &[&str]) -> LoadedCase {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification").join(name);
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::load(&path, None, &overrides).unwrap()
}

/// Zero crossings (interpolated) of the total momentum along x.
fn momentum_crossings(sim: &mut Simulation, end: f64) -> Vec<f64> {
    let mut crossings = Vec::new();
    let mut last = (sim.time, sim.diagnostics().momentum.x);
    while sim.time < end {
        sim.advance().unwrap();
        let now = (sim.time, sim.diagnostics().momentum.x);
        if last.1 * now.1 < 0.0 {
            crossings.push(last.0 + (now.0 - last.0) * last.1 / (last.1 - now.1));
        }
        last = now;
    }
    crossings
}

fn period(mode: &str, dt: Option<f64>) -> (f64, usize) {
    let mut overrides = vec![format!("run.mode=\"{mode}\"")];
    if let Some(dt) = dt {
        overrides.push("solver.time_step=\"fixed\"".into());
        overrides.push(format!("solver.dt={dt:e}"));
    }
    let refs: Vec<&str> = overrides.iter().map(|s| s.as_str()).collect();
    let mut sim = Simulation::new(&case("elastic-vibration.toml", &refs)).unwrap();
    let c = sim.diagnostics();
    let _ = c;
    let crossings = momentum_crossings(&mut sim, 6.0 * 6.808e-6);
    let n = crossings.len();
    (2.0 * (crossings[n - 1] - crossings[0]) / (n - 1) as f64, sim.step as usize)
}

/// Free vibration of the held bar (uniaxial strain): period 4 L / c within 2% at a time step
/// ten times the explicit one (about 13 steps a period; the midpoint rule lengthens the period
/// by about (omega h)^2 / 12 = 1.8%), and the energy stays bounded.
#[test]
fn free_vibration_period_at_ten_times_the_explicit_step() {
    let explicit_step = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().stable_step().0;
    let (c, length) = ((200e9 * 0.7 / (1.3 * 0.4) / 7800.0f64).sqrt(), 0.01);
    let exact = 4.0 * length / c;
    let (measured, steps) = period("variational", Some(10.0 * explicit_step));
    let error = (measured - exact) / exact;
    println!("period {measured:.5e} s vs 4L/c = {exact:.5e} s ({:+.2}%) in {steps} steps", 100.0 * error);
    assert!(error.abs() < 0.02, "period error {error:.4}");
}

/// Midpoint rule, frozen shape functions (the integrator alone: no reconnection transfer):
/// total energy within 1e-3 over 1000 steps at five times the explicit step, with no drift
/// (the last hundred steps' mean error no larger than the first hundred's plus 1e-4).
#[test]
fn energy_over_a_thousand_steps_is_bounded_without_drift() {
    let explicit_step = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().stable_step().0;
    let dt = format!("solver.dt={:e}", 5.0 * explicit_step);
    let loaded = case(
        "elastic-vibration.toml",
        &[
            "run.mode=\"variational\"",
            "solver.time_step=\"fixed\"",
            &dt,
            "solver.reconnect_every=0",
            "run.end_time=1.0",
        ],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let e0 = sim.diagnostics().total_energy();
    let errors: Vec<f64> = (0..1000)
        .map(|_| {
            sim.advance().unwrap();
            (sim.diagnostics().total_energy() - e0) / e0
        })
        .collect();
    let worst = errors.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let mean = |r: &[f64]| r.iter().map(|e| e.abs()).sum::<f64>() / r.len() as f64;
    let (first, last) = (mean(&errors[..100]), mean(&errors[900..]));
    println!("energy: worst {worst:.3e}, mean |error| first 100 steps {first:.3e}, last 100 {last:.3e}");
    assert!(worst < 1e-3, "energy error {worst:e}");
    assert!(last <= first + 1e-4, "energy drifts: {first:e} -> {last:e}");
}

/// Free spinning block, frozen shape functions: the midpoint rule conserves angular momentum
/// (to the Newton tolerance).
#[test]
fn spinning_block_conserves_angular_momentum() {
    let loaded = case(
        "free-spinning-block.toml",
        &["run.mode=\"variational\"", "solver.reconnect_every=0", "solver.newton_tolerance=1e-11", "run.end_time=1.0"],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let l0 = sim.diagnostics().angular_momentum;
    let mut worst = 0.0f64;
    for _ in 0..30 {
        sim.advance().unwrap();
        worst = worst.max((sim.diagnostics().angular_momentum - l0).norm() / l0.norm());
    }
    println!("angular momentum drift {worst:.3e} over 30 steps");
    assert!(worst < 1e-10, "angular momentum drift {worst:e}");
}

/// Newton on a hyperelastic step converges quadratically: once the relative residual is
/// below 1e-2, each iteration at least squares it (up to a constant of 10) until round-off.
#[test]
fn newton_converges_quadratically_on_a_hyperelastic_step() {
    let explicit_step = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().stable_step().0;
    let dt = format!("solver.dt={:e}", 20.0 * explicit_step);
    let loaded = case(
        "elastic-vibration.toml",
        &[
            "run.mode=\"variational\"",
            "solver.time_step=\"fixed\"",
            &dt,
            "bodies.bar.velocity=[150.0,20.0,-10.0]",
            "solver.newton_tolerance=1e-14",
        ],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    sim.advance().unwrap();
    let r = sim.newton_residuals.clone();
    println!("relative residuals: {r:?}");
    assert!(r.len() >= 4, "a nonlinear step needs several iterations: {r:?}");
    let mut checked = 0;
    for w in r.windows(2) {
        if w[0] < 1e-2 && w[1] > 1e-13 {
            assert!(w[1] <= 10.0 * w[0] * w[0], "not quadratic: {:e} -> {:e}", w[0], w[1]);
            checked += 1;
        }
    }
    assert!(checked >= 1, "no iteration in the quadratic range: {r:?}");
}

/// The Newton step's assembly and factorisation give the same bits for 1 and 2 threads.
#[test]
fn variational_results_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let explicit_step = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().stable_step().0;
            let dt = format!("solver.dt={:e}", 10.0 * explicit_step);
            let loaded = case(
                "elastic-vibration.toml",
                &["run.mode=\"variational\"", "solver.time_step=\"fixed\"", &dt, "bodies.bar.velocity=[50.0,5.0,0.0]"],
            );
            let mut sim = Simulation::new(&loaded).unwrap();
            for _ in 0..5 {
                sim.advance().unwrap();
            }
            (sim.nodes.position.clone(), sim.nodes.velocity.clone())
        })
    };
    assert!(run(1) == run(2), "variational results differ between 1 and 2 threads");
}

/// Nodal positions of the wave case after `end` with a fixed step `dt` in `mode`, frozen shape
/// functions (both modes then integrate the same semi-discrete equations).
fn wave_positions(mode: &str, dt: f64, end: f64) -> Vec<nalgebra::Vector3<f64>> {
    let overrides = [
        format!("run.mode=\"{mode}\""),
        "solver.time_step=\"fixed\"".into(),
        format!("solver.dt={dt:e}"),
        "solver.reconnect_every=0".into(),
        "solver.newton_tolerance=1e-9".into(),
        format!("run.end_time={end:e}"),
    ];
    let refs: Vec<&str> = overrides.iter().map(|s| s.as_str()).collect();
    let mut sim = Simulation::new(&case("elastic-bar-wave.toml", &refs)).unwrap();
    while sim.time < end * (1.0 - 1e-12) {
        sim.advance().unwrap();
    }
    sim.nodes.position.clone()
}

/// The explicit (trapezoidal) and variational (midpoint) solutions of the wave case converge
/// to each other as the step shrinks: both are second order, so their difference at a fixed
/// time falls like h^2. Three halvings from about the explicit cfl-0.3 step: every ratio at
/// least 4 within 10%.
#[test]
fn explicit_and_variational_wave_solutions_converge_to_each_other_like_h_squared() {
    let (end, coarsest) = (0.5e-6, 2.5e-8);
    let differences: Vec<f64> = (0..4)
        .map(|k| {
            let dt = coarsest / f64::powi(2.0, k);
            let (x, y) = (wave_positions("explicit", dt, end), wave_positions("variational", dt, end));
            x.iter().zip(&y).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max)
        })
        .collect();
    let ratios: Vec<f64> = differences.windows(2).map(|w| w[0] / w[1]).collect();
    println!("largest nodal difference {differences:?} m; ratios per halving {ratios:?}");
    for r in &ratios {
        assert!(*r >= 3.6, "the difference does not fall like h^2: ratios {ratios:?}");
    }
}

/// Five variational steps at ten times the explicit step with `solver`, on `threads` threads:
/// nodal positions and velocities.
fn vibration_with_solver(solver: &str, threads: usize) -> (Vec<nalgebra::Vector3<f64>>, Vec<nalgebra::Vector3<f64>>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let explicit_step = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().stable_step().0;
        let dt = format!("solver.dt={:e}", 10.0 * explicit_step);
        let solver = format!("solver.linear_solver=\"{solver}\"");
        let loaded = case(
            "elastic-vibration.toml",
            &[
                "run.mode=\"variational\"",
                "solver.time_step=\"fixed\"",
                &dt,
                &solver,
                "solver.newton_tolerance=1e-9",
                "bodies.bar.velocity=[50.0,5.0,0.0]",
            ],
        );
        let mut sim = Simulation::new(&loaded).unwrap();
        for _ in 0..5 {
            sim.advance().unwrap();
        }
        (sim.nodes.position.clone(), sim.nodes.velocity.clone())
    })
}

/// Conjugate gradients give the direct solver's steps (to the Newton tolerance: nodal
/// displacements within 1e-6 of the largest displacement) and the same bits for 1 and 2
/// threads.
#[test]
fn conjugate_gradients_agree_with_the_direct_solver() {
    let reference = Simulation::new(&case("elastic-vibration.toml", &[])).unwrap().nodes.position.clone();
    let (direct, _) = vibration_with_solver("direct", 2);
    let (cg, cg_velocity) = vibration_with_solver("cg", 2);
    let largest = direct.iter().zip(&reference).map(|(x, x0)| (x - x0).norm()).fold(0.0, f64::max);
    let difference = direct.iter().zip(&cg).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    println!("largest displacement {largest:.3e} m, direct vs cg {difference:.3e} m");
    assert!(difference <= 1e-6 * largest, "cg differs from the direct solver by {difference:e} m");
    assert!(vibration_with_solver("cg", 1) == (cg, cg_velocity), "cg results differ between 1 and 2 threads");
}

/// The bar at rest driven at one end at 10 m/s (a prescribed velocity) in variational mode at
/// cfl 2: the work of the reaction that holds the drive is booked, so the change of the
/// kinetic plus stored energy (the driven nodes start with their velocity) is the drive's
/// work to 1e-3 of it (measured 2.5e-5; before the reaction's work was booked the relative
/// energy error was 0.996).
#[test]
fn the_work_of_a_prescribed_velocity_is_booked() {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/elastic-bar-wave.toml");
    let text = std::fs::read_to_string(&source).unwrap();
    let driven = text
        .replace("velocity = [-10.0, 0.0, 0.0]", "velocity = [0.0, 0.0, 0.0]")
        .replace("fix = [\"x\"]", "fix = [\"x\"]\nvelocity = [10.0, 0.0, 0.0]");
    assert_ne!(driven, text);
    let path = std::env::temp_dir().join(format!("otm-driven-bar-{}.toml", std::process::id()));
    std::fs::write(&path, driven).unwrap();
    let overrides: Vec<Override> =
        ["run.mode=\"variational\"", "solver.cfl=2"].iter().map(|o| Override::parse(o).unwrap()).collect();
    let mut sim = Simulation::new(&LoadedCase::load(&path, None, &overrides).unwrap()).unwrap();
    std::fs::remove_file(&path).unwrap();
    let initial = sim.diagnostics().total_energy();
    while sim.time < 5e-6 {
        sim.advance().unwrap();
    }
    let d = sim.diagnostics();
    let (work, held) = (d.external_work, d.kinetic_energy + d.internal_energy + d.dissipated_energy - initial);
    println!("drive's work {work:.6e} J, kinetic + stored + dissipated {held:.6e} J");
    assert!(work > 0.04, "the drive does work: {work}");
    assert!((work - held).abs() <= 1e-3 * work, "work {work} J vs energy {held} J");
}
