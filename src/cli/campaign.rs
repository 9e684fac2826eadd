//! The campaign commands of the command line (`sweep`, `ballistic-limit`, `convergence`,
//! `fit recht-ipson`, `plot`): runs through [`crate::ballistics::campaign::Launcher`], tables and figures.
//! Impact speeds are applied as `bodies.projectile.velocity = [0, 0, -V]` (CASE_FORMAT.md).

use super::args::{CampaignArgs, ConvergenceArgs, LimitArgs, SchedulerArg, SweepArgs};
use crate::ballistics::campaign::{self, Launcher, RunRecord, RunSpec};
use crate::ballistics::slurm::SlurmOptions;
use crate::io::plots::{Draw, Figure, Series};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn stem(case: &Path) -> String {
    case.file_stem().and_then(|s| s.to_str()).unwrap_or("case").to_string()
}

/// The campaign's directory and launcher.
fn setup(args: &CampaignArgs, command: &str) -> Result<(PathBuf, Launcher)> {
    if !args.case.exists() {
        bail!("{}: no such case file", args.case.display());
    }
    let level = args.level.as_deref().map(|l| format!("-{l}")).unwrap_or_default();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(command).join(format!("{}{level}", stem(&args.case))));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let jobs = args.jobs.max(1);
    let slurm = args.scheduler == SchedulerArg::Slurm;
    if !slurm
        && (args.detach
            || args.slurm_partition.is_some()
            || args.slurm_time.is_some()
            || args.cpus_per_task.is_some()
            || !args.sbatch_options.is_empty())
    {
        bail!("--detach, --slurm-partition, --slurm-time, --cpus-per-task and --sbatch-option need --scheduler slurm");
    }
    let cpus_per_task = args.cpus_per_task.or(args.threads).unwrap_or(1);
    let threads_per_job = if slurm { cpus_per_task } else { args.threads.unwrap_or((cores / jobs).max(1)) };
    let launcher = Launcher {
        program: std::env::current_exe().context("locating the otm-var binary")?,
        jobs,
        threads_per_job,
        keep_going: args.keep_going,
        quiet: args.quiet,
        reuse: args.reuse.clone(),
        checkpoint_every: super::checkpoint_every(Some(args.checkpoint_every))?,
        slurm: slurm.then(|| SlurmOptions {
            campaign: out.clone(),
            partition: args.slurm_partition.clone(),
            time: args.slurm_time.clone(),
            cpus_per_task,
            extra: args.sbatch_options.clone(),
            detach: args.detach,
            quiet: args.quiet,
        }),
    };
    Ok((out, launcher))
}

fn spec(args: &CampaignArgs, case: &Path, v: f64, directory: PathBuf, level: Option<String>) -> RunSpec {
    let mut overrides = args.overrides.clone();
    overrides.push(format!("bodies.projectile.velocity=[0.0, 0.0, {:?}]", -v));
    RunSpec {
        case: case.to_path_buf(),
        level: level.or_else(|| args.level.clone()),
        overrides,
        impact_speed: v,
        directory,
    }
}

/// The cases of the requested thicknesses (or the case itself).
fn cases(case: &Path, thicknesses: &[String]) -> Result<Vec<PathBuf>> {
    if thicknesses.is_empty() {
        Ok(vec![case.to_path_buf()])
    } else {
        thicknesses.iter().map(|h| campaign::case_for_thickness(case, h.trim())).collect()
    }
}

fn label(h: f64) -> String {
    if h.is_finite() {
        format!("{h} mm")
    } else {
        "plate".into()
    }
}

