//! The run's outputs (shared/CASE_FORMAT.md): `history.csv` (a row per step), `bodies.csv` (a
//! row per body per frame), `run.pvd` with `vtk/*.vtu` frames (material points and nodes as
//! separate datasets), and `summary.toml`. Every file is rewritten atomically, so a reader
//! never sees half a file; tables are kept in memory and flushed at every frame.

use super::vtk::{collection, point_cloud, Field};
use super::write_atomic;
use crate::diagnostics::{Diagnostics, StepReport};
use crate::simulation::Simulation;
use anyhow::{Context, Result};
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub const HISTORY_HEADER: &str = "step,time,dt,kinetic_energy,internal_energy,dissipated_energy,external_work,total_energy,momentum_x,momentum_y,momentum_z,angular_momentum_x,angular_momentum_y,angular_momentum_z,newton_iterations,energy_defect,limiting_point,lme_iterations,projection_iterations,failures,contact_fallbacks,mass_scaled_nodes,discrete_energy,plastic_work,erosion_energy,heating_energy,contact_energy,transfer_energy,mass_scaling_energy,wall_work,linear_iterations,indenter_force_x,indenter_force_y,indenter_force_z";
pub const BODIES_HEADER: &str =
    "time,body,mass,com_x,com_y,com_z,velocity_x,velocity_y,velocity_z,failed_points,reaction_x,reaction_y,reaction_z";

/// The entries of an output directory a run writes into, files or directories.
pub const ENTRIES: [&str; 6] =
    ["summary.toml", "history.csv", "bodies.csv", "run.pvd", "vtk", crate::io::checkpoint::DIRECTORY];

/// Refuse an output directory whose entries are symbolic links: frames or checkpoints written
/// through one would land outside the run's directory (and overwrite whatever is there).
fn refuse_links(directory: &Path) -> Result<()> {
    for entry in ENTRIES {
        let path = directory.join(entry);
        if std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_symlink()) {
            anyhow::bail!(
                "{}: is a symbolic link; otm-var writes a run only into its own directory (remove the link, or choose another --out)",
                path.display()
            );
        }
    }
    Ok(())
}

/// Writes one run's output directory.
pub struct OutputWriter {
    pub directory: PathBuf,
    fields: Vec<String>,
    history: String,
    bodies: String,
    history_rows: usize,
    bodies_rows: usize,
    frames: Vec<(f64, usize, String)>,
}

impl OutputWriter {
    /// Prepare `directory` (created if needed) for the requested VTK `fields`.
    pub fn new(directory: &Path, fields: &[String]) -> Result<Self> {
        refuse_links(directory)?;
        std::fs::create_dir_all(directory.join("vtk"))
            .with_context(|| format!("{}: cannot create the output directory", directory.display()))?;
        Ok(Self {
            directory: directory.to_path_buf(),
            fields: fields.to_vec(),
            history: format!("{HISTORY_HEADER}\n"),
            bodies: format!("{BODIES_HEADER}\n"),
            history_rows: 0,
            bodies_rows: 0,
            frames: Vec::new(),
        })
    }

    /// Continue the outputs of `directory` from a checkpoint: the tables keep their first
    /// `history_rows` and `bodies_rows` data rows (rows written after the checkpoint by the
    /// interrupted run are dropped, so the resumed run neither repeats nor skips a row), and
    /// the VTK series continues after `frames`.
    pub fn resume(
        directory: &Path,
        fields: &[String],
        history_rows: usize,
        bodies_rows: usize,
        frames: Vec<(f64, usize, String)>,
    ) -> Result<Self> {
        let table = |name: &str, header: &str, rows: usize| -> Result<String> {
            let path = directory.join(name);
            let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
            let mut lines = text.lines();
            if lines.next() != Some(header) {
                anyhow::bail!("{}: not the table this run wrote (header differs)", path.display());
            }
            let kept: Vec<&str> = lines.take(rows).collect();
            if kept.len() != rows {
                anyhow::bail!("{}: {} rows, the checkpoint needs {rows}", path.display(), kept.len());
            }
            Ok(std::iter::once(header).chain(kept).map(|l| format!("{l}\n")).collect())
        };
        refuse_links(directory)?;
        Ok(Self {
            directory: directory.to_path_buf(),
            fields: fields.to_vec(),
            history: table("history.csv", HISTORY_HEADER, history_rows)?,
            bodies: table("bodies.csv", BODIES_HEADER, bodies_rows)?,
            history_rows,
            bodies_rows,
            frames,
        })
    }

    /// Data rows of history.csv so far.
    pub fn history_rows(&self) -> usize {
        self.history_rows
    }

    /// Data rows of bodies.csv so far.
    pub fn bodies_rows(&self) -> usize {
        self.bodies_rows
    }

    /// The frames of the VTK series: (time, part, file).
    pub fn frames(&self) -> &[(f64, usize, String)] {
        &self.frames
    }

