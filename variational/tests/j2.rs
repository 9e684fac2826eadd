//! J2 thermo-viscoplasticity (METHOD.md section 2): flow law, rate sensitivity, heating,
//! derivatives of the incremental energy, objectivity, robustness, EOS, both update routes.

use nalgebra::{Matrix3, Rotation3, Vector3};
use variational::paths::{drive, LoadPath};
use variational::{InternalState, J2Parameters, J2Thermoviscoplastic, Material, MieGruneisen, UpdateRoute};

fn aluminium() -> J2Parameters {
    J2Parameters {
        density: 2700.0,
        youngs_modulus: 69e9,
        poisson_ratio: 0.33,
        yield_stress: 276e6,
        reference_plastic_strain: 0.001,
        hardening_exponent: 13.5,
        reference_strain_rate: 1000.0,
        rate_sensitivity_exponent: 11.5,
        specific_heat: 896.0,
        reference_temperature: 298.0,
        melting_temperature: 853.0,
        thermal_softening_exponent: 0.5,
        taylor_quinney: 0.9,
        eos: None,
    }
}

fn steel() -> J2Parameters {
    J2Parameters {
        density: 12695.0,
        youngs_modulus: 193e9,
        poisson_ratio: 0.30,
        yield_stress: 2000e6,
        reference_plastic_strain: 0.001,
        hardening_exponent: 22.0,
        reference_strain_rate: 1.0,
        rate_sensitivity_exponent: 340.0,
        specific_heat: 477.0,
        reference_temperature: 298.0,
        melting_temperature: 1777.0,
        thermal_softening_exponent: 1.17,
        taylor_quinney: 0.9,
        eos: None,
    }
}

fn model(p: J2Parameters) -> J2Thermoviscoplastic {
    J2Thermoviscoplastic::new(p, UpdateRoute::Newton).unwrap()
}

#[test]
fn uniaxial_flow_stress_follows_the_power_laws() {
    for p in [aluminium(), steel()] {
        let m = model(p);
        let rate = 1e3;
        let path = drive(&m, LoadPath::UniaxialStress, InternalState::virgin(298.0), rate, 1.05, 2100, false).unwrap();
        let mut checked = 0;
        for w in path.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b.plastic_strain < 0.01 || b.plastic_strain > 1.0 {
                continue;
            }
            let plastic_rate = (b.plastic_strain - a.plastic_strain) / (1.05 / rate / 2100.0);
            let expected = m.hardening_stress(b.plastic_strain, 298.0)
                * (1.0 + plastic_rate / p.reference_strain_rate).powf(1.0 / p.rate_sensitivity_exponent);
            // The flow law is for the Kirchhoff stress J sigma (log-strain formulation).
            let kirchhoff = b.jacobian * b.stress;
            assert!(
                ((kirchhoff - expected) / expected).abs() < 5e-3,
                "eps_p {}: {kirchhoff} vs {expected}",
                b.plastic_strain
            );
            assert!(b.lateral_stress.abs() < 1e-6 * b.stress.abs(), "uniaxial stress: lateral {}", b.lateral_stress);
            checked += 1;
        }
        assert!(checked > 1000);
        // The plastic rate is the imposed rate once the elastic transient is over.
        let last = path[path.len() - 1];
        let before = path[path.len() - 2];
        let plastic_rate = (last.plastic_strain - before.plastic_strain) / (1.05 / rate / 2100.0);
        assert!((plastic_rate / rate - 1.0).abs() < 0.01);
    }
}

