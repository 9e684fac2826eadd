//! Reliability through the binary: checkpoints and bit-identical resume after SIGKILL and
//! SIGTERM, located numerical failures with a final frame, overwrite refusal, absurd sizes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

fn otm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_otm-var"))
}

fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/verification").join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-reliability-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The pre-cracked plate (a fracturing run: failed points are part of the state), with a
/// checkpoint every 20 us of its 45 us (the first half-way): about 900 steps, 2 s here.
fn griffith_run(out: &Path) -> Command {
    let mut c = otm();
    c.arg("run")
        .arg(case("griffith-plate.toml"))
        .args(["--level", "coarse", "--quiet", "--set", "output.checkpoint_interval=20e-6", "--out"])
        .arg(out);
    c
}

fn wait_for(path: &Path, child: &mut Child) {
    let start = Instant::now();
    while !path.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before {} appeared", path.display());
        assert!(start.elapsed() < Duration::from_secs(120), "{} did not appear", path.display());
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, name: &str) {
    assert!(Command::new("kill").args([name, &child.id().to_string()]).status().unwrap().success());
}

fn resume(out: &Path) -> Output {
    otm().arg("resume").arg(out).arg("--quiet").output().unwrap()
}

/// Every output that does not hold a wall time: the tables, the collection and each frame.
fn outputs(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = vec!["history.csv".to_string(), "bodies.csv".to_string(), "run.pvd".to_string()];
    let pvd = std::fs::read_to_string(out.join("run.pvd")).unwrap();
    files.extend(pvd.split("file=\"").skip(1).map(|s| s.split('"').next().unwrap().to_string()));
    files.into_iter().map(|f| (f.clone(), std::fs::read(out.join(&f)).unwrap())).collect()
}

fn summary(out: &Path) -> toml::Table {
    std::fs::read_to_string(out.join("summary.toml")).unwrap().parse().unwrap()
}

fn assert_same_run(reference: &Path, resumed: &Path) {
    let (a, b) = (outputs(reference), outputs(resumed));
    assert_eq!(a.len(), b.len(), "frame count differs");
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs between the uninterrupted and the resumed run");
    }
    let (sa, sb) = (summary(reference), summary(resumed));
    for key in ["steps", "final_time", "relative_energy_error", "relative_momentum_error", "bodies"] {
        assert_eq!(sa[key], sb[key], "summary `{key}` differs");
    }
    assert_eq!(sb["status"].as_str(), Some("completed"));
}

/// The run `run` writes into the scratch directory `name`, SIGKILLed as soon as its first
/// checkpoint is on disk.
fn killed_at_its_first_checkpoint(run: fn(&Path) -> Command, name: &str) -> PathBuf {
    let killed = scratch(name);
    let mut child = run(&killed).spawn().unwrap();
    wait_for(&killed.join("checkpoint/state.bin"), &mut child);
    signal(&child, "-KILL");
    child.wait().unwrap();
    killed
}

/// Resume `out` and require that it completes, then that it is the `reference` run.
fn resume_to_the_same_run(reference: &Path, out: &Path) {
    let r = resume(out);
    assert!(r.status.success(), "resume failed: {}", String::from_utf8_lossy(&r.stderr));
    assert_same_run(reference, out);
}

#[test]
fn sigkill_then_resume_is_bit_identical_to_the_uninterrupted_run() {
    let reference = scratch("reference");
    assert!(griffith_run(&reference).status().unwrap().success());
    let killed = killed_at_its_first_checkpoint(griffith_run, "killed");
    assert!(!summary_exists(&killed) || summary(&killed)["status"].as_str() != Some("completed"));
    resume_to_the_same_run(&reference, &killed);
}

fn summary_exists(out: &Path) -> bool {
    out.join("summary.toml").exists()
}

