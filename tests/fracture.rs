//! Eigenerosion (METHOD.md section 6): what failure conserves, order and thread independence,
//! and Griffith's criterion for a pre-cracked plate.

use nalgebra::Vector3;
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::{Path, PathBuf};

/// A free steel-like block expanding from its centre (velocity gradient 2e4 /s) while it
/// translates: it fragments, with nothing holding it.
const EXPANDING_BLOCK: &str = r#"
[run]
name = "expanding-block"
end_time = 1.0
output_interval = 1.0

[solver]
gamma = 4.0

# A generic steel-like elastic solid (round numbers, not a calibrated steel).
[[materials]]
name = "steel"
model = "hencky"
density = 7800.0
youngs_modulus = 200e9
poisson_ratio = 0.3

[[bodies]]
name = "block"
material = "steel"
geometry = { kind = "box", min = [0.0, 0.0, 0.0], max = [8e-3, 8e-3, 8e-3] }
spacing = 1e-3
velocity = [5.0, -2.0, 1.0]
velocity_gradient = [[2e4, 0.0, 0.0], [0.0, 2e4, 0.0], [0.0, 0.0, 2e4]]

[fracture]
model = "eigenerosion"
epsilon = 2e-3
constant = 1.0
# A low toughness (round number) so that the block fragments within a few hundred steps.
critical_energy_release_rate = { "steel" = 2000.0 }
"#;

fn expanding_block() -> LoadedCase {
    LoadedCase::from_text(EXPANDING_BLOCK.into(), PathBuf::from("expanding-block.toml"), PathBuf::from("."), None, &[])
        .unwrap()
}

fn griffith(level: &str, overrides: &[&str]) -> LoadedCase {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/griffith-plate.toml");
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::load(&path, Some(level), &overrides).unwrap()
}

/// Mass exactly, linear momentum to round-off while points fail; failed points carry no stress
/// and keep the mass they had.
#[test]
fn failure_conserves_mass_and_momentum_and_failed_points_carry_no_stress() {
    let mut sim = Simulation::new(&expanding_block()).unwrap();
    let mass: Vec<f64> = sim.points.mass.clone();
    let p0 = sim.diagnostics().momentum;
    let scale: f64 = (0..sim.points.len()).map(|p| sim.points.mass[p] * sim.points.velocity[p].norm()).sum();
    let mut failures = 0;
    for _ in 0..300 {
        let report = sim.advance().unwrap();
        failures += report.failures;
        let drift = (sim.diagnostics().momentum - p0).norm() / scale;
        assert!(drift < 1e-12, "step {}: momentum drift {drift:e} ({failures} failures so far)", sim.step);
    }
    println!("{failures} of {} material points failed", sim.points.len());
    assert!(failures >= 10, "the block must fragment: {failures} failures");
    assert_eq!(sim.points.mass, mass, "failure must not change any mass");
    assert_eq!(sim.points.failed.iter().filter(|f| **f).count(), failures);
    for p in (0..sim.points.len()).filter(|&p| sim.points.failed[p]) {
        assert_eq!(sim.points.cauchy_stress[p].norm(), 0.0, "failed point {p} carries stress");
        assert_eq!(sim.points.first_piola_stress[p].norm(), 0.0, "failed point {p} carries stress");
        assert_eq!(sim.points.stored_energy[p], 0.0, "failed point {p} stores energy");
    }
}

fn run_failing(threads: usize) -> (Vec<bool>, Vec<Vector3<f64>>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(&expanding_block()).unwrap();
        for _ in 0..200 {
            sim.advance().unwrap();
        }
        (sim.points.failed.clone(), sim.points.position.clone())
    })
}

/// The failure selection is a local maximum of G/Gc: identical for 1 and 2 threads.
#[test]
fn failures_do_not_depend_on_the_thread_count() {
    let (failed_1, position_1) = run_failing(1);
    let (failed_2, position_2) = run_failing(2);
    assert!(failed_1.iter().any(|f| *f), "the run must fail points");
    assert_eq!(failed_1, failed_2);
    assert_eq!(position_1, position_2);
}