#[test]
fn strain_rate_jump_matches_the_power_law() {
    let p = aluminium();
    let m = model(p);
    let slow = drive(&m, LoadPath::UniaxialStress, InternalState::virgin(298.0), 1e2, 0.2, 400, false).unwrap();
    let at_jump = *slow.last().unwrap();
    // Continue from the same plastic state at 1e4 1/s: compare flow stresses at equal eps_p.
    let slow_flow = m.flow_stress(at_jump.plastic_strain, 0.0, 1.0, 298.0).0; // sigma_c
    let low = slow_flow * (1.0 + 1e2 / p.reference_strain_rate).powf(1.0 / p.rate_sensitivity_exponent);
    let high = slow_flow * (1.0 + 1e4 / p.reference_strain_rate).powf(1.0 / p.rate_sensitivity_exponent);
    let fast = drive(&m, LoadPath::UniaxialStress, InternalState::virgin(298.0), 1e4, 0.2, 400, false).unwrap();
    // Interpolate both curves at the jump's plastic strain.
    let stress_at = |path: &[variational::paths::PathPoint], ep: f64| {
        let i = path.iter().position(|q| q.plastic_strain >= ep).unwrap();
        let (a, b) = (path[i - 1], path[i]);
        a.stress + (b.stress - a.stress) * (ep - a.plastic_strain) / (b.plastic_strain - a.plastic_strain)
    };
    let ep = 0.9 * at_jump.plastic_strain;
    let ratio = stress_at(&fast, ep) / stress_at(&slow, ep);
    let expected = high / low;
    assert!((ratio / expected - 1.0).abs() < 5e-3, "jump ratio {ratio} vs power law {expected}");
}

#[test]
fn adiabatic_heating_and_melting() {
    let p = aluminium();
    let m = model(p);
    let path = drive(&m, LoadPath::SimpleShear, InternalState::virgin(298.0), 1e4, 3.0, 3000, true).unwrap();
    let last = path.last().unwrap();
    // T = T0 + beta W_p / (rho c); the strength vanishes at Tm, so a path heats towards it but
    // not past it.
    let heated = 298.0 + p.taylor_quinney * last.dissipated_energy / (p.density * p.specific_heat);
    assert!(((last.temperature - heated) / (heated - 298.0)).abs() < 1e-6, "T {} vs {heated}", last.temperature);
    assert!(last.temperature > 350.0 && last.temperature < p.melting_temperature, "T {}", last.temperature);
    // One fast step just below Tm carries more heat than the remaining 3 K: the heat beyond
    // Tm melts the metal instead (latent heat), the temperature stops at Tm.
    let near = InternalState { temperature: 850.0, ..plastic_state(&m) };
    let mut f = near.plastic_deformation;
    f[(0, 1)] += 0.5;
    let u = m.update(&f, &near, 1e-7).unwrap();
    let heat = p.taylor_quinney * u.dissipated_energy / (p.density * p.specific_heat);
    assert!(850.0 + heat > p.melting_temperature, "the step must carry past melting: {} K", 850.0 + heat);
    assert_eq!(u.state.temperature, p.melting_temperature);
    // At and above the melting temperature: no shear strength, no shear modulus, no NaN.
    for t in [853.0, 900.0] {
        assert_eq!(m.hardening_stress(0.1, t), 0.0);
        assert_eq!(m.moduli(t).0, 0.0);
        let mut s = InternalState::virgin(t);
        s.plastic_strain = 0.3;
        let mut f = Matrix3::identity();
        f[(0, 1)] = 0.2;
        let u = m.update(&f, &s, 1e-6).unwrap();
        assert!(u.cauchy.iter().all(|v| v.is_finite()) && u.cauchy[(0, 1)].abs() < 1e-6);
    }
}

fn plastic_state(m: &J2Thermoviscoplastic) -> InternalState {
    // A state with plastic history: shear, then compress.
    let path = drive(m, LoadPath::SimpleShear, InternalState::virgin(298.0), 1e3, 0.3, 60, false).unwrap();
    let mut s = InternalState::virgin(298.0);
    s.plastic_strain = path.last().unwrap().plastic_strain;
    let mut f = Matrix3::identity();
    f[(0, 1)] = 0.3;
    let u = m.update(&f, &InternalState::virgin(298.0), 3e-4).unwrap();
    s.plastic_deformation = u.state.plastic_deformation;
    s
}

