//! Kinematic core: LME evaluation per material point (3D, gamma 1.8 and 4) and the full
//! neighbourhood rebuild (cell list and R*-tree) for 50k material points.
//! Run: `cargo bench --bench kinematics -- --noplot`; single-thread figures with
//! `RAYON_NUM_THREADS=1`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector3;
use otm_var::discretisation::{discretise, CellKind, Geometry};
use otm_var::neighbourhoods::{NeighbourQuery, Neighbourhoods, SearchBackend};
use otm_var::shape_functions::{evaluate, neighbourhood_radius, LmeScratch, LmeSettings};
use std::hint::black_box;
use std::path::Path;

/// A block of about `target` material points at unit spacing (hexahedral cells).
fn block(target: usize) -> otm_var::discretisation::Cloud {
    let side = (target as f64).cbrt().round();
    let g = Geometry::Box { min: [0.0; 3], max: [side, side, side] };
    discretise(&g, 1.0, CellKind::Hexahedra, Path::new(".")).unwrap()
}

fn lme(c: &mut Criterion) {
    let cloud = block(8000);
    let mut group = c.benchmark_group("lme_per_point");
    for gamma in [1.8, 4.0] {
        let support = vec![neighbourhood_radius(1.0, gamma, 1e-6); cloud.point_positions.len()];
        let body_n = vec![0; cloud.node_positions.len()];
        let body_p = vec![0; cloud.point_positions.len()];
        let q = NeighbourQuery {
            node_position: &cloud.node_positions,
            node_body: &body_n,
            point_position: &cloud.point_positions,
            point_body: &body_p,
            support_radius: &support,
            contact_radius: 0.0,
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
            b.iter(|| {
                let mut iterations = 0;
                for &p in &interior {
                    nodes.clear();
                    nodes.extend(hoods.nodes_of(p).iter().map(|&a| cloud.node_positions[a as usize]));
                    values.resize(nodes.len(), 0.0);
                    gradients.resize(nodes.len(), Vector3::zeros());
                    let mut multiplier = Vector3::zeros();
                    let r = evaluate(
                        &cloud.point_positions[p],
                        &nodes,
                        1.0,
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
    let support = vec![neighbourhood_radius(1.0, 1.8, 1e-6); n];
    let body_n = vec![0; cloud.node_positions.len()];
    let body_p = vec![0; n];
    let q = NeighbourQuery {
        node_position: &cloud.node_positions,
        node_body: &body_n,
        point_position: &cloud.point_positions,
        point_body: &body_p,
        support_radius: &support,
        contact_radius: 0.0,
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

criterion_group!(benches, lme, rebuild);
criterion_main!(benches);
