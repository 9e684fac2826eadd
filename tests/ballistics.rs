//! Ballistic measures (METHOD.md section 7) on constructed states, and the outcome of coarse
//! runs of the campaign's cases.

use nalgebra::Vector3;
use otm_var::ballistics::measures::{
    axial_velocity, fragments, hole, plug_mass, BallisticMonitor, Fragments, ImpactGeometry, Verdict,
};
use otm_var::case::{LoadedCase, Override};
use otm_var::simulation::Simulation;
use otm_var::state::MaterialPoints;
use std::f64::consts::PI;
use std::path::Path;

fn ballistic_case(name: &str, level: &str, overrides: &[&str]) -> LoadedCase {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics").join(name);
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::load(&path, Some(level), &overrides).unwrap()
}

fn open_area(points: &MaterialPoints, plate: std::ops::Range<usize>, f: &Fragments, g: &ImpactGeometry) -> f64 {
    hole(points, plate, f, g).open_area()
}

/// The radial distance of a plate point from the impact axis, in the reference configuration.
fn radial(sim: &Simulation, g: &ImpactGeometry, p: usize) -> f64 {
    let r = sim.points.reference_position[p] - g.impact_point;
    (r - g.axis * r.dot(&g.axis)).norm()
}

/// A hole of radius `a` made by failing every plate point within `a` of the axis: the measured
/// area is pi a^2 within 2%, for the quarter model (reported for the whole plate) and the
/// full one.
#[test]
fn a_circular_hole_has_its_area() {
    for (case, spacing, a) in [("quarter-1.27mm.toml", 0.25e-3, 4.0e-3), ("full-1.27mm.toml", 0.3e-3, 4.5e-3)] {
        let set = format!("bodies.plate.spacing={spacing}");
        let mut sim = Simulation::new(&ballistic_case(case, "coarse", &[&set])).unwrap();
        let g = ImpactGeometry::of(&sim).unwrap();
        let plate = sim.bodies[g.plate].points.clone();
        for p in plate.clone() {
            if radial(&sim, &g, p) < a {
                sim.points.failed[p] = true;
            }
        }
        let f = fragments(&sim.points, plate.clone());
        let area = open_area(&sim.points, plate, &f, &g);
        let exact = PI * a * a;
        let error = (area - exact) / exact;
        eprintln!("{case}: hole area {area:.6e} m^2 vs pi a^2 = {exact:.6e} ({:+.3}%)", 100.0 * error);
        assert!(
            error.abs() < 0.02,
            "{case}: hole area {area:.6e} m^2 vs pi a^2 = {exact:.6e} ({:+.2}%)",
            100.0 * error
        );
    }
}

/// The gauge pin sees the round hole, not the cracks that run from it: a hole of radius `a`
/// with two radial slits of failed points out to `2a` (one or two cells wide, along the x and
/// y axes: in the quarter model on its symmetry planes, mirrored) has an open area well above
/// pi a^2, and the largest circle through it is that of the hole: the hole's edge is the
/// staircase of the surviving cells, whose corners reach in to `a - h / sqrt(2)` at 45
/// degrees, so the pin's radius lies between that (less 1.5 raster cells of a quarter spacing)
/// and `a`. Measured: 2.82 mm for a = 3 mm, h = 0.25 mm (quarter model).
#[test]
fn the_gauge_pin_passes_through_the_hole_and_not_its_cracks() {
    for (case, spacing, a) in [("quarter-1.27mm.toml", 0.25e-3, 3.0e-3), ("full-1.27mm.toml", 0.3e-3, 3.0e-3)] {
        let set = format!("bodies.plate.spacing={spacing}");
        let mut sim = Simulation::new(&ballistic_case(case, "coarse", &[&set])).unwrap();
        let g = ImpactGeometry::of(&sim).unwrap();
        let plate = sim.bodies[g.plate].points.clone();
        for p in plate.clone() {
            let r = sim.points.reference_position[p] - g.impact_point;
            let on_slit = (r.x.abs() < 0.6 * spacing || r.y.abs() < 0.6 * spacing) && radial(&sim, &g, p) < 2.0 * a;
            if radial(&sim, &g, p) < a || on_slit {
                sim.points.failed[p] = true;
            }
        }
        let f = fragments(&sim.points, plate.clone());
        let hole = hole(&sim.points, plate, &f, &g);
        let (pin, open, exact) = (hole.gauge_pin_area(), hole.open_area(), PI * a * a);
        let radius = (pin / PI).sqrt();
        eprintln!("{case}: gauge pin radius {radius:.4e} m, open {open:.4e} m^2, pi a^2 = {exact:.4e}");
        let inscribed = a - spacing / 2f64.sqrt() - 1.5 * spacing / 4.0;
        assert!(radius <= a && radius >= inscribed, "{case}: gauge pin radius {radius:.4e} m, hole {a:.4e} m");
        assert!(open > 1.1 * exact, "{case}: the slits open {open:.4e} m^2 beyond pi a^2 {exact:.4e}");
    }
}