#[test]
fn stress_is_the_derivative_of_the_incremental_energy() {
    let mut with_eos = aluminium();
    with_eos.eos = Some(MieGruneisen { c0: 5240.0, s: 1.4, gamma0: 1.97 });
    for p in [aluminium(), steel(), with_eos] {
        let m = model(p);
        let h = 1e-5;
        let states = [InternalState::virgin(298.0), plastic_state(&m)];
        let gradients = [
            Matrix3::new(1.0005, 0.0002, 0.0, 0.0001, 0.9998, 0.0, 0.0, 0.0, 0.9999),
            Matrix3::new(1.03, 0.04, 0.01, -0.02, 0.98, 0.005, 0.0, 0.01, 0.995),
        ];
        for s in &states {
            for f in &gradients {
                let u = m.update(f, s, h).unwrap();
                let energy = |g: &Matrix3<f64>| {
                    let v = m.update(g, s, h).unwrap();
                    v.stored_energy + v.dissipation_potential
                };
                let eps = 1e-7;
                for c in 0..9 {
                    let (mut fp, mut fm) = (*f, *f);
                    fp.as_mut_slice()[c] += eps;
                    fm.as_mut_slice()[c] -= eps;
                    let d = (energy(&fp) - energy(&fm)) / (2.0 * eps);
                    let pc = u.first_piola.as_slice()[c];
                    assert!((pc - d).abs() <= 1e-6 * u.first_piola.norm() + 1e-3, "component {c}: P {pc} vs dW/dF {d}");
                }
                // The tangent against differences of the stress (and the combined call agrees).
                let t = m.tangent(f, s, h).unwrap();
                let mut t2 = variational::Tangent::zeros();
                let u2 = m.update_with_tangent(f, s, h, &mut t2).unwrap();
                assert_eq!(t, t2);
                assert_eq!(u.first_piola, u2.first_piola);
                let eps = 1e-6;
                for c in 0..9 {
                    let (mut fp, mut fm) = (*f, *f);
                    fp.as_mut_slice()[c] += eps;
                    fm.as_mut_slice()[c] -= eps;
                    let dp = (m.update(&fp, s, h).unwrap().first_piola - m.update(&fm, s, h).unwrap().first_piola)
                        / (2.0 * eps);
                    for r in 0..9 {
                        assert!((t[(r, c)] - dp.as_slice()[r]).abs() <= 1e-5 * t.norm(), "tangent ({r},{c})");
                    }
                }
            }
        }
    }
}

#[test]
fn objectivity() {
    let m = model(aluminium());
    let s = plastic_state(&m);
    let f = Matrix3::new(1.03, 0.04, 0.01, -0.02, 0.98, 0.005, 0.0, 0.01, 0.995);
    let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8)), 0.7).into_inner();
    let u = m.update(&f, &s, 1e-5).unwrap();
    let v = m.update(&(r * f), &s, 1e-5).unwrap();
    let rotated = r * u.cauchy * r.transpose();
    assert!(
        (v.cauchy - rotated).norm() <= 1e-12 * u.cauchy.norm(),
        "{:e}",
        (v.cauchy - rotated).norm() / u.cauchy.norm()
    );
    for (a, b) in [
        (u.stored_energy, v.stored_energy),
        (u.dissipated_energy, v.dissipated_energy),
        (u.state.plastic_strain, v.state.plastic_strain),
        (u.state.temperature, v.state.temperature),
    ] {
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-300), "{a} vs {b}");
    }
}