/// `otm-var sweep`.
pub fn sweep(args: &SweepArgs) -> Result<()> {
    let (out, launcher) = setup(&args.campaign, "sweep")?;
    let speeds = campaign::parse_speeds(&args.speeds)?;
    let limits = args.above_limits.as_deref().map(campaign::read_limits).transpose()?;
    let mut specs = Vec::new();
    for case in cases(&args.campaign.case, &args.thicknesses)? {
        let mut speeds = speeds.clone();
        if let (Some(limits), Some(path)) = (&limits, &args.above_limits) {
            let h = campaign::thickness_of(&case).unwrap_or(f64::NAN);
            let Some(limit) = limits.iter().find(|l| (l.thickness_mm - h).abs() < 1e-9) else {
                bail!("{}: no ballistic limit for the {h} mm plate ({})", path.display(), case.display());
            };
            // To 0.1 m/s, so that the directories' names stay short.
            speeds.extend(campaign::ABOVE_LIMIT.iter().map(|dv| ((limit.ballistic_limit + dv) * 10.0).round() / 10.0));
            // The fastest speed that did not perforate, so that the fit has a run on each side
            // of the limit (the grid's nearest can lie 50 m/s below it).
            speeds.push(limit.not_perforating);
            speeds.sort_by(f64::total_cmp);
            speeds.dedup();
        }
        for v in &speeds {
            let dir = out.join(stem(&case)).join(campaign::speed_label(*v));
            specs.push(spec(&args.campaign, &case, *v, dir, None));
        }
    }
    let records = if args.finished_only { campaign::finished_records(&specs)? } else { launcher.run_all(&specs)? };
    let csv = out.join("sweep.csv");
    campaign::write_records(&csv, &records)?;
    for r in &records {
        plot_run(Path::new(&r.directory))?;
    }
    let mut written = sweep_figures(&records, &out)?;
    written.insert(0, csv);
    print_records(&records);
    for p in written {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn print_records(records: &[RunRecord]) {
    println!(
        "thickness_mm,impact_speed,residual_velocity,perforated,outcome,perforation_area_mm2,open_area_mm2,plug_mass_g,peak_temperature,status"
    );
    for r in records {
        println!(
            "{},{},{:.1},{},{},{:.2},{:.2},{:.4},{:.0},{}",
            r.thickness_mm,
            r.impact_speed,
            r.residual_velocity,
            r.perforated,
            r.outcome,
            r.perforation_area * 1e6,
            r.open_area * 1e6,
            r.plug_mass * 1e3,
            r.peak_temperature,
            r.status
        );
    }
}

fn by_thickness(records: &[RunRecord]) -> BTreeMap<String, Vec<&RunRecord>> {
    let mut groups: BTreeMap<String, Vec<&RunRecord>> = BTreeMap::new();
    for r in records {
        groups.entry(format!("{:08.3}", r.thickness_mm)).or_default().push(r);
    }
    groups
}

/// The fitted Recht-Ipson curve from 0 to the fastest impact of `points`, for plotting.
fn recht_ipson_curve(points: &[(f64, f64)], a: f64, p: f64, v_bl: f64) -> Vec<(f64, f64)> {
    let hi = points.iter().map(|p| p.0).fold(0.0, f64::max);
    (0..=200).map(|i| hi * i as f64 / 200.0).map(|v| (v, campaign::recht_ipson(v, a, p, v_bl))).collect()
}

/// Residual velocity (with the Recht-Ipson fit where it exists) and perforation area versus
/// impact speed, one series per thickness.
fn sweep_figures(records: &[RunRecord], out: &Path) -> Result<Vec<PathBuf>> {
    let mut residual = Vec::new();
    let mut area = Vec::new();
    for (g, group) in by_thickness(records).values().enumerate() {
        let h = label(group[0].thickness_mm);
        let points: Vec<(f64, f64)> =
            group.iter().filter(|r| r.usable()).map(|r| (r.impact_speed, r.residual_velocity)).collect();
        residual.push(Series::new(format!("{h} (simulated)"), points.clone(), Draw::Points).coloured(g));
        if let Ok((a, p, v_bl, _)) = campaign::fit_recht_ipson(&points) {
            let curve = recht_ipson_curve(&points, a, p, v_bl);
            residual.push(
                Series::new(format!("{h}: Recht-Ipson a={a:.3} p={p:.2} v_bl={v_bl:.0} m/s"), curve, Draw::Line)
                    .coloured(g),
            );
        }
        area.push(
            Series::new(
                h,
                group.iter().filter(|r| r.usable()).map(|r| (r.impact_speed, r.perforation_area * 1e6)).collect(),
                Draw::LineAndPoints,
            )
            .coloured(g),
        );
    }
    let mut written = Figure {
        title: "Residual velocity".into(),
        x_label: "impact speed (m/s)".into(),
        y_label: "residual velocity (m/s)".into(),
        series: residual,
        log_log: false,
    }
    .write(&out.join("residual-velocity"))?;
    written.extend(
        Figure {
            title: "Perforation area".into(),
            x_label: "impact speed (m/s)".into(),
            y_label: "perforation area (mm^2)".into(),
            series: area,
            log_log: false,
        }
        .write(&out.join("perforation-area"))?,
    );
    Ok(written)
}

/// `otm-var ballistic-limit`.
pub fn ballistic_limit(args: &LimitArgs) -> Result<()> {
    let (out, launcher) = setup(&args.campaign, "ballistic-limit")?;
    let (lo, hi) = campaign::parse_range(&args.range)?;
    let cases = cases(&args.campaign.case, &args.thicknesses)?;
    // The bisections of all thicknesses advance together: each round runs the next speed of
    // every unfinished one (up to --jobs at a time locally, one array job on Slurm).
    let mut bisections: Vec<(f64, campaign::Bisection, usize, Option<anyhow::Error>)> = cases
        .iter()
        .map(|case| {
            let h = campaign::thickness_of(case).unwrap_or(f64::NAN);
            campaign::Bisection::new(lo, hi, args.tolerance).map(|b| (h, b, 0, None))
        })
        .collect::<Result<_>>()?;
    loop {
        let active: Vec<usize> =
            (0..cases.len()).filter(|&i| bisections[i].3.is_none() && bisections[i].1.next_speed().is_some()).collect();
        if active.is_empty() {
            break;
        }
        let specs: Vec<RunSpec> = active
            .iter()
            .map(|&i| {
                let v = bisections[i].1.next_speed().expect("active");
                let dir = out.join(stem(&cases[i])).join(campaign::speed_label(v));
                spec(&args.campaign, &cases[i], v, dir, None)
            })
            .collect();
        let records = launcher.run_all(&specs)?;
        for (&i, record) in active.iter().zip(records) {
            let (_, bisection, runs, error) = &mut bisections[i];
            *runs += 1;
            if record.status.starts_with("failed") {
                *error = Some(anyhow::anyhow!("{}: the run failed ({})", record.directory, record.status));
            } else if !record.settled {
                // Counting it either way would put the limit on the wrong side of a run that
                // has not decided.
                *error = Some(anyhow::anyhow!(
                    "{}: the outcome is not settled at the end time ({}): raise run.end_time",
                    record.directory,
                    record.outcome
                ));
            } else if let Err(e) = bisection.observe(record.perforated) {
                *error = Some(e.context(format!("{}", cases[i].display())));
            }
        }
    }
    let results: Vec<Result<(f64, campaign::Bracket, usize)>> = bisections
        .into_iter()
        .map(|(h, b, runs, error)| match error {
            Some(e) => Err(e),
            None => Ok((h, b.bracket().expect("finished"), runs)),
        })
        .collect();
    let mut rows = String::from("thickness_mm,ballistic_limit,not_perforating,perforating,runs\n");
    let mut points = Vec::new();
    // A thickness whose bisection stopped on a failed or unsettled run is reported; the others are written.
    let mut failed = Vec::new();
    for r in results {
        let (h, b, runs) = match r {
            Ok(found) => found,
            Err(e) => {
                eprintln!("error: {e:#}");
                failed.push(e);
                continue;
            }
        };
        println!(
            "thickness {h} mm: ballistic limit {:.1} m/s (no perforation at {:.1}, perforation at {:.1}; {runs} runs)",
            b.limit(),
            b.not_perforating,
            b.perforating
        );
        rows.push_str(&format!("{h},{},{},{},{runs}\n", b.limit(), b.not_perforating, b.perforating));
        points.push((h, b.limit()));
    }
    let csv = out.join("ballistic-limit.csv");
    crate::io::write_atomic(&csv, rows.as_bytes()).with_context(|| format!("{}: cannot write", csv.display()))?;
    println!("wrote {}", csv.display());
    let figure = Figure {
        title: "Ballistic limit".into(),
        x_label: "plate thickness (mm)".into(),
        y_label: "ballistic limit (m/s)".into(),
        series: vec![Series::new("simulated (bisection midpoint)", points, Draw::LineAndPoints)],
        log_log: false,
    };
    for p in figure.write(&out.join("ballistic-limit"))? {
        println!("wrote {}", p.display());
    }
    match failed.into_iter().next() {
        Some(first) => {
            Err(first.context("a bisection stopped on a failed or unsettled run (the other thicknesses are written)"))
        }
        None => Ok(()),
    }
}

/// `otm-var convergence`.
pub fn convergence(args: &ConvergenceArgs) -> Result<()> {
    let (out, launcher) = setup(&args.campaign, "convergence")?;
    if args.levels.len() < 3 {
        bail!("--levels: a convergence study needs at least three levels, got {}", args.levels.len());
    }
    let case = &args.campaign.case;
    // The impact speed is whatever the overrides (or the case) set: read it from the case.
    let overrides: Vec<crate::case::Override> = args
        .campaign
        .overrides
        .iter()
        .map(|o| crate::case::Override::parse(o).map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    let loaded = crate::case::LoadedCase::load(case, Some(&args.levels[0]), &overrides)?;
    let v = loaded
        .case
        .bodies
        .iter()
        .find(|b| b.name == "projectile")
        .map(|b| nalgebra::Vector3::from(b.velocity).norm())
        .context("a convergence study needs a body `projectile`")?;
    let specs: Vec<RunSpec> =
        args.levels.iter().map(|level| spec(&args.campaign, case, v, out.join(level), Some(level.clone()))).collect();
    let records = launcher.run_all(&specs)?;
    let data: Vec<(f64, f64)> = records.iter().map(|r| (r.nodes as f64, r.residual_velocity)).collect();
    let (v_inf, c, alpha, rms) = campaign::fit_convergence(&data)?;
    let mut rows = String::from("level,nodes,material_points,residual_velocity,wall_time\n");
    for (level, r) in args.levels.iter().zip(&records) {
        rows.push_str(&format!("{level},{},{},{},{}\n", r.nodes, r.material_points, r.residual_velocity, r.wall_time));
        println!("{level}: {} nodes, residual velocity {:.2} m/s ({:.0} s)", r.nodes, r.residual_velocity, r.wall_time);
    }
    rows.push_str(&format!("# fit v_r - v_inf = C N^alpha: v_inf = {v_inf}, C = {c}, alpha = {alpha}, rms = {rms}\n"));
    println!(
        "fit v_r - v_inf = C N^alpha: v_inf = {v_inf:.2} m/s, C = {c:.4e}, alpha = {alpha:.3} (rms {rms:.2e} m/s)"
    );
    // A power law needs monotone data; at a bound of the search the fit means nothing.
    let mut by_nodes = data.clone();
    by_nodes.sort_by(|a, b| a.0.total_cmp(&b.0));
    let steps: Vec<f64> = by_nodes.windows(2).map(|w| w[1].1 - w[0].1).collect();
    let monotone = steps.iter().all(|d| *d <= 0.0) || steps.iter().all(|d| *d >= 0.0);
    if !monotone || alpha <= -3.999 || alpha >= -0.0501 {
        let (last, before) = (by_nodes[by_nodes.len() - 1], by_nodes[by_nodes.len() - 2]);
        println!(
            "note: the residual velocities are {}; alpha = {alpha:.3} is at a bound of its search range [-4, -0.05], so the power law does not describe them: the two finest levels differ by {:.2} m/s ({:.2}%)",
            if monotone { "monotone in N" } else { "not monotone in N" },
            last.1 - before.1,
            100.0 * (last.1 - before.1) / last.1
        );
    }
    let csv = out.join("convergence.csv");
    crate::io::write_atomic(&csv, rows.as_bytes()).with_context(|| format!("{}: cannot write", csv.display()))?;
    println!("wrote {}", csv.display());
    let (n0, n1) = data.iter().fold((f64::INFINITY, 0.0f64), |(a, b), (n, _)| (a.min(*n), b.max(*n)));
    let line = (0..=50).map(|i| n0 * (n1 / n0).powf(i as f64 / 50.0)).map(|n| (n, (c * n.powf(alpha)).abs())).collect();
    let figure = Figure {
        title: format!("Convergence: v_inf = {v_inf:.1} m/s, alpha = {alpha:.2}"),
        x_label: "nodes N".into(),
        y_label: "|v_r - v_inf| (m/s)".into(),
        series: vec![
            Series::new("simulated", data.iter().map(|(n, vr)| (*n, (vr - v_inf).abs())).collect(), Draw::Points),
            Series::new(format!("|C| N^{alpha:.2}"), line, Draw::Line),
        ],
        log_log: true,
    };
    for p in figure.write(&out.join("convergence"))? {
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// `otm-var fit recht-ipson`.
pub fn fit_recht_ipson(csv: &Path) -> Result<()> {
    let records = campaign::read_records(csv)?;
    if records.is_empty() {
        bail!("{}: no runs to fit (an empty or header-only table)", csv.display());
    }
    for (i, r) in records.iter().enumerate() {
        let finite =
            r.thickness_mm > 0.0 && r.thickness_mm.is_finite() && r.impact_speed > 0.0 && r.impact_speed.is_finite();
        if !finite || (r.usable() && !(r.residual_velocity >= 0.0 && r.residual_velocity.is_finite())) {
            bail!(
                "{}: row {}: thickness_mm ({}) and impact_speed ({}) must be positive and finite, residual_velocity ({}) finite and >= 0",
                csv.display(),
                i + 2,
                r.thickness_mm,
                r.impact_speed,
                r.residual_velocity
            );
        }
    }
    let (mut text, mut series, mut skipped) = (String::new(), Vec::new(), Vec::new());
    for (g, group) in by_thickness(&records).values().enumerate() {
        let h = group[0].thickness_mm;
        // Runs that ended in a numerical failure measured nothing; unsettled ones decided nothing.
        let points: Vec<(f64, f64)> =
            group.iter().filter(|r| r.usable()).map(|r| (r.impact_speed, r.residual_velocity)).collect();
        // A thickness that cannot be fitted (a partial campaign) is reported and left out.
        let (a, p, v_bl, rms) = match campaign::fit_recht_ipson(&points) {
            Ok(fit) => fit,
            Err(e) => {
                println!("thickness {h} mm: not fitted: {e}");
                skipped.push(format!("thickness {h} mm: {e}"));
                continue;
            }
        };
        let perforating: Vec<&&RunRecord> = group.iter().filter(|r| r.perforated && r.usable()).collect();
        let a_plug = perforating.iter().map(|r| r.projectile_mass / (r.projectile_mass + r.plug_mass)).sum::<f64>()
            / perforating.len() as f64;
        println!(
            "thickness {h} mm: a = {a:.4}, p = {p:.3}, v_bl = {v_bl:.1} m/s (rms {rms:.2} m/s); m_p / (m_p + m_plug) = {a_plug:.4} from {} perforating runs",
            perforating.len()
        );
        text.push_str(&format!(
            "[\"{h}mm\"]\na = {a}\np = {p}\nballistic_limit = {v_bl}\nrms_residual = {rms}\nmass_ratio_from_plugs = {a_plug}\nperforating_runs = {}\n\n",
            perforating.len()
        ));
        series.push(Series::new(format!("{} (simulated)", label(h)), points.clone(), Draw::Points).coloured(g));
        let curve = recht_ipson_curve(&points, a, p, v_bl);
        series.push(
            Series::new(format!("{}: a={a:.3} p={p:.2} v_bl={v_bl:.0}", label(h)), curve, Draw::Line).coloured(g),
        );
    }
    if series.is_empty() {
        bail!("{}: {}", csv.display(), skipped.join("; "));
    }
    let base = csv.with_extension("");
    let toml_path = PathBuf::from(format!("{}-recht-ipson.toml", base.display()));
    crate::io::write_atomic(&toml_path, text.as_bytes())
        .with_context(|| format!("{}: cannot write", toml_path.display()))?;
    println!("wrote {}", toml_path.display());
    let figure = Figure {
        title: "Recht-Ipson fit".into(),
        x_label: "impact speed (m/s)".into(),
        y_label: "residual velocity (m/s)".into(),
        series,
        log_log: false,
    };
    for p in figure.write(&PathBuf::from(format!("{}-recht-ipson", base.display())))? {
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// The booked terms of the energy budget, bottom of the stack first (history.csv columns).
const BUDGET: [(&str, &str); 8] = [
    ("kinetic_energy", "kinetic"),
    ("internal_energy", "internal (stored)"),
    ("plastic_work", "plastic work"),
    ("erosion_energy", "erosion"),
    ("heating_energy", "heating (thermal softening)"),
    ("contact_energy", "seizing contact"),
    ("transfer_energy", "velocity transfer"),
    ("mass_scaling_energy", "mass scaling"),
];

/// The stacked energy budget of one run (`energy-budget.png/svg`): the booked terms stacked
/// over time, against the energy supplied, `E_0 + W_ext`; the gap between the stack's top and
/// that line is the unbooked energy. Nothing is drawn for a history without the budget's
/// columns (written before they existed).
fn plot_energy_budget(history: &Path) -> Result<Vec<PathBuf>> {
    let mut reader = csv::Reader::from_path(history).with_context(|| format!("{}: cannot read", history.display()))?;
    let headers = reader.headers().with_context(|| format!("{}: no header", history.display()))?.clone();
    let column = |name: &str| headers.iter().position(|h| h == name);
    let (Some(time), Some(external)) = (column("time"), column("external_work")) else {
        return Ok(Vec::new());
    };
    let Some(columns) = BUDGET.iter().map(|(c, _)| column(c)).collect::<Option<Vec<usize>>>() else {
        return Ok(Vec::new());
    };
    let mut stacks: Vec<Vec<(f64, f64)>> = vec![Vec::new(); BUDGET.len()];
    let mut supplied = Vec::new();
    let mut initial = None;
    for (i, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{}: row {}", history.display(), i + 2))?;
        let value = |c: usize| row[c].parse::<f64>().unwrap_or(f64::NAN);
        let terms: Vec<f64> = columns.iter().map(|&c| value(c)).collect();
        let start = *initial.get_or_insert_with(|| terms.iter().sum::<f64>() - value(external));
        if i % 10 != 0 {
            continue;
        }
        let t = value(time) * 1e6;
        let mut top = 0.0;
        for (stack, term) in stacks.iter_mut().zip(&terms) {
            top += term;
            stack.push((t, top));
        }
        supplied.push((t, start + value(external)));
    }
    let mut series: Vec<Series> = BUDGET
        .iter()
        .zip(stacks)
        .enumerate()
        .map(|(k, ((_, label), pts))| Series::new(*label, pts, Draw::Area).coloured(k))
        .rev()
        .collect();
    series.push(Series::new("supplied: E0 + external work", supplied, Draw::Line).coloured(5));
    Figure {
        title: "Energy budget (stacked)".into(),
        x_label: "time (us)".into(),
        y_label: "energy (J)".into(),
        series,
        log_log: false,
    }
    .write(&history.with_file_name("energy-budget"))
}

/// Energy and projectile-velocity histories of one run (`energy.png/svg`,
/// `projectile-velocity.png/svg` in its directory).
pub fn plot_run(directory: &Path) -> Result<Vec<PathBuf>> {
    let history = directory.join("history.csv");
    let mut reader = csv::Reader::from_path(&history).with_context(|| format!("{}: cannot read", history.display()))?;
    let headers = reader.headers().with_context(|| format!("{}: no header", history.display()))?.clone();
    let column = |name: &str| {
        headers.iter().position(|h| h == name).with_context(|| format!("{}: no column `{name}`", history.display()))
    };
    let names = ["kinetic_energy", "internal_energy", "dissipated_energy", "external_work", "total_energy"];
    let time = column("time")?;
    let columns: Vec<usize> = names.iter().map(|n| column(n)).collect::<Result<_>>()?;
    let mut energy: Vec<Vec<(f64, f64)>> = vec![Vec::new(); names.len()];
    for (i, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{}: row {}", history.display(), i + 2))?;
        let t: f64 = row[time].parse().unwrap_or(f64::NAN) * 1e6;
        // Every step is a row: a few thousand points per curve are plenty.
        if i % 10 != 0 {
            continue;
        }
        for (k, c) in columns.iter().enumerate() {
            energy[k].push((t, row[*c].parse().unwrap_or(f64::NAN)));
        }
    }
    let mut written = Figure {
        title: "Energy".into(),
        x_label: "time (us)".into(),
        y_label: "energy (J)".into(),
        series: names.iter().zip(energy).map(|(n, pts)| Series::new(*n, pts, Draw::Line)).collect(),
        log_log: false,
    }
    .write(&directory.join("energy"))?;
    written.extend(plot_energy_budget(&history)?);
    let bodies = directory.join("bodies.csv");
    let mut reader = csv::Reader::from_path(&bodies).with_context(|| format!("{}: cannot read", bodies.display()))?;
    let headers = reader.headers().with_context(|| format!("{}: no header", bodies.display()))?.clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).with_context(|| format!("{}: no column `{name}`", bodies.display()))
    };
    let (t, body, vz) = (col("time")?, col("body")?, col("velocity_z")?);
    let mut velocity = Vec::new();
    for row in reader.records() {
        let row = row.with_context(|| format!("{}: a bad row", bodies.display()))?;
        if &row[body] == "projectile" {
            velocity
                .push((row[t].parse::<f64>().unwrap_or(f64::NAN) * 1e6, -row[vz].parse::<f64>().unwrap_or(f64::NAN)));
        }
    }
    if !velocity.is_empty() {
        written.extend(
            Figure {
                title: "Projectile velocity".into(),
                x_label: "time (us)".into(),
                y_label: "velocity along -z (m/s)".into(),
                series: vec![Series::new("projectile", velocity, Draw::LineAndPoints)],
                log_log: false,
            }
            .write(&directory.join("projectile-velocity"))?,
        );
    }
    written.extend(crate::io::pictures::ballistic_pictures(directory)?);
    Ok(written)
}

/// `otm-var campaign task ROUND INDEX`: one task of a Slurm round runs (or resumes) its run
/// exactly as a local job does; its messages go to the task's log.
pub fn task(round: &Path, index: usize) -> Result<()> {
    let r = crate::ballistics::slurm::read_round(round)?;
    let Some(run) = r.runs.get(index) else {
        bail!("{}: no task {index} (the round has {} runs)", round.display(), r.runs.len());
    };
    // Slurm signals every process of the task (at its time limit, or on scancel): the run
    // checkpoints and writes its summary; this process waits for it instead of ending first.
    let _ = ctrlc::set_handler(|| eprintln!("otm-var campaign task: signalled; waiting for the run to checkpoint"));
    Launcher::for_round(&r).run_one(run)
}
