//! Checkpoints: the complete state of a run (nodes, material points with all internal state,
//! shape functions, step counters, time-step state, the run loop's bookkeeping) in one binary
//! file, `checkpoint/state.bin`, written atomically (temporary file, fsync, rename, directory
//! fsync): the previous checkpoint stays in place until the new one is complete.
//!
//! Nothing is recomputed on resume, so a resumed run is bit-identical to the uninterrupted one
//! (the shape functions in particular are stored: re-evaluating them from the warm-start
//! multipliers would differ in the last bits). The format is postcard (serde); `FORMAT`
//! changes whenever the layout does.
//!
//! The file is `OTMVARCK`, the format (u32), the payload's length (u64) and its CRC-32 (u32),
//! then the payload: a flipped bit, a truncation or trailing bytes are refused by name before
//! anything is decoded, instead of resuming from a state that is not the run's.

use super::write_atomic;
use crate::action::interpolation::ShapeFunctions;
use crate::diagnostics::{Conservation, StageTimes, StepReport};
use crate::simulation::Simulation;
use crate::state::{MaterialPoints, Nodes};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Layout version of `state.bin`, and of the tables a resumed run appends to (15: history.csv
/// gained the indenter's force columns).
pub const FORMAT: u32 = 15;
/// The checkpoint directory inside a run's output directory.
pub const DIRECTORY: &str = "checkpoint";
const FILE: &str = "state.bin";
const MAGIC: &[u8; 8] = b"OTMVARCK";
/// Magic, format, payload length, payload CRC-32.
const HEADER: usize = 8 + 4 + 8 + 4;

/// How the run was started: enough to rebuild everything that is not state (materials,
/// settings, boundary conditions) from the case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// The case file (absolute).
    pub case: PathBuf,
    pub level: Option<String>,
    /// `--set` overrides as given (`PATH=VALUE`).
    pub overrides: Vec<String>,
    /// `--mode`, when given.
    pub mode: Option<String>,
    /// `--keep-going`.
    pub keep_going: bool,
}

/// The simulation's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulationState {
    pub step: u64,
    pub time: f64,
    pub external_work: f64,
    pub energy_accounts: crate::diagnostics::EnergyAccounts,
    pub last: StepReport,
    pub timings: StageTimes,
    pub last_transfer_blend: f64,
    pub kept_going_total: u64,
    pub melted_total: u64,
    pub distorted_total: u64,
    pub unsupported_total: u64,
    pub peak_added_mass: Vec<f64>,
    pub energy_target: Option<f64>,
    pub energy_root_failures: u64,
    pub largest_plastic_increment: f64,
    pub nodes: Nodes,
    pub points: MaterialPoints,
    pub shape: ShapeFunctions,
}

/// The run loop's bookkeeping at the checkpoint.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct DriverState {
    pub conservation: Conservation,
    /// The ballistic outcome watch, for ballistic cases.
    pub ballistics: Option<crate::ballistics::measures::BallisticMonitor>,
    pub next_output: f64,
    pub next_checkpoint: f64,
    pub last_frame_time: f64,
    /// Data rows of history.csv and bodies.csv written up to the checkpoint.
    pub history_rows: usize,
    pub bodies_rows: usize,
    /// The VTK frames listed in run.pvd: (time, part, file).
    pub frames: Vec<(f64, usize, String)>,
    /// Wall time of the run before this session (s).
    pub wall_seconds: f64,
    /// Steps before this session began.
    pub steps: u64,
}

/// Everything a checkpoint holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    pub identity: RunIdentity,
    pub simulation: SimulationState,
    pub driver: DriverState,
}

impl SimulationState {
    pub fn of(sim: &Simulation) -> Self {
        Self {
            step: sim.step,
            time: sim.time,
            external_work: sim.external_work,
            energy_accounts: sim.energy_accounts,
            last: sim.last,
            timings: sim.timings,
            last_transfer_blend: sim.last_transfer_blend,
            kept_going_total: sim.kept_going_total,
            melted_total: sim.melted_total,
            distorted_total: sim.distorted_total,
            unsupported_total: sim.unsupported_total,
            peak_added_mass: sim.peak_added_mass.clone(),
            energy_target: sim.energy_target,
            energy_root_failures: sim.energy_root_failures,
            largest_plastic_increment: sim.largest_plastic_increment,
            nodes: sim.nodes.clone(),
            points: sim.points.clone(),
            shape: sim.shape.clone(),
        }
    }

