//! The explicit step near cracks (#18): a point near the face of its nodes' hull reconnects to
//! the nodes beyond it, a point squeezed thinner than its nodes resolve fails, and the step
//! stays at least `NODAL_STEP_FLOOR` of the material points' `cfl` step with the added mass
//! small and the linear momentum of a free body exact.

use nalgebra::Vector3;
use otm_var::action::interpolation::{Connectivity, ShapeFunctions, ILL_CONDITIONED_GRADIENT_SUM};
use otm_var::case::LoadedCase;
use otm_var::diagnostics::StageClock;
use otm_var::integrators::step_size::NODAL_STEP_FLOOR;
use otm_var::kinematics::neighbourhoods::SearchBackend;
use otm_var::kinematics::shape_functions::{evaluate_cold, neighbourhood_radius, LmeSettings};
use otm_var::simulation::Simulation;
use std::path::PathBuf;

const H: f64 = 1e-3;

/// A free steel-like block of 8 x 8 x 6 cells of 1 mm, translating, with a row of failed points
/// (the cells 3 < z/H < 4): a crack through it.
const CRACKED_BLOCK: &str = r#"
[run]
name = "cracked-block"
end_time = 1.0
output_interval = 1.0

[solver]
gamma = 4.0
cfl = 0.3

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
geometry = { kind = "box", min = [0.0, 0.0, 0.0], max = [8e-3, 8e-3, 6e-3] }
spacing = 1e-3
velocity = [5.0, -2.0, 1.0]
initially_failed = { min = [0.0, 0.0, 3e-3], max = [8e-3, 8e-3, 4e-3] }
"#;

fn cracked_block() -> Simulation {
    let case =
        LoadedCase::from_text(CRACKED_BLOCK.into(), PathBuf::from("cracked-block.toml"), PathBuf::from("."), None, &[])
            .unwrap();
    Simulation::new(&case).unwrap()
}

/// `sum_a |grad N_a(x_p)|` times the spacing.
fn gradient_sum(shape: &ShapeFunctions, p: usize) -> f64 {
    shape.gradient[shape.neighbourhoods.pairs(p)].iter().map(|g| g.norm()).sum::<f64>() * H
}

/// The crack opened by `gap` (everything above it moves up), its lower face corrugated by
/// 0.01 spacings (a sheared lip), and one point of the lower side, at (3.5, 3.5, 2.5) mm, moved
/// onto that face: the nodes within its support surround it only from below. Returns that
/// point.
fn open_the_crack(sim: &mut Simulation, gap: f64, height: f64) -> usize {
    for x in sim.nodes.position.iter_mut() {
        if x.z > 3.5 * H {
            x.z += gap;
        } else if (x.z - 3.0 * H).abs() < 1e-9 {
            let parity = ((x.x / H).round() + (x.y / H).round()) as i64 % 2;
            x.z += if parity == 0 { 0.01 * H } else { -0.01 * H };
        }
    }
    for x in sim.points.position.iter_mut().filter(|x| x.z > 3.5 * H) {
        x.z += gap;
    }
    let target = Vector3::new(3.5 * H, 3.5 * H, 2.5 * H);
    let p = (0..sim.points.len()).find(|&p| (sim.points.position[p] - target).norm() < 1e-9).expect("a cell centre");
    sim.points.position[p].z = 3.0 * H + height;
    p
}

