//! The `inspect` research tools through the real binary: output parses and matches the
//! library; bad input is one clear line naming the file and line, never a panic.

use nalgebra::SVector;
use otm_var::kinematics::shape_functions::{evaluate_cold, neighbourhood_radius, LmeSettings};
use std::path::{Path, PathBuf};
use std::process::Command;

fn otm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_otm-var"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-inspect-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn shape_functions_match_the_library_in_2d() {
    let dir = scratch("sf2");
    let mut nodes = String::from("x,y\n");
    let mut coords = Vec::new();
    for j in 0..6 {
        for i in 0..6 {
            nodes.push_str(&format!("{},{}\n", i as f64 * 0.5, j as f64 * 0.5));
            coords.push(SVector::<f64, 2>::new(i as f64 * 0.5, j as f64 * 0.5));
        }
    }
    let points = [SVector::<f64, 2>::new(1.1, 1.3), SVector::<f64, 2>::new(1.26, 0.9)];
    let n = write(&dir, "nodes.csv", &nodes);
    let p = write(&dir, "points.csv", "1.1,1.3\n1.26,0.9\n");
    let out = otm()
        .args(["inspect", "shape-functions", "--nodes"])
        .arg(&n)
        .arg("--points")
        .arg(&p)
        .args(["--spacing", "0.5", "--gamma", "2.5"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("point,node,value,d_dx,d_dy"));
    let settings = LmeSettings { gamma: 2.5, ..LmeSettings::default() };
    let mut rows = 0;
    let mut sums = [0.0; 2];
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let (pt, node): (usize, usize) = (f[0].parse().unwrap(), f[1].parse().unwrap());
        let (v, dx, dy): (f64, f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap(), f[4].parse().unwrap());
        let x = points[pt];
        let near: Vec<usize> =
            (0..coords.len()).filter(|&a| (coords[a] - x).norm() <= neighbourhood_radius(0.5, 2.5, 1e-6)).collect();
        let local: Vec<_> = near.iter().map(|&a| coords[a]).collect();
        let (values, grads, _) = evaluate_cold(&x, &local, 0.5, &settings).unwrap();
        let k = near.iter().position(|&a| a == node).unwrap();
        assert!((values[k] - v).abs() < 1e-15 && (grads[k][0] - dx).abs() < 1e-12 && (grads[k][1] - dy).abs() < 1e-12);
        sums[pt] += v;
        rows += 1;
    }
    assert!(rows > 10);
    for s in sums {
        assert!((s - 1.0).abs() < 1e-11, "listed values sum to {s}");
    }
}

#[test]
fn shape_functions_in_1d_and_3d_run() {
    let dir = scratch("sf13");
    let n1 = write(&dir, "n1.csv", "0\n1\n2\n3\n");
    let p1 = write(&dir, "p1.csv", "1.5\n");
    let out = otm()
        .args(["inspect", "shape-functions", "--nodes"])
        .arg(&n1)
        .arg("--points")
        .arg(&p1)
        .args(["--spacing", "1"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8(out.stdout).unwrap().starts_with("point,node,value,d_dx\n"));
    let mut cube = String::new();
    for c in 0..8 {
        cube.push_str(&format!("{},{},{}\n", c & 1, (c >> 1) & 1, (c >> 2) & 1));
    }
    let n3 = write(&dir, "n3.csv", &cube);
    let p3 = write(&dir, "p3.csv", "0.5,0.5,0.5\n");
    let out = otm()
        .args(["inspect", "shape-functions", "--nodes"])
        .arg(&n3)
        .arg("--points")
        .arg(&p3)
        .args(["--spacing", "1"])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("point,node,value,d_dx,d_dy,d_dz\n"));
    // Trilinear at the centre: every vertex 1/8.
    for line in text.lines().skip(1) {
        let v: f64 = line.split(',').nth(2).unwrap().parse().unwrap();
        assert!((v - 0.125).abs() < 1e-10);
    }
}

