//! The explicit OTM step on an elastic 3-D block with reconnection every step: microseconds
//! per material-point-step, the share of each stage, and memory per material point.
//! Run: `RAYON_NUM_THREADS=1 cargo bench --bench step -- --noplot` (and 2 for the speed-up).

mod common;

use common::block_case;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use otm_var::simulation::Simulation;

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("explicit_step");
    group.sample_size(10);
    for (side, label) in [(27usize, "20k"), (37, "50k")] {
        for gamma in [4.0, 1.8] {
            let mut sim =
                Simulation::new(&block_case(side, "", &format!("cfl = 0.3\ngamma = {gamma}\nreconnect_every = 1")))
                    .unwrap();
            let points = sim.points.len();
            group.throughput(Throughput::Elements(points as u64));
            let before = sim.timings;
            let steps_before = sim.step;
            group.bench_function(BenchmarkId::new(format!("{label}_points"), gamma), |b| {
                b.iter(|| sim.advance().unwrap())
            });
            let steps = (sim.step - steps_before) as f64;
            let t = sim.timings.since(&before);
            let per = |x: f64| 1e6 * x / (steps * points as f64);
            let pairs = sim.shape.neighbourhoods.pair_count() as f64 / points as f64;
            eprintln!(
                "{points} points, gamma {gamma}, {pairs:.1} nodes per point, {} threads: {:.3} us per material-point-step \
                 (kinematics {:.3}, constitutive {:.3}, forces {:.3}, neighbourhoods {:.3}, shape functions {:.3}, transfer {:.3}); \
                 memory {:.0} bytes per material point",
                rayon::current_num_threads(),
                per(t.total()),
                per(t.kinematics),
                per(t.constitutive),
                per(t.forces),
                per(t.neighbourhoods),
                per(t.shape_functions),
                per(t.transfer),
                sim.memory_bytes() as f64 / points as f64
            );
        }
    }
    group.finish();
}

/// The eigenerosion failure check on the 20k-point block (epsilon = 2 spacings, about 33
/// points per ball): with nothing near failure (one pass over the points), and the worst case
/// in which every point must be evaluated (a checkerboard of energy densities: half the
/// points "hot", none failing).
fn failure_check(c: &mut Criterion) {
    use otm_var::case::FractureEnergy;
    use otm_var::physics::fracture::Eigenerosion;
    let mut group = c.benchmark_group("failure_check");
    group.sample_size(10);
    let mut sim = Simulation::new(&block_case(27, "", "cfl = 0.3\ngamma = 4.0\nreconnect_every = 1")).unwrap();
    let points = sim.points.len();
    group.throughput(Throughput::Elements(points as u64));
    let (epsilon, constant, w0) = (2e-3, 1.0, 1e6);
    let erosion = Eigenerosion {
        epsilon,
        constant,
        energy: FractureEnergy::Free,
        critical_energy_release_rate: vec![Some(1.5 * constant * epsilon * w0)],
        symmetry_planes: Vec::new(),
    };
    for (label, checkerboard) in [("quiet", false), ("all_evaluated", true)] {
        for p in 0..points {
            let x = sim.points.reference_position[p] * 1e3;
            let parity = (x.x.floor() + x.y.floor() + x.z.floor()) as i64 % 2;
            sim.points.stored_energy[p] = if checkerboard { 2.0 * w0 * parity as f64 } else { 0.5 * w0 };
        }
        let check = erosion.check(&sim.points);
        assert!(check.failed.is_empty());
        eprintln!("{label}: {} of {points} points evaluated", check.evaluated);
        group.bench_function(label, |b| b.iter(|| erosion.check(&sim.points)));
    }
    group.finish();
}

criterion_group!(benches, step, failure_check);
criterion_main!(benches);