/// A point at the corrugated face of the hull of the nodes within its support (the face's
/// nodes 0.01 spacings above and below, the point 0.001 spacings inside, as on a sheared crack
/// lip), with nodes beyond that face just outside the support, converges with gradients many
/// times those of the bulk; reconnected, its support grows and its gradients
/// are those of a point well inside its nodes, with the functions still consistent (partition
/// of unity, linear reproduction to 1e-10).
#[test]
fn a_point_near_the_face_of_its_nodes_hull_reconnects_to_the_nodes_beyond() {
    let mut lattice = Vec::new();
    for i in -3..=3 {
        for j in -3..=3 {
            for k in -3..0 {
                lattice.push(Vector3::new(i as f64, j as f64, k as f64) * H);
            }
            // The lip's face, corrugated by 0.01 spacings (a sheared lip).
            let corrugation = if (i + j) % 2 == 0 { 0.01 } else { -0.01 };
            lattice.push(Vector3::new(i as f64, j as f64, corrugation) * H);
            // The other lip, 2.3 spacings above: beyond the support of a point at the face.
            for k in 0..3 {
                lattice.push(Vector3::new(i as f64, j as f64, 2.3 + k as f64) * H);
            }
        }
    }
    let x = Vector3::new(0.5, 0.5, 0.009) * H;
    let settings = LmeSettings { gamma: 4.0, ..LmeSettings::default() };
    let tolerance = 1e-6;
    let radius = neighbourhood_radius(H, settings.gamma, tolerance);
    let within: Vec<Vector3<f64>> = lattice.iter().copied().filter(|a| (a - x).norm() <= radius).collect();
    assert!(within.iter().all(|a| a.z <= 0.1 * H), "the other lip must be outside the support");
    let (_, gradients, _) = evaluate_cold(&x, &within, H, &settings).expect("inside the hull: converges");
    let before = gradients.iter().map(|g| g.norm()).sum::<f64>() * H;
    assert!(
        before > 2.0 * ILL_CONDITIONED_GRADIENT_SUM,
        "the set-up must be ill-conditioned: sum |grad N| h = {before}"
    );

    let node_body = vec![0u32; lattice.len()];
    let spacing = [Vector3::repeat(H)];
    let c = Connectivity {
        node_position: &lattice,
        node_body: &node_body,
        point_position: &[x],
        point_body: &[0],
        point_spacing: &spacing,
        contact_radius: 0.0,
        contact_reach: None,
        lme_tolerance: tolerance,
        backend: SearchBackend::CellList,
        keep_going: false,
        point_failed: &[false],
        point_erodible: &|_| false,
        previous: None,
    };
    let mut multiplier = vec![Vector3::zeros()];
    let shape = ShapeFunctions::reconnect(&c, &settings, &mut multiplier).unwrap();
    let after = gradient_sum(&shape, 0);
    assert!(shape.enlarged_neighbourhoods >= 1);
    assert!(after <= ILL_CONDITIONED_GRADIENT_SUM, "reconnected: sum |grad N| h = {after} (was {before})");
    let nodes = shape.neighbourhoods.nodes_of(0);
    assert!(nodes.iter().any(|&a| lattice[a as usize].z > 2.0 * H), "it must reach the other lip");
    let pairs = shape.neighbourhoods.pairs(0);
    let unity: f64 = shape.value[pairs.clone()].iter().sum();
    let reproduced: Vector3<f64> =
        pairs.clone().map(|k| lattice[shape.neighbourhoods.pair_node[k] as usize] * shape.value[k]).sum();
    let gradient_of_unity: Vector3<f64> = shape.gradient[pairs].iter().sum();
    assert!((unity - 1.0).abs() < 1e-10, "partition of unity {unity}");
    assert!((reproduced - x).norm() < 1e-10 * H, "linear reproduction off by {:e} m", (reproduced - x).norm());
    assert!(gradient_of_unity.norm() * H < 1e-8, "gradients of unity sum to {:e}", gradient_of_unity.norm());
}

/// The cracked block with its crack opened 1.3 spacings and a lower-lip point at the crack's
/// face: before #18 that point's gradients cut the step to the nodal bound, 0.3 of the `cfl`
/// step. Reconnected now, the step is at least `NODAL_STEP_FLOOR` of it, with no mass added,
/// and the free block's linear momentum stays exact (1e-12) over ten steps.
#[test]
fn a_cracked_block_keeps_its_step_and_its_momentum() {
    let mut sim = cracked_block();
    let p = open_the_crack(&mut sim, 1.3 * H, 0.009 * H);
    sim.reconnect(sim.last.dt, &mut StageClock::start()).unwrap();
    assert!(gradient_sum(&sim.shape, p) <= ILL_CONDITIONED_GRADIENT_SUM);
    let (stable, _) = sim.stable_step();
    let size = sim.step_size().unwrap();
    assert!(size.h >= NODAL_STEP_FLOOR * stable, "step {:e} s against the cfl step {stable:e} s", size.h);
    assert_eq!(size.mass_scaled_nodes, 0);
    let momentum = sim.diagnostics().momentum;
    for _ in 0..10 {
        let report = sim.advance().unwrap();
        assert!(report.dt >= NODAL_STEP_FLOOR * sim.stable_step().0 * 0.999, "step {:e} s", report.dt);
    }
    let drift = (sim.diagnostics().momentum - momentum).norm() / momentum.norm();
    assert!(drift < 1e-12, "momentum drifted by {drift:e}");
}

