//! Research tools: shape functions at arbitrary points from CSV clouds, and discretisation
//! summaries, so that anyone can cross-check our LME and our clouds against other codes.

use crate::case::LoadedCase;
use crate::kinematics::discretisation::Discretisation;
use crate::kinematics::neighbourhoods::{NeighbourQuery, Neighbourhoods};
use crate::kinematics::shape_functions::{self, neighbourhood_radius, scaled_neighbourhood_radius, LmeSettings};
use anyhow::{bail, Context, Result};
use nalgebra::SVector;
use std::fmt::Write as _;
use std::path::Path;
use variational::paths::{drive, LoadPath};

/// Rows of a coordinate CSV (1 to 3 columns, optional header starting with a letter).
pub fn read_coordinates(path: &Path) -> Result<Vec<Vec<f64>>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse_coordinates(&text, &path.display().to_string())
}

/// Parse coordinate CSV text; `file` names it in errors.
pub fn parse_coordinates(text: &str, file: &str) -> Result<Vec<Vec<f64>>> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        // A header names columns: some field is no number at all (`nan` and `inf` are numbers,
        // refused below as not finite, not headers).
        if rows.is_empty() && i == 0 && line.split(',').any(|w| w.trim().parse::<f64>().is_err()) {
            continue;
        }
        let row: Vec<f64> = line
            .split(',')
            .map(|w| {
                let w = w.trim();
                w.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .with_context(|| format!("{file}:{}: `{w}` is not a finite number", i + 1))
            })
            .collect::<Result<_>>()?;
        if !(1..=3).contains(&row.len()) {
            bail!("{file}:{}: expected 1 to 3 coordinates, found {}", i + 1, row.len());
        }
        if let Some(first) = rows.first() {
            if first.len() != row.len() {
                bail!("{file}:{}: expected {} coordinates like the first row, found {}", i + 1, first.len(), row.len());
            }
        }
        rows.push(row);
    }
    if rows.is_empty() {
        bail!("{file}: no coordinates");
    }
    Ok(rows)
}

/// Shape functions below this value are left out of the listing.
pub const NEGLIGIBLE: f64 = 1e-12;

/// CSV `point,node,value,d_dx[,d_dy[,d_dz]]` of the LME functions of `nodes` at `points`.
pub fn shape_function_table(
    nodes: &[Vec<f64>],
    points: &[Vec<f64>],
    spacing: f64,
    gamma: f64,
    tolerance: f64,
) -> Result<String> {
    // beta = gamma / h^2 must be a normal number (1e155 squared overflows, and the functions
    // then come out NaN).
    if !(spacing > 0.0 && (gamma / (spacing * spacing)).is_normal() && (spacing * spacing).is_normal()) {
        bail!("--spacing must be positive with gamma / spacing^2 a finite, non-zero number, got {spacing}");
    }
    if !(gamma > 0.0 && gamma.is_finite()) {
        bail!("--gamma must be positive, got {gamma}");
    }
    if !(tolerance > 0.0 && tolerance < 1.0) {
        bail!("--tolerance must lie in (0, 1), got {tolerance}");
    }
    let dim = nodes[0].len();
    if points[0].len() != dim {
        bail!("nodes have {dim} coordinates but points have {}", points[0].len());
    }
    match dim {
        1 => table::<1>(nodes, points, spacing, gamma, tolerance),
        2 => table::<2>(nodes, points, spacing, gamma, tolerance),
        _ => table::<3>(nodes, points, spacing, gamma, tolerance),
    }
}

fn table<const D: usize>(
    nodes: &[Vec<f64>],
    points: &[Vec<f64>],
    spacing: f64,
    gamma: f64,
    tolerance: f64,
) -> Result<String> {
    let to_vec = |r: &Vec<f64>| SVector::<f64, D>::from_iterator(r.iter().copied());
    let nodes: Vec<SVector<f64, D>> = nodes.iter().map(to_vec).collect();
    let radius = neighbourhood_radius(spacing, gamma, tolerance);
    let settings = LmeSettings { gamma, ..LmeSettings::default() };
    let mut out = String::from("point,node,value,d_dx");
    for axis in ["d_dy", "d_dz"].iter().take(D - 1) {
        out.push(',');
        out.push_str(axis);
    }
    out.push('\n');
    for (p, row) in points.iter().enumerate() {
        let x = to_vec(row);
        let near: Vec<usize> = (0..nodes.len()).filter(|&a| (nodes[a] - x).norm() <= radius).collect();
        let local: Vec<SVector<f64, D>> = near.iter().map(|&a| nodes[a]).collect();
        let (values, gradients, _) = shape_functions::evaluate_cold(&x, &local, spacing, &settings)
            .map_err(|e| anyhow::anyhow!("point {p} (line {} of the points file's data): {e}", p + 1))?;
        if let Some(k) =
            (0..near.len()).find(|&k| !(values[k].is_finite() && gradients[k].iter().all(|g| g.is_finite())))
        {
            bail!(
                "point {p} (line {} of the points file's data): the shape function of node {} is not finite (value {}, gradient {:?}): the spacing {spacing:e} does not suit these coordinates",
                p + 1,
                near[k],
                values[k],
                gradients[k].as_slice()
            );
        }
        for (k, &a) in near.iter().enumerate() {
            if values[k] < NEGLIGIBLE {
                continue;
            }
            let _ = write!(out, "{p},{a},{:.17e}", values[k]);
            for component in gradients[k].iter() {
                let _ = write!(out, ",{component:.17e}");
            }
            out.push('\n');
        }
    }
    Ok(out)
}

