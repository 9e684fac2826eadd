//! Hostile input: thousands of mutated case files (proptest) never panic the parser, the
//! validation or the discretisation, and every error names a key or a line.

use otm_var::case::LoadedCase;
use otm_var::kinematics::discretisation::{estimated_cells, Discretisation};
use proptest::prelude::*;

mod mutants;
use mutants::{apply, mutation};
use std::path::{Path, PathBuf};

fn cases() -> Vec<(PathBuf, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
    let mut out = Vec::new();
    for dir in ["verification", "demo"] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            out.push((f, text));
        }
    }
    out
}

proptest! {
    // 3000 mutants over the shipped cases, about 10 s here.
    #![proptest_config(ProptestConfig { cases: 3000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_cases_never_panic_and_errors_name_a_key_or_line(
        which in any::<usize>(),
        mutations in proptest::collection::vec(mutation(), 1..4),
    ) {
        let all = cases();
        let (path, text) = &all[which % all.len()];
        let mutated = mutations.iter().fold(text.clone(), |t, m| apply(&t, m));
        let dir = path.parent().unwrap().to_path_buf();
        let result = std::panic::catch_unwind(|| {
            match LoadedCase::from_text(mutated.clone(), path.clone(), dir.clone(), None, &[]) {
                Ok(loaded) => {
                    // Accepted: discretising it must not panic either (bounded sizes only).
                    let small = loaded
                        .case
                        .bodies
                        .iter()
                        .all(|b| estimated_cells(&b.geometry, b.spacing).is_some_and(|c| c < 2e4));
                    if small {
                        let _ = Discretisation::from_case(&loaded);
                    }
                    Ok(())
                }
                Err(e) => Err(e),
            }
        });
        prop_assert!(result.is_ok(), "panic on mutant of {}:\n{mutated}", path.display());
        if let Ok(Err(e)) = result {
            prop_assert!(!e.key.is_empty() || e.line.is_some(), "error names neither key nor line: {e}\n{mutated}");
            prop_assert!(!e.reason.is_empty());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Coordinate CSV (`inspect shape-functions`): arbitrary text never panics, and every
    /// error names the file (and the line, when one is at fault).
    #[test]
    fn coordinate_csv_never_panics_and_errors_name_the_file(
        rows in proptest::collection::vec("[-0-9.,e# a-z\\t]{0,24}", 0..8),
    ) {
        let text = rows.join("\n");
        let result = std::panic::catch_unwind(|| otm_var::cli::inspect::parse_coordinates(&text, "points.csv"));
        prop_assert!(result.is_ok(), "panic on:\n{text}");
        if let Ok(Err(e)) = result {
            let message = e.to_string();
            prop_assert!(message.starts_with("points.csv"), "{message}");
        }
    }
}
