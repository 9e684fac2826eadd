//! The command line's arguments (clap): the commands, their options, and the case selection
//! they share.

use crate::case::{LoadedCase, Override};
use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};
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
    /// Also write a checkpoint every SECONDS of wall time (0: after every step), so that a
    /// run killed without warning resumes from it; the results do not change.
    #[arg(long, value_name = "SECONDS")]
    pub checkpoint_every: Option<f64>,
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
    /// As for `run`: a checkpoint every SECONDS of wall time as well.
    #[arg(long, value_name = "SECONDS")]
    pub checkpoint_every: Option<f64>,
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
    /// Campaign bookkeeping: `campaign status DIR`.
    #[command(subcommand)]
    Campaign(CampaignCommand),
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
    /// Take a finished run of this campaign directory instead of running it again
    /// (repeatable): one with the same case file, level, overrides and --keep-going. The copy
    /// names its source in `reused-from.txt`.
    #[arg(long, value_name = "DIR")]
    pub reuse: Vec<PathBuf>,
    /// No progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Every run also checkpoints every SECONDS of wall time: a run killed without warning
    /// (the session or the node ended) resumes from its last checkpoint when the campaign is
    /// run again, instead of starting over.
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0)]
    pub checkpoint_every: f64,
    /// Where the runs execute: `local` (child processes, --jobs at a time) or `slurm` (one
    /// `sbatch --array` job per round: the sweep is one round, the bisection one per step).
    #[arg(long, value_enum, default_value_t = SchedulerArg::Local)]
    pub scheduler: SchedulerArg,
    /// Slurm partition of the tasks.
    #[arg(long)]
    pub slurm_partition: Option<String>,
    /// Slurm time limit of each task (`MINUTES`, `HH:MM:SS`, `D-HH`, ...).
    #[arg(long)]
    pub slurm_time: Option<String>,
    /// CPUs per Slurm task (default: --threads, or 1); each run uses that many threads.
    #[arg(long)]
    pub cpus_per_task: Option<usize>,
    /// A further `sbatch` option, passed through as given (repeatable):
    /// `--sbatch-option=--account=abc`.
    #[arg(long = "sbatch-option", value_name = "OPTION", allow_hyphen_values = true)]
    pub sbatch_options: Vec<String>,
    /// Slurm: submit the round and exit without waiting (`otm-var campaign status DIR` then
    /// says where it stands; the same command again collects it or continues).
    #[arg(long)]
    pub detach: bool,
}

/// Where a campaign's runs execute.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum SchedulerArg {
    Local,
    Slurm,
}

/// `otm-var campaign ...`.
#[derive(Subcommand, Debug)]
pub enum CampaignCommand {
    /// Where every run of a campaign stands: done, running, pending, failed (with its Slurm
    /// log), interrupted.
    Status {
        /// The campaign's output directory.
        directory: PathBuf,
    },
    /// One task of a Slurm round (run by the batch script, not by hand).
    #[command(hide = true)]
    Task {
        /// The round's `round-K.toml`.
        round: PathBuf,
        /// The array task index.
        index: usize,
    },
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
    /// Also run four speeds within 30 m/s above each thickness's ballistic limit (limit + 7.5,
    /// 15, 22.5 and 30 m/s) and the fastest speed that did not perforate, read from a
    /// `ballistic-limit.csv` of `otm-var ballistic-limit`: the Recht-Ipson curve is steepest
    /// there, and the fit then has runs on both sides of the limit.
    #[arg(long, value_name = "CSV")]
    pub above_limits: Option<PathBuf>,
    /// Run nothing: write sweep.csv and the figures of the runs already finished (the partial
    /// table of an interrupted campaign; the others are named on stderr and left out).
    #[arg(long)]
    pub finished_only: bool,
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
