//! What drives eigenerosion in the plate (issue: the plate must plug, not be eroded by the
//! impact's compression): the crack-opening part of the stored energy (`fracture.energy =
//! "tensile"`) leaves a compressed block intact where the whole stored energy erodes it (the
//! Griffith plate with it is in tests/fracture.rs); and a point that reaches its melting
//! temperature fails, its temperature held there.

use nalgebra::Matrix3;
use otm_var::case::LoadedCase;
use otm_var::simulation::Simulation;
use std::path::PathBuf;

/// A block of the campaign's Al 6061-T6 card (METHOD.md section 2; Mie-Grueneisen constants of
/// Steinberg, UCRL-MA-106439, 1996) with the campaign's eigenerosion settings (Gc from
/// K_IC = 29 MPa sqrt(m), eps = 0.9 mm, C = 6.0565: cases/ballistics/*.toml).
fn aluminium_block(energy: &str, temperature: f64) -> LoadedCase {
    let text = format!(
        r#"
[run]
name = "aluminium-block"
end_time = 1e-6
output_interval = 1e-6

[solver]
gamma = 4.0

[[materials]]
name = "al6061-t6"
model = "j2-thermoviscoplastic"
density = 2700.0
youngs_modulus = 69e9
poisson_ratio = 0.33
yield_stress = 276e6
reference_plastic_strain = 0.001
hardening_exponent = 13.5
reference_strain_rate = 1000.0
rate_sensitivity_exponent = 11.5
specific_heat = 896.0
reference_temperature = 298.0
melting_temperature = 853.0
thermal_softening_exponent = 0.5
taylor_quinney = 0.9
eos = {{ model = "mie-gruneisen", c0 = 5240.0, s = 1.40, gamma0 = 1.97 }}

[[bodies]]
name = "block"
material = "al6061-t6"
geometry = {{ kind = "box", min = [0.0, 0.0, 0.0], max = [4e-3, 4e-3, 4e-3] }}
spacing = 0.5e-3
temperature = {temperature}

[fracture]
model = "eigenerosion"
epsilon = 0.9e-3
constant = 6.0565
energy = "{energy}"
critical_energy_release_rate = {{ "al6061-t6" = 1.09e4 }}
"#
    );
    LoadedCase::from_text(text, PathBuf::from("aluminium-block.toml"), PathBuf::from("."), None, &[]).unwrap()
}