/// A plug cut free by a ring of failed points and pushed beyond the rear face is measured with
/// exactly its mass (times four in the quarter model); the intact plate has no hole.
#[test]
fn a_detached_plug_has_its_mass_and_an_intact_plate_no_hole() {
    let mut sim = Simulation::new(&ballistic_case("quarter-1.27mm.toml", "coarse", &[])).unwrap();
    let g = ImpactGeometry::of(&sim).unwrap();
    let plate = sim.bodies[g.plate].points.clone();
    let f = fragments(&sim.points, plate.clone());
    assert_eq!(f.mass.len(), 1, "the intact plate is one piece");
    assert_eq!(open_area(&sim.points, plate.clone(), &f, &g), 0.0);
    assert_eq!(plug_mass(&sim.points, plate.clone(), &f, &g.axis, g.rear_face), 0.0);
    let (a, ring) = (3.0e-3, 1.0e-3);
    let mut expected = 0.0;
    for p in plate.clone() {
        let r = radial(&sim, &g, p);
        if r < a {
            expected += sim.points.mass[p];
            sim.points.position[p] += g.axis * 2e-3;
        } else if r < a + ring {
            sim.points.failed[p] = true;
        }
    }
    let f = fragments(&sim.points, plate.clone());
    assert_eq!(f.mass.len(), 2, "plate and plug");
    let measured = g.symmetry_factor * plug_mass(&sim.points, plate.clone(), &f, &g.axis, g.rear_face);
    assert_eq!(g.symmetry_factor, 4.0);
    assert!((measured - 4.0 * expected).abs() <= 1e-14 * measured, "plug {measured} kg vs {} kg", 4.0 * expected);
    // The hole is the failed ring and the plug's place: pi (a + ring)^2 within 5% (one ring of
    // 0.45 mm cells on a 4 mm radius).
    let area = open_area(&sim.points, plate, &f, &g);
    let exact = PI * (a + ring).powi(2);
    assert!(((area - exact) / exact).abs() < 0.05, "hole {area:.4e} vs {exact:.4e}");
}

