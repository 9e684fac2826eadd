//! One Newton iteration of the variational mode (constitutive updates with tangents,
//! assembly of the sparse tangent and numeric Cholesky with the symbolic analysis reused, or
//! preconditioned conjugate gradients on the unassembled tangent) on an elastic block at gamma = 4,
//! at a step ten times the explicit one, for about 10k, 50k and 200k unknowns (the direct
//! solver at 200k only with `OTM_NEWTON_200K=1`: it needs minutes and several GiB), with the
//! time and the tangent's stored entries per size, and one variational step at 10x the
//! explicit step against ten explicit steps on the vibration case.
//! `OTM_NEWTON_SOLVER=direct|cg` restricts the Newton groups to one solver.
//! Run: `cargo bench --bench newton -- --noplot`.

mod common;

use common::block_case;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use std::path::Path;

fn newton_iteration(c: &mut Criterion) {
    // `OTM_NEWTON_SOLVER=direct|cg` runs one solver only (the setup runs whatever the filter).
    let only = std::env::var("OTM_NEWTON_SOLVER").ok();
    for (solver, group_name) in [("direct", "newton_iteration"), ("cg", "newton_iteration_cg")] {
        if only.as_deref().is_some_and(|o| o != solver) {
            continue;
        }
        let mut group = c.benchmark_group(group_name);
        group.sample_size(10);
        let mut sides = vec![(14usize, "10k"), (25, "50k")];
        // The factorisation needs minutes and several GiB at 200k; conjugate gradients do not.
        if solver == "cg" || std::env::var("OTM_NEWTON_200K").is_ok() {
            sides.push((40, "200k"));
        }
        for (side, label) in sides {
            let solver_lines = format!("gamma = 4.0\nlinear_solver = \"{solver}\"");
            let mut sim = Simulation::new(&block_case(side, "mode = \"variational\"", &solver_lines)).unwrap();
            let h = 10.0 * sim.stable_step().0;
            let start = std::time::Instant::now();
            let (nonzeros, solve) = sim.newton_iteration(h).unwrap();
            let stored = if solver == "direct" {
                format!("{nonzeros} stored tangent entries ({:.1} MB of values)", nonzeros as f64 * 8.0 / 1e6)
            } else {
                "the tangent applied unassembled".to_string()
            };
            eprintln!(
                "{solver} {label}: {} unknowns, {stored}, {} cg iterations, first iteration{} {:.2} s",
                3 * sim.nodes.len(),
                solve.iterations,
                if solver == "direct" { " (with the pattern and the symbolic analysis)" } else { "" },
                start.elapsed().as_secs_f64()
            );
            group.bench_function(BenchmarkId::new("unknowns", label), |b| b.iter(|| sim.newton_iteration(h).unwrap()));
        }
        group.finish();
    }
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