/// Every point of the block put in the state of a uniform (hydrostatic) compression to
/// `pressure`; returns the points that eigenerosion fails there.
fn failures_under_uniform_compression(energy: &str, pressure: f64) -> usize {
    let mut sim = Simulation::new(&aluminium_block(energy, 298.0)).unwrap();
    let material = &sim.materials[0];
    let state = sim.points.internal[0];
    let pressure_at = |j: f64| {
        let f = Matrix3::identity() * j.cbrt();
        let u = material.update(&f, &state, 1e-8).unwrap();
        (-u.cauchy.trace() / 3.0, u)
    };
    // Bisection on J for the pressure (monotone in J).
    let (mut lo, mut hi) = (0.5, 1.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if pressure_at(mid).0 > pressure {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (p, update) = pressure_at(0.5 * (lo + hi));
    assert!((p - pressure).abs() < 1e-6 * pressure, "pressure {p:e}");
    assert!(update.tensile_energy >= 0.0 && update.tensile_energy < 1e-9 * update.stored_energy.abs().max(1.0));
    for i in 0..sim.points.len() {
        sim.points.stored_energy[i] = update.stored_energy;
        sim.points.tensile_energy[i] = update.tensile_energy;
    }
    sim.settings.fracture.as_ref().unwrap().check(&sim.points).failed.len()
}

/// 5 GPa of uniform compression (above the 3.5 GPa impedance match of the steel sphere on the
/// plate at 300 m/s) fails no point with the crack-opening energy; the whole stored energy
/// (the Mie-Grueneisen compression energy, 20 MJ/m^3 against Gc / (C eps) = 2.0 MJ/m^3) erodes
/// the block: the failure the ballistic runs showed in the plate under the nose.
#[test]
fn a_block_compressed_to_5_gpa_fails_no_point_with_the_tensile_energy() {
    assert_eq!(failures_under_uniform_compression("tensile", 5e9), 0);
    assert!(failures_under_uniform_compression("free", 5e9) > 0, "the control: free energy erodes the block");
}

/// Uniform dilatation is crack-opening: its volumetric energy counts in full.
#[test]
fn dilatation_energy_counts_in_full() {
    let sim = Simulation::new(&aluminium_block("tensile", 298.0)).unwrap();
    let u = sim.materials[0].update(&(Matrix3::identity() * 1.001), &sim.points.internal[0], 1e-8).unwrap();
    assert!(u.stored_energy > 0.0);
    assert!((u.tensile_energy - u.stored_energy).abs() <= 1e-12 * u.stored_energy, "{u:?}");
}

/// A point at its melting temperature has no strength: it fails in the first failure check
/// (and is counted), one a kelvin below does not.
#[test]
fn a_point_at_its_melting_temperature_fails() {
    let mut at_melting = Simulation::new(&aluminium_block("tensile", 853.0)).unwrap();
    at_melting.advance().unwrap();
    assert!(at_melting.points.failed.iter().all(|f| *f));
    assert_eq!(at_melting.melted_total as usize, at_melting.points.len());
    let mut below = Simulation::new(&aluminium_block("tensile", 852.0)).unwrap();
    below.advance().unwrap();
    assert!(below.points.failed.iter().all(|f| !*f));
    assert_eq!(below.melted_total, 0);
}

/// The staggered heating does not overshoot the melting temperature: a point driven far past
/// the heat that melting needs in one step stops at `Tm` (the excess melts it), with its
/// dissipated work booked in full.
#[test]
fn heating_stops_at_the_melting_temperature() {
    let sim = Simulation::new(&aluminium_block("tensile", 830.0)).unwrap();
    let material = &sim.materials[0];
    let state = sim.points.internal[0];
    // A shear of 1.5 in 1 ns: the plastic work heats the point by more than the 23 K left.
    let mut f = Matrix3::identity();
    f[(0, 1)] = 1.5;
    let u = material.update(&f, &state, 1e-9).unwrap();
    let unbounded = 830.0 + 0.9 * u.dissipated_energy / (2700.0 * 896.0);
    assert!(unbounded > 860.0, "the step must carry past Tm: {unbounded} K");
    assert_eq!(u.state.temperature, 853.0);
    assert!(u.dissipated_energy > 0.0);
}

/// Every point of the block given the update at `f` over the step `h`; returns the update and
/// the points eigenerosion fails there.
fn failures_at(energy: &str, f: &Matrix3<f64>, h: f64) -> (variational::Update, usize) {
    let mut sim = Simulation::new(&aluminium_block(energy, 298.0)).unwrap();
    let update = sim.materials[0].update(f, &sim.points.internal[0], h).unwrap();
    for i in 0..sim.points.len() {
        sim.points.stored_energy[i] = update.stored_energy;
        sim.points.tensile_energy[i] = update.tensile_energy;
    }
    let failed = sim.settings.fracture.as_ref().unwrap().check(&sim.points).failed.len();
    (update, failed)
}

/// The plate under the sphere in the first half microsecond: uniaxial strain, 3% in 10 ns
/// (3e6 1/s: the rate raises the flow stress to about 0.62 GPa, at 2.35 GPa of pressure). The
/// volumetric-deviatoric split keeps the deviatoric energy, q^2 / 6 mu = 2.48 MJ/m^3, above
/// Gc / (C eps) = 2.0 MJ/m^3 and erodes the whole block in compression (the default case fails
/// 14 points under the sphere so by 0.5 us); the spectral split has no positive principal
/// elastic strain there and fails none.
#[test]
fn the_spectral_split_fails_no_point_in_a_fast_uniaxial_compression() {
    let f = Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, 0.97));
    let (amor, amor_failed) = failures_at("tensile", &f, 1e-8);
    let pressure = -amor.cauchy.trace() / 3.0;
    assert!(pressure > 1.5e9 && amor.state.plastic_strain > 0.0, "p = {pressure:e}, {amor:?}");
    assert!(amor.tensile_energy > 2.0e6 && amor_failed > 0, "the control: {amor_failed} failed, {amor:?}");
    let (spectral, spectral_failed) = failures_at("spectral", &f, 1e-8);
    assert_eq!(spectral.tensile_energy, 0.0);
    assert_eq!(spectral_failed, 0);
    // The split changes what drives cracks, not the response.
    assert_eq!(spectral.first_piola, amor.first_piola);
}

/// In an elastic simple shear the spectral split keeps half the deviatoric energy (principal
/// log strains about (g/2, 0, -g/2)); in a uniform dilatation all of it, like the other split;
/// and it never exceeds the volumetric-deviatoric split's energy (the positive parts of the
/// principal strains are a part of the deviator's when tr e < 0, and `sum <e_i>_+^2 - (tr
/// e)^2/3 <= |dev e|^2` when tr e > 0), checked over stretched, sheared and compressed states.
#[test]
fn the_spectral_split_keeps_half_a_shear_and_all_of_a_dilatation() {
    let mut shear = Matrix3::identity();
    shear[(0, 1)] = 2e-3;
    let (u, _) = failures_at("spectral", &shear, 1e-6);
    assert_eq!(u.state.plastic_strain, 0.0, "elastic: {u:?}");
    assert!((u.tensile_energy / u.stored_energy - 0.5).abs() < 1e-3, "{u:?}");
    let (d, _) = failures_at("spectral", &(Matrix3::identity() * 1.001), 1e-8);
    assert!((d.tensile_energy - d.stored_energy).abs() <= 1e-12 * d.stored_energy, "{d:?}");
    for (stretch, shear, h) in [(1.002f64, 1e-3, 1e-6), (0.99, 2e-3, 1e-6), (1.01, 0.05, 1e-8), (0.97, 0.1, 1e-8)] {
        let mut f = Matrix3::from_diagonal(&nalgebra::Vector3::new(stretch, 1.0 / stretch.sqrt(), 1.0));
        f[(0, 2)] = shear;
        let (spectral, _) = failures_at("spectral", &f, h);
        let (amor, _) = failures_at("tensile", &f, h);
        assert!(spectral.tensile_energy <= amor.tensile_energy * (1.0 + 1e-12), "{f}: {spectral:?} {amor:?}");
        assert!(spectral.tensile_energy > 0.0, "{f}: a stretch or shear has positive strains");
    }
}
