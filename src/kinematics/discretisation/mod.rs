//! Initial discretisations: nodes (carry the motion) and material points (carry mass, volume
//! and all state), METHOD.md section 3.
//!
//! Structured kinds (`box`, graded `plate`, `cylinder`, `sphere`) are logically Cartesian grids
//! of hexahedral cells mapped onto the body. Material points sit at the mapped cell centres with
//! the *exact* volume of the mapped cell (the integral of the map's Jacobian), so the cells tile
//! the body and its total volume is exact up to quadrature round-off; or, with
//! `cells = "tetrahedra"`, each cell is split into six Kuhn tetrahedra with material points at
//! their barycentres, the cell's exact volume shared in proportion to the straight tetrahedra.
//! `gmsh` reads ASCII MSH 4.1 tetrahedral meshes.

pub mod gmsh;
mod grids;

use nalgebra::Vector3;
use serde::Deserialize;
use std::ops::Range;
use std::path::Path;

pub use grids::{graded_coordinates, BALL_MAP_GAUSS_POINTS};

/// Geometry of a body, as written in the case file (`geometry = { kind = ..., ... }`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Geometry {
    /// Axis-aligned box `[min, max]`.
    Box { min: [f64; 3], max: [f64; 3] },
    /// Sphere of `radius` about `center`; surface nodes lie on the sphere. `quarter = true`
    /// keeps only the quadrant x >= center.x, y >= center.y (symmetry model).
    /// `lattice = true` builds it from the cubic lattice instead of the mapped cube (see
    /// [`grids::lattice_sphere`]): no distorted cells, so no short stable step.
    Sphere {
        center: [f64; 3],
        radius: f64,
        #[serde(default)]
        quarter: bool,
        #[serde(default)]
        lattice: bool,
    },
    /// Circular cylinder from `base` along `axis` (any length; normalised) of `length`.
    Cylinder { base: [f64; 3], axis: [f64; 3], radius: f64, length: f64 },
    /// Square plate normal to z, `center` at the centre of its volume, in-plane half width
    /// `half_width`, graded in-plane: cells of `spacing` within `fine_radius` of the centre
    /// lines, growing by the factor `coarsening` outwards; uniform layers through `thickness`.
    /// `quarter = true` keeps only the quadrant x >= center.x, y >= center.y (symmetry model).
    Plate {
        center: [f64; 3],
        half_width: f64,
        thickness: f64,
        fine_radius: f64,
        coarsening: f64,
        #[serde(default)]
        quarter: bool,
    },
    /// Tetrahedral mesh in Gmsh ASCII MSH 4.1, path relative to the case file.
    Gmsh { file: String },
}

/// Which cells carry the material points of structured kinds.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum CellKind {
    /// One material point per hexahedral cell, at its centre.
    #[default]
    Hexahedra,
    /// Six Kuhn tetrahedra per hexahedral cell, material points at barycentres.
    Tetrahedra,
}

/// The nodes and material points of one body, before it is placed among the others.
#[derive(Clone, Debug, Default)]
pub struct Cloud {
    pub node_positions: Vec<Vector3<f64>>,
    pub point_positions: Vec<Vector3<f64>>,
    pub point_volumes: Vec<f64>,
    /// Local nodal spacing at each material point along the x, y and z axes (the extents of
    /// its cell): `h_p`, anisotropic in thin cells.
    pub point_spacing: Vec<Vector3<f64>>,
    /// The thickness of each material point's cell (its volume over its largest face): the
    /// length of the stable step, smaller than the spacing in distorted (sliver) cells.
    pub point_thickness: Vec<f64>,
}