/// The cracked block with its crack opened and a lower-lip point inside the corrugation of
/// the lip's face: its gradients are those of the corrugation, which no support changes. Left
/// alone it would cut the step to a fraction of the `cfl` step; it fails as distorted at the
/// first step, which then keeps at least `NODAL_STEP_FLOOR` of the `cfl` step with the added
/// mass below 1e-4 of the block's.
#[test]
fn a_point_thinner_than_its_nodes_resolve_fails_and_keeps_the_step() {
    let mut sim = cracked_block();
    let p = open_the_crack(&mut sim, 1.3 * H, 0.0);
    sim.reconnect(sim.last.dt, &mut StageClock::start()).unwrap();
    let (stable, _) = sim.stable_step();
    let stiffness = sim.nodal_stiffness();
    let nodal = (0..sim.nodes.len())
        .filter(|&a| stiffness[a] > 0.0)
        .map(|a| 1.8 * (sim.nodes.mass[a] / stiffness[a]).sqrt())
        .fold(f64::INFINITY, f64::min);
    assert!(gradient_sum(&sim.shape, p) > ILL_CONDITIONED_GRADIENT_SUM, "the point must stay ill-conditioned");
    assert!(
        nodal < 0.9 * NODAL_STEP_FLOOR * stable,
        "the set-up must cut the step: nodal bound {:.3} of the cfl step",
        nodal / stable
    );
    let failed_before = sim.points.failed.iter().filter(|f| **f).count();
    let report = sim.advance().unwrap();
    assert!(report.dt >= NODAL_STEP_FLOOR * stable * 0.999, "step {:.3} of the cfl step", report.dt / stable);
    assert_eq!(sim.distorted_total, 1, "the one distorted point fails");
    assert!(sim.points.failed[p]);
    assert_eq!(sim.points.failed.iter().filter(|f| **f).count(), failed_before + 1);
    let block_mass: f64 = sim.points.mass.iter().sum();
    assert!(
        sim.peak_added_mass[0] <= 1e-4 * block_mass,
        "added mass {:e} of the block's",
        sim.peak_added_mass[0] / block_mass
    );
}

/// The block of `CRACKED_BLOCK` without its crack, its face x = 8 mm clamped and its face
/// z = 6 mm held in z (simply supported), or free.
fn supported_block(supported: bool) -> Simulation {
    let mut text =
        CRACKED_BLOCK.replace("initially_failed = { min = [0.0, 0.0, 3e-3], max = [8e-3, 8e-3, 4e-3] }\n", "");
    if supported {
        text += "\n[[boundary]]\nbody = \"block\"\nwhere = { x_max = 8e-3 }\nfix = [\"x\", \"y\", \"z\"]\n";
        text += "\n[[boundary]]\nbody = \"block\"\nwhere = { z_max = 6e-3 }\nfix = [\"z\"]\n";
    }
    let case =
        LoadedCase::from_text(text, PathBuf::from("supported-block.toml"), PathBuf::from("."), None, &[]).unwrap();
    Simulation::new(&case).unwrap()
}

/// A held component has no dynamics, so the nodal (Gershgorin) bound counts only a node's
/// free ones: the row sums of free nodes are those of the free block (to the bit), a node held
/// in every component has none, and one held in z alone has `2 s R_a <= R_a,held <= R_a`
/// (`s = mu / (lambda + 2 mu)` = 2/7 at Poisson's 0.3) against its free row sum `R_a`.
#[test]
fn held_components_leave_the_nodal_bound() {
    let (free, supported) = (supported_block(false), supported_block(true));
    let (r_free, r_held) = (free.nodal_stiffness(), supported.nodal_stiffness());
    let s = 0.4 / 1.4;
    let (mut clamped, mut simply_supported) = (0, 0);
    for (a, x) in supported.nodes.position.iter().enumerate() {
        let (on_clamp, on_support) = ((x.x - 8e-3).abs() < 1e-9, (x.z - 6e-3).abs() < 1e-9);
        if on_clamp {
            assert_eq!(r_held[a], 0.0, "clamped node {a}");
            clamped += 1;
        } else if on_support {
            assert!(r_held[a] <= r_free[a] * (1.0 + 1e-12), "node {a}: {:e} > {:e}", r_held[a], r_free[a]);
            assert!(
                r_held[a] >= 2.0 * s * r_free[a] * (1.0 - 1e-12),
                "node {a}: {:e} < 2 s {:e}",
                r_held[a],
                r_free[a]
            );
            simply_supported += 1;
        } else {
            assert_eq!(r_held[a], r_free[a], "free node {a}");
        }
    }
    assert!(clamped > 0 && simply_supported > 0, "{clamped} clamped and {simply_supported} supported nodes");
}

/// A clamped node the material has left (its lumped mass cut to a thousandth, as at the top
/// edge of the campaign's clamped plates, where the material moved away from the held nodes)
/// neither cuts the step nor takes a kick mass: before 2026-12-22 it took the step to
/// `NODAL_STEP_FLOOR` of the `cfl` step and a kick mass of about 1e-3 of the block's.
#[test]
fn a_light_clamped_node_neither_cuts_the_step_nor_takes_a_kick_mass() {
    let mut sim = supported_block(true);
    let before = sim.step_size().unwrap().h;
    let a = sim.nodes.position.iter().position(|x| (x.x - 8e-3).abs() < 1e-9 && x.y > 1e-3 && x.z > 1e-3).unwrap();
    sim.nodes.mass[a] *= 1e-3;
    let size = sim.step_size().unwrap();
    assert_eq!(size.h, before, "the step");
    assert_eq!(size.mass_scaled_nodes, 0);
    assert_eq!(size.added_mass, vec![0.0]);
}