#[test]
fn sigterm_writes_checkpoint_and_summary_and_resume_completes() {
    let reference = scratch("reference-term");
    assert!(griffith_run(&reference).status().unwrap().success());
    let out = scratch("term");
    // No periodic checkpoints: the one written on SIGTERM is the only one.
    let mut child = otm()
        .arg("run")
        .arg(case("griffith-plate.toml"))
        .args(["--level", "coarse", "--quiet", "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    wait_for(&out.join("run.pvd"), &mut child);
    std::thread::sleep(Duration::from_millis(400));
    signal(&child, "-TERM");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "an interrupted run exits non-zero");
    let s = summary(&out);
    assert_eq!(s["status"].as_str(), Some("interrupted"));
    let t = s["final_time"].as_float().unwrap();
    assert!(t > 0.0 && t < 45e-6, "interrupted at {t}");
    assert!(out.join("checkpoint/state.bin").exists(), "SIGTERM must write a checkpoint");
    let r = resume(&out);
    assert!(r.status.success(), "resume failed: {}", String::from_utf8_lossy(&r.stderr));
    assert_same_run(&reference, &out);
}

#[test]
fn a_run_refuses_to_overwrite_an_earlier_run_without_force() {
    let out = scratch("overwrite");
    let run = |extra: &[&str]| {
        otm()
            .arg("run")
            .arg(case("bar-impact.toml"))
            .args(["--quiet", "--set", "run.end_time=2e-7", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    assert!(run(&[]).status.success());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let second = run(&[]);
    assert_eq!(second.status.code(), Some(1));
    let message = String::from_utf8_lossy(&second.stderr);
    assert!(message.contains("refusing to overwrite") && message.contains("--force"), "{message}");
    assert!(run(&["--force"]).status.success());
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine", "a file we did not create survives");
}

#[test]
fn absurd_sizes_are_refused_before_allocating_with_the_estimate() {
    let out = scratch("absurd");
    let r = otm()
        .arg("run")
        .arg(case("bar-impact.toml"))
        .args(["--quiet", "--set", "bodies.left.spacing=1e-9", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(message.contains("bodies[0].spacing") && message.contains("material points"), "{message}");
    assert!(!out.exists(), "nothing is written for a refused case");
}

/// Run a crafted case; it must fail with a located one-line message naming `cause`, exit 1,
/// and leave a final frame that marks the offending material point.
fn provoke(name: &str, args: &[&str], cause: &str) {
    let out = scratch(name);
    let r =
        otm().arg("run").arg(case("bar-impact.toml")).args(["--quiet", "--out"]).arg(&out).args(args).output().unwrap();
    let message = String::from_utf8_lossy(&r.stderr).to_string();
    assert_eq!(r.status.code(), Some(1), "{name}: {message}");
    assert_eq!(message.trim().lines().count(), 1, "{name}: one line: {message}");
    for part in ["numerical failure at step", "t = ", "body `", "material point", cause] {
        assert!(message.contains(part), "{name}: `{part}` missing from: {message}");
    }
    let pvd = std::fs::read_to_string(out.join("run.pvd")).unwrap();
    let files: Vec<&str> = pvd.split("file=\"").skip(1).map(|s| s.split('"').next().unwrap()).collect();
    let last = files.iter().rev().find(|f| f.contains("points")).unwrap();
    let frame = std::fs::read(out.join(last)).unwrap();
    assert!(String::from_utf8_lossy(&frame).contains("Name=\"offending\""), "{name}: the final frame marks the point");
    assert_eq!(summary(&out)["status"].as_str().map(|s| s.starts_with("failed")), Some(true));
}

#[test]
fn inverted_deformation_is_located() {
    // A fixed step 50x the stable one: the impact inverts material points at once.
    provoke(
        "detf",
        &[
            "--set",
            "solver.time_step=\"fixed\"",
            "--set",
            "solver.dt=2e-6",
            "--set",
            "bodies.left.velocity=[3000.0,0.0,0.0]",
        ],
        "det F",
    );
}

#[test]
fn non_finite_state_is_located() {
    // An absurd velocity is refused when the case loads (tests/case_input.rs); a finite but
    // absurd velocity gradient still reaches the kernels, which must locate what it does.
    provoke(
        "nan",
        &["--set", "bodies.left.velocity_gradient=[[1e308,0.0,0.0],[0.0,0.0,0.0],[0.0,0.0,0.0]]"],
        "non-finite",
    );
}

/// A material point carried away from every node, with no node of the last reconnection to
/// fall back on (a crafted state: its neighbourhood emptied), is a located failure under
/// `--keep-going` too, naming the step, the body, the point and the cause. (Until 2026-12-15 a
/// keep-going run of the bar at a fixed step 5x the stable one scrambled its cloud until a
/// point left every neighbourhood; with ill-conditioned points reconnected to more nodes that
/// run completes, with 356 points failed, so the state is crafted here.)
#[test]
fn a_point_leaving_every_neighbourhood_is_located() {
    use otm_var::case::LoadedCase;
    use otm_var::diagnostics::StageClock;
    use otm_var::kinematics::neighbourhoods::Neighbourhoods;
    use otm_var::simulation::Simulation;
    let loaded = LoadedCase::load(&case("bar-impact.toml"), None, &[]).unwrap();
    let mut sim = Simulation::new(&loaded).unwrap();
    sim.settings.keep_going = true;
    let stray = 36;
    let h = &sim.shape.neighbourhoods;
    let mut point_offsets = vec![0u32];
    let mut pair_node = Vec::new();
    for p in 0..sim.points.len() {
        if p != stray {
            pair_node.extend_from_slice(h.nodes_of(p));
        }
        point_offsets.push(pair_node.len() as u32);
    }
    sim.shape.neighbourhoods = Neighbourhoods::from_pairs(point_offsets, pair_node);
    sim.points.position[stray].x += 1.0;
    let error = sim.reconnect(sim.last.dt, &mut StageClock::start()).expect_err("the point has no node");
    assert_eq!(error.point, Some(stray));
    assert_eq!(error.body, sim.body_of_point(stray));
    assert_eq!(error.step, 0);
    assert!(error.cause.contains("left every neighbourhood"), "{}", error.cause);
}

/// Max-ent at reconnection, for one material point (spacing 1) beside a cluster of nodes
/// `x in {-1, 0, 1}^3`, at `x = 1.4`: outside the hull of every node its support (grown twice)
/// reaches. `previous` are its nodes of the last reconnection; `erodible`: the point is of
/// fracturing material.
fn reconnect_beside_a_cluster(
    previous: &[[f64; 3]],
    erodible: bool,
) -> Result<otm_var::action::interpolation::ShapeFunctions, otm_var::action::interpolation::ShapeFunctionFailure> {
    use nalgebra::Vector3;
    use otm_var::action::interpolation::{Connectivity, ShapeFunctions};
    use otm_var::kinematics::neighbourhoods::{Neighbourhoods, SearchBackend};
    use otm_var::kinematics::shape_functions::LmeSettings;
    let mut nodes: Vec<Vector3<f64>> = Vec::new();
    for i in -1..=1 {
        for j in -1..=1 {
            for k in -1..=1 {
                nodes.push(Vector3::new(i as f64, j as f64, k as f64));
            }
        }
    }
    let first_previous = nodes.len() as u32;
    nodes.extend(previous.iter().map(|x| Vector3::from(*x)));
    let earlier = Neighbourhoods {
        point_offsets: vec![0, (nodes.len() as u32 - first_previous)],
        pair_node: (first_previous..nodes.len() as u32).collect(),
        chunks: Vec::new(),
    };
    let node_body = vec![0; nodes.len()];
    let connectivity = Connectivity {
        node_position: &nodes,
        node_body: &node_body,
        point_position: &[Vector3::new(1.4, 0.1, -0.2)],
        point_body: &[0],
        point_spacing: &[Vector3::repeat(1.0)],
        contact_radius: 0.0,
        contact_reach: None,
        lme_tolerance: 1e-6,
        backend: SearchBackend::CellList,
        keep_going: false,
        point_failed: &[false],
        point_erodible: &move |_| erodible,
        previous: Some(&earlier),
    };
    ShapeFunctions::reconnect(
        &connectivity,
        &LmeSettings { gamma: 1.8, ..LmeSettings::default() },
        &mut [Vector3::zeros()],
    )
}

/// A point outside the hull of every node it can reach, its previous nodes included, is a
/// located failure naming the point and the cause (the CLI turns it into the one-line message
/// of the other numerical failures).
#[test]
fn max_ent_non_convergence_is_located() {
    let failure = reconnect_beside_a_cluster(&[[-1.0, 0.0, 0.0]], false).expect_err("no node encloses the point");
    assert_eq!(failure.point, 0);
    assert!(failure.error.to_string().contains("max-ent Newton did not converge"), "{}", failure.error);
}

/// The same point of fracturing material is not a failure of the run: it follows its nearest
/// node (weight 1 on the node at x = 1, zero gradients) and is reported for erosion.
#[test]
fn an_unsupported_point_of_fracturing_material_follows_its_nearest_node() {
    let shape = reconnect_beside_a_cluster(&[[-1.0, 0.0, 0.0]], true).expect("the point is eroded, not a failure");
    assert_eq!(shape.unsupported, vec![0]);
    assert!(shape.orphans.is_empty(), "not kept going: {:?}", shape.orphans);
    let h = &shape.neighbourhoods;
    let pairs: Vec<usize> = h.pairs(0).collect();
    let nearest: Vec<usize> = pairs.iter().copied().filter(|&k| shape.value[k] != 0.0).collect();
    assert_eq!(nearest.len(), 1, "one node carries the weight");
    assert_eq!(shape.value[nearest[0]], 1.0);
    // Node index (i+1)*9 + (j+1)*3 + (k+1) of the cluster: (1, 0, 0) is node 22.
    assert_eq!(h.pair_node[nearest[0]], 22);
    assert!(pairs.iter().all(|&k| shape.gradient[k] == nalgebra::Vector3::zeros()));
}

/// Nodes that moved apart leave a point outside the hull of the nodes within its support
/// (grown twice: 6.2 spacings), but its nodes of the last reconnection still enclose it: they
/// join its neighbourhood, and its functions reproduce its position (linear consistency).
#[test]
fn the_previous_nodes_of_a_stranded_point_enclose_it() {
    let far = [[9.0, -1.0, -1.0], [9.0, 1.0, -1.0], [9.0, 0.0, 1.0], [9.0, 0.0, 0.0]];
    let shape = reconnect_beside_a_cluster(&far, false).expect("the previous nodes enclose the point");
    let h = &shape.neighbourhoods;
    assert_eq!(h.nodes_of(0).len(), 27 + far.len(), "the cluster and the previous nodes");
    let mut cluster: Vec<nalgebra::Vector3<f64>> = Vec::new();
    for i in -1..=1 {
        for j in -1..=1 {
            for k in -1..=1 {
                cluster.push(nalgebra::Vector3::new(i as f64, j as f64, k as f64));
            }
        }
    }
    cluster.extend(far.iter().map(|x| nalgebra::Vector3::from(*x)));
    let position: nalgebra::Vector3<f64> = h.pairs(0).map(|k| cluster[h.pair_node[k] as usize] * shape.value[k]).sum();
    assert!((position - nalgebra::Vector3::new(1.4, 0.1, -0.2)).norm() < 1e-5, "reproduces {position:?}");
}

#[test]
fn step_size_collapse_is_located() {
    provoke("collapse", &["--set", "materials.steel.youngs_modulus=1e40"], "time step collapsed");
}

/// A crafted state: one node of the bar pushed twenty spacings through its neighbours in one step inverts
/// the material points around it. Without `--keep-going` the step stops naming one of them;
/// with it they are failed (counted), and the run goes on.
#[test]
fn keep_going_fails_the_points_instead_and_counts_them() {
    use otm_var::case::LoadedCase;
    use otm_var::simulation::Simulation;
    let loaded = LoadedCase::load(&case("bar-impact.toml"), None, &[]).unwrap();
    let crafted = |keep_going: bool| {
        let mut sim = Simulation::new(&loaded).unwrap();
        sim.settings.keep_going = keep_going;
        let centre = nalgebra::Vector3::new(-5.05e-3, 0.5e-3, 0.5e-3);
        let a = (0..sim.nodes.len())
            .min_by(|&a, &b| {
                (sim.nodes.position[a] - centre).norm().total_cmp(&(sim.nodes.position[b] - centre).norm())
            })
            .unwrap();
        sim.nodes.velocity[a].x += 1e-2 / sim.stable_step().0;
        sim
    };
    let mut stopping = crafted(false);
    let error = stopping.advance().expect_err("the crafted step must fail");
    assert!(error.to_string().contains("det F"), "{error}");
    let mut going = crafted(true);
    for _ in 0..20 {
        going.advance().unwrap();
    }
    assert!(going.kept_going_total > 0, "points must have been failed");
    assert_eq!(going.points.failed.iter().filter(|f| **f).count() as u64, going.kept_going_total);
}

#[test]
fn resume_without_a_checkpoint_is_a_clear_error() {
    let out = scratch("no-checkpoint");
    std::fs::create_dir_all(&out).unwrap();
    let r = resume(&out);
    assert_eq!(r.status.code(), Some(1));
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(message.contains("no checkpoint to resume from") && message.contains("state.bin"), "{message}");
}

/// All temporary files (`.NAME.tmpPID`) under `dir`.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            found.extend(temporaries(&path));
        } else if otm_var::io::is_temporary(&entry.file_name().to_string_lossy()) {
            found.push(path);
        }
    }
    found
}

/// Class 3 of #22: a flipped bit anywhere in the checkpoint, a truncation or trailing bytes
/// are refused by name, and nothing is written; the intact file still resumes. Before, single
/// flipped bits resumed with exit 0 and different results, trailing garbage was accepted.
#[test]
fn a_damaged_checkpoint_is_refused_by_name_and_nothing_is_written() {
    let out = scratch("damaged");
    assert!(griffith_run(&out).status().unwrap().success());
    let file = out.join("checkpoint/state.bin");
    let intact = std::fs::read(&file).unwrap();
    let summary_before = std::fs::read(out.join("summary.toml")).unwrap();
    let mut damaged: Vec<(String, Vec<u8>)> = Vec::new();
    // 48 single-bit flips spread over the file, header included.
    for k in 0..48usize {
        let at = if k < 24 { k } else { (k * 7919 * 104_729) % intact.len() };
        let mut bytes = intact.clone();
        bytes[at] ^= 1 << (k % 8);
        damaged.push((format!("bit {} of byte {at}", k % 8), bytes));
    }
    damaged.push(("truncated".into(), intact[..intact.len() - 1].to_vec()));
    damaged.push(("trailing garbage".into(), [intact.as_slice(), b"garbage"].concat()));
    damaged.push(("empty".into(), Vec::new()));
    for (what, bytes) in &damaged {
        std::fs::write(&file, bytes).unwrap();
        let r = resume(&out);
        let message = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{what}: resumed ({message})");
        assert!(message.contains("state.bin"), "{what}: the file is named: {message}");
        assert!(
            message.contains("damaged checkpoint")
                || message.contains("not an otm-var checkpoint")
                || message.contains("checkpoint format"),
            "{what}: {message}"
        );
        assert_eq!(
            std::fs::read(out.join("summary.toml")).unwrap(),
            summary_before,
            "{what}: the summary is untouched"
        );
    }
    std::fs::write(&file, &intact).unwrap();
    let r = resume(&out);
    assert!(r.status.success(), "the intact checkpoint resumes: {}", String::from_utf8_lossy(&r.stderr));
}

/// Class 4 of #22: two runs into one directory at once: the second is refused while the first
/// holds the directory's lock, even with --force (before, both exited 0 and one run's results
/// vanished); the first completes untouched.
#[test]
fn a_second_run_into_a_directory_in_use_is_refused() {
    let out = scratch("locked");
    let mut first = griffith_run(&out).spawn().unwrap();
    wait_for(&out.join("history.csv"), &mut first);
    let second = griffith_run(&out).arg("--force").output().unwrap();
    let message = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{message}");
    assert!(message.contains("another otm-var process is writing into this directory"), "{message}");
    let resumed = resume(&out);
    assert_eq!(resumed.status.code(), Some(1), "a resume is refused too");
    assert!(first.wait().unwrap().success());
    assert_eq!(summary(&out)["status"].as_str(), Some("completed"));
}

/// Class 4 of #22: a directory with only some of a run's entries (a run killed before its
/// first table) is not overwritten without --force, and a `vtk` symbolic link is never
/// written through, --force or not.
#[test]
fn partial_runs_and_symbolic_links_are_not_written_over() {
    let out = scratch("partial");
    std::fs::create_dir_all(out.join("vtk")).unwrap();
    std::fs::write(out.join("bodies.csv"), "mine").unwrap();
    let run = |extra: &[&str]| {
        otm()
            .arg("run")
            .arg(case("bar-impact.toml"))
            .args(["--quiet", "--set", "run.end_time=2e-7", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let r = run(&[]);
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.code() == Some(1) && message.contains("refusing to overwrite"), "{message}");
    assert_eq!(std::fs::read_to_string(out.join("bodies.csv")).unwrap(), "mine");
    std::fs::remove_dir_all(&out).unwrap();
    let elsewhere = scratch("partial-elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink(&elsewhere, out.join("vtk")).unwrap();
    let r = run(&["--force"]);
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.code() == Some(1) && message.contains("is a symbolic link"), "{message}");
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0, "nothing written through the link");
}

/// Class 4 of #22: a write that fails (a file-size limit standing in for a full disk) stops
/// the run with the file named, leaves no temporary file behind, and the summary says so; a
/// first checkpoint that cannot be written leaves a summary too. Before, `.*.tmpPID` files
/// stayed and a failed checkpoint left no summary.
#[test]
fn failed_writes_leave_no_temporaries_and_a_summary() {
    use std::os::unix::process::CommandExt;
    let out = scratch("full");
    let mut command = otm();
    command
        .arg("run")
        .arg(case("elastic-vibration.toml"))
        .args(["--quiet", "--set", "run.output_interval=1e-6", "--out"])
        .arg(&out);
    // SAFETY: async-signal-safe calls only, between fork and exec.
    unsafe {
        command.pre_exec(|| {
            // Files beyond 40 kB cannot be written (EFBIG, like ENOSPC for one file), and the
            // signal that would kill the process instead is ignored.
            let limit = libc::rlimit { rlim_cur: 40_000, rlim_max: 40_000 };
            libc::setrlimit(libc::RLIMIT_FSIZE, &limit);
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let r = command.output().unwrap();
    let message = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{message}");
    assert!(message.contains("output failed at step") && message.contains("history.csv"), "{message}");
    assert_eq!(temporaries(&out), Vec::<PathBuf>::new(), "temporary files left behind");
    let status = summary(&out)["status"].as_str().unwrap().to_string();
    assert!(status.starts_with("failed: output:") && status.contains("history.csv"), "{status}");

    let out = scratch("no-checkpoint-dir");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("checkpoint"), "a file where the checkpoint directory goes").unwrap();
    let r = griffith_run(&out).arg("--force").output().unwrap();
    let message = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{message}");
    assert!(message.contains("cannot write the checkpoint"), "{message}");
    let status = summary(&out)["status"].as_str().unwrap().to_string();
    assert!(status.starts_with("failed: output:") && status.contains("checkpoint"), "{status}");
    assert_eq!(temporaries(&out), Vec::<PathBuf>::new());
}

/// Class 2 of #22: a second interrupt ends the process at once, whatever it is doing (status
/// 130); the first one alone ends the run cleanly after its step (tested above). Before, a run
/// stuck inside a step ignored SIGTERM until SIGKILL. What the abrupt end leaves (a temporary
/// file) is removed by the next process in the directory.
#[test]
fn a_second_interrupt_ends_the_process_at_once() {
    let out = scratch("twice");
    // 50 000 material points: a step takes a good fraction of a second here.
    let mut child = otm()
        .arg("run")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-1.27mm.toml"))
        .args(["--set", "bodies.plate.spacing=1.2e-4", "--quiet", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&out.join("history.csv"), &mut child);
    let pid = child.id() as libc::pid_t;
    // Two different signals: two of the same kind sent at once may merge into one pending
    // signal. The first ends the run after its step; the second arrives well within it.
    // SAFETY: signalling our own child.
    unsafe {
        libc::kill(pid, libc::SIGTERM);
        libc::kill(pid, libc::SIGINT);
    }
    let start = Instant::now();
    let r = child.wait_with_output().unwrap();
    let message = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(130), "{message}");
    assert!(message.contains("interrupted again: stopping at once"), "{message}");
    assert!(start.elapsed() < Duration::from_secs(20), "took {:?}", start.elapsed());
    // Stopped mid-write, a temporary file may be left (the targets are whole: renames are
    // atomic); the next process to take the directory's lock removes it.
    let _ = resume(&out);
    assert_eq!(temporaries(&out), Vec::<PathBuf>::new(), "{message}");
}

/// A material point moved 1.4 spacings beyond the free edge of the pre-cracked plate is
/// outside the hull of every node it can reach. Of fracturing material (glass with its Gc) it
/// is eroded at the reconnection and counted; without a fracture model the reconnection
/// stops, naming it; and in the initial configuration it stops the set-up either way.
#[test]
fn an_unsupported_point_is_eroded_only_in_fracturing_material() {
    use otm_var::case::{LoadedCase, Override};
    use otm_var::diagnostics::StageClock;
    use otm_var::simulation::Simulation;
    let stranded = |sets: &[&str]| {
        let sets: Vec<Override> = sets.iter().map(|o| Override::parse(o).unwrap()).collect();
        let loaded = LoadedCase::load(&case("griffith-plate.toml"), Some("coarse"), &sets).unwrap();
        let mut sim = Simulation::new(&loaded).unwrap();
        let p = (0..sim.points.len())
            .max_by(|&a, &b| sim.points.position[a].x.total_cmp(&sim.points.position[b].x))
            .unwrap();
        sim.points.position[p].x += 1.4 * sim.points.spacing[p].x;
        // A reconnection after some step: in the initial configuration no point erodes.
        sim.step = 1;
        (sim, p)
    };
    let (mut fracturing, p) = stranded(&[]);
    let failed_before = fracturing.points.failed.iter().filter(|&&f| f).count();
    let report = fracturing.reconnect(fracturing.last.dt, &mut StageClock::start()).expect("the point is eroded");
    assert_eq!((report.unsupported, fracturing.unsupported_total), (1, 1));
    assert!(fracturing.points.failed[p], "the stranded point failed");
    assert_eq!(fracturing.points.failed.iter().filter(|&&f| f).count(), failed_before + 1, "and no other");
    assert_eq!(fracturing.points.stored_energy[p], 0.0);
    let (mut initial, p) = stranded(&[]);
    initial.step = 0;
    let error = initial
        .reconnect(initial.last.dt, &mut StageClock::start())
        .expect_err("at step 0 the discretisation is wrong");
    assert_eq!(error.point, Some(p), "{error}");
    let (mut intact, p) = stranded(&["fracture.model=none"]);
    let error = intact.reconnect(intact.last.dt, &mut StageClock::start()).expect_err("no fracture: the run stops");
    assert_eq!(error.point, Some(p), "{error}");
    assert!(error.to_string().contains("max-ent Newton did not converge"), "{error}");
}

/// The coarse quarter plate at 400 m/s switching to variational steps after the exit (at
/// 33.0 us), checkpointed at 38 us, after the switch: killed there and resumed, it is
/// bit-identical to the uninterrupted run (the resumed run switches before its first step).
fn switching_run(out: &Path) -> Command {
    let mut c = otm();
    c.arg("run")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-1.27mm.toml"))
        .args(["--level", "coarse", "--quiet", "--set", "bodies.projectile.velocity=[0,0,-400]"])
        .args(["--set", "run.mode_after_exit=\"variational\"", "--set", "run.end_time=42e-6"])
        .args(["--set", "output.checkpoint_interval=38e-6", "--out"])
        .arg(out);
    c
}

#[test]
fn a_run_resumed_after_its_switch_to_variational_steps_is_bit_identical() {
    let reference = scratch("reference-switch");
    assert!(switching_run(&reference).status().unwrap().success());
    let killed = killed_at_its_first_checkpoint(switching_run, "killed-switch");
    resume_to_the_same_run(&reference, &killed);
    let b = |out: &Path| summary(out)["ballistics"]["mode_switch_time"].clone();
    assert_eq!(b(&reference), b(&killed));
}

/// A campaign killed without warning (SIGKILL to its whole process group, as when a session
/// or a node ends) leaves its run without a summary but with the checkpoint of
/// `--checkpoint-every`; the same campaign run again resumes that run from it instead of
/// starting over, and the run ends as the uninterrupted one (which wrote no checkpoint): the
/// same tables and frames to the byte.
#[test]
fn a_killed_campaign_resumes_its_run_from_the_wall_clock_checkpoint() {
    use std::os::unix::process::CommandExt;
    let (reference, killed) = (scratch("campaign-reference"), scratch("campaign-killed"));
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let sweep = |out: &Path, checkpoint_every: &str| {
        let mut c = otm();
        c.arg("sweep").arg(&case).args(["--level", "coarse", "--speeds", "300", "--set", "run.end_time=5e-6"]);
        c.args(["--checkpoint-every", checkpoint_every, "--out"]).arg(out);
        c
    };
    // A day between checkpoints: the reference writes none.
    let made = sweep(&reference, "86400").output().unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let mut child = sweep(&killed, "0").arg("--quiet").process_group(0).spawn().unwrap();
    let run = killed.join("quarter-0.8mm/V300");
    wait_for(&run.join("checkpoint/state.bin"), &mut child);
    // The whole group: the campaign and the run it started (`--` makes the negative id a group).
    assert!(Command::new("kill").args(["-KILL", "--", &format!("-{}", child.id())]).status().unwrap().success());
    child.wait().unwrap();
    assert!(!summary_exists(&run), "the run was killed before its end");
    let again = sweep(&killed, "0").output().unwrap();
    let log = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{log}");
    assert!(log.contains("resuming"), "{log}");
    assert_same_run(&reference.join("quarter-0.8mm/V300"), &run);
    assert!(!reference.join("quarter-0.8mm/V300/checkpoint/state.bin").exists());
}

/// A negative or non-finite wall interval is refused by name before anything is written.
#[test]
fn a_bad_checkpoint_interval_is_refused_by_name() {
    for bad in ["-1", "NaN", "inf"] {
        let out = scratch("bad-checkpoint-every");
        let r = griffith_run(&out).arg(format!("--checkpoint-every={bad}")).output().unwrap();
        let message = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && message.contains("--checkpoint-every"), "{bad}: {message}");
        assert!(!out.join("history.csv").exists(), "{bad}: nothing may be written");
    }
}