#[test]
fn bad_csv_names_file_and_line() {
    let dir = scratch("badcsv");
    let n = write(&dir, "nodes.csv", "x,y\n0,0\n1,zero\n");
    let p = write(&dir, "points.csv", "0.5,0.5\n");
    let out = otm()
        .args(["inspect", "shape-functions", "--nodes"])
        .arg(&n)
        .arg("--points")
        .arg(&p)
        .args(["--spacing", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "a clear error, not a panic (101)");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("nodes.csv:3") && err.contains("`zero`"), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    let ragged = write(&dir, "ragged.csv", "0,0\n1,1,1\n");
    let out = otm()
        .args(["inspect", "shape-functions", "--nodes"])
        .arg(&ragged)
        .arg("--points")
        .arg(&p)
        .args(["--spacing", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(out.status.code() == Some(1) && err.contains("ragged.csv:2"), "{err}");
}

#[test]
fn discretisation_summary_and_vtk() {
    let dir = scratch("disc");
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/verification/free-spinning-block.toml");
    let out = otm().args(["inspect", "discretisation", case, "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    // 10 x 10 x 10 cells of 1 mm: 1331 nodes, 1000 material points, 1e-6 m^3, 7.8e-3 kg.
    assert!(
        text.contains("body block: nodes 1331, material points 1000, volume 1.000000e-6 m^3, mass 7.800000e-3 kg"),
        "{text}"
    );
    let vtu = std::fs::read(dir.join("block-points.vtu")).unwrap();
    let head = String::from_utf8_lossy(&vtu[..400]);
    assert!(head.contains("NumberOfPoints=\"1000\""), "{head}");
}

#[test]
fn bad_case_is_one_line_naming_file_key_and_line() {
    let dir = scratch("badcase");
    let case =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/cases/verification/free-spinning-block.toml"))
            .unwrap();
    let bad = write(&dir, "bad.toml", &case.replace("spacing = 1e-3", "spacing = -1e-3"));
    let out = otm().args(["check"]).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.toml:") && err.contains("key `bodies[0].spacing`") && err.contains("must be positive"),
        "{err}"
    );
}

#[test]
fn material_paths_print_the_contract_csv() {
    let case = concat!(env!("CARGO_MANIFEST_DIR"), "/cases/materials/campaign-materials.toml");
    let out = otm()
        .args([
            "inspect",
            "material",
            case,
            "--material",
            "al6061-t6",
            "--path",
            "uniaxial",
            "--strain-rate",
            "1000",
            "--to",
            "0.3",
            "--increments",
            "300",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("strain,stress,plastic_strain,temperature,stored_energy,dissipated_energy"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 301);
    let last = &rows[300];
    // Isothermal: the temperature is held; the flow stress is of the order of the yield stress.
    assert_eq!(last[3], 298.0);
    assert!(last[1] > 276e6 && last[1] < 600e6, "flow stress {}", last[1]);
    assert!(last[5] > 0.0, "plastic work dissipated");
    let out = otm()
        .args([
            "inspect",
            "material",
            case,
            "--material",
            "steal",
            "--path",
            "shear",
            "--strain-rate",
            "1",
            "--to",
            "1",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr).unwrap().contains("no material `steal`"));
}

/// A first row of `nan` is data (refused as not finite), not a header, and a spacing whose
/// square overflows is refused; whatever is printed is finite. Before, `nan,nan` was skipped
/// as a header and `--spacing 1e155` printed NaN derivatives with exit 0.
#[test]
fn non_finite_coordinates_and_absurd_spacings_are_refused() {
    let dir = scratch("nonfinite");
    let nodes = write(&dir, "nodes.csv", "0,0\n1,0\n0,1\n1,1\n");
    let points = write(&dir, "points.csv", "0.5,0.5\n");
    let run = |nodes: &Path, points: &Path, spacing: &str| {
        otm()
            .args(["inspect", "shape-functions", "--nodes"])
            .arg(nodes)
            .arg("--points")
            .arg(points)
            .args(["--spacing", spacing])
            .output()
            .unwrap()
    };
    for first in ["nan,nan", "inf,0", "NaN,1"] {
        let bad = write(&dir, "first.csv", &format!("{first}\n1,0\n0,1\n1,1\n"));
        let out = run(&bad, &points, "1");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(
            out.status.code() == Some(1) && err.contains("first.csv:1") && err.contains("not a finite number"),
            "{first}: {err}"
        );
    }
    let out = run(&nodes, &points, "1e155");
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(out.status.code() == Some(1) && err.contains("--spacing"), "{err}");
    for spacing in ["1e100", "1e-100", "1e-160", "1e30"] {
        let out = run(&nodes, &points, spacing);
        let text = String::from_utf8(out.stdout).unwrap();
        assert!(out.status.code() != Some(101), "panic at --spacing {spacing}");
        if out.status.success() {
            assert!(!text.to_lowercase().contains("nan") && !text.contains("inf"), "--spacing {spacing}:\n{text}");
        }
    }
}
