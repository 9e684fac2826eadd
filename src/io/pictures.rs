//! Pictures of what a ballistic run did, from its last frame (plotters, PNG and SVG): the plate
//! seen along the impact axis, its material points coloured by plastic strain, failed points
//! marked, with the largest gauge pin through the hole and the sphere's outline; and a section
//! through the axis, plate and projectile coloured by temperature. Symmetry models are
//! mirrored to the whole plate.

use super::plots::{write_png_and_svg, Drawing};
use super::vtk::{read_point_cloud, Cloud};
use crate::ballistics::hole::in_plane_directions;
use anyhow::{anyhow, bail, Context, Result};
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What the pictures need of a run's `[ballistics]` summary.
struct Impact {
    point: Vector3<f64>,
    axis: Vector3<f64>,
    projectile_radius: f64,
    gauge_pin_radius: f64,
    symmetry_factor: f64,
}

impl Impact {
    fn of(summary: &toml::Table, path: &Path) -> Result<Option<Self>> {
        let Some(b) = summary.get("ballistics").and_then(|b| b.as_table()) else { return Ok(None) };
        if !b.contains_key("impact_point") {
            // A campaign replotting its runs must not stop at one made before the pictures.
            eprintln!(
                "otm-var: {}: no pictures ([ballistics] has no `impact_point`: a run made before 2026-12-19)",
                path.display()
            );
            return Ok(None);
        }
        let vector = |key: &str| -> Result<Vector3<f64>> {
            let a = b
                .get(key)
                .and_then(|v| v.as_array())
                .ok_or_else(|| anyhow!("{}: [ballistics] has no `{key}`", path.display()))?;
            let c: Vec<f64> = a.iter().filter_map(|v| v.as_float()).collect();
            match c.as_slice() {
                [x, y, z] => Ok(Vector3::new(*x, *y, *z)),
                _ => bail!("{}: [ballistics].{key} is not a vector", path.display()),
            }
        };
        let number = |key: &str| b.get(key).and_then(|v| v.as_float());
        Ok(Some(Self {
            point: vector("impact_point")?,
            axis: vector("impact_axis")?.normalize(),
            projectile_radius: number("projectile_radius").unwrap_or(0.0),
            gauge_pin_radius: (number("perforation_area").unwrap_or(0.0) / std::f64::consts::PI).sqrt(),
            symmetry_factor: number("symmetry_factor").unwrap_or(1.0),
        }))
    }
}

/// The first and last frames of the material points in `directory/vtk`.
fn points_frames(directory: &Path) -> Result<(Cloud, PathBuf, Cloud)> {
    let vtk = directory.join("vtk");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&vtk)
        .with_context(|| format!("{}: cannot read", vtk.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("points_") && n.ends_with(".vtu"))
        })
        .collect();
    frames.sort();
    let last = frames.pop().ok_or_else(|| anyhow!("{}: no frames of the material points", vtk.display()))?;
    let first = read_point_cloud(frames.first().unwrap_or(&last))?;
    let cloud = read_point_cloud(&last)?;
    Ok((first, last, cloud))
}

/// A colour from blue (0) through green to red (1).
fn colour_of(s: f64) -> RGBColor {
    let s = s.clamp(0.0, 1.0);
    let ramp = |c: f64| (255.0 * c.clamp(0.0, 1.0)) as u8;
    RGBColor(ramp(2.0 * s - 0.5), ramp(1.5 - (2.0 * s - 1.0).abs() * 1.5), ramp(1.5 - 2.0 * s))
}

/// The copies of an in-plane position that the symmetry planes through the axis imply.
fn mirrored(c1: f64, c2: f64, factor: f64) -> Vec<(f64, f64)> {
    match factor as u32 {
        4 => vec![(c1, c2), (-c1, c2), (c1, -c2), (-c1, -c2)],
        2 => vec![(c1, c2), (-c1, c2)],
        _ => vec![(c1, c2)],
    }
}

