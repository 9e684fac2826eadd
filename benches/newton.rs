//! One Newton iteration of the variational mode (constitutive updates with tangents,
//! assembly of the sparse tangent, numeric Cholesky with the symbolic analysis reused, solve)
//! on an elastic block at gamma = 4, for about 10k and 50k unknowns (and 200k with
//! `OTM_NEWTON_200K=1`: it needs minutes and several GiB), with the time and the tangent's
//! stored entries per size, and one variational step at 10x the explicit step against ten
//! explicit steps on the vibration case.
//! Run: `cargo bench --bench newton -- --noplot`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::{Path, PathBuf};

fn block_case(side_cells: usize) -> LoadedCase {
    let side = side_cells as f64 * 1e-3;
    let text = format!(
        r#"
[run]
name = "bench-newton"
end_time = 1.0
output_interval = 1.0
mode = "variational"
[solver]
gamma = 4.0
[[materials]]
name = "steel"
model = "hencky"
density = 7800.0
youngs_modulus = 200e9
poisson_ratio = 0.3
[[bodies]]
name = "block"
material = "steel"
geometry = {{ kind = "box", min = [0.0, 0.0, 0.0], max = [{side}, {side}, {side}] }}
spacing = 1e-3
velocity = [5.0, 0.0, 0.0]
angular_velocity = [0.0, 0.0, 500.0]
"#
    );
    LoadedCase::from_text(text, PathBuf::from("bench.toml"), PathBuf::from("."), None, &[]).unwrap()
}

fn newton_iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("newton_iteration");
    group.sample_size(10);
    let mut sides = vec![(14usize, "10k"), (25, "50k")];
    if std::env::var("OTM_NEWTON_200K").is_ok() {
        sides.push((40, "200k"));
    }
    for (side, label) in sides {
        let mut sim = Simulation::new(&block_case(side)).unwrap();
        let h = 10.0 * sim.stable_step().0;
        let start = std::time::Instant::now();
        let nonzeros = sim.newton_iteration(h).unwrap();
        eprintln!(
            "{label}: {} unknowns, {} stored tangent entries ({:.1} MB), first iteration with the symbolic analysis {:.2} s",
            3 * sim.nodes.len(),
            nonzeros,
            nonzeros as f64 * 8.0 / 1e6,
            start.elapsed().as_secs_f64()
        );
        group.bench_function(BenchmarkId::new("unknowns", label), |b| b.iter(|| sim.newton_iteration(h).unwrap()));
    }
    group.finish();
}

/// The vibration case: one variational step at 10x the explicit step vs ten explicit steps.
fn step_against_explicit(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification/elastic-vibration.toml");
    let explicit = LoadedCase::load(&path, None, &[]).unwrap();
    let stable = Simulation::new(&explicit).unwrap().stable_step().0;
    let overrides: Vec<Override> = [
        "run.mode=\"variational\"".to_string(),
        "solver.time_step=\"fixed\"".into(),
        format!("solver.dt={:e}", 10.0 * stable),
        "run.end_time=1.0".into(),
    ]
    .iter()
    .map(|o| Override::parse(o).unwrap())
    .collect();
    let variational = LoadedCase::load(&path, None, &overrides).unwrap();
    let mut group = c.benchmark_group("vibration");
    group.sample_size(20);
    let explicit = LoadedCase::load(&path, None, &[Override::parse("run.end_time=1.0").unwrap()]).unwrap();
    let mut sim = Simulation::new(&explicit).unwrap();
    group.bench_function("ten_explicit_steps", |b| {
        b.iter(|| {
            for _ in 0..10 {
                sim.advance().unwrap();
            }
        })
    });
    let mut sim = Simulation::new(&variational).unwrap();
    group.bench_function("one_variational_step_10x", |b| b.iter(|| sim.advance().unwrap()));
    group.finish();
}

criterion_group!(benches, newton_iteration, step_against_explicit);
criterion_main!(benches);
