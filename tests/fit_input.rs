//! `otm-var fit recht-ipson` on tables that cannot be fitted: an error that names the file
//! (and the row) and says why, exit status 1, and no table or figure written; a table that
//! can be fitted still recovers its Recht-Ipson curve.

use std::path::PathBuf;

const HEADER: &str = "thickness_mm,impact_speed,residual_velocity,perforated,perforation_area,plug_mass,projectile_mass,peak_temperature,nodes,material_points,wall_time,kept_going_failures,status,directory";

fn row(speed: f64, residual: f64) -> String {
    format!("1.27,{speed},{residual},{},5e-5,5e-5,3.324e-3,700,3175,2166,10,0,completed,V{speed}", residual > 0.0)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-var-fit-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Run the fit on `text`; returns (success, stderr, stdout, files written beside the table).
fn fit(name: &str, text: &str) -> (bool, String, String, Vec<String>) {
    let dir = scratch(name);
    let csv = dir.join("sweep.csv");
    std::fs::write(&csv, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_otm-var"))
        .args(["fit", "recht-ipson"])
        .arg(&csv)
        .output()
        .unwrap();
    let mut written: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n != "sweep.csv")
        .collect();
    written.sort();
    let result = (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        written,
    );
    std::fs::remove_dir_all(&dir).unwrap();
    result
}

fn refused(name: &str, text: &str, reason: &str) {
    let (ok, stderr, _, written) = fit(name, text);
    assert!(!ok, "{name}: the fit succeeded");
    assert!(stderr.contains("sweep.csv") && stderr.contains(reason), "{name}: {stderr}");
    assert!(written.is_empty(), "{name}: wrote {written:?}");
}

#[test]
fn tables_that_cannot_be_fitted_are_refused_by_name() {
    refused("empty", "", "no runs to fit");
    refused("header-only", &format!("{HEADER}\n"), "no runs to fit");
    let nan = [
        row(150.0, 50.0),
        "1.27,NaN,100,true,5e-5,5e-5,3.324e-3,700,3175,2166,10,0,completed,V".into(),
        row(400.0, 360.0),
    ];
    refused("nan", &format!("{HEADER}\n{}\n", nan.join("\n")), "row 3");
    let one_speed = [row(300.0, 250.0), row(300.0, 251.0), row(300.0, 249.0)];
    refused("one-speed", &format!("{HEADER}\n{}\n", one_speed.join("\n")), "two speeds at least");
    let two_speeds = [row(100.0, 0.0), row(300.0, 250.0), row(400.0, 360.0), row(300.0, 250.5)];
    let (ok, _, _, _) = fit("control", &format!("{HEADER}\n{}\n", two_speeds.join("\n")));
    assert!(ok, "the control (three speeds, two perforating) is fitted");
}

/// The limit of the exact Recht-Ipson curve the tests' rows lie on.
const CURVE_LIMIT: f64 = 140.0;

/// 1.27 mm rows at `speeds` on an exact Recht-Ipson curve (a = 0.95, p = 2.5, v_bl = 140 m/s).
fn curve_rows(speeds: &[f64]) -> Vec<String> {
    let (a, p) = (0.95f64, 2.5f64);
    let v_r = |v: f64| if v > CURVE_LIMIT { a * (v.powf(p) - CURVE_LIMIT.powf(p)).powf(1.0 / p) } else { 0.0 };
    speeds.iter().map(|&v| row(v, v_r(v))).collect()
}

/// The fit's line for the 1.27 mm plate, and the limit it gives.
fn fitted_limit(stdout: &str) -> (&str, f64) {
    let line = stdout.lines().find(|l| l.starts_with("thickness 1.27 mm")).unwrap();
    (line, line.split("v_bl = ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap())
}

/// Rows on an exact Recht-Ipson curve (a = 0.95, p = 2.5, v_bl = 140 m/s) give its limit back.
#[test]
fn a_table_on_a_recht_ipson_curve_gives_its_limit() {
    let rows = curve_rows(&[100.0, 130.0, 150.0, 200.0, 250.0, 300.0, 400.0]);
    let (ok, stderr, stdout, written) = fit("curve", &format!("{HEADER}\n{}\n", rows.join("\n")));
    assert!(ok, "{stderr}");
    assert!(written.iter().any(|w| w == "sweep-recht-ipson.toml"), "{written:?}");
    let (line, fitted) = fitted_limit(&stdout);
    assert!((fitted - CURVE_LIMIT).abs() < 1.0, "{line}");
}

/// A partial campaign: the thickness with perforating runs at two speeds is fitted, the one
/// without (every run stopped so far) is named as not fitted and left out of the table.
#[test]
fn a_thickness_that_cannot_be_fitted_yet_is_left_out_by_name() {
    let mut rows = curve_rows(&[100.0, 150.0, 200.0, 300.0, 400.0]);
    rows.extend([100.0, 150.0].iter().map(|&v| row(v, 0.0).replacen("1.27,", "1.6,", 1)));
    let (ok, stderr, stdout, written) = fit("partial", &format!("{HEADER}\n{}\n", rows.join("\n")));
    assert!(ok, "{stderr}");
    assert!(stdout.contains("thickness 1.6 mm: not fitted") && stdout.contains("two speeds at least"), "{stdout}");
    let (line, fitted) = fitted_limit(&stdout);
    assert!((fitted - CURVE_LIMIT).abs() < 1.0, "{line}");
    assert!(written.iter().any(|w| w == "sweep-recht-ipson.toml"), "{written:?}");
}