/// Write `plate-axial.{png,svg}` and `section.{png,svg}` for a ballistic run; nothing for
/// another run (no `[ballistics]` in its summary).
pub fn ballistic_pictures(directory: &Path) -> Result<Vec<PathBuf>> {
    let summary_path = directory.join("summary.toml");
    let Ok(text) = std::fs::read_to_string(&summary_path) else { return Ok(Vec::new()) };
    let summary: toml::Table = text.parse().with_context(|| format!("{}: not a summary", summary_path.display()))?;
    let Some(impact) = Impact::of(&summary, &summary_path)? else { return Ok(Vec::new()) };
    let (first, frame, cloud) = points_frames(directory)?;
    let field = |name: &str| -> Result<Vec<f64>> { Ok(cloud.array(name, &frame)?.1.to_vec()) };
    let (body, failed, plastic, temperature) =
        (field("body")?, field("failed")?, field("plastic_strain")?, field("temperature")?);
    let plate_body = body_index(directory, "plate")? as f64;
    // The hole measure's directions, so that the gauge pin sits where it was measured.
    let (e1, e2) = in_plane_directions(&impact.axis);
    let window = 4.0 * impact.projectile_radius.max(1e-9) * 1e3;

    // The plate as a gauge pin meets it: a plug carried off with the sphere (beyond one
    // sphere radius behind the rear face) is left out.
    let rear = first
        .points
        .iter()
        .zip(first.array("body", &frame)?.1)
        .filter(|(_, b)| **b == plate_body)
        .map(|(x, _)| (x - impact.point).dot(&impact.axis))
        .fold(f64::NEG_INFINITY, f64::max);
    let mut axial = AxialView { window, points: Vec::new(), failed: Vec::new(), strain_top: 1e-6, impact: &impact };
    for p in (0..cloud.points.len()).filter(|&p| body[p] == plate_body) {
        let r = cloud.points[p] - impact.point;
        if r.dot(&impact.axis) > rear + impact.projectile_radius {
            continue;
        }
        for c in mirrored(r.dot(&e1) * 1e3, r.dot(&e2) * 1e3, impact.symmetry_factor) {
            if failed[p] != 0.0 {
                axial.failed.push(c);
            } else {
                axial.points.push((c, plastic[p]));
                axial.strain_top = axial.strain_top.max(plastic[p]);
            }
        }
    }
    let mut written = write_png_and_svg(&directory.join("plate-axial"), (800, 800), &axial)?;

    // The unfailed points within a slab about the plane through the axis and e1, wide enough
    // to hold the sphere's first layer of points at the campaign's spacings.
    let half_width = 0.15 * impact.projectile_radius;
    let mut section = Section { window, points: Vec::new(), t_low: f64::INFINITY, t_high: f64::NEG_INFINITY };
    for (p, x) in cloud.points.iter().enumerate() {
        let r = x - impact.point;
        if failed[p] == 0.0 && r.dot(&e2).abs() <= half_width {
            for (c1, _) in mirrored(r.dot(&e1) * 1e3, 0.0, impact.symmetry_factor.min(2.0)) {
                section.points.push(((c1, -r.dot(&impact.axis) * 1e3), temperature[p]));
            }
            section.t_low = section.t_low.min(temperature[p]);
            section.t_high = section.t_high.max(temperature[p]);
        }
    }
    written.extend(write_png_and_svg(&directory.join("section"), (900, 600), &section)?);
    Ok(written)
}

/// A picture's chart: its caption and label areas.
fn framed<'a, 'b, DB: DrawingBackend>(root: &'a DrawingArea<DB, Shift>, title: String) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(root);
    builder.caption(title, ("sans-serif", 14)).margin(15).x_label_area_size(40).y_label_area_size(50);
    builder
}

/// The plate seen along the axis (mm about the axis).
struct AxialView<'a> {
    window: f64,
    /// Unfailed points and their plastic strain.
    points: Vec<((f64, f64), f64)>,
    failed: Vec<(f64, f64)>,
    strain_top: f64,
    impact: &'a Impact,
}