    /// Put this state into a simulation built from the same case; the array sizes must match.
    pub fn restore(self, sim: &mut Simulation) -> Result<()> {
        if self.nodes.len() != sim.nodes.len() || self.points.len() != sim.points.len() {
            bail!(
                "the checkpoint has {} nodes and {} material points, the case now gives {} and {}: the case file changed since the run started",
                self.nodes.len(),
                self.points.len(),
                sim.nodes.len(),
                sim.points.len()
            );
        }
        sim.step = self.step;
        sim.time = self.time;
        sim.external_work = self.external_work;
        sim.energy_accounts = self.energy_accounts;
        sim.last = self.last;
        sim.timings = self.timings;
        sim.last_transfer_blend = self.last_transfer_blend;
        sim.kept_going_total = self.kept_going_total;
        sim.melted_total = self.melted_total;
        sim.distorted_total = self.distorted_total;
        sim.unsupported_total = self.unsupported_total;
        sim.peak_added_mass = self.peak_added_mass;
        sim.energy_target = self.energy_target;
        sim.energy_root_failures = self.energy_root_failures;
        sim.largest_plastic_increment = self.largest_plastic_increment;
        sim.nodes = self.nodes;
        sim.points = self.points;
        sim.shape = self.shape;
        Ok(())
    }
}

/// Path of the checkpoint file of an output directory.
pub fn path(directory: &Path) -> PathBuf {
    directory.join(DIRECTORY).join(FILE)
}

/// Write atomically; the previous checkpoint is replaced only once this one is on disk.
pub fn write(directory: &Path, checkpoint: &Checkpoint) -> Result<()> {
    let payload = postcard::to_stdvec(checkpoint).context("serialising the checkpoint")?;
    let mut bytes = Vec::with_capacity(HEADER + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend(payload);
    let file = path(directory);
    write_atomic(&file, &bytes).with_context(|| format!("{}: cannot write the checkpoint", file.display()))
}

/// The layout version of an output directory's checkpoint, if it has one (read from its
/// header alone): a campaign resumes only what this solver can read.
pub fn format_of(directory: &Path) -> Option<u32> {
    use std::io::Read;
    let mut header = [0u8; 12];
    std::fs::File::open(path(directory)).ok()?.read_exact(&mut header).ok()?;
    (&header[..8] == MAGIC).then(|| u32::from_le_bytes(header[8..12].try_into().expect("4 bytes")))
}

/// Read the checkpoint of an output directory, refusing one that is not whole.
pub fn read(directory: &Path) -> Result<Checkpoint> {
    let file = path(directory);
    let bytes = std::fs::read(&file).with_context(|| format!("{}: no checkpoint to resume from", file.display()))?;
    decode(&bytes).with_context(|| format!("{}: refusing to resume from it", file.display()))
}

/// The checkpoint in `bytes` (a whole file).
fn decode(bytes: &[u8]) -> Result<Checkpoint> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        bail!("not an otm-var checkpoint");
    }
    let format = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if format != FORMAT {
        bail!("checkpoint format {format}, this otm-var reads format {FORMAT}");
    }
    if bytes.len() < HEADER {
        bail!("damaged checkpoint: {} bytes, shorter than its header", bytes.len());
    }
    let length = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let checksum = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let payload = &bytes[HEADER..];
    if payload.len() as u64 != length {
        bail!(
            "damaged checkpoint: {} bytes of state where the header says {length} ({})",
            payload.len(),
            if (payload.len() as u64) < length { "truncated" } else { "trailing bytes" }
        );
    }
    let found = crc32fast::hash(payload);
    if found != checksum {
        bail!("damaged checkpoint: checksum {found:08x} where the header says {checksum:08x}");
    }
    let (checkpoint, rest) = postcard::take_from_bytes(payload).context("damaged checkpoint: undecodable state")?;
    if !rest.is_empty() {
        bail!("damaged checkpoint: {} bytes after the state", rest.len());
    }
    Ok(checkpoint)
}
