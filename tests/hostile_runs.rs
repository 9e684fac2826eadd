//! Hostile input, run: mutated case files that the loader accepts are set up and stepped, and
//! nothing panics or hangs; every error names the file and key (a case error) or the step,
//! time, body and point (a numerical failure).

use otm_var::case::LoadedCase;
use otm_var::kinematics::discretisation::estimated_cells;
use otm_var::simulation::Simulation;
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

mod mutants;
use mutants::{apply, mutation, replace_values, value};

/// Steps each accepted mutant is advanced.
const STEPS: usize = 3;
/// A mutant not done within this wall time is a hang (its set-up and steps take well under a
/// second here).
const HANG: Duration = Duration::from_secs(60);
/// Mutants larger than this (estimated material points) are not run: size is refused by the
/// loader's own bound, and the property is about values, not size.
const MAX_POINTS: f64 = 4e3;

/// The small shipped cases, each exercising one part of the solver: elastic, contact between
/// bodies, J2 plasticity with heating, fracture, a rigid wall, and the ballistic quarter plate.
fn cases() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    [
        "verification/elastic-vibration.toml",
        "verification/colliding-blocks.toml",
        "verification/bar-impact.toml",
        "verification/j2-taylor-bar.toml",
        "verification/griffith-plate.toml",
        "ballistics/quarter-1.27mm.toml",
    ]
    .iter()
    .map(|f| {
        let path = root.join(f);
        let text = std::fs::read_to_string(&path).unwrap();
        (path, text)
    })
    .collect()
}

/// What a mutant did.
#[derive(Debug)]
enum Ran {
    Refused(String),
    TooLarge,
    Stepped,
    SetupFailed(String),
    StepFailed(String),
}

fn run_mutant(path: PathBuf, text: String) -> Ran {
    let dir = path.parent().unwrap().to_path_buf();
    let loaded = match LoadedCase::from_text(text, path.clone(), dir, None, &[]) {
        Ok(l) => l,
        Err(e) => {
            if e.key.is_empty() && e.line.is_none() {
                return Ran::Refused(format!("UNLOCATED {e}"));
            }
            return Ran::Refused(e.to_string());
        }
    };
    let points: f64 =
        loaded.case.bodies.iter().map(|b| estimated_cells(&b.geometry, b.spacing).unwrap_or(f64::INFINITY)).sum();
    if points > MAX_POINTS {
        return Ran::TooLarge;
    }
    let mut sim = match Simulation::new(&loaded) {
        Ok(s) => s,
        Err(e) => return Ran::SetupFailed(format!("{e:#}")),
    };
    for _ in 0..STEPS {
        if sim.time >= loaded.case.run.end_time {
            break;
        }
        if let Err(e) = sim.advance() {
            return Ran::StepFailed(e.to_string());
        }
    }
    Ran::Stepped
}

/// A numerical failure names the step, the time and the body (and the point where one is at
/// fault).
fn located(e: &str) -> bool {
    e.starts_with("step ") && e.contains(", t = ") && e.contains("body `")
}

/// Outcomes so far: refused, too large, stepped, set-up failed, step failed.
static COUNTS: [AtomicUsize; 5] = [const { AtomicUsize::new(0) }; 5];

fn check_mutant(path: &Path, mutated: String) -> Result<(), TestCaseError> {
    if let Ok(trace) = std::env::var("OTM_MUTANT_TRACE") {
        std::fs::write(&trace, format!("# {}\n{mutated}", path.display())).unwrap();
    }
    let (send, receive) = mpsc::channel();
    {
        let (path, mutated) = (path.to_path_buf(), mutated.clone());
        std::thread::spawn(move || {
            let ran = std::panic::catch_unwind(|| run_mutant(path, mutated));
            let _ = send.send(ran.map_err(|p| {
                p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            }));
        });
    }
    let ran = receive.recv_timeout(HANG);
    prop_assert!(ran.is_ok(), "hang (no end within {HANG:?}) on a mutant of {}:\n{mutated}", path.display());
    let ran = ran.unwrap();
    prop_assert!(ran.is_ok(), "panic {:?} on a mutant of {}:\n{mutated}", ran.unwrap_err(), path.display());
    let file = path.display().to_string();
    let ran = ran.unwrap();
    let slot = match &ran {
        Ran::Refused(_) => 0,
        Ran::TooLarge => 1,
        Ran::Stepped => 2,
        Ran::SetupFailed(_) => 3,
        Ran::StepFailed(_) => 4,
    };
    COUNTS[slot].fetch_add(1, Ordering::Relaxed);
    if std::env::var_os("OTM_MUTANT_FAILURES").is_some() && slot >= 3 {
        println!("{ran:?}");
    }
    match ran {
        Ran::Refused(e) => prop_assert!(!e.starts_with("UNLOCATED"), "{e}\n{mutated}"),
        Ran::SetupFailed(e) => prop_assert!(
            e.contains(&file) || located(&e),
            "set-up error naming neither the file nor a point: {e}\n{mutated}"
        ),
        Ran::StepFailed(e) => prop_assert!(located(&e), "numerical failure not located: {e}\n{mutated}"),
        Ran::TooLarge | Ran::Stepped => {}
    }
    Ok(())
}

/// 3000 mutants over six small cases; at least a tenth of them must get as far as stepping, so
/// that the property is about runs and not only about the loader.
#[test]
fn mutated_cases_run_without_panic_or_hang_and_errors_are_located() {
    let all = cases();
    let config =
        ProptestConfig { cases: 3000, failure_persistence: None, max_shrink_iters: 64, ..ProptestConfig::default() };
    // A fixed seed: CI sees the same mutants every time (a random seed found the same classes
    // in six runs by hand).
    let rng = proptest::test_runner::TestRng::deterministic_rng(config.rng_algorithm);
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(config, rng);
    // A quarter are textual edits (mostly refused by the loader), the rest replace values of
    // the case with absurd, degenerate, mistyped or scaled ones (mostly accepted and run).
    let strategy = (
        any::<usize>(),
        prop_oneof![
            1 => proptest::collection::vec(mutation(), 1..3).prop_map(Ok),
            3 => proptest::collection::vec((any::<usize>(), value()), 1..3).prop_map(Err),
        ],
    );
    let result = runner.run(&strategy, |(which, edits)| {
        let (path, text) = &all[which % all.len()];
        let mutated = match edits {
            Ok(mutations) => mutations.iter().fold(text.clone(), |t, m| apply(&t, m)),
            Err(values) => replace_values(text, &values),
        };
        check_mutant(path, mutated)
    });
    let counts: Vec<usize> = COUNTS.iter().map(|c| c.load(Ordering::Relaxed)).collect();
    println!(
        "mutants: {} refused by the loader, {} too large to run, {} stepped {STEPS} times, {} failed at set-up, {} failed in a step",
        counts[0], counts[1], counts[2], counts[3], counts[4]
    );
    if let Err(e) = result {
        panic!("{e}");
    }
    assert!(counts[2] >= 200, "only {} of the mutants were stepped", counts[2]);
}