impl Drawing for AxialView<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        root.fill(&WHITE).map_err(e)?;
        let w = self.window;
        let title = format!(
            "along the axis (no plug): plastic strain 0 (blue) to {:.2} (red), failed x; gauge pin r = {:.2} mm, sphere r = {:.2} mm",
            self.strain_top,
            self.impact.gauge_pin_radius * 1e3,
            self.impact.projectile_radius * 1e3
        );
        let mut chart = framed(root, title).build_cartesian_2d(-w..w, -w..w).map_err(e)?;
        chart.configure_mesh().x_desc("mm").y_desc("mm").label_style(("sans-serif", 13)).draw().map_err(e)?;
        let inside = |c: &(f64, f64)| c.0.abs() <= w && c.1.abs() <= w;
        chart
            .draw_series(
                self.points
                    .iter()
                    .filter(|(c, _)| inside(c))
                    .map(|(c, strain)| Circle::new(*c, 2, colour_of(strain / self.strain_top).filled())),
            )
            .map_err(e)?;
        chart.draw_series(self.failed.iter().filter(|c| inside(c)).map(|c| Cross::new(*c, 3, BLACK))).map_err(e)?;
        let circle = |radius: f64| -> Vec<(f64, f64)> {
            (0..=180)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::PI / 90.0;
                    (radius * 1e3 * a.cos(), radius * 1e3 * a.sin())
                })
                .collect()
        };
        let outlines = [
            (self.impact.projectile_radius, BLACK.stroke_width(2)),
            (self.impact.gauge_pin_radius, MAGENTA.stroke_width(3)),
        ];
        for (radius, style) in outlines {
            chart.draw_series(std::iter::once(PathElement::new(circle(radius), style))).map_err(e)?;
        }
        Ok(())
    }
}

/// The section through the axis (mm from the axis, mm against the impact direction).
struct Section {
    window: f64,
    points: Vec<((f64, f64), f64)>,
    t_low: f64,
    t_high: f64,
}

impl Drawing for Section {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e:?}");
        root.fill(&WHITE).map_err(e)?;
        let w = self.window;
        let (z0, z1) =
            self.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), ((_, z), _)| (a.min(*z), b.max(*z)));
        let (z0, z1) = if z0.is_finite() { (z0 - 1.0, z1 + 1.0) } else { (-1.0, 1.0) };
        let span = (self.t_high - self.t_low).max(1.0);
        let title =
            format!("section through the axis: temperature {:.0} K (blue) to {:.0} K (red)", self.t_low, self.t_high);
        let mut chart = framed(root, title).build_cartesian_2d(-w..w, z0..z1).map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("mm from the axis")
            .y_desc("mm against the impact direction")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(
                self.points
                    .iter()
                    .filter(|(c, _)| c.0.abs() <= w)
                    .map(|(c, t)| Circle::new(*c, 3, colour_of((t - self.t_low) / span).filled())),
            )
            .map_err(e)?;
        Ok(())
    }
}

/// The index of body `name` in the run's frames: its place among the bodies of the first
/// time in bodies.csv.
fn body_index(directory: &Path, name: &str) -> Result<usize> {
    let path = directory.join("bodies.csv");
    let mut reader = csv::Reader::from_path(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let headers = reader.headers().with_context(|| format!("{}: no header", path.display()))?.clone();
    let (t, b) = (
        headers.iter().position(|h| h == "time").ok_or_else(|| anyhow!("{}: no column `time`", path.display()))?,
        headers.iter().position(|h| h == "body").ok_or_else(|| anyhow!("{}: no column `body`", path.display()))?,
    );
    let mut first = None;
    for (k, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{}: row {}", path.display(), k + 2))?;
        if first.get_or_insert_with(|| row[t].to_string()) != &row[t] {
            break;
        }
        if &row[b] == name {
            return Ok(k);
        }
    }
    bail!("{}: no body `{name}`", path.display())
}