#[test]
fn large_shear_and_compression_converge() {
    for p in [aluminium(), steel()] {
        let m = model(p);
        let shear = drive(&m, LoadPath::SimpleShear, InternalState::virgin(298.0), 1e3, 5.0, 2500, true).unwrap();
        assert!(shear.iter().all(|q| q.stress.is_finite()));
        // 80% compression: final stretch 0.2, log strain ln 0.2.
        let comp =
            drive(&m, LoadPath::UniaxialStress, InternalState::virgin(298.0), -1e3, (0.2f64).ln(), 2000, true).unwrap();
        assert!(comp.iter().all(|q| q.stress.is_finite() && q.stress <= 1e-6));
        assert!(comp.last().unwrap().plastic_strain > 1.5);
    }
}

#[test]
fn hugoniot_pressure() {
    let eos = MieGruneisen { c0: 5240.0, s: 1.4, gamma0: 1.97 };
    for eta in [0.01, 0.05, 0.1, 0.2, 0.3] {
        let expected = 2700.0 * 5240.0f64.powi(2) * eta / (1.0 - 1.4 * eta).powi(2);
        let p = eos.hugoniot_pressure(2700.0, eta);
        assert!(((p - expected) / expected).abs() < 1e-10);
    }
    // Through the material: pure compression at T0 carries p = p_H (1 - Gamma0 eta / 2).
    let mut params = aluminium();
    params.eos = Some(eos);
    let m = model(params);
    let j: f64 = 0.9;
    let f = Matrix3::identity() * j.cbrt();
    let u = m.update(&f, &InternalState::virgin(298.0), 1e-6).unwrap();
    let expected = eos.hugoniot_pressure(2700.0, 0.1) * (1.0 - 0.5 * 1.97 * 0.1);
    let pressure = -u.cauchy.trace() / 3.0;
    assert!(((pressure - expected) / expected).abs() < 1e-10, "{pressure} vs {expected}");
}

