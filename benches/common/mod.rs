//! The elastic test block the benchmarks share.

use otm_var::case::LoadedCase;
use std::path::PathBuf;

/// A steel-like elastic cube of `side_cells` 1 mm cells, translating and spinning, with the
/// given `[run]` and `[solver]` lines added.
pub fn block_case(side_cells: usize, run: &str, solver: &str) -> LoadedCase {
    let side = side_cells as f64 * 1e-3;
    let text = format!(
        r#"
[run]
name = "bench-block"
end_time = 1.0
output_interval = 1.0
{run}
[solver]
{solver}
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
