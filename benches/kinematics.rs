//! Kinematic core: LME evaluation per material point (3D, gamma 1.8 and 4) and the full
//! neighbourhood rebuild (cell list and R*-tree) for 50k material points.
//! Run: `cargo bench --bench kinematics -- --noplot`; single-thread figures with
//! `RAYON_NUM_THREADS=1`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector3;
use otm_var::kinematics::discretisation::{discretise, CellKind, Geometry};
use otm_var::kinematics::neighbourhoods::{NeighbourQuery, Neighbourhoods, SearchBackend};
use otm_var::kinematics::shape_functions::{evaluate, neighbourhood_radius, LmeScratch, LmeSettings};
use std::hint::black_box;
use std::path::Path;

/// A block of about `target` material points at unit spacing (hexahedral cells).
fn block(target: usize) -> otm_var::kinematics::discretisation::Cloud {
    let side = (target as f64).cbrt().round();
    let g = Geometry::Box { min: [0.0; 3], max: [side, side, side] };
    discretise(&g, 1.0, CellKind::Hexahedra, Path::new(".")).unwrap()
}

fn lme(c: &mut Criterion) {
    let cloud = block(8000);
    let mut group = c.benchmark_group("lme_per_point");
    for gamma in [1.8, 4.0] {
        let support = vec![Vector3::repeat(neighbourhood_radius(1.0, gamma, 1e-6)); cloud.point_positions.len()];
        let body_n = vec![0; cloud.node_positions.len()];
        let body_p = vec![0; cloud.point_positions.len()];
        let q = NeighbourQuery {
            node_position: &cloud.node_positions,
            node_body: &body_n,
            point_position: &cloud.point_positions,
            point_body: &body_p,
            support: &support,
            contact_radius: 0.0,
            contact_axes: None,
        };
        let hoods = Neighbourhoods::build(&q, SearchBackend::CellList);
        // Interior points only: one full evaluation from a cold start each.
        let centre = Vector3::repeat(10.0);
        let interior: Vec<usize> =
            (0..cloud.point_positions.len()).filter(|&p| (cloud.point_positions[p] - centre).amax() < 6.0).collect();
        let pairs: usize = interior.iter().map(|&p| hoods.pairs(p).len()).sum();
        eprintln!(
            "gamma {gamma}: {} interior points, {:.1} neighbours per point",
            interior.len(),
            pairs as f64 / interior.len() as f64
        );
        let settings = LmeSettings { gamma, ..LmeSettings::default() };
        group.throughput(Throughput::Elements(pairs as u64));
        group.bench_with_input(BenchmarkId::new("gamma", gamma), &gamma, |b, _| {
            let mut scratch = LmeScratch::default();
            let mut nodes = Vec::new();
            let mut values = Vec::new();
            let mut gradients = Vec::new();
            let mut warm = vec![Vector3::zeros(); cloud.point_positions.len()];
            for &p in &interior {
                let nodes: Vec<_> = hoods.nodes_of(p).iter().map(|&a| cloud.node_positions[a as usize]).collect();
                let mut v = vec![0.0; nodes.len()];
                let mut g = vec![Vector3::zeros(); nodes.len()];
                evaluate(
                    &cloud.point_positions[p],
                    &nodes,
                    &Vector3::repeat(1.0),
                    &settings,
                    &mut warm[p],
                    &mut v,
                    &mut g,
                    &mut scratch,
                )
                .unwrap();
            }
            b.iter(|| {
                let mut iterations = 0;
                for &p in &interior {
                    nodes.clear();
                    nodes.extend(hoods.nodes_of(p).iter().map(|&a| cloud.node_positions[a as usize]));
                    values.resize(nodes.len(), 0.0);
                    gradients.resize(nodes.len(), Vector3::zeros());
                    // Warm start from a converged multiplier, as a reconnection gets it.
                    let mut multiplier = warm[p];
                    let r = evaluate(
                        &cloud.point_positions[p],
                        &nodes,
                        &Vector3::repeat(1.0),
                        &settings,
                        &mut multiplier,
                        &mut values,
                        &mut gradients,
                        &mut scratch,
                    )
                    .unwrap();
                    iterations += r.iterations;
                }
                black_box(iterations)
            })
        });
    }
    group.finish();
}

fn rebuild(c: &mut Criterion) {
    let cloud = block(50_000);
    let n = cloud.point_positions.len();
    let support = vec![Vector3::repeat(neighbourhood_radius(1.0, 1.8, 1e-6)); n];
    let body_n = vec![0; cloud.node_positions.len()];
    let body_p = vec![0; n];
    let q = NeighbourQuery {
        node_position: &cloud.node_positions,
        node_body: &body_n,
        point_position: &cloud.point_positions,
        point_body: &body_p,
        support: &support,
        contact_radius: 0.0,
        contact_axes: None,
    };
    let mut group = c.benchmark_group("neighbourhood_rebuild");
    group.throughput(Throughput::Elements(n as u64));
    group.sample_size(20);
    for backend in [SearchBackend::CellList, SearchBackend::RTree] {
        group.bench_function(format!("{backend:?}"), |b| {
            b.iter(|| black_box(Neighbourhoods::build(&q, backend).pair_count()))
        });
    }
    group.finish();
}

/// One internal-force gather `f_a = -sum_p T_p grad N_a(x_p)` on a 20k-point block.
fn force_gather(c: &mut Criterion) {
    use otm_var::action::interpolation::{Connectivity, ShapeFunctions};
    let cloud = block(20_000);
    let n = cloud.point_positions.len();
    let body_n = vec![0; cloud.node_positions.len()];
    let body_p = vec![0; n];
    let connectivity = Connectivity {
        node_position: &cloud.node_positions,
        node_body: &body_n,
        point_position: &cloud.point_positions,
        point_body: &body_p,
        point_spacing: &cloud.point_spacing,
        contact_radius: 0.0,
        contact_reach: None,
        lme_tolerance: 1e-6,
        backend: SearchBackend::CellList,
        keep_going: false,
        point_failed: &vec![false; n],
        point_erodible: &|_| false,
        previous: None,
    };
    let settings = LmeSettings { gamma: 4.0, ..LmeSettings::default() };
    let mut multiplier = vec![Vector3::zeros(); n];
    let shape = ShapeFunctions::reconnect(&connectivity, &settings, &mut multiplier).unwrap();
    let stress = vec![nalgebra::Matrix3::new(1.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 3.0); n];
    let mut group = c.benchmark_group("force_gather");
    group.throughput(Throughput::Elements(shape.neighbourhoods.pair_count() as u64));
    group.bench_function("gamma4_20k", |b| {
        b.iter(|| black_box(shape.internal_force(&stress, cloud.node_positions.len())))
    });
    group.finish();
}

criterion_group!(benches, lme, rebuild, force_gather);
criterion_main!(benches);
