//! Terminal ballistics (METHOD.md sections 1 and 7): the measures of one run (impact geometry,
//! residual velocity, plug, the hole and its gauge-pin area, the outcome monitor, the Taylor anvil) and
//! campaigns of runs (sweeps, bisection, convergence, Recht-Ipson fits), locally or as Slurm
//! array jobs.

pub mod campaign;
pub mod fits;
pub mod hole;
pub mod measures;
pub mod run_state;
pub mod slurm;
