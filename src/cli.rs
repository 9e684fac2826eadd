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
        let overrides = self
            .overrides
            .iter()
            .map(|o| Override::parse(o).map_err(anyhow::Error::msg))
            .collect::<Result<Vec<_>>>()?;
        Ok(LoadedCase::load(&self.case, self.level.as_deref(), &overrides)?)
    }
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Validate a case without running it and print its discretisation summary.
    Check(CaseArgs),
    /// Research tools.
    #[command(subcommand)]
    Inspect(Inspect),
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