#[test]
fn bad_parameters_are_named_errors() {
    type Mutation = Box<dyn Fn(&mut J2Parameters)>;
    let cases: Vec<(Mutation, &str)> = vec![
        (Box::new(|p| p.youngs_modulus = -1.0), "youngs_modulus"),
        (Box::new(|p| p.hardening_exponent = 0.0), "hardening_exponent"),
        (Box::new(|p| p.melting_temperature = 200.0), "melting_temperature"),
        (Box::new(|p| p.taylor_quinney = 1.5), "taylor_quinney"),
        (Box::new(|p| p.rate_sensitivity_exponent = f64::NAN), "rate_sensitivity_exponent"),
        (Box::new(|p| p.eos = Some(MieGruneisen { c0: -1.0, s: 1.0, gamma0: 1.0 })), "eos.c0"),
    ];
    for (mutate, name) in cases {
        let mut p = aluminium();
        mutate(&mut p);
        let e = J2Thermoviscoplastic::new(p, UpdateRoute::Newton).unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
}

#[test]
fn newton_and_clarabel_routes_agree() {
    // Random plastic states: both routes give the same update to 1e-8 relative.
    let mut seed = 12345u64;
    let mut rand = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for p in [aluminium(), steel()] {
        let newton = J2Thermoviscoplastic::new(p, UpdateRoute::Newton).unwrap();
        let clarabel = J2Thermoviscoplastic::new(p, UpdateRoute::Clarabel).unwrap();
        let mut plastic = 0;
        for _ in 0..20 {
            let mut f = Matrix3::identity();
            for v in f.iter_mut() {
                *v += 0.04 * (rand() - 0.5);
            }
            let mut s = InternalState::virgin(298.0 + 300.0 * rand());
            s.plastic_strain = 0.5 * rand();
            let h = 10f64.powf(-7.0 + 3.0 * rand());
            let a = newton.update(&f, &s, h).unwrap();
            let b = clarabel.update(&f, &s, h).unwrap();
            let increment = a.state.plastic_strain - s.plastic_strain;
            if increment > 0.0 {
                plastic += 1;
                let other = b.state.plastic_strain - s.plastic_strain;
                assert!(((increment - other) / increment).abs() < 1e-8, "increments {increment} vs {other}");
            }
            assert!((a.first_piola - b.first_piola).norm() <= 1e-8 * a.first_piola.norm());
        }
        assert!(plastic > 10, "the states must be plastic");
    }
}

#[test]
fn dissipation_integral_is_accurate() {
    // Reference: composite 8-point Gauss on geometrically graded subintervals of [0, d].
    let reference = |m: &J2Thermoviscoplastic, ep: f64, d: f64, h: f64, t: f64| {
        let (x, w) = variational::kinematics::gauss_legendre(8);
        let mut edges = vec![0.0];
        edges.extend((0..60).rev().map(|k| d * 0.7f64.powi(k)));
        let mut sum = 0.0;
        for pair in edges.windows(2) {
            let (lo, hi) = (pair[0], pair[1]);
            for (xi, wi) in x.iter().zip(&w) {
                let s = lo + 0.5 * (hi - lo) * (1.0 + xi);
                sum += 0.5 * (hi - lo) * wi * m.flow_stress(ep, s, h, t).0;
            }
        }
        sum
    };
    for p in [aluminium(), steel()] {
        let m = model(p);
        for (ep, d, h) in [
            (0.0, 1e-3, 1e-8),
            (0.0, 2e-2, 1e-7),
            (0.1, 8e-3, 1e-8),
            (0.3, 1e-4, 1e-9),
            (1.0, 5e-2, 1e-6),
            (0.05, 4e-3, 1e-5),
        ] {
            let exact = reference(&m, ep, d, h, 350.0);
            let got = m.dissipation(ep, d, h, 350.0);
            eprintln!("eps_p {ep}, d {d}, h {h}: relative error {:e}", (got - exact) / exact);
            assert!(((got - exact) / exact).abs() < 1e-6, "eps_p {ep}, d {d}, h {h}: {got} vs {exact}");
        }
    }
}

/// The dissipated energy of an update is its plastic work: along uniaxial and simple-shear
/// paths of both materials, isothermal and adiabatic, the booked dissipation equals the
/// trapezoidal integral of the equivalent Kirchhoff stress over the equivalent plastic strain
/// to 1e-4, and the adiabatic temperature is `T0 + beta W_p / (rho c)` to 1e-4 of its rise.
/// (With the incremental potential's dissipation term booked instead, the Al card at 1e4 1/s
/// was 6% low.)
#[test]
fn the_dissipated_energy_is_the_plastic_work() {
    let cases = [
        ("aluminium", aluminium(), LoadPath::UniaxialStress, 0.5),
        ("steel", steel(), LoadPath::UniaxialStress, 0.3),
        ("aluminium", aluminium(), LoadPath::SimpleShear, 0.8),
        ("steel", steel(), LoadPath::SimpleShear, 0.5),
    ];
    for (name, p, load, to) in cases {
        let m = model(p);
        for adiabatic in [false, true] {
            let path = drive(&m, load, InternalState::virgin(298.0), 1e4, to, 4000, adiabatic).unwrap();
            let work: f64 = path
                .windows(2)
                .map(|w| {
                    let (a, b) = (w[0], w[1]);
                    let (ta, tb) = (a.jacobian * a.equivalent_stress, b.jacobian * b.equivalent_stress);
                    0.5 * (ta + tb) * (b.plastic_strain - a.plastic_strain)
                })
                .sum();
            let last = path.last().unwrap();
            let error = last.dissipated_energy / work - 1.0;
            assert!(
                error.abs() < 1e-4,
                "{name} {load:?} adiabatic={adiabatic}: booked {} vs work {work} ({error:e})",
                last.dissipated_energy
            );
            if adiabatic {
                let rise = p.taylor_quinney * work / (p.density * p.specific_heat);
                let t_error = (last.temperature - 298.0 - rise) / rise;
                assert!(t_error.abs() < 1e-4, "{name}: T {} vs {}", last.temperature, 298.0 + rise);
            }
        }
    }
}

/// Work of the stress over a path of deformation gradients `f` (trapezoidal in `P : dF`) and
/// what the updates book for it: the stored energy's change by deformation (the heating's
/// change at fixed `F` is not work) plus the plastic work.
fn work_and_booked(m: &J2Thermoviscoplastic, f: &[Matrix3<f64>], step: f64) -> (f64, f64) {
    let mut state = InternalState::virgin(298.0);
    let (mut work, mut booked) = (0.0, 0.0);
    let (mut p_prev, mut f_prev, mut stored_prev) = (Matrix3::zeros(), Matrix3::identity(), 0.0);
    for fk in f {
        let u = m.update(fk, &state, step).unwrap();
        work += 0.5 * (p_prev + u.first_piola).dot(&(fk - f_prev));
        booked += u.stored_energy - stored_prev + u.dissipated_energy;
        (p_prev, f_prev, stored_prev, state) = (u.first_piola, *fk, u.stored_energy + u.heating_energy, u.state);
    }
    (work, booked)
}

/// In simple shear to gamma = 2 the material rotates by tens of degrees: the work of the stress
/// must be the stored energy plus the plastic work (to the trapezoidal rule's error, 0.5% at
/// 4000 steps). An update that applied the plastic increment to `F^p` in the spatial frame,
/// without the elastic rotation, created energy here: its next trial strain carried an
/// elastic strain nobody had stored (aluminium booked 1.57e9 J/m^3 against a work of
/// 2.27e8 J/m^3, and the turn below left a plastic strain of 2.89 instead of 0.046).
#[test]
fn large_shear_books_the_work_of_the_stress() {
    for p in [aluminium(), steel()] {
        let m = model(p);
        let (n, gamma, rate) = (4000, 2.0, 1e3);
        let step = gamma / rate / n as f64;
        let path: Vec<Matrix3<f64>> = (1..=n)
            .map(|k| {
                let mut f = Matrix3::identity();
                f[(0, 1)] = gamma * k as f64 / n as f64;
                f
            })
            .collect();
        let (work, booked) = work_and_booked(&m, &path, step);
        assert!(work > 0.0);
        assert!((booked - work).abs() <= 5e-3 * work, "booked {booked:e} J/m^3 against the work {work:e} J/m^3");
    }
}

/// Stretch, then turn the stretched material rigidly by 90 degrees and stretch it on: the
/// history seen in the material's own frame is the same as without the turn, so the plastic
/// strain, temperature and stored energy must be those of the unturned path, and the stress
/// the turned one (1e-9).
#[test]
fn a_rigid_turn_mid_path_changes_nothing_in_the_material_frame() {
    let m = model(aluminium());
    let (n, step) = (400, 1e-7);
    let stretch = |k: usize| Matrix3::from_diagonal(&Vector3::new(1.0 + 1e-4 * k as f64, 1.0, 1.0));
    let turn = |angle: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), angle).into_inner();
    let (mut plain, mut turned) = (InternalState::virgin(298.0), InternalState::virgin(298.0));
    let (mut last_plain, mut last_turned) = (None, None);
    for k in 1..=2 * n {
        let (s, angle) = if k <= n { (stretch(k), 0.0) } else { (stretch(k), std::f64::consts::FRAC_PI_2) };
        // The turn itself takes 40 steps at the stretch of step n.
        let rotation = if k > n && k <= n + 40 { turn(angle * (k - n) as f64 / 40.0) } else { turn(angle) };
        let hold = if k > n && k <= n + 40 { stretch(n) } else { s };
        let u = m.update(&hold, &plain, step).unwrap();
        let v = m.update(&(rotation * hold), &turned, step).unwrap();
        (plain, turned) = (u.state, v.state);
        (last_plain, last_turned) = (Some((u, hold)), Some((v, rotation)));
    }
    let ((u, _), (v, rotation)) = (last_plain.unwrap(), last_turned.unwrap());
    assert!(u.state.plastic_strain > 0.02, "the path must be plastic: {}", u.state.plastic_strain);
    for (a, b) in [
        (u.state.plastic_strain, v.state.plastic_strain),
        (u.state.temperature, v.state.temperature),
        (u.stored_energy, v.stored_energy),
    ] {
        assert!((a - b).abs() <= 1e-9 * a.abs(), "{a} vs {b}");
    }
    let rotated = rotation * u.cauchy * rotation.transpose();
    assert!(
        (v.cauchy - rotated).norm() <= 1e-9 * u.cauchy.norm(),
        "{:e}",
        (v.cauchy - rotated).norm() / u.cauchy.norm()
    );
}