/// A projectile moving freely (far above the plate) keeps, and is measured with, its velocity.
#[test]
fn a_free_projectile_gives_its_velocity() {
    let loaded = ballistic_case(
        "quarter-1.27mm.toml",
        "coarse",
        &["bodies.projectile.geometry.center=[0.0, 0.0, 0.02]", "bodies.projectile.velocity=[0,0,-250]"],
    );
    let mut sim = Simulation::new(&loaded).unwrap();
    let g = ImpactGeometry::of(&sim).unwrap();
    assert!((g.axis - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    for _ in 0..20 {
        sim.advance().unwrap();
    }
    let v = axial_velocity(&sim.points, sim.bodies[g.projectile].points.clone(), &g.axis);
    assert!((v - 250.0).abs() < 1e-9 * 250.0, "free projectile at {v} m/s");
}

/// The plate pulled into a cone 30 mm deep about the axis (links stretched 1.8x, so it stays
/// one piece) with the projectile resting on its tip, 26 mm past the rear face: the plate
/// material near the projectile is a strand of the main piece far behind the plate, which
/// does not hold it, nor does a projectile node without mass left on the plate; the
/// projectile has left the plate.
#[test]
fn a_strand_of_plate_far_behind_it_does_not_hold_the_projectile() {
    let mut sim = Simulation::new(&ballistic_case("quarter-1.27mm.toml", "coarse", &[])).unwrap();
    let g = ImpactGeometry::of(&sim).unwrap();
    // The monitor takes the plate's rear face at the start, as in a run.
    let mut monitor = BallisticMonitor::new(&sim, 0.0).unwrap();
    let (depth, cone_radius) = (30e-3, 20e-3);
    let pull = |x: Vector3<f64>, reference: Vector3<f64>| {
        let r = reference - g.impact_point;
        let radial = (r - g.axis * r.dot(&g.axis)).norm();
        x + g.axis * depth * (1.0 - radial / cone_radius).max(0.0)
    };
    for p in sim.bodies[g.plate].points.clone() {
        sim.points.position[p] = pull(sim.points.position[p], sim.points.reference_position[p]);
    }
    for a in sim.bodies[g.plate].nodes.clone() {
        sim.nodes.position[a] = pull(sim.nodes.position[a], sim.nodes.position[a]);
    }
    for p in sim.bodies[g.projectile].points.clone() {
        sim.points.position[p] += g.axis * depth;
    }
    for a in sim.bodies[g.projectile].nodes.clone() {
        sim.nodes.position[a] += g.axis * depth;
    }
    // The setup: the tip is main-piece material touching the projectile.
    let plate = sim.bodies[g.plate].points.clone();
    let f = fragments(&sim.points, plate.clone());
    let touching = plate.clone().filter(|&p| f.piece[p - plate.start] == Some(f.main)).any(|p| {
        sim.bodies[g.projectile]
            .points
            .clone()
            .any(|q| (sim.points.position[p] - sim.points.position[q]).norm() <= g.contact_distance)
    });
    assert!(touching, "the cone's tip must touch the projectile and belong to the plate's main piece");
    // A projectile node that no projectile point uses stays behind on the plate (plate points
    // may still give it mass through contact): no contact.
    let (stray, other) = (sim.bodies[g.projectile].nodes.start, sim.bodies[g.projectile].nodes.end - 1);
    let on_plate =
        plate.clone().find(|&p| f.piece[p - plate.start] == Some(f.main) && radial(&sim, &g, p) > 15e-3).unwrap();
    // Make it unused: the neighbourhoods of the projectile's points drop it.
    for p in sim.bodies[g.projectile].points.clone() {
        let pairs = sim.shape.neighbourhoods.pairs(p);
        for k in pairs {
            if sim.shape.neighbourhoods.pair_node[k] == stray as u32 {
                sim.shape.neighbourhoods.pair_node[k] = other as u32;
            }
        }
    }
    sim.nodes.position[stray] = sim.points.position[on_plate];
    sim.time += otm_var::ballistics::measures::CHECK_INTERVAL;
    monitor.observe(&sim);
    assert!(matches!(monitor.verdict, Verdict::Exiting(_)), "verdict {:?}", monitor.verdict);
}

fn otm() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_otm-var"))
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-var-ballistics-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Run a ballistic case at the coarse level with `--keep-going` (as the campaign does) and
/// return its `[ballistics]` table; at most `max_kept_going` points may be eroded that way.
fn ballistic_run(case: &str, speed: f64, name: &str, max_kept_going: i64) -> toml::Table {
    let out = scratch(name);
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics").join(case);
    let r = otm()
        .arg("run")
        .arg(&case)
        .args([
            "--level",
            "coarse",
            "--quiet",
            "--keep-going",
            "--set",
            &format!("bodies.projectile.velocity=[0,0,{}]", -speed),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{name}: {}", String::from_utf8_lossy(&r.stderr));
    let summary: toml::Table = std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap();
    std::fs::remove_dir_all(&out).unwrap();
    let kept_going = summary["kept_going_failures"].as_integer().unwrap();
    assert!(kept_going <= max_kept_going, "{name}: {kept_going} points failed by --keep-going");
    summary["ballistics"].as_table().unwrap().clone()
}

/// Points the whole plate at 400 m/s may lose to `--keep-going` (plate points left outside the
/// hull of their nodes in the fragmenting plate even with their previous nodes added: two from
/// 25.8 us). The quarter model loses none (three, from 25.5 us, before a point's previous
/// nodes joined a neighbourhood that no longer enclosed it). Issue #16 wants none anywhere.
const MAX_KEPT_GOING: i64 = 2;

/// The coarse quarter model of the 1.27 mm plate: the sphere perforates at 400 m/s (leaving
/// with a positive residual velocity below its impact speed) and is stopped at 60 m/s; the
/// whole plate at 400 m/s leaves it within 3% of the quarter's residual velocity (measured
/// 347.25 against 347.22 m/s). No unfailed plate point is seen at or above aluminium's
/// melting temperature (853 K): a point that reaches it fails (measured peaks 851.7 K at
/// 400 m/s, quarter and whole, and 323.5 K at 60 m/s).
#[test]
fn coarse_models_perforate_at_400_alike_and_stop_at_60() {
    let fast = ballistic_run("quarter-1.27mm.toml", 400.0, "v400", 0);
    assert_eq!(fast["perforated"].as_bool(), Some(true), "{fast:?}");
    let v_r = fast["residual_velocity"].as_float().unwrap();
    assert!(v_r > 0.0 && v_r < 400.0, "residual velocity {v_r}");
    assert!(fast["perforation_area"].as_float().unwrap() > 0.0);
    let slow = ballistic_run("quarter-1.27mm.toml", 60.0, "v60", 0);
    assert_eq!(slow["perforated"].as_bool(), Some(false), "{slow:?}");
    assert_eq!(slow["residual_velocity"].as_float(), Some(0.0));
    assert_eq!(slow["outcome"].as_str(), Some("stopped"));
    let whole = ballistic_run("full-1.27mm.toml", 400.0, "full-v400", MAX_KEPT_GOING);
    let v_whole = whole["residual_velocity"].as_float().unwrap();
    let difference = (v_whole - v_r).abs() / v_r;
    println!("residual velocity at 400 m/s: quarter {v_r:.2} m/s, full {v_whole:.2} m/s ({:.2}%)", 100.0 * difference);
    assert!(difference < 0.03, "quarter {v_r} m/s vs full {v_whole} m/s");
    for (name, b) in [("quarter at 400 m/s", &fast), ("quarter at 60 m/s", &slow), ("whole at 400 m/s", &whole)] {
        let peak = b["peak_temperature"].as_float().unwrap();
        println!("{name}: peak temperature of unfailed plate points {peak:.1} K");
        assert!(peak > 298.0 && peak < 853.0, "{name}: peak temperature {peak} K against Tm = 853 K");
    }
}

/// `--finished-only` runs nothing: the table and figures of the finished runs (an interrupted
/// campaign's partial report), the unfinished ones named and left out.
#[test]
fn a_sweep_with_finished_only_reports_the_finished_runs_and_runs_nothing() {
    let out = scratch("sweep-finished-only");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let sweep = |speeds: &str, extra: &[&str]| {
        otm()
            .arg("sweep")
            .arg(&case)
            .args(["--level", "coarse", "--speeds", speeds, "--set", "run.end_time=1e-6", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let nothing = sweep("300", &["--finished-only"]);
    assert!(!nothing.status.success(), "nothing finished yet: an error");
    assert!(String::from_utf8_lossy(&nothing.stderr).contains("no finished run to report"));
    let first = sweep("300", &[]);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let partial = sweep("150,300", &["--finished-only"]);
    let log = String::from_utf8_lossy(&partial.stderr);
    assert!(partial.status.success(), "{log}");
    assert!(log.contains("V150: not finished, left out (--finished-only)"), "{log}");
    assert!(!log.contains("running"), "{log}");
    assert!(!out.join("quarter-0.8mm/V150").exists(), "nothing is run");
    let table = otm_var::ballistics::campaign::read_records(&out.join("sweep.csv")).unwrap();
    assert_eq!(table.iter().map(|r| r.impact_speed).collect::<Vec<_>>(), [300.0]);
}

/// A sweep writes a CSV of its runs and, run again, redoes none of them.
#[test]
fn a_sweep_resumes_without_redoing_finished_runs() {
    let out = scratch("sweep");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    // `otm-var sweep` of this plate at the coarse level with these extra arguments.
    let sweep_with = |extra: &[&std::ffi::OsStr]| {
        otm()
            .arg("sweep")
            .arg(&case)
            .args(["--level", "coarse", "--jobs", "2", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let os = |s: &'static str| std::ffi::OsStr::new(s);
    let sweep = || sweep_with(&[os("--speeds"), os("150,300"), os("--set"), os("run.end_time=1e-6")]);
    let first = sweep();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let runs = [out.join("quarter-0.8mm/V150"), out.join("quarter-0.8mm/V300")];
    let stamps: Vec<_> =
        runs.iter().map(|d| std::fs::metadata(d.join("summary.toml")).unwrap().modified().unwrap()).collect();
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "header and two runs: {csv}");
    assert!(out.join("residual-velocity.png").exists() && out.join("residual-velocity.svg").exists());
    assert!(runs[0].join("energy.png").exists() && runs[0].join("projectile-velocity.svg").exists());
    assert!(runs[0].join("energy-budget.png").exists() && runs[0].join("energy-budget.svg").exists());
    let second = sweep();
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    let log = String::from_utf8_lossy(&second.stderr);
    assert_eq!(log.matches("not redone").count(), 2, "{log}");
    assert!(!log.contains("running"), "{log}");
    let again: Vec<_> =
        runs.iter().map(|d| std::fs::metadata(d.join("summary.toml")).unwrap().modified().unwrap()).collect();
    assert_eq!(stamps, again, "finished runs are not rewritten");
    assert_eq!(std::fs::read_to_string(out.join("sweep.csv")).unwrap(), csv, "the same table");
    // Undecided at 1 us, the run at 150 m/s is run again when the end time grows to 2 us; four
    // speeds above a limit of 142.5 m/s join it (150 m/s once: 142.5 + 7.5), and the fastest
    // that did not perforate (140 m/s).
    let limits = out.join("limits.csv");
    std::fs::write(&limits, "thickness_mm,ballistic_limit,not_perforating,perforating,runs\n0.8,142.5,140,145,8\n")
        .unwrap();
    let longer_with_limits = || {
        sweep_with(&[
            os("--speeds"),
            os("150"),
            os("--set"),
            os("run.end_time=2e-6"),
            os("--above-limits"),
            limits.as_os_str(),
        ])
    };
    let third = longer_with_limits();
    assert!(third.status.success(), "{}", String::from_utf8_lossy(&third.stderr));
    let log = String::from_utf8_lossy(&third.stderr);
    assert!(log.contains("undecided at the end time at 1.0 us, and the end time is now 2.0 us: run again"), "{log}");
    let table = otm_var::ballistics::campaign::read_records(&out.join("sweep.csv")).unwrap();
    let speeds: Vec<f64> = table.iter().map(|r| r.impact_speed).collect();
    assert_eq!(speeds, [140.0, 150.0, 157.5, 165.0, 172.5], "{speeds:?}");
    for r in &table {
        assert_eq!((r.outcome.as_str(), r.settled, r.usable()), ("undecided at the end time", false, false), "{r:?}");
        let summary: toml::Table =
            std::fs::read_to_string(Path::new(&r.directory).join("summary.toml")).unwrap().parse().unwrap();
        assert!((summary["final_time"].as_float().unwrap() - 2e-6).abs() < 1e-12, "{summary:?}");
    }
    // An interrupted run whose checkpoint another solver wrote (its format) starts again.
    let interrupted = out.join("quarter-0.8mm/V157.5");
    let summary = std::fs::read_to_string(interrupted.join("summary.toml")).unwrap();
    std::fs::write(
        interrupted.join("summary.toml"),
        summary.replace("status = \"completed\"", "status = \"interrupted\""),
    )
    .unwrap();
    let checkpoint = otm_var::io::checkpoint::path(&interrupted);
    std::fs::create_dir_all(checkpoint.parent().unwrap()).unwrap();
    std::fs::write(&checkpoint, [b"OTMVARCK".as_slice(), &1u32.to_le_bytes(), &[0u8; 12]].concat()).unwrap();
    let fourth = longer_with_limits();
    let log = String::from_utf8_lossy(&fourth.stderr);
    assert!(fourth.status.success(), "{log}");
    let expected = format!(
        "V157.5: interrupted, with a checkpoint of format 1 (this solver reads {}): run again",
        otm_var::io::checkpoint::FORMAT
    );
    assert!(log.contains(&expected), "{log}");
    assert_eq!(log.matches("not redone").count(), 4, "{log}");
    let rerun: toml::Table = std::fs::read_to_string(interrupted.join("summary.toml")).unwrap().parse().unwrap();
    assert_eq!(rerun["status"].as_str(), Some("completed"));
    // A campaign at another level into the same directory is refused, naming both levels
    // (it would otherwise reuse the coarse runs as if they were medium ones).
    let other_level = otm()
        .arg("sweep")
        .arg(&case)
        .args(["--level", "medium", "--speeds", "150", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&other_level.stderr);
    assert!(
        !other_level.status.success()
            && stderr
                .contains("holds a run at level coarse, and this campaign asks for level medium: choose another --out"),
        "{stderr}"
    );
    // A limit file without the plate's thickness is refused by name.
    std::fs::write(&limits, "thickness_mm,ballistic_limit,not_perforating,perforating,runs\n1.6,240,235,245,8\n")
        .unwrap();
    let refused = sweep_with(&[os("--speeds"), os("150"), os("--above-limits"), limits.as_os_str()]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && stderr.contains("limits.csv: no ballistic limit for the 0.8 mm plate"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

/// The bisection never counts a run whose outcome is not settled: at an end time of 1 us the
/// low end has decided nothing, and the bisection of that thickness stops, naming the run.
#[test]
fn a_bisection_stops_on_an_unsettled_run() {
    let out = scratch("unsettled-bisection");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let r = otm()
        .arg("ballistic-limit")
        .arg(&case)
        .args(["--level", "coarse", "--range", "100:400", "--set", "run.end_time=1e-6", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "V100: the outcome is not settled at the end time (undecided at the end time): raise run.end_time"
        ),
        "{stderr}"
    );
    let csv = std::fs::read_to_string(out.join("ballistic-limit.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1, "no limit written: {csv}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// The Taylor anvil measures of a constructed state: the rod as built has its length and
/// diameter; squashed to 0.6 of its length and spread to 1.5 of its diameter, it has those.
#[test]
fn taylor_measures_of_a_constructed_rod() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/taylor-anvil/ofhc-copper-190.toml");
    let mut sim = Simulation::new(&LoadedCase::load(&path, Some("coarse"), &[] as &[Override]).unwrap()).unwrap();
    let t = otm_var::ballistics::measures::taylor_summary(&sim).unwrap();
    let (length, diameter) = (t["final_length"].as_float().unwrap(), t["mushroom_diameter"].as_float().unwrap());
    assert!((length - 25.4e-3).abs() < 1e-12 && (diameter - 7.6e-3).abs() < 1e-12, "{length} {diameter}");
    for x in sim.nodes.position.iter_mut() {
        *x = Vector3::new(1.5 * x.x, 1.5 * x.y, 0.6 * x.z);
    }
    let t = otm_var::ballistics::measures::taylor_summary(&sim).unwrap();
    assert!((t["length_ratio"].as_float().unwrap() - 0.6).abs() < 1e-12);
    assert!((t["diameter_ratio"].as_float().unwrap() - 1.5).abs() < 1e-12);
}

/// `run.mode_after_exit = "variational"` with `run.hole_settle_limit`: the coarse quarter
/// model at 400 m/s perforates in explicit steps, then, once the exit has settled, carries the
/// plate's settling with steps at least twenty times the explicit ones before the switch
/// (their median), Newton's, until the hole has stopped changing (its gauge-pin area within 1%
/// over 10 us), well before the end time; the energy stays booked (relative error below 1e-3
/// over the run). The gauge pin is no larger than the open area and within 30% of the
/// sphere's cross-section (measured at 300 m/s: 49.7 mm^2 against 49.5 mm^2, open area 63.9
/// mm^2; v_r 239.48 m/s, the explicit run's 239.52).
#[test]
fn the_plate_settles_in_variational_steps_after_the_exit() {
    let out = scratch("mode-after-exit");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-1.27mm.toml");
    let r = otm()
        .arg("run")
        .arg(&case)
        .args(["--level", "coarse", "--quiet", "--set", "bodies.projectile.velocity=[0,0,-400]"])
        .args(["--set", "run.mode_after_exit=\"variational\"", "--set", "run.hole_settle_limit=40e-6", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary: toml::Table = std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap();
    let b = summary["ballistics"].as_table().unwrap();
    let switch = b["mode_switch_time"].as_float().expect("the run switched");
    assert!(switch > b["exit_time"].as_float().unwrap(), "{b:?}");
    let settled = b["hole_settle_time"].as_float().expect("the hole was watched");
    assert!(b["hole_stopped_changing"].as_bool().unwrap(), "{b:?}");
    let end = summary["final_time"].as_float().unwrap();
    assert!(end == settled && end < 100e-6 && end >= switch + 10e-6, "ends when the hole settles: {end:e} s, {b:?}");
    let (pin, open) = (b["perforation_area"].as_float().unwrap(), b["open_area"].as_float().unwrap());
    let section = PI * 3.96875e-3f64.powi(2);
    assert!(
        pin <= open && (pin / section - 1.0).abs() < 0.3,
        "gauge pin {pin:e} m^2, open {open:e}, sphere {section:e}"
    );
    assert!(summary["relative_energy_error"].as_float().unwrap() < 1e-3, "{summary:?}");
    let history = std::fs::read_to_string(out.join("history.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        history.lines().skip(2).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    // Columns: time 1, dt 2, newton_iterations 14.
    let (before, after): (Vec<&Vec<f64>>, Vec<&Vec<f64>>) =
        rows.iter().partition(|r| r[1] - r[2] < switch * (1.0 - 1e-12));
    let mut explicit: Vec<f64> = before.iter().map(|r| r[2]).collect();
    explicit.sort_by(f64::total_cmp);
    let median = explicit[explicit.len() / 2];
    let settling = &after[..];
    let smallest = settling.iter().map(|r| r[2]).fold(f64::INFINITY, f64::min);
    println!(
        "switch at {switch:.4e} s after {} explicit steps (median {median:.3e} s); {} variational steps, smallest {smallest:.3e} s ({:.1}x)",
        before.len(),
        after.len(),
        smallest / median
    );
    assert!(before.iter().all(|r| r[14] == 0.0) && after.iter().all(|r| r[14] > 0.0), "explicit, then Newton");
    assert!(settling.len() >= 10 && smallest >= 20.0 * median, "steps after the switch: {smallest:e} vs {median:e}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// `otm-var plot` of a ballistic run also draws the plate along the axis and a section through
/// it from the last frame: the sphere's outline has the radius of its volume (3.97 mm), the
/// gauge pin none before a hole opens; a run whose frames lack a field the pictures need says
/// which.
#[test]
fn a_ballistic_run_is_pictured_along_and_across_the_axis() {
    let out = scratch("pictures");
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-1.27mm.toml");
    let run = |fields: &str| {
        let r = otm()
            .arg("run")
            .arg(&case)
            .args(["--quiet", "--force", "--set", "run.end_time=2e-6", "--set", "run.output_interval=1e-6"])
            .args(["--set", fields, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        otm().arg("plot").arg(&out).output().unwrap()
    };
    let plot = run("output.fields=[\"velocity\",\"stress\",\"plastic_strain\",\"temperature\",\"failed\",\"body\"]");
    assert!(plot.status.success(), "{}", String::from_utf8_lossy(&plot.stderr));
    for name in ["plate-axial", "section"] {
        let png = std::fs::read(out.join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{name}.png");
    }
    let svg = std::fs::read_to_string(out.join("plate-axial.svg")).unwrap();
    assert!(svg.contains("gauge pin r = 0.00 mm, sphere r = 3.97 mm"), "the axial view's caption");
    let plot = run("output.fields=[\"velocity\",\"failed\",\"body\"]");
    assert!(!plot.status.success());
    let message = String::from_utf8_lossy(&plot.stderr);
    assert!(message.contains("no `plastic_strain` field (add it to output.fields)"), "{message}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// `--reuse DIR` takes a finished run of another campaign instead of running it again when it
/// is the same run (case file, level, overrides in order, `--keep-going`): a copy that names
/// its source, with the source's summary to the byte. Another override is another run.
#[test]
fn a_sweep_takes_the_same_finished_run_from_another_campaign() {
    let (source, into, other) = (scratch("reuse-source"), scratch("reuse-into"), scratch("reuse-other"));
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let sweep = |out: &Path, speeds: &str, extra: &[&str]| {
        otm()
            .arg("sweep")
            .arg(&case)
            .args(["--level", "coarse", "--speeds", speeds, "--set", "run.end_time=1e-6", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let made = sweep(&source, "300", &[]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let from = source.join("quarter-0.8mm/V300");
    let took = sweep(&into, "150,300", &["--reuse", source.to_str().unwrap()]);
    let log = String::from_utf8_lossy(&took.stderr);
    assert!(took.status.success(), "{log}");
    assert_eq!(log.matches("taken, not run again").count(), 1, "{log}");
    assert_eq!(log.matches("running").count(), 1, "only V150 runs: {log}");
    let taken = into.join("quarter-0.8mm/V300");
    assert_eq!(std::fs::read(taken.join("summary.toml")).unwrap(), std::fs::read(from.join("summary.toml")).unwrap());
    assert_eq!(std::fs::read_to_string(taken.join("reused-from.txt")).unwrap().trim(), from.display().to_string());
    let table = otm_var::ballistics::campaign::read_records(&into.join("sweep.csv")).unwrap();
    assert_eq!(table.iter().map(|r| r.impact_speed).collect::<Vec<_>>(), [150.0, 300.0]);
    let changed = sweep(&other, "300", &["--reuse", source.to_str().unwrap(), "--set", "fracture.epsilon=1e-3"]);
    let log = String::from_utf8_lossy(&changed.stderr);
    assert!(changed.status.success() && log.contains("running") && !log.contains("taken"), "{log}");
    assert!(!other.join("quarter-0.8mm/V300/reused-from.txt").exists());
}