/// Remote stress (mean sigma_yy between 0.6 H and 0.9 H from the crack plane) when the first
/// material point beyond the pre-crack fails.
fn griffith_initiation_stress(level: &str, overrides: &[&str]) -> f64 {
    let loaded = griffith(level, overrides);
    let mut sim = Simulation::new(&loaded).unwrap();
    let half_height = 24e-3;
    let far: Vec<usize> = (0..sim.points.len())
        .filter(|&p| {
            let y = sim.points.reference_position[p].y.abs();
            y > 0.6 * half_height && y < 0.9 * half_height
        })
        .collect();
    while sim.time < loaded.case.run.end_time {
        if sim.advance().unwrap().failures > 0 {
            return far.iter().map(|&p| sim.points.cauchy_stress[p][(1, 1)]).sum::<f64>() / far.len() as f64;
        }
    }
    panic!("{level}: the crack did not start by {} s", sim.time);
}

/// `sqrt(E' Gc / (pi a)) / sqrt(sec(pi a / 2W))` for the Griffith plate's constants.
fn griffith_stress() -> f64 {
    let (e, nu, gc, a, w): (f64, f64, f64, f64, f64) = (70e9, 0.3, 10.0, 8e-3, 24e-3);
    let plane_strain_modulus = e / (1.0 - nu * nu);
    (plane_strain_modulus * gc / (std::f64::consts::PI * a)).sqrt()
        / (1.0 / (std::f64::consts::PI * a / (2.0 * w)).cos()).sqrt()
}

/// The coarse Griffith plate with `fracture.energy = energy` cracks within 15% of Griffith.
fn assert_cracks_near_griffith(energy: &str) {
    let stress = griffith_initiation_stress("coarse", &[&format!("fracture.energy=\"{energy}\"")]);
    let error = stress / griffith_stress() - 1.0;
    println!("{energy} energy: crack starts at {stress:.4e} Pa ({:+.1}%)", 100.0 * error);
    assert!(error.abs() < 0.15, "{energy}: {stress:e} Pa vs Griffith {:e} Pa", griffith_stress());
}

/// The deviatoric-volumetric crack energy (`fracture.energy = "tensile"`, the ballistic cases'
/// choice until the spectral split) is the stored energy in tension: the plate cracks within 15%
/// of Griffith at the coarse level (measured -1.1%).
#[test]
fn griffith_plate_cracks_at_the_griffith_stress_with_the_tensile_energy() {
    assert_cracks_near_griffith("tensile");
}

/// The spectral split (`fracture.energy = "spectral"`, the ballistic cases' choice: the energy of
/// the positive principal elastic strains) leaves out the compressive principal strains of the
/// tip field, and the plate still cracks within 15% of Griffith (measured +0.6%; the tensile
/// energy -1.1%).
#[test]
fn griffith_plate_cracks_at_the_griffith_stress_with_the_spectral_split() {
    assert_cracks_near_griffith("spectral");
}

/// Griffith: the pre-cracked plate starts to crack at a remote stress within 15% of
/// sqrt(E' Gc / (pi a)) / sqrt(sec(pi a / 2W)), at two refinements (h = 1 and 0.5 mm, eps = 2h),
/// with the error shrinking under refinement (measured -1.1% and -0.3%; the `finest` level,
/// h = 0.25 mm, run by hand: +1.1%).
#[test]
fn griffith_plate_cracks_at_the_griffith_stress() {
    let griffith = griffith_stress();
    let errors: Vec<f64> = ["coarse", "fine"]
        .iter()
        .map(|level| {
            let stress = griffith_initiation_stress(level, &[]);
            let error = (stress - griffith) / griffith;
            println!(
                "{level}: crack starts at {stress:.4e} Pa, Griffith {griffith:.4e} Pa, error {:+.1}%",
                100.0 * error
            );
            assert!(error.abs() < 0.15, "{level}: {stress:e} Pa vs Griffith {griffith:e} Pa");
            error
        })
        .collect();
    assert!(errors[1].abs() < errors[0].abs(), "the error does not shrink under refinement: {errors:?}");
}

