//! The command line: a thin layer over the library. Every error becomes one line on stderr
//! and a non-zero exit status.

pub mod args;
pub mod campaign;
pub mod inspect;

use crate::case::LoadedCase;
use crate::kinematics::discretisation::Discretisation;
use anyhow::{Context, Result};
use args::{CampaignCommand, CaseArgs, Cli, Command, Fit, Inspect, PathArg, ResumeArgs, RunArgs};
use clap::Parser;
use std::path::PathBuf;
use variational::paths::LoadPath;

/// Run the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => run_case(&args)?,
        Command::Resume(args) => resume_run(&args)?,
        Command::Check(args) => {
            let loaded = args.load()?;
            let d = Discretisation::from_case(&loaded)?;
            // The conditions select their nodes: one that selects none cannot run.
            crate::physics::boundary::Constraints::from_case(&loaded, &d)?;
            print!("{}", inspect::discretisation_summary(&loaded, &d));
            println!("case {} is valid", args.case.display());
        }
        Command::Inspect(Inspect::ShapeFunctions { nodes, points, spacing, gamma, tolerance }) => {
            let n = inspect::read_coordinates(&nodes)?;
            let p = inspect::read_coordinates(&points)?;
            print!("{}", inspect::shape_function_table(&n, &p, spacing, gamma, tolerance)?);
        }
        Command::Inspect(Inspect::Material { case, material, path, strain_rate, to, adiabatic, increments }) => {
            let loaded = case.load()?;
            let path = match path {
                PathArg::Uniaxial => LoadPath::UniaxialStress,
                PathArg::Shear => LoadPath::SimpleShear,
            };
            print!("{}", inspect::material_path(&loaded, &material, path, strain_rate, to, adiabatic, increments)?);
        }
        Command::Sweep(args) => campaign::sweep(&args)?,
        Command::BallisticLimit(args) => campaign::ballistic_limit(&args)?,
        Command::Convergence(args) => campaign::convergence(&args)?,
        Command::Fit(Fit::RechtIpson { csv }) => campaign::fit_recht_ipson(&csv)?,
        Command::Campaign(CampaignCommand::Status { directory }) => {
            print!("{}", crate::ballistics::slurm::status_report(&directory)?)
        }
        Command::Campaign(CampaignCommand::Task { round, index }) => campaign::task(&round, index)?,
        Command::Plot { directory } => {
            for path in campaign::plot_run(&directory)? {
                println!("wrote {}", path.display());
            }
        }
        Command::Inspect(Inspect::Discretisation { case, out }) => {
            let loaded = case.load()?;
            let d = Discretisation::from_case(&loaded)?;
            print!("{}", inspect::discretisation_summary(&loaded, &d));
            if let Some(dir) = out {
                for path in inspect::write_discretisation_vtk(&d, &dir).context("writing the clouds")? {
                    println!("wrote {}", path.display());
                }
            }
        }
    }
    Ok(())
}

/// Entry point of the binary: parse, run, report one line on failure.
pub fn main() -> std::process::ExitCode {
    // A closed stdout (`otm-var check CASE | head`) ends the process quietly, as any Unix
    // tool does, instead of panicking in `println!` (Rust ignores SIGPIPE by default).
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A detached Slurm round: what was submitted is the command's result.
        Err(e) if e.downcast_ref::<crate::ballistics::slurm::Detached>().is_some() => {
            println!("otm-var: {e}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            std::process::ExitCode::FAILURE
        }
    }
}