/// The frozen response (the variational mode's end-of-step state) holds the internal
/// variables: inside the yield surface it is the update; beyond it, it is the elastic trial
/// (a larger stress than the update's return, nothing dissipated, the state unchanged).
#[test]
fn the_frozen_response_holds_the_internal_variables() {
    let m = model(aluminium());
    let s = plastic_state(&m);
    let h = 1e-6;
    // Near the plastic deformation, the elastic strain is small.
    let inside = Matrix3::new(1.0002, 0.0001, 0.0, 0.0, 0.9999, 0.0, 0.0, 0.0, 0.9999) * s.plastic_deformation;
    let (update, frozen) = (m.update(&inside, &s, h).unwrap(), m.frozen_response(&inside, &s, h).unwrap());
    assert_eq!(update.state.plastic_strain, s.plastic_strain, "the check needs an elastic step");
    assert!((update.first_piola - frozen.first_piola).norm() <= 1e-12 * update.first_piola.norm());
    assert!((update.stored_energy - frozen.stored_energy).abs() <= 1e-12 * update.stored_energy.abs());
    let mut beyond = Matrix3::identity();
    beyond[(0, 1)] = 0.05;
    let beyond = beyond * s.plastic_deformation;
    let (update, frozen) = (m.update(&beyond, &s, h).unwrap(), m.frozen_response(&beyond, &s, h).unwrap());
    assert!(update.state.plastic_strain > s.plastic_strain, "the check needs a plastic step");
    assert_eq!(frozen.state, s);
    assert_eq!((frozen.dissipated_energy, frozen.dissipation_potential, frozen.heating_energy), (0.0, 0.0, 0.0));
    assert!(frozen.stored_energy > update.stored_energy, "the trial stores more than the return");
    assert!(frozen.cauchy.norm() > update.cauchy.norm());
}

