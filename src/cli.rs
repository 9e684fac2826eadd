//! The command line: a thin layer over the library. Every error becomes one line on stderr
//! and a non-zero exit status.

use crate::case::{LoadedCase, Override};
use crate::discretisation::Discretisation;
use crate::inspect;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "otm-var", version, about = "Optimal Transportation Meshfree solver for impact mechanics")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Case selection shared by the commands that read a case.
#[derive(Args, Debug, Clone)]
pub struct CaseArgs {
    /// The case file (TOML).
    pub case: PathBuf,
    /// Override a key: `--set bodies.projectile.velocity=[0,0,-300]` (repeatable; VALUE is TOML).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
    /// Resolution level: applies the case's `[levels.NAME]` overrides.
    #[arg(long)]
    pub level: Option<String>,
}

impl CaseArgs {
    pub fn load(&self) -> Result<LoadedCase> {
        self.load_in_mode(None)
    }

    /// Load with `--mode` as the last override of `run.mode`, so that the case is validated
    /// in the mode it runs in (a `cfl` above 1 is the variational mode's to take).
    pub fn load_in_mode(&self, mode: Option<&str>) -> Result<LoadedCase> {
        let mut overrides = self
            .overrides
            .iter()
            .map(|o| Override::parse(o).map_err(anyhow::Error::msg))
            .collect::<Result<Vec<_>>>()?;
        if let Some(mode) = mode {
            overrides.push(Override::parse(&format!("run.mode=\"{mode}\"")).map_err(anyhow::Error::msg)?);
        }
        Ok(LoadedCase::load(&self.case, self.level.as_deref(), &overrides)?)
    }
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PathArg {
    Uniaxial,
    Shear,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ModeArg {
    Explicit,
    Variational,
}

/// Options of `otm-var run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub case: CaseArgs,
    /// Time integrator (overrides `run.mode`).
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Output directory (overrides `output.directory`; default `out/RUN_NAME`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (0 = all cores; overrides `solver.threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Write into an output directory that already holds a run (files of the same names are
    /// replaced; nothing else is deleted).
    #[arg(long)]
    pub force: bool,
    /// Fail material points whose constitutive update fails (det F <= 0, non-finite values)
    /// instead of stopping; they are counted in the summary (`kept_going_failures`).
    #[arg(long)]
    pub keep_going: bool,
}

/// Options of `otm-var resume`.
#[derive(Args, Debug, Clone)]
pub struct ResumeArgs {
    /// The output directory of the interrupted run (holds `checkpoint/`).
    pub directory: PathBuf,
    /// Worker threads (0 = all cores); results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run one simulation.
    Run(RunArgs),
    /// Continue an interrupted run from its last checkpoint (appending to its outputs).
    Resume(ResumeArgs),
    /// Validate a case without running it and print its discretisation summary.
    Check(CaseArgs),
    /// Research tools.
    #[command(subcommand)]
    Inspect(Inspect),
    /// Ballistic runs over impact speeds (and plate thicknesses) in parallel processes: a CSV
    /// of the measures and figures; resumable (finished runs are not redone).
    Sweep(SweepArgs),
    /// Bisection on perforation for the ballistic limit v_bl (per thickness); resumable.
    BallisticLimit(LimitArgs),
    /// Residual velocity at several resolution levels and the fit v_r - v_inf = C N^alpha.
    Convergence(ConvergenceArgs),
    /// Fits of campaign results.
    #[command(subcommand)]
    Fit(Fit),
    /// Figures of one run: energy and projectile velocity histories.
    Plot {
        /// The run's output directory.
        directory: PathBuf,
    },
}

/// Options shared by the campaign commands.
#[derive(Args, Debug, Clone)]
pub struct CampaignArgs {
    /// The case file (a ballistic case: bodies `projectile` and `plate`).
    pub case: PathBuf,
    /// Override a key of every run (repeatable).
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
    /// Resolution level of every run.
    #[arg(long)]
    pub level: Option<String>,
    /// Runs at a time (parallel processes).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Threads per run (default: the cores shared among the jobs).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output directory of the campaign (default `out/campaign/CASE-NAME`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pass --keep-going to every run.
    #[arg(long)]
    pub keep_going: bool,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
}

/// Options of `otm-var sweep`.
#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    #[command(flatten)]
    pub campaign: CampaignArgs,
    /// Impact speeds (m/s): `A:B:STEP` or a comma-separated list.
    #[arg(long)]
    pub speeds: String,
    /// Plate thicknesses (mm), comma-separated: the sibling cases `...-Hmm.toml`.
    #[arg(long, value_delimiter = ',')]
    pub thicknesses: Vec<String>,
}

/// Options of `otm-var ballistic-limit`.
#[derive(Args, Debug, Clone)]
pub struct LimitArgs {
    #[command(flatten)]
    pub campaign: CampaignArgs,
    /// Plate thicknesses (mm), comma-separated (default: the case's own).
    #[arg(long = "thickness", alias = "thicknesses", value_delimiter = ',')]
    pub thicknesses: Vec<String>,
    /// Speed range `LO:HI` (m/s): LO must not perforate, HI must.
    #[arg(long, default_value = "100:400")]
    pub range: String,
    /// Stop when the bracket is narrower than this (m/s).
    #[arg(long, default_value_t = 5.0)]
    pub tolerance: f64,
}

/// Options of `otm-var convergence`.
#[derive(Args, Debug, Clone)]
pub struct ConvergenceArgs {
    #[command(flatten)]
    pub campaign: CampaignArgs,
    /// Resolution levels, comma-separated, at least three (coarsest first).
    #[arg(long, value_delimiter = ',')]
    pub levels: Vec<String>,
}

#[derive(Subcommand, Debug)]
pub enum Fit {
    /// Fit v_r = a (v_i^p - v_bl^p)^(1/p) (METHOD 7) to a sweep's CSV, per thickness, and
    /// compare a with m_p / (m_p + m_plug) from the measured plug masses.
    RechtIpson {
        /// The sweep's CSV.
        csv: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
pub enum Inspect {
    /// LME shape functions of a node cloud at given points, as CSV
    /// `point,node,value,d_dx[,d_dy[,d_dz]]` (1, 2 or 3 dimensions from the CSV columns).
    ShapeFunctions {
        /// Node coordinates, CSV with 1-3 columns (optional header line starting with a letter).
        #[arg(long)]
        nodes: PathBuf,
        /// Evaluation points, CSV with the same number of columns.
        #[arg(long)]
        points: PathBuf,
        /// Nodal spacing h (beta = gamma / h^2).
        #[arg(long)]
        spacing: f64,
        /// Locality parameter gamma.
        #[arg(long, default_value_t = 1.8)]
        gamma: f64,
        /// Cut-off tolerance that sets the support radius.
        #[arg(long, default_value_t = 1e-6)]
        tolerance: f64,
    },
    /// Drive one material point of a case's material along a homogeneous path; prints CSV
    /// `strain,stress,plastic_strain,temperature,stored_energy,dissipated_energy`
    /// (logarithmic axial strain and Cauchy stress for uniaxial stress, shear strain and shear
    /// stress for simple shear; energies per unit reference volume).
    Material {
        #[command(flatten)]
        case: CaseArgs,
        /// The material's name in the case.
        #[arg(long)]
        material: String,
        /// `uniaxial` (uniaxial stress) or `shear` (simple shear).
        #[arg(long, value_enum)]
        path: PathArg,
        /// Strain rate (1/s): logarithmic axial rate, or shear rate.
        #[arg(long)]
        strain_rate: f64,
        /// Final strain (negative for compression).
        #[arg(long = "to", allow_hyphen_values = true)]
        to: f64,
        /// Keep the heating of the update (default: isothermal, temperature held).
        #[arg(long)]
        adiabatic: bool,
        /// Load increments.
        #[arg(long, default_value_t = 1000)]
        increments: usize,
    },
    /// Counts, volumes, masses, spacings and neighbour statistics per body; with --out, the
    /// clouds as VTK `.vtu` files.
    Discretisation {
        #[command(flatten)]
        case: CaseArgs,
        /// Directory for `BODY-nodes.vtu` and `BODY-points.vtu`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Run the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => run_case(&args)?,
        Command::Resume(args) => resume_run(&args)?,
        Command::Check(args) => {
            let loaded = args.load()?;
            let d = Discretisation::from_case(&loaded)?;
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
            print!("{}", inspect::material_path(&loaded, &material, path, strain_rate, to, adiabatic, increments)?);
        }
        Command::Sweep(args) => crate::campaign_cli::sweep(&args)?,
        Command::BallisticLimit(args) => crate::campaign_cli::ballistic_limit(&args)?,
        Command::Convergence(args) => crate::campaign_cli::convergence(&args)?,
        Command::Fit(Fit::RechtIpson { csv }) => crate::campaign_cli::fit_recht_ipson(&csv)?,
        Command::Plot { directory } => {
            for path in crate::campaign_cli::plot_run(&directory)? {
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
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Files by which an output directory is recognised as holding a run.
const RUN_FILES: [&str; 4] = ["summary.toml", "history.csv", "run.pvd", crate::io::checkpoint::DIRECTORY];

/// `otm-var run`: one simulation with progress, outputs and a clean end on Ctrl-C.
pub fn run_case(args: &RunArgs) -> Result<()> {
    let mode = args.mode.map(|m| format!("{m:?}").to_lowercase());
    let loaded = args.case.load_in_mode(mode.as_deref())?;
    let directory = args
        .out
        .clone()
        .or_else(|| loaded.case.output.directory.as_ref().map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("out").join(&loaded.case.run.name));
    if !args.force {
        if let Some(found) = RUN_FILES.iter().find(|f| directory.join(f).exists()) {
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
    session(&loaded, &directory, identity, None, threads, args.quiet)
}

/// `otm-var resume`: rebuild the case the run was started from, restore the checkpoint's state
/// and continue, appending to the run's outputs.
pub fn resume_run(args: &ResumeArgs) -> Result<()> {
    let checkpoint = crate::io::checkpoint::read(&args.directory)?;
    let identity = checkpoint.identity.clone();
    let case =
        CaseArgs { case: identity.case.clone(), overrides: identity.overrides.clone(), level: identity.level.clone() };
    let loaded = case.load_in_mode(identity.mode.as_deref()).context("reloading the run's case")?;
    let threads = args.threads.unwrap_or(loaded.case.solver.threads as usize);
    session(&loaded, &args.directory, identity, Some(checkpoint), threads, args.quiet)
}

/// One session of a run (fresh or resumed): thread pool, signal handling, progress, the run
/// loop, and the one-line report.
fn session(
    loaded: &LoadedCase,
    directory: &std::path::Path,
    identity: crate::io::checkpoint::RunIdentity,
    resume: Option<crate::io::checkpoint::Checkpoint>,
    threads: usize,
    quiet: bool,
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
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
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
            identity,
            interrupt: &interrupt,
            resume: resume_state,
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
            Outcome::Failed(e) => anyhow::bail!(
                "numerical failure at {e} (final frame marking the point, and summary, written to {})",
                directory.display()
            ),
        }
    })
}
