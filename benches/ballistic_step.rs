//! The whole explicit step of the ballistic problem (#18): the medium level of the default
//! case (1.27 mm at 300 m/s, 6 324 material points) carried to mid-perforation (25 us, the
//! plug forming) in the bench itself, then stepped by criterion: microseconds of wall time per
//! material-point-step, each stage's share, and bytes per material point.
//! Run: `RAYON_NUM_THREADS=1 cargo bench --bench ballistic_step -- --noplot` (and 2 for the
//! speed-up). `OTM_BENCH_LEVEL=coarse` takes the coarse level instead (quicker).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use otm_var::case::LoadedCase;
use otm_var::simulation::Simulation;
use std::path::Path;

/// Mid-perforation: the shear ring has formed and points are failing.
const MID_PERFORATION: f64 = 25e-6;

fn ballistic_step(c: &mut Criterion) {
    let level = std::env::var("OTM_BENCH_LEVEL").unwrap_or_else(|_| "medium".into());
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-1.27mm.toml");
    let case = LoadedCase::load(&path, Some(&level), &[]).unwrap();
    // As `otm-var run` does, each step runs inside the pool: its parallel loops then start on
    // a worker thread instead of being injected from the bench's own thread (which sleeps and
    // wakes at every loop, even with one worker).
    let pool = rayon::ThreadPoolBuilder::new().build().expect("thread pool");
    let mut sim = pool.install(|| Simulation::new(&case)).unwrap();
    let start = std::time::Instant::now();
    pool.install(|| {
        while sim.time < MID_PERFORATION {
            sim.advance().unwrap();
        }
    });
    eprintln!(
        "{level}: {} material points at t = {:.2} us after {} steps ({:.0} s to get there)",
        sim.points.len(),
        sim.time * 1e6,
        sim.step,
        start.elapsed().as_secs_f64()
    );
    let points = sim.points.len();
    let mut group = c.benchmark_group("ballistic_step");
    group.sample_size(10);
    group.throughput(Throughput::Elements(points as u64));
    let (before, steps_before) = (sim.timings, sim.step);
    group.bench_function(format!("quarter_1.27mm_{level}"), |b| b.iter(|| pool.install(|| sim.advance().unwrap())));
    group.finish();
    let steps = (sim.step - steps_before) as f64;
    let t = sim.timings.since(&before);
    let per = |x: f64| 1e6 * x / (steps * points as f64);
    eprintln!(
        "{points} points, {} threads, {steps} steps to t = {:.2} us: {:.3} us per material-point-step (kinematics {:.3}, \
         constitutive {:.3}, forces {:.3}, neighbourhoods {:.3}, shape functions {:.3}, transfer {:.3}, fracture {:.3}); \
         {} neighbour-list searches; memory {:.0} bytes per material point",
        pool.current_num_threads(),
        sim.time * 1e6,
        per(t.total()),
        per(t.kinematics),
        per(t.constitutive),
        per(t.forces),
        per(t.neighbourhoods),
        per(t.shape_functions),
        per(t.transfer),
        per(t.fracture),
        sim.verlet.builds,
        sim.memory_bytes() as f64 / points as f64
    );
}

criterion_group!(benches, ballistic_step);
criterion_main!(benches);
