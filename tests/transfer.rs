//! The velocity transfers (docs/CHOICES.md, "Velocity transfer at reconnection") and the
//! energy they are booked with ("Energy budget"): the affine (APIC) transfer keeps a rigid
//! spin and both momenta, and what every transfer removes is booked, so that the unbooked
//! energy of the verification runs stays at the integrator's error.

use nalgebra::Vector3;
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

/// The free spinning block reconnecting every step with APIC: a rigid rotation is an affine
/// field whose second moments only rotate, so the transfer keeps it: angular momentum to
/// 1e-10 and kinetic plus stored energy to 1e-5 over 1000 steps (PIC loses the spin within 400
/// steps).
#[test]
fn apic_keeps_a_rigid_spin() {
    let loaded = case(
        "free-spinning-block.toml",
        &["solver.velocity_transfer=\"apic\"", "solver.reconnect_every=1", "run.end_time=1.0"],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let d0 = sim.diagnostics();
    let mechanical = |d: &otm_var::diagnostics::Diagnostics| d.kinetic_energy + d.internal_energy;
    let (mut angular, mut energy) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        sim.advance().unwrap();
        let d = sim.diagnostics();
        angular = angular.max(relative(d.angular_momentum, d0.angular_momentum));
        energy = energy.max((mechanical(&d) - mechanical(&d0)).abs() / mechanical(&d0));
    }
    eprintln!("apic spin: angular momentum {angular:e}, kinetic + stored energy {energy:e}");
    assert!(angular < 1e-10, "angular momentum drift {angular:e}");
    assert!(energy < 1e-5, "energy drift {energy:e}");
}

/// Colliding blocks that seize, under each transfer: linear momentum to 1e-10, and the energy
/// nobody booked (the contact's and transfer's losses are booked) within 1% of the initial.
#[test]
fn every_transfer_books_what_it_removes_in_a_collision() {
    for (transfer, remainder) in
        [("projection", false), ("flip", false), ("pic", false), ("apic", false), ("apic", true)]
    {
        let loaded = case(
            "colliding-blocks.toml",
            &[&format!("solver.velocity_transfer=\"{transfer}\""), &format!("solver.keep_nodal_remainder={remainder}")],
        );
        let transfer = if remainder { "apic + remainder" } else { transfer };
        let mut sim = Simulation::new(&loaded).unwrap();
        let d0 = sim.diagnostics();
        let mut unbooked = 0.0f64;
        while sim.time < loaded.case.run.end_time * (1.0 - 1e-12) {
            sim.advance().unwrap();
            let d = sim.diagnostics();
            unbooked = unbooked.max((d.total_energy() - d0.total_energy()).abs() / d0.total_energy());
        }
        let d = sim.diagnostics();
        let removed = d.accounts.contact + d.accounts.transfer;
        eprintln!(
            "{transfer}: contact {:.4e} J, transfer {:.4e} J, unbooked at worst {unbooked:.2e}",
            d.accounts.contact, d.accounts.transfer
        );
        assert!(relative(d.momentum, d0.momentum) < 1e-10, "{transfer}: momentum");
        assert!(removed > 0.0, "{transfer}: a seizing collision removes kinetic energy, booked {removed:e} J");
        assert!(unbooked < 0.01, "{transfer}: unbooked energy {unbooked:e} of the initial");
    }
}