impl Cloud {
    /// The same cloud with its nodes and its material points each sorted along a Morton
    /// (Z-order) curve over the body's bounding cube: points that are neighbours in space are
    /// mostly neighbours in the arrays, so a chunk of consecutive points touches a compact
    /// range of nodes. The generators' lattice order put the default case's thin plate's
    /// layers a whole plane of nodes apart: a chunk of 128 points touched 1 600-3 175 of its
    /// 3 175 nodes, and the scatters' buffers and their combination cost as much as the sums.
    pub fn in_space_filling_order(self) -> Cloud {
        let all = self.node_positions.iter().chain(&self.point_positions);
        let lo = all.clone().fold(Vector3::repeat(f64::INFINITY), |m, x| m.inf(x));
        let hi = all.fold(Vector3::repeat(f64::NEG_INFINITY), |m, x| m.sup(x));
        let scale = ((1u64 << 21) - 1) as f64 / (hi - lo).max().max(f64::MIN_POSITIVE);
        let order = |x: &[Vector3<f64>]| {
            let mut keys: Vec<(u64, usize)> =
                x.iter().enumerate().map(|(i, x)| (morton_code(&((x - lo) * scale)), i)).collect();
            keys.sort_unstable();
            keys.into_iter().map(|(_, i)| i).collect::<Vec<usize>>()
        };
        let (nodes, points) = (order(&self.node_positions), order(&self.point_positions));
        fn permuted<T: Copy>(v: &[T], order: &[usize]) -> Vec<T> {
            order.iter().map(|&i| v[i]).collect()
        }
        Cloud {
            node_positions: permuted(&self.node_positions, &nodes),
            point_positions: permuted(&self.point_positions, &points),
            point_volumes: permuted(&self.point_volumes, &points),
            point_spacing: permuted(&self.point_spacing, &points),
            point_thickness: permuted(&self.point_thickness, &points),
        }
    }
}

/// The Morton code of a point with coordinates in `[0, 2^21)`: the bits of its three integer
/// coordinates interleaved.
fn morton_code(x: &Vector3<f64>) -> u64 {
    let spread = |v: f64| {
        let mut b = (v.max(0.0) as u64) & 0x1f_ffff;
        b = (b | (b << 32)) & 0x1f_0000_0000_ffff;
        b = (b | (b << 16)) & 0x1f_0000_ff00_00ff;
        b = (b | (b << 8)) & 0x100f_00f0_0f00_f00f;
        b = (b | (b << 4)) & 0x10c3_0c30_c30c_30c3;
        (b | (b << 2)) & 0x1249_2492_4924_9249
    };
    spread(x.x) | (spread(x.y) << 1) | (spread(x.z) << 2)
}

/// A discretisation error: the reason, and where (file and line) when it came from a file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DiscretisationError {
    #[error("{reason}")]
    Geometry { reason: String },
    #[error("{file}:{line}: {reason}")]
    File { file: String, line: usize, reason: String },
}

fn geometry_error(reason: impl Into<String>) -> DiscretisationError {
    DiscretisationError::Geometry { reason: reason.into() }
}

/// Upper bound on the cells a discretisation may create (refused before allocating).
pub const MAX_CELLS: f64 = 5.0e7;

/// Discretise `geometry` at nodal `spacing`. `case_dir` resolves relative mesh paths.
pub fn discretise(
    geometry: &Geometry,
    spacing: f64,
    cells: CellKind,
    case_dir: &Path,
) -> Result<Cloud, DiscretisationError> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(geometry_error(format!("spacing must be positive, got {spacing}")));
    }
    let positive = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(geometry_error(format!("{name} must be positive, got {v}")))
        }
    };
    match geometry {
        Geometry::Box { min, max } => {
            let (min, max) = (Vector3::from(*min), Vector3::from(*max));
            for i in 0..3 {
                positive("box extent max - min", max[i] - min[i])?;
            }
            let axes = [0, 1, 2].map(|i| grids::uniform_coordinates(min[i], max[i], spacing));
            grids::tensor_grid(axes, cells)
        }
        Geometry::Plate { center, half_width, thickness, fine_radius, coarsening, quarter } => {
            positive("half_width", *half_width)?;
            positive("thickness", *thickness)?;
            if !(fine_radius.is_finite() && *fine_radius >= 0.0) {
                return Err(geometry_error(format!("fine_radius must be >= 0, got {fine_radius}")));
            }
            if !(coarsening.is_finite() && *coarsening >= 1.0) {
                return Err(geometry_error(format!("coarsening must be >= 1, got {coarsening}")));
            }
            let half = graded_coordinates(*half_width, spacing, *fine_radius, *coarsening);
            let in_plane = |c: f64| -> Vec<f64> {
                if *quarter {
                    half.iter().map(|s| c + s).collect()
                } else {
                    half[1..].iter().rev().map(|s| c - s).chain(half.iter().map(|s| c + s)).collect()
                }
            };
            let z = grids::uniform_coordinates(center[2] - thickness / 2.0, center[2] + thickness / 2.0, spacing);
            grids::tensor_grid([in_plane(center[0]), in_plane(center[1]), z], cells)
        }
        Geometry::Cylinder { base, axis, radius, length } => {
            positive("radius", *radius)?;
            positive("length", *length)?;
            let axis = Vector3::from(*axis);
            if !(axis.norm() > 0.0) {
                return Err(geometry_error("cylinder axis must be non-zero"));
            }
            grids::cylinder(Vector3::from(*base), axis.normalize(), *radius, *length, spacing, cells)
        }
        Geometry::Sphere { center, radius, quarter, lattice } => {
            positive("radius", *radius)?;
            if *lattice {
                grids::lattice_sphere(Vector3::from(*center), *radius, spacing, cells, *quarter)
            } else {
                grids::sphere(Vector3::from(*center), *radius, spacing, cells, *quarter)
            }
        }
        Geometry::Gmsh { file } => {
            let path = case_dir.join(file);
            gmsh::read_tetrahedra(&path)
        }
    }
}

