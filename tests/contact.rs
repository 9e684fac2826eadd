//! Seizing contact (METHOD.md section 5): no interaction at a distance and the 1-D bar impact.

use nalgebra::Vector3;
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::Path;

fn case(name: &str, overrides: &[&str]) -> LoadedCase {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification").join(name);
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::load(&path, None, &overrides).unwrap()
}

fn body_points(sim: &Simulation, name: &str) -> std::ops::Range<usize> {
    sim.bodies.iter().find(|b| b.name == name).unwrap().points.clone()
}

/// Bars 2 mm apart with a 0.5 mm contact radius: every material point keeps its velocity to
/// round-off while the gap stays above the contact radius.
#[test]
fn bodies_beyond_the_contact_radius_do_not_interact() {
    let loaded = case(
        "bar-impact.toml",
        &[
            "bodies.left.geometry.min=[-12.0e-3,0.0,0.0]",
            "bodies.left.geometry.max=[-2.0e-3,1.5e-3,1.5e-3]",
            "bodies.left.velocity=[200.0,0.0,0.0]",
            "bodies.right.velocity=[-100.0,0.0,0.0]",
        ],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let (left, right) = (body_points(&sim, "left"), body_points(&sim, "right"));
    let v0: Vec<Vector3<f64>> = sim.points.velocity.clone();
    let mut steps = 0;
    loop {
        let gap = right.clone().map(|p| sim.points.position[p].x).fold(f64::INFINITY, f64::min)
            - left.clone().map(|p| sim.points.position[p].x).fold(f64::NEG_INFINITY, f64::max);
        // Points sit half a spacing inside the surfaces: node-to-point distance is gap - h/2.
        if gap - 0.25e-3 <= loaded.case.contact.radius * 1.01 {
            break;
        }
        let worst = sim.points.velocity.iter().zip(&v0).map(|(v, w)| (v - w).norm()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "step {steps}: a velocity changed by {worst:e} m/s at gap {gap:e} m");
        sim.advance().unwrap();
        steps += 1;
    }
    assert!(steps > 50, "the bodies must fly free for a while ({steps} steps)");
}

/// Equal elastic bars, one at speed v onto one at rest: interface stress -rho c v / 2 within
/// 5%, total momentum to round-off, no material point of one bar inside the other.
#[test]
fn bar_impact_interface_stress_momentum_and_no_interpenetration() {
    let loaded = case("bar-impact.toml", &[]);
    let mut sim = Simulation::new(&loaded).unwrap();
    let (left, right) = (body_points(&sim, "left"), body_points(&sim, "right"));
    let (rho, e, nu, v): (f64, f64, f64, f64) = (7800.0, 200e9, 0.3, 10.0);
    let c = (e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu)) / rho).sqrt();
    let (length, expected) = (10e-3, -rho * c * v / 2.0);
    let p0 = sim.diagnostics().momentum;
    let mut samples = Vec::new();
    while sim.time < 1.5e-6 * (1.0 - 1e-9) {
        sim.advance().unwrap();
        let p = sim.diagnostics().momentum;
        assert!(
            (p - p0).norm() <= 1e-12 * p0.norm(),
            "step {}: momentum drift {:e}",
            sim.step,
            (p - p0).norm() / p0.norm()
        );
        let left_front = left.clone().map(|p| sim.points.position[p].x).fold(f64::NEG_INFINITY, f64::max);
        let right_back = right.clone().map(|p| sim.points.position[p].x).fold(f64::INFINITY, f64::min);
        assert!(
            left_front < right_back,
            "step {}: the bars interpenetrate ({left_front:e} >= {right_back:e})",
            sim.step
        );
        // Once the fronts are well inside the bars: the mean stress between the interface and
        // half-way to the fronts.
        let front = c * sim.time;
        if front > 0.3 * length && front < 0.9 * length {
            let near: Vec<f64> = (0..sim.points.len())
                .filter(|&p| sim.points.position[p].x.abs() < 0.5 * front)
                .map(|p| sim.points.cauchy_stress[p][(0, 0)])
                .collect();
            samples.push(near.iter().sum::<f64>() / near.len() as f64);
        }
    }
    assert!(samples.len() > 20);
    let mean = samples.iter().sum::<f64>() / samples.len() as f64;
    let error = (mean - expected).abs() / expected.abs();
    println!("interface stress {mean:e} Pa vs rho c v / 2 = {expected:e} Pa: error {error:.4}");
    assert!(error < 0.05, "interface stress {mean:e} vs {expected:e} ({:.1}%)", 100.0 * error);
}