    /// Append the history row of the current state.
    pub fn history_row(&mut self, sim: &Simulation, d: &Diagnostics, report: &StepReport) {
        self.history_rows += 1;
        // The force on the rigid indenters (all of them: a case has one).
        let indenters: nalgebra::Vector3<f64> = sim.indenter_force.iter().sum();
        let _ = writeln!(
            self.history,
            "{},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{},{:.17e},{},{},{},{},{},{},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{},{:.17e},{:.17e},{:.17e}",
            sim.step,
            sim.time,
            report.dt,
            d.kinetic_energy,
            d.internal_energy,
            d.dissipated_energy,
            d.external_work,
            d.total_energy(),
            d.momentum.x,
            d.momentum.y,
            d.momentum.z,
            d.angular_momentum.x,
            d.angular_momentum.y,
            d.angular_momentum.z,
            report.newton_iterations,
            report.energy_defect,
            report.limiting_point as i64,
            report.lme_iterations,
            report.projection_iterations,
            report.failures,
            report.contact_fallbacks,
            report.mass_scaled_nodes,
            report.discrete_energy,
            d.plastic_work,
            d.erosion_energy,
            d.accounts.heating,
            d.accounts.contact,
            d.accounts.transfer,
            d.accounts.mass_scaling,
            d.accounts.wall_work,
            report.linear_iterations,
            indenters.x,
            indenters.y,
            indenters.z,
        );
    }

    /// Write a VTK frame (points and nodes), the bodies rows, and flush the tables. With an
    /// `offending` material point (a numerical failure), the frame marks it in the field
    /// `offending`.
    pub fn frame(&mut self, sim: &Simulation, offending: Option<usize>) -> Result<()> {
        let index = self.frames.len() / 2;
        let reactions = sim.boundary_reactions();
        for (b, r) in reactions.iter().enumerate() {
            self.bodies_rows += 1;
            let (mass, com, v, failed) = sim.body_summary(b);
            let _ = writeln!(
                self.bodies,
                "{:.17e},{},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{},{:.17e},{:.17e},{:.17e}",
                sim.time, sim.bodies[b].name, mass, com.x, com.y, com.z, v.x, v.y, v.z, failed, r.x, r.y, r.z
            );
        }
        let p = &sim.points;
        let want = |f: &str| self.fields.iter().any(|x| x == f);
        let body: Vec<i32> = p.body.iter().map(|b| *b as i32).collect();
        let failed: Vec<i32> = p.failed.iter().map(|f| *f as i32).collect();
        let plastic: Vec<f64> = p.internal.iter().map(|s| s.plastic_strain).collect();
        let temperature: Vec<f64> = p.internal.iter().map(|s| s.temperature).collect();
        let displacement: Vec<Vector3<f64>> =
            p.position.iter().zip(&p.reference_position).map(|(x, x0)| x - x0).collect();
        let energy: Vec<f64> = p.stored_energy.clone();
        let mut fields: Vec<(&str, Field)> = Vec::new();
        if want("velocity") {
            fields.push(("velocity", Field::Vector(&p.velocity)));
        }
        if want("displacement") {
            fields.push(("displacement", Field::Vector(&displacement)));
        }
        if want("stress") {
            fields.push(("stress", Field::Tensor(&p.cauchy_stress)));
        }
        if want("plastic_strain") {
            fields.push(("plastic_strain", Field::Scalar(&plastic)));
        }
        if want("temperature") {
            fields.push(("temperature", Field::Scalar(&temperature)));
        }
        if want("failed") {
            fields.push(("failed", Field::Integer(&failed)));
        }
        if want("body") {
            fields.push(("body", Field::Integer(&body)));
        }
        if want("volume") {
            fields.push(("volume", Field::Scalar(&p.volume)));
        }
        if want("energy") {
            fields.push(("energy", Field::Scalar(&energy)));
        }
        let marked: Vec<i32> = match offending {
            Some(point) => (0..p.len()).map(|i| (i == point) as i32).collect(),
            None => Vec::new(),
        };
        if offending.is_some() {
            fields.push(("offending", Field::Integer(&marked)));
        }
        let points_file = format!("vtk/points_{index:06}.vtu");
        self.write(&points_file, &point_cloud(&p.position, &fields))?;
        let n = &sim.nodes;
        let node_body: Vec<i32> = n.body.iter().map(|b| *b as i32).collect();
        let node_displacement: Vec<Vector3<f64>> =
            n.position.iter().zip(&n.reference_position).map(|(x, x0)| x - x0).collect();
        let mut node_fields: Vec<(&str, Field)> = vec![("mass", Field::Scalar(&n.mass))];
        if want("velocity") {
            node_fields.push(("velocity", Field::Vector(&n.velocity)));
        }
        if want("displacement") {
            node_fields.push(("displacement", Field::Vector(&node_displacement)));
        }
        if want("body") {
            node_fields.push(("body", Field::Integer(&node_body)));
        }
        let nodes_file = format!("vtk/nodes_{index:06}.vtu");
        self.write(&nodes_file, &point_cloud(&n.position, &node_fields))?;
        self.frames.push((sim.time, 0, points_file));
        self.frames.push((sim.time, 1, nodes_file));
        self.flush()
    }

    /// Rewrite the tables and the collection.
    pub fn flush(&self) -> Result<()> {
        self.write("history.csv", self.history.as_bytes())?;
        self.write("bodies.csv", self.bodies.as_bytes())?;
        self.write("run.pvd", collection(&self.frames).as_bytes())
    }

    /// Write `summary.toml` from a table.
    pub fn summary(&self, table: &toml::Table) -> Result<()> {
        let text = toml::to_string(table).context("serialising the summary")?;
        self.write("summary.toml", text.as_bytes())
    }

    fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        let path = self.directory.join(name);
        write_atomic(&path, bytes).with_context(|| format!("{}: cannot write", path.display()))
    }

    pub fn frame_count(&self) -> usize {
        self.frames.len() / 2
    }
}