/// Estimated cell count of a structured geometry at `spacing` (for refusing absurd sizes
/// before anything is allocated). `None` for meshes read from files.
pub fn estimated_cells(geometry: &Geometry, spacing: f64) -> Option<f64> {
    let n = |l: f64| (l / spacing).ceil().max(1.0);
    match geometry {
        Geometry::Box { min, max } => Some((0..3).map(|i| n(max[i] - min[i])).product()),
        Geometry::Plate { half_width, thickness, quarter, .. } => {
            let side = if *quarter { n(*half_width) } else { n(2.0 * half_width) };
            Some(side * side * n(*thickness))
        }
        Geometry::Cylinder { radius, length, .. } => Some(n(2.0 * radius).powi(2) * n(*length)),
        Geometry::Sphere { radius, quarter, .. } => Some(n(2.0 * radius).powi(3) / if *quarter { 4.0 } else { 1.0 }),
        Geometry::Gmsh { .. } => None,
    }
}

/// All bodies' nodes and material points in flat arrays (structure of arrays).
#[derive(Clone, Debug, Default)]
pub struct Discretisation {
    pub node_position: Vec<Vector3<f64>>,
    pub node_body: Vec<u32>,
    pub point_position: Vec<Vector3<f64>>,
    pub point_volume: Vec<f64>,
    pub point_mass: Vec<f64>,
    pub point_spacing: Vec<Vector3<f64>>,
    pub point_thickness: Vec<f64>,
    pub point_body: Vec<u32>,
    /// Per body: its name and the index ranges of its nodes and material points.
    pub bodies: Vec<BodyRange>,
}

/// Where one body's nodes and material points live in the flat arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyRange {
    pub name: String,
    pub nodes: Range<usize>,
    pub points: Range<usize>,
}

impl Discretisation {
    /// Append a body's cloud with mass density `density`.
    pub fn push_body(&mut self, name: &str, cloud: Cloud, density: f64) {
        let cloud = cloud.in_space_filling_order();
        let body = self.bodies.len() as u32;
        let nodes = self.node_position.len()..self.node_position.len() + cloud.node_positions.len();
        let points = self.point_position.len()..self.point_position.len() + cloud.point_positions.len();
        self.node_body.extend(std::iter::repeat_n(body, cloud.node_positions.len()));
        self.node_position.extend(cloud.node_positions);
        self.point_body.extend(std::iter::repeat_n(body, cloud.point_positions.len()));
        self.point_mass.extend(cloud.point_volumes.iter().map(|v| v * density));
        self.point_volume.extend(cloud.point_volumes);
        self.point_position.extend(cloud.point_positions);
        self.point_spacing.extend(cloud.point_spacing);
        self.point_thickness.extend(cloud.point_thickness);
        self.bodies.push(BodyRange { name: name.to_string(), nodes, points });
    }

    pub fn node_count(&self) -> usize {
        self.node_position.len()
    }

    pub fn point_count(&self) -> usize {
        self.point_position.len()
    }
}
