//! The explicit OTM step (METHOD.md section 4) on the verification cases: patch test,
//! conservation in free flight, wave speed, energy in free vibration, momentum in a collision,
//! and thread-count determinism.

use nalgebra::{Matrix3, Vector3};
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::Path;

fn case(name: &str, overrides: &[&str]) -> LoadedCase {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification").join(name);
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::load(&path, None, &overrides).unwrap()
}

fn relative(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// An affine velocity field with (numerically) no stresses keeps F uniform, with frozen
/// shape functions and with reconnection every step (the projection transfer is exact for
/// linear fields).
#[test]
fn patch_test_affine_motion_keeps_deformation_uniform() {
    for reconnect in ["0", "1"] {
        let loaded = case(
            "free-spinning-block.toml",
            &[
                "materials.steel.youngs_modulus=1e-20",
                "solver.time_step=\"fixed\"",
                "solver.dt=1e-6",
                &format!("solver.reconnect_every={reconnect}"),
                "bodies.block.angular_velocity=[0,0,0]",
            ],
        );
        let mut sim = Simulation::new(&loaded).unwrap();
        let a = Matrix3::new(30.0, 5.0, -2.0, 1.0, -20.0, 4.0, -3.0, 2.0, 10.0);
        let v0 = Vector3::new(1.0, -2.0, 0.5);
        for (v, x) in sim.nodes.velocity.iter_mut().zip(&sim.nodes.position) {
            *v = v0 + a * x;
        }
        sim.points.velocity = sim.shape.interpolate(&sim.nodes.velocity);
        for _ in 0..50 {
            sim.advance().unwrap();
        }
        let f0 = sim.points.deformation[0];
        let spread = sim.points.deformation.iter().map(|f| (f - f0).norm()).fold(0.0, f64::max);
        assert!(spread < 1e-12, "reconnect_every {reconnect}: F varies by {spread:e}");
        // And F is the affine map's gradient I + t A (to the integration of x' = v0 + A x).
        assert!((f0 - Matrix3::identity()).norm() > 1e-3, "the test must deform the block");
    }
}

fn spinning(reconnect: &str, steps: usize) -> (f64, f64) {
    let loaded =
        case("free-spinning-block.toml", &[&format!("solver.reconnect_every={reconnect}"), "run.end_time=1.0"]);
    let mut sim = Simulation::new(&loaded).unwrap();
    let d0 = sim.diagnostics();
    let (mut p_err, mut l_err) = (0.0f64, 0.0f64);
    for _ in 0..steps {
        sim.advance().unwrap();
        let d = sim.diagnostics();
        p_err = p_err.max(relative(d.momentum, d0.momentum));
        l_err = l_err.max(relative(d.angular_momentum, d0.angular_momentum));
    }
    (p_err, l_err)
}

#[test]
fn free_spinning_block_frozen_shape_functions_conserves_momenta() {
    let (p, l) = spinning("0", 1000);
    assert!(p < 1e-12, "linear momentum drift {p:e}");
    assert!(l < 1e-9, "angular momentum drift {l:e}");
}

#[test]
fn free_spinning_block_reconnecting_conserves_momenta() {
    // Measured here: linear 2e-14, angular 1e-13 over 1000 steps (projection transfer with the
    // rigid-body momentum correction); the bound leaves a factor of 100.
    let (p, l) = spinning("1", 1000);
    assert!(p < 1e-12, "linear momentum drift {p:e}");
    assert!(l < 1e-11, "angular momentum drift {l:e}");
}

/// Position of the compression front: the first material point from x = 0 end... the largest x
/// where the velocity has fallen to half the initial speed.
fn front(sim: &Simulation, v0: f64) -> f64 {
    let mut samples: Vec<(f64, f64)> =
        sim.points.reference_position.iter().zip(&sim.points.velocity).map(|(x, v)| (x.x, v.x)).collect();
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Bin by x (several points per cross-section), then find the crossing of v0/2.
    let mut bins: Vec<(f64, f64, usize)> = Vec::new();
    for (x, v) in samples {
        match bins.last_mut() {
            Some(b) if (b.0 - x).abs() < 1e-9 => {
                b.1 += v;
                b.2 += 1;
            }
            _ => bins.push((x, v, 1)),
        }
    }
    let profile: Vec<(f64, f64)> = bins.iter().map(|b| (b.0, b.1 / b.2 as f64)).collect();
    for w in profile.windows(2).rev() {
        let (x0, v0_) = w[0];
        let (x1, v1) = w[1];
        let half = 0.5 * v0;
        if (v0_ - half) * (v1 - half) <= 0.0 && v0_ != v1 {
            return x0 + (half - v0_) / (v1 - v0_) * (x1 - x0);
        }
    }
    panic!("no front found");
}

#[test]
fn elastic_wave_front_travels_at_the_dilatational_speed() {
    let loaded = case("elastic-bar-wave.toml", &[]);
    let (e, nu, rho): (f64, f64, f64) = (200e9, 0.3, 7800.0);
    let c = (e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)) / rho).sqrt();
    let mut sim = Simulation::new(&loaded).unwrap();
    let mut samples = Vec::new();
    for target in [1.5e-6, 4.5e-6] {
        while sim.time < target {
            sim.advance().unwrap();
        }
        samples.push((sim.time, front(&sim, -10.0)));
    }
    let speed = (samples[1].1 - samples[0].1) / (samples[1].0 - samples[0].0);
    eprintln!("measured front speed {speed:.1} m/s, c = {c:.1} m/s ({:+.2}%)", 100.0 * (speed - c) / c);
    assert!(((speed - c) / c).abs() < 0.03, "front speed {speed:.1} m/s vs c = {c:.1} m/s");
}