/// The seizing contact's booked loss is the averaging of the two bodies' velocities at the
/// nodes they share: the kinetic energy of one interface layer, which vanishes at first order
/// with the spacing. The welded elastic blocks keep the rest of the relative motion's energy
/// as vibration, so the booked loss is not the perfectly inelastic collision's (0.161 J:
/// reduced mass 1.284e-4 kg, relative speed 50.04 m/s): measured 0.106 J at 1 mm, 0.049 J at
/// 0.5 mm, 0.019 J at 0.25 mm (projection). Asserted: halving the spacing (contact radius
/// with it) cuts it by at least 1.6 (first order: 2), and it stays below that bound.
#[test]
fn the_seizing_loss_of_elastic_blocks_vanishes_with_the_spacing() {
    let contact_loss = |h: f64| {
        let loaded = case(
            "colliding-blocks.toml",
            &[
                &format!("bodies.left.spacing={h}"),
                &format!("bodies.right.spacing={h}"),
                &format!("contact.radius={h}"),
            ],
        );
        let mut sim = Simulation::new(&loaded).unwrap();
        while sim.time < loaded.case.run.end_time * (1.0 - 1e-12) {
            sim.advance().unwrap();
        }
        sim.diagnostics().accounts.contact
    };
    let perfectly_inelastic = {
        let (m1, m2) = (7800.0 * 4.0e-3f64.powi(3), 2700.0 * 4.0e-3f64.powi(3));
        0.5 * m1 * m2 / (m1 + m2) * (Vector3::new(20.0, 0.0, 0.0) - Vector3::new(-30.0, 2.0, 0.0)).norm_squared()
    };
    let (coarse, fine) = (contact_loss(1e-3), contact_loss(0.5e-3));
    eprintln!(
        "seizing loss: {coarse:.4e} J (1 mm), {fine:.4e} J (0.5 mm), inelastic bound {perfectly_inelastic:.4e} J"
    );
    assert!(coarse < perfectly_inelastic, "{coarse:e} J above the perfectly inelastic loss");
    assert!(coarse / fine > 1.6, "loss {coarse:e} -> {fine:e} J on halving the spacing: not first order");
}

/// Two elastic bars meeting at 10 m/s (uniaxial strain, c = 5 874 m/s): with
/// `solver.keep_nodal_remainder` the nodes keep what the points' affine fields do not carry,
/// except where the bodies share nodes, so the contact still seizes: at 1.5 us both bars'
/// velocities are APIC's to 2% (measured 5.682 / 4.318 m/s against 5.688 / 4.312; the exact
/// wave gives about 5.6 / 4.4; with the remainder kept at the shared nodes too they were
/// 7.05 / 2.95), while the reconnections remove at most 0.6 of what APIC's remove (measured
/// 7.3e-5 against 1.76e-4 J). Linear momentum to 1e-10, and the unbooked energy at the
/// integrator's error.
#[test]
fn the_nodal_remainder_lowers_the_transfer_loss_and_keeps_the_seizing() {
    let run = |remainder: bool| {
        let loaded = case(
            "bar-impact.toml",
            &["solver.velocity_transfer=\"apic\"", &format!("solver.keep_nodal_remainder={remainder}")],
        );
        let mut sim = Simulation::new(&loaded).unwrap();
        let d0 = sim.diagnostics();
        while sim.time < loaded.case.run.end_time * (1.0 - 1e-12) {
            sim.advance().unwrap();
        }
        let d = sim.diagnostics();
        assert!(relative(d.momentum, d0.momentum) < 1e-10, "remainder {remainder}: momentum");
        // The integrator's own error over the 59 steps: measured 1.8e-4 (APIC) and 2.6e-4.
        let unbooked = (d.total_energy() - d0.total_energy()) / d0.total_energy();
        assert!(unbooked.abs() < 1e-3, "remainder {remainder}: unbooked energy {unbooked:e} of the initial");
        let velocity = |body: usize| {
            let range = sim.bodies[body].points.clone();
            let (m, mv) = range.fold((0.0, 0.0), |(m, mv), p| {
                (m + sim.points.mass[p], mv + sim.points.mass[p] * sim.points.velocity[p].x)
            });
            mv / m
        };
        ((velocity(0), velocity(1)), d.accounts.contact + d.accounts.transfer)
    };
    let ((left_apic, right_apic), loss_apic) = run(false);
    let ((left, right), loss) = run(true);
    eprintln!(
        "bars at 1.5 us: APIC {left_apic:.3} / {right_apic:.3} m/s, loss {loss_apic:.3e} J; \
         with the remainder {left:.3} / {right:.3} m/s, loss {loss:.3e} J"
    );
    for (with, without) in [(left, left_apic), (right, right_apic)] {
        assert!((with - without).abs() < 0.02 * without, "bar velocity {with} against APIC's {without}");
    }
    assert!(loss > 0.0 && loss < 0.6 * loss_apic, "reconnection loss {loss:e} J against APIC's {loss_apic:e} J");
}