/// Per-body summary of a case's discretisation (and neighbourhood statistics).
pub fn discretisation_summary(loaded: &LoadedCase, d: &Discretisation) -> String {
    let solver = &loaded.case.solver;
    let radius = scaled_neighbourhood_radius(solver.gamma, solver.lme_tolerance);
    let support: Vec<nalgebra::Vector3<f64>> = d.point_spacing.iter().map(|h| h * radius).collect();
    let contact: Option<Vec<nalgebra::Vector3<f64>>> =
        loaded.case.contact.reach.map(|reach| d.point_spacing.iter().map(|h| h * reach).collect());
    let query = NeighbourQuery {
        node_position: &d.node_position,
        node_body: &d.node_body,
        point_position: &d.point_position,
        point_body: &d.point_body,
        support: &support,
        contact_radius: loaded.case.contact.radius,
        contact_axes: contact.as_deref(),
    };
    let hoods = Neighbourhoods::build(&query, solver.search);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "case {} ({}): {} bodies, {} nodes, {} material points",
        loaded.case.run.name,
        loaded.path.display(),
        d.bodies.len(),
        d.node_count(),
        d.point_count()
    );
    for b in &d.bodies {
        let volume: f64 = d.point_volume[b.points.clone()].iter().sum();
        let mass: f64 = d.point_mass[b.points.clone()].iter().sum();
        let h = &d.point_spacing[b.points.clone()];
        let counts: Vec<usize> = b.points.clone().map(|p| hoods.pairs(p).len()).collect();
        let _ = writeln!(
            s,
            "body {}: nodes {}, material points {}, volume {:.6e} m^3, mass {:.6e} kg, spacing min {:.4e} max {:.4e} m, neighbours per material point min {} mean {:.1} max {}",
            b.name,
            b.nodes.len(),
            b.points.len(),
            volume,
            mass,
            h.iter().map(|v| v.min()).fold(f64::INFINITY, f64::min),
            h.iter().map(|v| v.max()).fold(0.0, f64::max),
            counts.iter().min().unwrap_or(&0),
            counts.iter().sum::<usize>() as f64 / counts.len().max(1) as f64,
            counts.iter().max().unwrap_or(&0),
        );
    }
    s
}

/// Write each body's nodes and material points as `.vtu` files in `dir`.
pub fn write_discretisation_vtk(d: &Discretisation, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    use crate::io::vtk::{point_cloud, Field};
    let mut written = Vec::new();
    for b in &d.bodies {
        let nodes = point_cloud(&d.node_position[b.nodes.clone()], &[]);
        let path = dir.join(format!("{}-nodes.vtu", b.name));
        crate::io::write_atomic(&path, &nodes).with_context(|| format!("{}: cannot write", path.display()))?;
        written.push(path);
        let p = b.points.clone();
        let points = point_cloud(
            &d.point_position[p.clone()],
            &[
                ("volume", Field::Scalar(&d.point_volume[p.clone()])),
                ("mass", Field::Scalar(&d.point_mass[p.clone()])),
                ("spacing", Field::Vector(&d.point_spacing[p])),
            ],
        );
        let path = dir.join(format!("{}-points.vtu", b.name));
        crate::io::write_atomic(&path, &points).with_context(|| format!("{}: cannot write", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// CSV of one material point driven along a homogeneous path (`inspect material`).
pub fn material_path(
    loaded: &LoadedCase,
    material: &str,
    load: LoadPath,
    strain_rate: f64,
    to: f64,
    adiabatic: bool,
    increments: usize,
) -> Result<String> {
    let card = loaded.case.materials.iter().find(|m| m.name == material).with_context(|| {
        let names: Vec<&str> = loaded.case.materials.iter().map(|m| m.name.as_str()).collect();
        format!("{}: no material `{material}` (the case defines: {})", loaded.path.display(), names.join(", "))
    })?;
    if !(strain_rate.is_finite() && strain_rate > 0.0) {
        bail!("--strain-rate must be positive, got {strain_rate}");
    }
    if !to.is_finite() || to == 0.0 {
        bail!("--to must be a non-zero finite strain, got {to}");
    }
    let split = crate::physics::materials::crack_split(loaded.case.fracture.energy);
    let model = crate::physics::materials::build(card, split)
        .map_err(|e| anyhow::anyhow!("{}: material `{material}`: {e}", loaded.path.display()))?;
    let temperature = card.reference_temperature.unwrap_or(298.0);
    let points = drive(model.as_ref(), load, model.initial_state(temperature), strain_rate, to, increments, adiabatic)
        .map_err(|e| anyhow::anyhow!("material `{material}`: {e}"))?;
    let mut out = String::from("strain,stress,plastic_strain,temperature,stored_energy,dissipated_energy\n");
    for q in points {
        let _ = writeln!(
            out,
            "{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e}",
            q.strain, q.stress, q.plastic_strain, q.temperature, q.stored_energy, q.dissipated_energy
        );
    }
    Ok(out)
}