/// A block of side 2L centred on the origin, whole or as the quarter x, y >= 0 with symmetry
/// planes, with eigenerosion over eps = 2.5 mm.
fn symmetric_block(quarter: bool) -> LoadedCase {
    let (min, planes) = if quarter {
        ("[0.0, 0.0, -4e-3]", "[[boundary]]\nbody = \"block\"\nwhere = { x_min = 0.0 }\nsymmetry = true\n[[boundary]]\nbody = \"block\"\nwhere = { y_min = 0.0 }\nsymmetry = true\n")
    } else {
        ("[-4e-3, -4e-3, -4e-3]", "")
    };
    let text = format!(
        r#"
[run]
name = "symmetric-block"
end_time = 1.0
output_interval = 1.0
[solver]
gamma = 4.0
# A generic steel-like elastic solid (round numbers, not a calibrated steel).
[[materials]]
name = "steel"
model = "hencky"
density = 7800.0
youngs_modulus = 200e9
poisson_ratio = 0.3
[[bodies]]
name = "block"
material = "steel"
geometry = {{ kind = "box", min = {min}, max = [4e-3, 4e-3, 4e-3] }}
spacing = 1e-3
{planes}
[fracture]
model = "eigenerosion"
epsilon = 2.5e-3
constant = 1.0
critical_energy_release_rate = {{ "steel" = 1.0 }}
"#
    );
    LoadedCase::from_text(text, PathBuf::from("symmetric-block.toml"), PathBuf::from("."), None, &[]).unwrap()
}

/// The quarter model's epsilon-ball counts the mirror images across its symmetry planes, so a
/// point near both planes gets the whole body's energy-release rate: a field symmetric about
/// x = 0 and y = 0 peaked 0.5 mm from each plane gives the same G (to 1e-12) in the whole
/// block and in the quarter, where the ball is cut by both planes (without the images the cut
/// ball's G differs by more than 1%).
#[test]
fn a_quarter_model_has_the_whole_bodys_energy_release_rate() {
    let g_at_peak = |quarter: bool, images: bool| {
        let mut sim = Simulation::new(&symmetric_block(quarter)).unwrap();
        let peak = Vector3::new(0.5e-3, 0.5e-3, 0.5e-3);
        let folded = |x: Vector3<f64>| Vector3::new(x.x.abs(), x.y.abs(), x.z);
        for p in 0..sim.points.len() {
            let d = folded(sim.points.position[p]) - peak;
            sim.points.stored_energy[p] = 1e4 * (-d.norm_squared() / 4e-6).exp();
        }
        let mut erosion = sim.settings.fracture.clone().unwrap();
        if !images {
            erosion.symmetry_planes.clear();
        }
        let check = erosion.check(&sim.points);
        // In the whole block one of the peak's four images wins (they tie).
        let i = (0..check.failed.len())
            .find(|&i| (folded(sim.points.position[check.failed[i]]) - peak).norm() < 1e-9)
            .expect("a point at the peak fails");
        check.energy_release_rate[i]
    };
    let (whole, quarter, cut) = (g_at_peak(false, true), g_at_peak(true, true), g_at_peak(true, false));
    println!("G at the peak: whole block {whole:.12e}, quarter {quarter:.12e}, quarter without images {cut:.6e} J/m^2");
    assert!(((quarter - whole) / whole).abs() < 1e-12, "quarter {quarter:e} vs whole {whole:e}");
    assert!(((cut - whole) / whole).abs() > 1e-2, "the images made no difference: {cut:e} vs {whole:e}");
}
