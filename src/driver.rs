//! The run loop: step until the end time, write a history row every step and a frame every
//! output interval, watch for interruption, and write the summary whatever happens.

use crate::case::Mode;
use crate::diagnostics::{Conservation, Diagnostics, StepReport};
use crate::io::checkpoint::{self, Checkpoint, DriverState, RunIdentity, SimulationState};
use crate::io::output::OutputWriter;
use crate::simulation::{Simulation, SolverError};
use anyhow::Result;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Completed,
    /// Interrupted (Ctrl-C / SIGTERM) after writing the last frame and the summary.
    Interrupted,
    /// A numerical failure; the last frame and the summary were written.
    Failed(SolverError),
    /// An output could not be written (a full disk, a file-size limit, a path that is not a
    /// directory): the run stopped there, and the summary says so where it still can be
    /// written.
    OutputFailed(String),
}

/// What the progress display is told after each step.
pub struct Progress<'a> {
    pub sim: &'a Simulation,
    pub diagnostics: &'a Diagnostics,
    pub conservation: &'a Conservation,
    pub wall_seconds: f64,
}

/// Everything a run produced besides its files.
pub struct RunResult {
    pub outcome: Outcome,
    pub conservation: Conservation,
    /// Wall time of this session (s).
    pub wall_seconds: f64,
    /// Wall time including the sessions before a resume (s).
    pub total_wall_seconds: f64,
    /// Steps of this session.
    pub steps: u64,
}

/// How the run loop writes and when it stops.
pub struct RunControl<'a> {
    /// Simulated time between VTK frames.
    pub output_interval: f64,
    /// Simulated time between checkpoints (`None`: only on interruption).
    pub checkpoint_interval: Option<f64>,
    /// Wall time between checkpoints as well (`--checkpoint-every`; 0: after every step): a
    /// run killed without warning (a campaign's session ending, a node lost) resumes from the
    /// last one. Checkpoints change no result.
    pub checkpoint_every: Option<f64>,
    /// How the run was started (written into checkpoints).
    pub identity: RunIdentity,
    /// Set by the signal handler: checkpoint, summary, stop.
    pub interrupt: &'a AtomicBool,
    /// The bookkeeping of the checkpoint this run resumes from.
    pub resume: Option<DriverState>,
    /// `run.stop_when_settled`: end a ballistic run once its outcome is settled.
    pub stop_when_settled: bool,
    /// `run.mode_after_exit` and `run.cfl_after_exit`: once the projectile has perforated,
    /// the rest of the run (to its end time) in that mode.
    pub mode_after_exit: Option<(Mode, f64)>,
    /// `run.hole_settle_limit`: after a steady exit, wait at most this long for the hole.
    pub hole_settle_limit: f64,
}

