//! The J2 thermo-viscoplastic update of the campaign's aluminium at a plastic state: per call,
//! Newton route, with the tangent, and the Clarabel route.
//! Run: `cargo bench --bench materials -- --noplot`.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Matrix3;
use std::hint::black_box;
use variational::{InternalState, J2Parameters, J2Thermoviscoplastic, Material, UpdateRoute};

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

fn j2(c: &mut Criterion) {
    let newton = J2Thermoviscoplastic::new(aluminium(), UpdateRoute::Newton).unwrap();
    let clarabel = J2Thermoviscoplastic::new(aluminium(), UpdateRoute::Clarabel).unwrap();
    let mut state = InternalState::virgin(298.0);
    state.plastic_strain = 0.1;
    let f = Matrix3::new(1.01, 0.02, 0.0, 0.005, 0.995, 0.0, 0.0, 0.0, 0.996);
    let h = 1e-8;
    assert!(newton.update(&f, &state, h).unwrap().dissipated_energy > 0.0, "the benchmark state must be plastic");
    let mut group = c.benchmark_group("j2_update");
    group.bench_function("newton", |b| b.iter(|| black_box(newton.update(black_box(&f), &state, h).unwrap())));
    group.bench_function("newton_with_tangent", |b| {
        b.iter(|| black_box(newton.update_with_tangent(black_box(&f), &state, h).unwrap()))
    });
    group.bench_function("clarabel", |b| b.iter(|| black_box(clarabel.update(black_box(&f), &state, h).unwrap())));
    group.finish();
}

criterion_group!(benches, j2);
criterion_main!(benches);
