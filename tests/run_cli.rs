//! `otm-var run` end to end through the binary: the output contract of CASE_FORMAT.md
//! (history, bodies, VTK frames read back with an XML parser, summary), overrides, clear
//! errors, and a clean end on Ctrl-C.

use quick_xml::events::Event;
use quick_xml::Reader;
use std::path::{Path, PathBuf};
use std::process::Command;

fn otm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_otm-var"))
}

fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification").join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A parsed `.vtu`: point count and, per named array, its components and decoded values.
struct Vtu {
    points: usize,
    arrays: Vec<(String, usize, Vec<f64>)>,
}

fn read_vtu(path: &Path) -> Vtu {
    let bytes = std::fs::read(path).unwrap();
    let marker = b"<AppendedData encoding=\"raw\">";
    let start = bytes.windows(marker.len()).position(|w| w == marker).expect("appended data") + marker.len();
    let underscore = start + bytes[start..].iter().position(|&b| b == b'_').unwrap() + 1;
    let xml = std::str::from_utf8(&bytes[..start]).unwrap().to_string() + "</AppendedData></VTKFile>";
    let mut reader = Reader::from_str(&xml);
    let mut points = 0;
    let mut arrays = Vec::new();
    loop {
        match reader.read_event().unwrap() {
            Event::Eof => break,
            Event::Start(e) | Event::Empty(e) => {
                let attr = |name: &str| {
                    e.attributes()
                        .flatten()
                        .find(|a| a.key.as_ref() == name.as_bytes())
                        .map(|a| String::from_utf8(a.value.to_vec()).unwrap())
                };
                match e.name().as_ref() {
                    b"Piece" => points = attr("NumberOfPoints").unwrap().parse().unwrap(),
                    b"DataArray" => {
                        let kind = attr("type").unwrap();
                        let offset: usize = attr("offset").unwrap().parse().unwrap();
                        let components: usize = attr("NumberOfComponents").unwrap().parse().unwrap();
                        let at = underscore + offset;
                        let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
                        let data = &bytes[at + 8..at + 8 + len];
                        let values: Vec<f64> = match kind.as_str() {
                            "Float64" => data.chunks(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect(),
                            "Int32" => {
                                data.chunks(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as f64).collect()
                            }
                            "Int64" => {
                                data.chunks(8).map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64).collect()
                            }
                            "UInt8" => data.iter().map(|&b| b as f64).collect(),
                            other => panic!("unexpected type {other}"),
                        };
                        arrays.push((attr("Name").unwrap_or_else(|| "Points".into()), components, values));
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    }
    Vtu { points, arrays }
}

#[test]
fn run_writes_the_output_contract() {
    let out = scratch("contract");
    let status = otm()
        .arg("run")
        .arg(case("free-spinning-block.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--set", "run.end_time=4e-6", "--set", "run.output_interval=1e-6"])
        .status()
        .unwrap();
    assert!(status.success());
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let header = history.lines().next().unwrap();
    for column in "step,time,dt,kinetic_energy,internal_energy,dissipated_energy,external_work,total_energy,momentum_x,momentum_y,momentum_z,angular_momentum_x,angular_momentum_y,angular_momentum_z,newton_iterations,energy_defect".split(',') {
        assert!(header.split(',').any(|c| c == column), "history.csv lacks {column}");
    }
    let rows: Vec<&str> = history.lines().skip(1).collect();
    let last_time: f64 = rows.last().unwrap().split(',').nth(1).unwrap().parse().unwrap();
    assert!((last_time - 4e-6).abs() < 1e-15, "ends on the end time");
    // One row per step, steps consecutive from 0.
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.split(',').next().unwrap(), i.to_string());
    }
    let bodies = std::fs::read_to_string(out.join("bodies.csv")).unwrap();
    // The contract's columns first (ours, the supports' reaction, after them).
    assert!(bodies.starts_with("time,body,mass,com_x,com_y,com_z,velocity_x,velocity_y,velocity_z,failed_points,"));
    // Frames at 0, 1, 2, 3, 4 us: five rows for the one body, five pairs of .vtu.
    assert_eq!(bodies.lines().count(), 6);
    let pvd = std::fs::read_to_string(out.join("run.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 10);
    let points = read_vtu(&out.join("vtk/points_000004.vtu"));
    assert_eq!(points.points, 1000);
    let names: Vec<&str> = points.arrays.iter().map(|a| a.0.as_str()).collect();
    for field in ["velocity", "stress", "body", "Points", "connectivity", "offsets", "types"] {
        assert!(names.contains(&field), "points.vtu lacks {field}: {names:?}");
    }
    for (name, components, values) in &points.arrays {
        let expected = match name.as_str() {
            "connectivity" | "offsets" | "types" => 1000,
            _ => 1000 * components,
        };
        assert_eq!(values.len(), expected, "array {name}");
        assert!(values.iter().all(|v| v.is_finite()));
    }
    let velocity = &points.arrays.iter().find(|a| a.0 == "velocity").unwrap().2;
    let mean_vx = velocity.chunks(3).map(|v| v[0]).sum::<f64>() / 1000.0;
    assert!((mean_vx - 10.0).abs() < 0.5, "the block flies at 10 m/s, got {mean_vx}");
    let nodes = read_vtu(&out.join("vtk/nodes_000004.vtu"));
    assert_eq!(nodes.points, 1331);
    let summary: toml::Table = std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap();
    for key in [
        "wall_time",
        "steps",
        "material_points",
        "nodes",
        "material_point_steps_per_second",
        "final_time",
        "relative_energy_error",
        "relative_momentum_error",
    ] {
        assert!(summary.contains_key(key), "summary lacks {key}");
    }
    assert_eq!(summary["material_points"].as_integer(), Some(1000));
    let block = summary["bodies"]["block"].as_table().unwrap();
    assert!((block["mass"].as_float().unwrap() - 7.8e-3).abs() < 1e-12);
    assert_eq!(block["velocity"].as_array().unwrap().len(), 3);
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

/// An absurd variational step (the whole run in one, a bar hit at 500 m/s) with the direct
/// solver: Newton fails, the step is cut ten times, then the run stops with a clear message
/// and a final frame. (Conjugate gradients, the default, get through this one by cutting.)
#[test]
fn variational_mode_stops_clearly_when_newton_cannot_converge() {
    let dir = scratch("variational-absurd");
    let out = otm()
        .arg("run")
        .arg(case("elastic-vibration.toml"))
        .args(["--mode", "variational", "--quiet", "--set", "solver.time_step=\"fixed\"", "--set", "solver.dt=1.0"])
        .args(["--set", "bodies.bar.velocity=[500.0,0.0,0.0]", "--set", "solver.linear_solver=\"direct\"", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("numerical failure at step") && err.contains("does not converge even cut 10 times"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let summary: toml::Table = std::fs::read_to_string(dir.join("summary.toml")).unwrap().parse().unwrap();
    assert!(summary["status"].as_str().unwrap().starts_with("failed"));
    let pvd = std::fs::read_to_string(dir.join("run.pvd")).unwrap();
    assert!(pvd.matches("<DataSet").count() >= 4, "initial and final frames");
}

#[test]
fn bad_override_is_a_clear_error() {
    let out = otm()
        .arg("run")
        .arg(case("free-spinning-block.toml"))
        .args(["--set", "bodies.plate.spacing=1e-3", "--quiet"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("no entry `plate` in `bodies`"), "{err}");
}

#[test]
fn ctrl_c_ends_the_run_cleanly() {
    let out = scratch("sigint");
    let mut child = otm()
        .arg("run")
        .arg(case("elastic-vibration.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--set", "run.end_time=1.0", "--set", "run.output_interval=1.0"])
        .spawn()
        .unwrap();
    // Wait until the run is under way (its first frame exists), then interrupt it.
    let started = std::time::Instant::now();
    while !out.join("run.pvd").exists() {
        assert!(started.elapsed().as_secs() < 60, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "interrupted runs exit non-zero");
    let summary: toml::Table = std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap();
    assert_eq!(summary["status"].as_str(), Some("interrupted"));
    let final_time = summary["final_time"].as_float().unwrap();
    assert!(final_time > 0.0 && final_time < 1.0);
    // The last frame is the interrupted state.
    let pvd = std::fs::read_to_string(out.join("run.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 4, "initial and final frames, points and nodes");
}

#[test]
fn histories_are_bit_identical_for_one_and_two_threads() {
    let mut histories = Vec::new();
    for threads in ["1", "2"] {
        let out = scratch(&format!("threads{threads}"));
        let status = otm()
            .arg("run")
            .arg(case("colliding-blocks.toml"))
            .arg("--out")
            .arg(&out)
            .args(["--quiet", "--threads", threads, "--set", "run.end_time=1e-6"])
            .status()
            .unwrap();
        assert!(status.success());
        histories.push((
            std::fs::read(out.join("history.csv")).unwrap(),
            std::fs::read(out.join("vtk/points_000001.vtu")).unwrap(),
        ));
    }
    assert!(histories[0].0 == histories[1].0, "history.csv differs between 1 and 2 threads");
    assert!(histories[0].1 == histories[1].1, "the last frame differs between 1 and 2 threads");
}

/// The `[energy]` budget of summary.toml closes: the initial energy and the external work equal
/// the final kinetic and stored energy, every booked term and the unbooked remainder (to
/// round-off); the budget's columns end history.csv with the same final values; and `otm-var
/// plot` draws the stacked budget (docs/CHOICES.md, "Energy budget").
#[test]
fn the_energy_budget_closes_and_is_plotted() {
    let out = scratch("budget");
    let status = otm()
        .arg("run")
        .arg(case("colliding-blocks.toml"))
        .arg("--out")
        .arg(&out)
        .args(["--quiet", "--set", "run.end_time=2e-6"])
        .status()
        .unwrap();
    assert!(status.success());
    let summary: toml::Table = std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap();
    let energy = summary["energy"].as_table().expect("an [energy] table");
    let term = |name: &str| energy[name].as_float().unwrap_or_else(|| panic!("[energy] lacks {name}"));
    let booked = ["kinetic", "internal", "plastic_work", "erosion", "heating", "contact", "transfer", "mass_scaling"];
    let end: f64 = booked.iter().map(|n| term(n)).sum();
    let supplied = term("initial") + term("external_work") + term("unbooked");
    assert!((end - supplied).abs() <= 1e-12 * term("initial"), "the budget does not close: {end} vs {supplied}");
    assert!(term("contact") > 0.0, "the blocks seize: contact loss {}", term("contact"));
    assert!(term("unbooked").abs() <= term("largest_unbooked"));
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let header: Vec<&str> = history.lines().next().unwrap().split(',').collect();
    let last: Vec<f64> = history.lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    for (column, name) in [
        ("plastic_work", "plastic_work"),
        ("erosion_energy", "erosion"),
        ("heating_energy", "heating"),
        ("contact_energy", "contact"),
        ("transfer_energy", "transfer"),
        ("mass_scaling_energy", "mass_scaling"),
        ("wall_work", "wall_work"),
    ] {
        let i = header.iter().position(|h| *h == column).unwrap_or_else(|| panic!("history.csv lacks {column}"));
        assert_eq!(last[i], term(name), "{column}");
    }
    let plot = otm().arg("plot").arg(&out).output().unwrap();
    assert!(plot.status.success(), "{}", String::from_utf8_lossy(&plot.stderr));
    assert!(out.join("energy-budget.png").exists() && out.join("energy-budget.svg").exists());
    std::fs::remove_dir_all(&out).unwrap();
}