/// `otm-var run`: one simulation with progress, outputs and a clean end on Ctrl-C.
pub fn run_case(args: &RunArgs) -> Result<()> {
    let mode = args.mode.map(|m| format!("{m:?}").to_lowercase());
    let loaded = args.case.load_in_mode(mode.as_deref())?;
    let directory = args
        .out
        .clone()
        .or_else(|| loaded.case.output.directory.as_ref().map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("out").join(&loaded.case.run.name));
    // The lock first: two runs started at once into one directory must not both pass the
    // check below and then write over each other.
    let lock = crate::io::OutputLock::acquire(&directory)?;
    if !args.force {
        // Any entry a run writes marks the directory as holding one (a run killed before its
        // first table leaves only some of them).
        if let Some(found) =
            crate::io::output::ENTRIES.iter().find(|f| std::fs::symlink_metadata(directory.join(f)).is_ok())
        {
            anyhow::bail!(
                "{}: holds the output of an earlier run ({found}); refusing to overwrite it: choose another --out, `otm-var resume {}`, or pass --force",
                directory.display(),
                directory.display()
            );
        }
    }
    let identity = crate::io::checkpoint::RunIdentity {
        case: std::path::absolute(&args.case.case).unwrap_or_else(|_| args.case.case.clone()),
        level: args.case.level.clone(),
        overrides: args.case.overrides.clone(),
        mode,
        keep_going: args.keep_going,
    };
    let threads = args.threads.unwrap_or(loaded.case.solver.threads as usize);
    let options =
        SessionOptions { threads, quiet: args.quiet, checkpoint_every: checkpoint_every(args.checkpoint_every)? };
    session(&loaded, &directory, identity, None, options, lock)
}

/// `otm-var resume`: rebuild the case the run was started from, restore the checkpoint's state
/// and continue, appending to the run's outputs.
pub fn resume_run(args: &ResumeArgs) -> Result<()> {
    if !args.directory.is_dir() {
        anyhow::bail!("{}: no such run directory", args.directory.display());
    }
    let lock = crate::io::OutputLock::acquire(&args.directory)?;
    let checkpoint = crate::io::checkpoint::read(&args.directory)?;
    let identity = checkpoint.identity.clone();
    let case =
        CaseArgs { case: identity.case.clone(), overrides: identity.overrides.clone(), level: identity.level.clone() };
    let loaded = case.load_in_mode(identity.mode.as_deref()).context("reloading the run's case")?;
    let threads = args.threads.unwrap_or(loaded.case.solver.threads as usize);
    let options =
        SessionOptions { threads, quiet: args.quiet, checkpoint_every: checkpoint_every(args.checkpoint_every)? };
    session(&loaded, &args.directory, identity, Some(checkpoint), options, lock)
}

/// `--checkpoint-every SECONDS`, refused unless a number of seconds >= 0.
pub fn checkpoint_every(seconds: Option<f64>) -> Result<Option<f64>> {
    match seconds {
        Some(s) if !(s >= 0.0 && s.is_finite()) => {
            anyhow::bail!("--checkpoint-every: wall seconds between checkpoints must be a finite number >= 0, not {s}")
        }
        s => Ok(s),
    }
}

/// How a session runs: worker threads, progress display, wall-clock checkpoints.
struct SessionOptions {
    threads: usize,
    quiet: bool,
    /// `--checkpoint-every`: wall seconds between checkpoints.
    checkpoint_every: Option<f64>,
}

