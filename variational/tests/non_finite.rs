//! Hostile state: every material's update and tangent return an error, never panic and never
//! report a non-finite stress or energy as a result, whatever the deformation gradient, the
//! internal state or the step (non-finite, or finite and absurd).

use nalgebra::Matrix3;
use variational::{
    Hencky, InternalState, J2Parameters, J2Thermoviscoplastic, Material, MieGruneisen, NeoHookean, UpdateRoute,
};

fn aluminium(eos: Option<MieGruneisen>) -> J2Parameters {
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
        eos,
    }
}

fn materials() -> Vec<(&'static str, Box<dyn Material>)> {
    let eos = MieGruneisen { c0: 5350.0, s: 1.34, gamma0: 2.0 };
    vec![
        ("hencky", Box::new(Hencky::new(7800.0, 200e9, 0.3).unwrap())),
        ("neo-hookean", Box::new(NeoHookean::new(7800.0, 200e9, 0.3).unwrap())),
        ("j2", Box::new(J2Thermoviscoplastic::new(aluminium(None), UpdateRoute::Newton).unwrap())),
        ("j2+eos", Box::new(J2Thermoviscoplastic::new(aluminium(Some(eos)), UpdateRoute::Newton).unwrap())),
        ("j2 clarabel", Box::new(J2Thermoviscoplastic::new(aluminium(None), UpdateRoute::Clarabel).unwrap())),
    ]
}

fn finite(m: &Matrix3<f64>) -> bool {
    m.iter().all(|x| x.is_finite())
}

#[test]
fn updates_on_hostile_state_are_errors_not_panics_or_non_finite_results() {
    let stretch = Matrix3::new(1.01, 0.02, 0.0, 0.0, 0.99, 0.0, 0.0, 0.0, 1.0);
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];
    let mut gradients = vec![
        stretch,
        Matrix3::from_diagonal_element(1e150),
        Matrix3::new(1e150, 0.0, 0.0, 0.0, 1e-150, 0.0, 0.0, 0.0, 1.0),
    ];
    for x in bad {
        let mut f = stretch;
        f[(0, 1)] = x;
        gradients.push(f);
        gradients.push(Matrix3::from_diagonal_element(x));
    }
    let mut states = vec![InternalState::virgin(298.0)];
    for x in bad {
        states.push(InternalState::virgin(x));
        states.push(InternalState { plastic_strain: x, ..InternalState::virgin(298.0) });
        let mut s = InternalState::virgin(298.0);
        s.plastic_deformation[(2, 2)] = x;
        states.push(s);
    }
    let steps = [1e-8, 0.0, f64::NAN, f64::INFINITY, -1e-8, 1e300, 1e-300];
    let mut cases = 0;
    for (name, material) in materials() {
        for f in &gradients {
            for state in &states {
                for &h in &steps {
                    cases += 1;
                    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        (material.update(f, state, h), material.tangent(f, state, h))
                    }));
                    let (update, tangent) = run.unwrap_or_else(|_| {
                        panic!("{name}: update panicked at F = {f:?}, state = {state:?}, h = {h:e}")
                    });
                    if let Ok(u) = update {
                        assert!(
                            finite(&u.first_piola) && finite(&u.cauchy) && u.stored_energy.is_finite()
                                && u.dissipated_energy.is_finite() && u.state.temperature.is_finite()
                                && u.state.plastic_strain.is_finite() && finite(&u.state.plastic_deformation),
                            "{name}: a non-finite result reported as a success at F = {f:?}, state = {state:?}, h = {h:e}: {u:?}"
                        );
                    }
                    if let Ok(t) = tangent {
                        assert!(
                            t.iter().all(|x| x.is_finite()),
                            "{name}: non-finite tangent at F = {f:?}, state = {state:?}, h = {h:e}"
                        );
                    }
                }
            }
        }
    }
    assert!(cases > 1000, "{cases}");
}