/// The shear fraction `mu / (rho c^2)` the nodal step bound uses: `(1 - 2 nu) / (2 (1 - nu))`
/// without an EOS (0.254 at aluminium's Poisson ratio 0.33), and `mu / (rho c0^2 + 4 mu / 3)`
/// with the Mie-Grueneisen bulk modulus `rho c0^2` (0.239 with METHOD 2's c0 = 5240 m/s), to
/// 1e-12; consistent with the reference wave speed `c^2 = mu / (s rho)`.
#[test]
fn the_shear_fraction_is_the_shear_over_the_dilatational_modulus() {
    let nu: f64 = 0.33;
    let m = model(aluminium());
    assert!((m.reference_shear_fraction() - (1.0 - 2.0 * nu) / (2.0 * (1.0 - nu))).abs() < 1e-12);
    let mut p = aluminium();
    p.eos = Some(MieGruneisen { c0: 5240.0, s: 1.40, gamma0: 1.97 });
    let m = model(p);
    let shear = 69e9 / (2.0 * (1.0 + nu));
    let expected = shear / (2700.0 * 5240.0_f64.powi(2) + 4.0 * shear / 3.0);
    assert!((m.reference_shear_fraction() - expected).abs() < 1e-12, "{}", m.reference_shear_fraction());
    let c = m.reference_wave_speed(298.0);
    assert!((shear / (expected * 2700.0) / (c * c) - 1.0).abs() < 1e-12);
}