/// Run `sim` to its end time, writing into `writer`.
pub fn run(
    sim: &mut Simulation,
    writer: &mut OutputWriter,
    control: RunControl,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunResult> {
    let start = Instant::now();
    let output_interval = control.output_interval;
    let (
        mut conservation,
        mut next_output,
        mut next_checkpoint,
        mut last_frame_time,
        wall_before,
        steps_before,
        mut ballistics,
    ) = match control.resume {
        Some(state) => (
            state.conservation,
            state.next_output,
            state.next_checkpoint,
            state.last_frame_time,
            state.wall_seconds,
            state.steps,
            state.ballistics,
        ),
        None => {
            let d0 = sim.diagnostics();
            let scale: f64 = sim.nodes.mass.iter().zip(&sim.nodes.velocity).map(|(m, v)| m * v.norm()).sum();
            let mut conservation = Conservation::new(&d0, scale);
            conservation.record(&d0);
            writer.history_row(sim, &d0, &StepReport::default());
            writer.frame(sim, None)?;
            let first_checkpoint = control.checkpoint_interval.unwrap_or(f64::INFINITY);
            let ballistics = crate::ballistics::measures::BallisticMonitor::new(sim, control.hole_settle_limit);
            (conservation, output_interval, first_checkpoint, sim.time, 0.0, sim.step, ballistics)
        }
    };
    let first_step = sim.step;
    let mut last_checkpoint = Instant::now();
    let checkpoint = |sim: &Simulation,
                      writer: &OutputWriter,
                      conservation: &Conservation,
                      next_output: f64,
                      next_checkpoint: f64,
                      last_frame_time: f64,
                      ballistics: &Option<crate::ballistics::measures::BallisticMonitor>|
     -> Result<()> {
        // Tables first: on disk they then hold at least the checkpoint's rows (resume cuts
        // the surplus).
        writer.flush()?;
        let driver = DriverState {
            conservation: conservation.clone(),
            ballistics: ballistics.clone(),
            next_output,
            next_checkpoint,
            last_frame_time,
            history_rows: writer.history_rows(),
            bodies_rows: writer.bodies_rows(),
            frames: writer.frames().to_vec(),
            wall_seconds: wall_before + start.elapsed().as_secs_f64(),
            steps: steps_before,
        };
        let state = Checkpoint { identity: control.identity.clone(), simulation: SimulationState::of(sim), driver };
        checkpoint::write(&writer.directory, &state)
    };
    let end = sim.settings.end_time;
    let mut outcome = Outcome::Completed;
    while sim.time < end * (1.0 - 1e-12) {
        if control.interrupt.load(Ordering::Relaxed) {
            outcome = Outcome::Interrupted;
            break;
        }
        // Before the step, so that a resumed run switches where the uninterrupted one did.
        if let (Some((mode, cfl)), Some(b)) = (control.mode_after_exit, ballistics.as_mut()) {
            if b.perforated() && sim.settings.mode != mode {
                sim.switch_mode(mode, cfl);
                b.mode_switch_time.get_or_insert(sim.time);
            }
        }
        match sim.advance() {
            Ok(report) => {
                let d = sim.diagnostics();
                conservation.record(&d);
                writer.history_row(sim, &d, &report);
                if sim.time >= next_output * (1.0 - 1e-9) {
                    if let Err(e) = writer.frame(sim, None) {
                        outcome = Outcome::OutputFailed(format!("{e:#}"));
                        break;
                    }
                    last_frame_time = sim.time;
                    next_output = next_after(sim.time, output_interval);
                }
                let simulated = sim.time >= next_checkpoint * (1.0 - 1e-9);
                let wall =
                    control.checkpoint_every.is_some_and(|every| last_checkpoint.elapsed().as_secs_f64() >= every);
                if simulated || wall {
                    if simulated {
                        let interval = control.checkpoint_interval.expect("finite only with an interval");
                        next_checkpoint = next_after(sim.time, interval);
                    }
                    last_checkpoint = Instant::now();
                    let written = checkpoint(
                        sim,
                        writer,
                        &conservation,
                        next_output,
                        next_checkpoint,
                        last_frame_time,
                        &ballistics,
                    );
                    if let Err(e) = written {
                        outcome = Outcome::OutputFailed(format!("{e:#}"));
                        break;
                    }
                }
                progress(&Progress {
                    sim,
                    diagnostics: &d,
                    conservation: &conservation,
                    wall_seconds: start.elapsed().as_secs_f64(),
                });
                // A ballistic run ends once its outcome is settled (unless the case asks for
                // its whole end time; the monitor still watches).
                let settled = ballistics.as_mut().is_some_and(|b| b.observe(sim));
                // After a mode switch the run goes on for the plate's settling: to the end
                // time, or until the hole has stopped changing.
                let waits = control.mode_after_exit.is_some() && control.hole_settle_limit <= 0.0;
                if settled && control.stop_when_settled && !waits {
                    break;
                }
            }
            Err(e) => {
                outcome = Outcome::Failed(e);
                break;
            }
        }
    }
    match &outcome {
        Outcome::Failed(e) => writer.frame(sim, e.point)?,
        Outcome::Interrupted => {
            checkpoint(sim, writer, &conservation, next_output, next_checkpoint, last_frame_time, &ballistics)?;
            writer.frame(sim, None)?;
        }
        Outcome::Completed if sim.time != last_frame_time => writer.frame(sim, None)?,
        Outcome::Completed => {}
        // The outputs are as far as they got; only the summary is still tried.
        Outcome::OutputFailed(_) => {}
    }
    let wall_seconds = start.elapsed().as_secs_f64();
    let result = RunResult {
        outcome,
        conservation,
        wall_seconds,
        total_wall_seconds: wall_before + wall_seconds,
        steps: sim.step - first_step,
    };
    let mut table = summary(sim, &result);
    table.insert("run".into(), identity_table(&control.identity).into());
    if let Some(b) = &ballistics {
        table.insert("ballistics".into(), b.summary(sim).into());
    }
    if let Some(taylor) = crate::ballistics::measures::taylor_summary(sim) {
        table.insert("taylor".into(), taylor.into());
    }
    writer.summary(&table)?;
    Ok(result)
}

/// The summary's `[run]` table: what was run (case, level, overrides, mode), so that a table
/// of runs, or a campaign resuming into a directory, can tell runs of another level apart.
fn identity_table(identity: &RunIdentity) -> toml::Table {
    let mut t = toml::Table::new();
    t.insert("case".into(), identity.case.display().to_string().into());
    if let Some(level) = &identity.level {
        t.insert("level".into(), level.clone().into());
    }
    let overrides = identity.overrides.iter().map(|o| toml::Value::from(o.clone())).collect();
    t.insert("overrides".into(), toml::Value::Array(overrides));
    if let Some(mode) = &identity.mode {
        t.insert("mode".into(), mode.clone().into());
    }
    t.insert("keep_going".into(), identity.keep_going.into());
    t
}

/// The first multiple of `interval` after `time` (beyond a relative 1e-9), in closed form: a
/// loop adding the interval would never end once the interval is below the resolution of the
/// time.
fn next_after(time: f64, interval: f64) -> f64 {
    ((time * (1.0 + 1e-9) / interval).floor() + 1.0) * interval
}

/// The `[energy]` budget of `summary.toml` at the end of a run (J): where the initial energy
/// and the external work went, every term by name; `unbooked` is what no term accounts for
/// (`E - E_0`, E = kinetic + internal + dissipated - external work), the remainder that
/// `relative_energy_error` reports at its worst instant.
pub fn energy_budget(d: &Diagnostics, conservation: &Conservation) -> toml::Table {
    let mut t = toml::Table::new();
    let a = &d.accounts;
    for (name, value) in [
        ("initial", conservation.initial.total_energy()),
        ("external_work", d.external_work),
        ("wall_work", a.wall_work),
        ("kinetic", d.kinetic_energy),
        ("internal", d.internal_energy),
        ("plastic_work", d.plastic_work),
        ("erosion", d.erosion_energy),
        ("heating", a.heating),
        ("contact", a.contact),
        ("transfer", a.transfer),
        ("mass_scaling", a.mass_scaling),
        ("unbooked", d.total_energy() - conservation.initial.total_energy()),
        ("largest_unbooked", conservation.max_energy_error),
    ] {
        t.insert(name.into(), value.into());
    }
    t
}

/// The `summary.toml` table (CASE_FORMAT.md).
pub fn summary(sim: &Simulation, r: &RunResult) -> toml::Table {
    let mut t = toml::Table::new();
    let status = match &r.outcome {
        Outcome::Completed => "completed".to_string(),
        Outcome::Interrupted => "interrupted".to_string(),
        Outcome::Failed(e) => format!("failed: {e}"),
        Outcome::OutputFailed(e) => format!("failed: output: {e}"),
    };
    t.insert("status".into(), status.into());
    t.insert("wall_time".into(), r.total_wall_seconds.into());
    t.insert("steps".into(), (sim.step as i64).into());
    t.insert("material_points".into(), (sim.points.len() as i64).into());
    t.insert("nodes".into(), (sim.nodes.len() as i64).into());
    let rate = if r.wall_seconds > 0.0 { r.steps as f64 * sim.points.len() as f64 / r.wall_seconds } else { 0.0 };
    t.insert("material_point_steps_per_second".into(), rate.into());
    t.insert("final_time".into(), sim.time.into());
    t.insert("relative_energy_error".into(), r.conservation.relative_energy_error().into());
    t.insert("relative_momentum_error".into(), r.conservation.relative_momentum_error().into());
    t.insert("kept_going_failures".into(), (sim.kept_going_total as i64).into());
    t.insert("melted_points".into(), (sim.melted_total as i64).into());
    t.insert("distorted_points".into(), (sim.distorted_total as i64).into());
    t.insert("unsupported_points".into(), (sim.unsupported_total as i64).into());
    // Range searches of the Verlet lists since this process started the run (or resumed it).
    t.insert("neighbour_list_builds".into(), (sim.verlet.builds as i64).into());
    if sim.settings.time_step == crate::case::TimeStepRule::Energy {
        t.insert("energy_root_failures".into(), (sim.energy_root_failures as i64).into());
    }
    let mut bodies = toml::Table::new();
    for b in 0..sim.bodies.len() {
        let (mass, com, v, failed) = sim.body_summary(b);
        let mut bt = toml::Table::new();
        bt.insert("mass".into(), mass.into());
        bt.insert("velocity".into(), toml::Value::Array(vec![v.x.into(), v.y.into(), v.z.into()]));
        bt.insert("centre_of_mass".into(), toml::Value::Array(vec![com.x.into(), com.y.into(), com.z.into()]));
        bt.insert("failed_points".into(), (failed as i64).into());
        // The kick masses' largest addition, against the body's mass (#18: at most 1e-4).
        let added = sim.peak_added_mass.get(b).copied().unwrap_or(0.0);
        bt.insert("peak_added_mass".into(), added.into());
        bt.insert("peak_added_mass_fraction".into(), (added / mass).into());
        bodies.insert(sim.bodies[b].name.clone(), bt.into());
    }
    t.insert("bodies".into(), bodies.into());
    t.insert("energy".into(), energy_budget(&sim.diagnostics(), &r.conservation).into());
    let st = &sim.timings;
    let mut timings = toml::Table::new();
    for (name, seconds) in [
        ("kinematics", st.kinematics),
        ("constitutive", st.constitutive),
        ("forces", st.forces),
        ("neighbourhoods", st.neighbourhoods),
        ("shape_functions", st.shape_functions),
        ("transfer", st.transfer),
        ("fracture", st.fracture),
    ] {
        timings.insert(name.into(), seconds.into());
    }
    t.insert("stage_seconds".into(), timings.into());
    t
}