#[test]
fn elastic_vibration_energy_does_not_drift() {
    let loaded = case("elastic-vibration.toml", &[]);
    let mut sim = Simulation::new(&loaded).unwrap();
    let e0 = sim.diagnostics().total_energy();
    let mut worst = 0.0f64;
    let mut min_kinetic = f64::INFINITY;
    while sim.time < loaded.case.run.end_time * (1.0 - 1e-12) {
        sim.advance().unwrap();
        let d = sim.diagnostics();
        worst = worst.max((d.total_energy() - e0).abs() / e0);
        min_kinetic = min_kinetic.min(d.kinetic_energy);
    }
    // The transfers' losses are booked (docs/CHOICES.md, "Energy budget"); the projection's
    // must stay small as well, or the booked balance would hide a damped vibration.
    let transfer = sim.diagnostics().accounts.transfer;
    eprintln!(
        "elastic vibration over 20 periods: largest unbooked energy {worst:e}, transfer {transfer:e} J of {e0:e} J"
    );
    assert!(worst < 0.01, "energy error {worst:e} over 20 periods");
    assert!(transfer.abs() < 0.01 * e0, "the projection removed {transfer:e} J of {e0:e} J");
    assert!(min_kinetic < 0.5 * e0, "the bar must actually vibrate (kinetic energy down to {min_kinetic:e} of {e0:e})");
}

#[test]
fn colliding_blocks_conserve_linear_momentum() {
    let loaded = case("colliding-blocks.toml", &[]);
    let mut sim = Simulation::new(&loaded).unwrap();
    let p0 = sim.diagnostics().momentum;
    let v_left0 = sim.body_summary(0).2;
    let mut worst = 0.0f64;
    while sim.time < loaded.case.run.end_time * (1.0 - 1e-12) {
        sim.advance().unwrap();
        worst = worst.max(relative(sim.diagnostics().momentum, p0));
    }
    assert!(worst < 1e-12, "momentum drift {worst:e}");
    // They did collide: the left block was slowed by more than 10%.
    assert!(sim.body_summary(0).2.x < 0.9 * v_left0.x, "left block at {:?}", sim.body_summary(0).2);
}

#[test]
fn distant_bodies_do_not_interact() {
    // Move the right block 10 mm away: nothing happens to either block's velocity.
    let loaded = case(
        "colliding-blocks.toml",
        &[
            "bodies.right.geometry.min=[10.25e-3, -1.5e-3, -1.5e-3]",
            "bodies.right.geometry.max=[14.25e-3, 2.5e-3, 2.5e-3]",
            "run.end_time=2e-6",
        ],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let v0: Vec<Vector3<f64>> = (0..2).map(|b| sim.body_summary(b).2).collect();
    while sim.time < 2e-6 * (1.0 - 1e-12) {
        sim.advance().unwrap();
    }
    for (b, v0b) in v0.iter().enumerate() {
        assert!((sim.body_summary(b).2 - v0b).norm() < 1e-12 * v0b.norm(), "body {b} changed velocity");
    }
}

fn history_with_threads(threads: usize) -> String {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let loaded = case("colliding-blocks.toml", &[]);
        let mut sim = Simulation::new(&loaded).unwrap();
        let mut out = String::new();
        for _ in 0..40 {
            sim.advance().unwrap();
            let d = sim.diagnostics();
            out.push_str(&format!("{:?} {:?} {:?}\n", d, sim.points.position[17], sim.nodes.velocity[33]));
        }
        out
    })
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    assert_eq!(history_with_threads(1), history_with_threads(2));
}