/// One session of a run (fresh or resumed): thread pool, signal handling, progress, the run
/// loop, and the one-line report.
fn session(
    loaded: &LoadedCase,
    directory: &std::path::Path,
    identity: crate::io::checkpoint::RunIdentity,
    resume: Option<crate::io::checkpoint::Checkpoint>,
    SessionOptions { threads, quiet, checkpoint_every }: SessionOptions,
    // Held to the end of the session.
    _lock: crate::io::OutputLock,
) -> Result<()> {
    use crate::driver::{self, Outcome};
    use std::io::IsTerminal;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building the thread pool")?;
    let interrupt = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupt.clone();
        // A second handler cannot be installed in the same process (tests call this twice):
        // the first one already sets a flag we share.
        // The first interrupt ends the run cleanly after its step (checkpoint, frame,
        // summary); a second one ends the process at once, whatever it is doing (every file
        // on disk is whole: all are written atomically).
        let _ = ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::Relaxed) {
                eprintln!("otm-var: interrupted again: stopping at once (the files on disk are complete, the last checkpoint is the one to resume)");
                std::process::exit(130);
            }
        });
    }
    pool.install(|| -> Result<()> {
        let mut sim = crate::simulation::Simulation::new(loaded)?;
        sim.settings.keep_going = identity.keep_going;
        let fields = &loaded.case.output.fields;
        let (mut writer, resume_state) = match resume {
            Some(c) => {
                c.simulation.restore(&mut sim)?;
                let d = c.driver;
                let writer = crate::io::output::OutputWriter::resume(
                    directory,
                    fields,
                    d.history_rows,
                    d.bodies_rows,
                    d.frames.clone(),
                )?;
                (writer, Some(d))
            }
            None => (crate::io::output::OutputWriter::new(directory, fields)?, None),
        };
        let end = loaded.case.run.end_time;
        let terminal = std::io::stderr().is_terminal() && !quiet;
        let bar = terminal.then(|| {
            let bar = indicatif::ProgressBar::new(1000);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:30} {percent:>3}% step {msg} eta {eta}")
                    .expect("valid template"),
            );
            bar
        });
        let mut last_line = std::time::Instant::now();
        if !quiet {
            eprintln!(
                "otm-var: {} ({} nodes, {} material points, {} threads) -> {}{}",
                loaded.case.run.name,
                sim.nodes.len(),
                sim.points.len(),
                rayon::current_num_threads(),
                directory.display(),
                if resume_state.is_some() { format!(" (resumed at step {}, t = {:.6e} s)", sim.step, sim.time) } else { String::new() }
            );
        }
        let mut progress = |p: &driver::Progress| {
            let line = format!(
                "{} t {:.3e}/{:.3e} s dt {:.3e} s energy error {:.2e}",
                p.sim.step,
                p.sim.time,
                end,
                p.sim.last.dt,
                p.conservation.relative_energy_error()
            );
            if let Some(bar) = &bar {
                bar.set_position((1000.0 * p.sim.time / end) as u64);
                bar.set_message(line);
            } else if !quiet && last_line.elapsed().as_secs_f64() > 10.0 {
                eprintln!("step {line} ({:.0}% in {:.0} s)", 100.0 * p.sim.time / end, p.wall_seconds);
                last_line = std::time::Instant::now();
            }
        };
        let control = driver::RunControl {
            output_interval: loaded.case.run.output_interval,
            checkpoint_interval: loaded.case.output.checkpoint_interval,
            checkpoint_every,
            identity,
            interrupt: &interrupt,
            resume: resume_state,
            stop_when_settled: loaded.case.run.stop_when_settled,
            mode_after_exit: loaded.case.run.mode_after_exit.map(|m| (m, loaded.case.run.cfl_after_exit)),
            hole_settle_limit: loaded.case.run.hole_settle_limit,
        };
        let result = driver::run(&mut sim, &mut writer, control, &mut progress)?;
        if let Some(bar) = &bar {
            bar.finish_and_clear();
        }
        let rate = result.steps as f64 * sim.points.len() as f64 / result.wall_seconds.max(1e-9);
        match result.outcome {
            Outcome::Completed => {
                if !quiet {
                    eprintln!(
                        "otm-var: completed {} steps to t = {:.4e} s in {:.1} s ({:.3e} material-point-steps/s); relative energy error {:.3e}; outputs in {}",
                        result.steps,
                        sim.time,
                        result.wall_seconds,
                        rate,
                        result.conservation.relative_energy_error(),
                        directory.display()
                    );
                }
                Ok(())
            }
            Outcome::Interrupted => anyhow::bail!(
                "interrupted at step {}, t = {:.6e} s: checkpoint, last frame and summary written to {} (continue with `otm-var resume {}`)",
                sim.step,
                sim.time,
                directory.display(),
                directory.display()
            ),
            Outcome::OutputFailed(e) => anyhow::bail!(
                "output failed at step {}, t = {:.6e} s: {e} (the run stopped; the summary in {} says so)",
                sim.step,
                sim.time,
                directory.display()
            ),
            Outcome::Failed(e) => anyhow::bail!(
                "numerical failure at {e} (final frame marking the point, and summary, written to {})",
                directory.display()
            ),
        }
    })
}