#[test]
fn free_fall_under_gravity_accelerates_at_g_and_conserves_energy() {
    let loaded = case(
        "free-spinning-block.toml",
        &["run.gravity=[0.0, 0.0, -9.81e4]", "bodies.block.angular_velocity=[0,0,0]", "run.end_time=1.0"],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let (mass, com0, v0, _) = sim.body_summary(0);
    let e0 = sim.diagnostics().total_energy();
    for _ in 0..200 {
        sim.advance().unwrap();
    }
    let v = sim.body_summary(0).2;
    let expected = v0 + Vector3::new(0.0, 0.0, -9.81e4) * sim.time;
    assert!((v - expected).norm() < 1e-9 * expected.norm(), "velocity {v:?} vs {expected:?}");
    let d = sim.diagnostics();
    let work = mass * Vector3::new(0.0, 0.0, -9.81e4).dot(&(sim.body_summary(0).1 - com0));
    assert!(
        (d.external_work - work).abs() < 1e-9 * work.abs(),
        "external work {} vs m g . dx = {work}",
        d.external_work
    );
    assert!((d.total_energy() - e0).abs() < 1e-9 * e0, "energy with external work: {} vs {e0}", d.total_energy());
}

/// A sphere at rest stays at rest: the ball map's corner cells are slivers, and a stable step
/// from the cells' spacing alone let round-off grow 45-fold a step at 20 cells across.
#[test]
fn a_resting_sphere_stays_at_rest() {
    let text = r#"
[run]
name = "resting-sphere"
end_time = 1.0
output_interval = 1.0
[[materials]]
name = "steel"
model = "hencky"
density = 7800.0
youngs_modulus = 200e9
poisson_ratio = 0.3
[[bodies]]
name = "sphere"
material = "steel"
geometry = { kind = "sphere", center = [0.0, 0.0, 0.0], radius = 5e-3, quarter = true }
spacing = 0.5e-3
[[boundary]]
body = "sphere"
where = { x_min = 0.0 }
symmetry = true
[[boundary]]
body = "sphere"
where = { y_min = 0.0 }
symmetry = true
"#;
    let loaded = LoadedCase::from_text(text.into(), "resting-sphere.toml".into(), ".".into(), None, &[]).unwrap();
    let mut sim = Simulation::new(&loaded).unwrap();
    for _ in 0..60 {
        sim.advance().unwrap();
    }
    let kinetic = sim.diagnostics().kinetic_energy;
    assert!(kinetic < 1e-18, "a resting sphere gained kinetic energy {kinetic:e} J in 60 steps");
}

/// The supports' force on a body (`Simulation::boundary_reactions`, the reaction columns of
/// bodies.csv): the steel bar hitting its fixed end at 10 m/s in uniaxial strain is held by
/// `sigma A = rho c_L v A` (1031 N) while the wave runs, c_L = sqrt((lambda + 2 mu)/rho):
/// the mean over 1-4 us within 3% of it, and no reaction across the symmetry planes.
#[test]
fn the_support_holds_the_bar_with_the_force_of_its_wave() {
    let mut sim = Simulation::new(&case("elastic-bar-wave.toml", &[])).unwrap();
    let (rho, e, nu, v, area): (f64, f64, f64, f64, f64) = (7800.0, 200e9, 0.3, 10.0, 1.5e-3 * 1.5e-3);
    let modulus = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu));
    let expected = (rho * modulus).sqrt() * v * area;
    let (mut sum, mut count) = (Vector3::zeros(), 0);
    while sim.time < 4e-6 {
        sim.advance().unwrap();
        if sim.time > 1e-6 {
            sum += sim.boundary_reactions()[0];
            count += 1;
        }
    }
    let mean = sum / count as f64;
    println!("mean reaction {mean:?} N over {count} steps, rho c_L v A = {expected:.1} N");
    assert!((mean.x - expected).abs() <= 0.03 * expected, "reaction {} N vs {expected} N", mean.x);
    assert!(mean.y.abs() <= 1e-9 * expected && mean.z.abs() <= 1e-9 * expected, "{mean:?}");
}
