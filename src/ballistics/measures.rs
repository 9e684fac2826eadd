//! Ballistic measures (METHOD.md sections 1 and 7): residual velocity, perforation, the
//! perforation area, the plug mass and the peak temperature of a projectile striking a plate,
//! and the rule that ends a ballistic run once its outcome is settled.
//!
//! A case is ballistic when it has bodies named `projectile` and `plate`. The impact axis is
//! the projectile's initial velocity; the measures of a symmetry model (a quarter plate with
//! two symmetry planes) are reported for the whole plate: areas and masses times `2^planes`.

use super::hole::HoleRaster;
use crate::kinematics::neighbourhoods::{CellList, NodeIndex};
use crate::physics::boundary::Constraint;
use crate::simulation::Simulation;
use crate::state::MaterialPoints;
use nalgebra::Vector3;
use std::ops::Range;

/// Simulated time between two looks at the outcome (s).
pub const CHECK_INTERVAL: f64 = 0.5e-6;
/// After the projectile has left the plate, its velocity is steady once it changes by less
/// than this fraction of the impact speed over [`STEADY_WINDOW`] **(ours)**.
pub const STEADY_TOLERANCE: f64 = 2e-3;
/// Time over which the exit velocity must be steady (s) **(ours)**.
pub const STEADY_WINDOW: f64 = 2e-6;
/// After a steady exit, the hole has stopped changing once its gauge-pin area changes by less
/// than [`HOLE_TOLERANCE`] of itself over [`HOLE_WINDOW`] (#19: no plastic flow left around
/// it), looked at every [`HOLE_CHECK_INTERVAL`].
pub const HOLE_TOLERANCE: f64 = 0.01;
pub const HOLE_WINDOW: f64 = 10e-6;
pub const HOLE_CHECK_INTERVAL: f64 = 1e-6;
/// Two unfailed plate points are joined when closer than this fraction of the sum of their
/// largest cell extents (face neighbours of a tensor grid are at one half of that sum, diagonal
/// ones beyond it), and not stretched apart to more than [`LINK_STRETCH`] times their
/// reference distance.
const LINK_FRACTION: f64 = 0.6;
const LINK_STRETCH: f64 = 2.0;

/// The geometry of the impact, fixed at t = 0.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImpactGeometry {
    pub projectile: usize,
    pub plate: usize,
    /// Unit vector along the projectile's initial velocity (the impact axis).
    pub axis: Vector3<f64>,
    pub impact_speed: f64,
    /// The projectile's initial centre of mass (the axis passes through it).
    pub impact_point: Vector3<f64>,
    /// `max x . axis` over the plate's nodes at t = 0: its rear face.
    pub rear_face: f64,
    /// 1 for the full model, 2 per symmetry plane of the plate.
    pub symmetry_factor: f64,
    /// Projectile points within this distance of the plate are in contact (2x the contact radius,
    /// or 2x the reach of the projectile's coarsest point).
    pub contact_distance: f64,
    /// Half width of the square window, about the axis, in which the hole is measured: four
    /// projectile radii (the projectile's largest distance from the axis).
    pub window: f64,
}

impl ImpactGeometry {
    /// `None` unless the simulation has bodies `projectile` and `plate` and the projectile moves.
    pub fn of(sim: &Simulation) -> Option<Self> {
        let find = |name: &str| sim.bodies.iter().position(|b| b.name == name);
        let (projectile, plate) = (find("projectile")?, find("plate")?);
        let (_, com, velocity, _) = sim.body_summary(projectile);
        let impact_speed = velocity.norm();
        if !(impact_speed > 0.0) {
            return None;
        }
        let axis = velocity / impact_speed;
        let plate_nodes = sim.bodies[plate].nodes.clone();
        let rear_face = plate_nodes.clone().map(|a| sim.nodes.position[a].dot(&axis)).fold(f64::NEG_INFINITY, f64::max);
        // Symmetry planes of the plate (normal and offset): the axis lies in each of them.
        let mut planes: Vec<(Vector3<f64>, f64)> = Vec::new();
        for (node, c) in sim.constraints.node.iter().zip(&sim.constraints.constraint) {
            if let Constraint::Symmetry(n) = c {
                if plate_nodes.contains(&(*node as usize)) && !planes.iter().any(|(m, _)| (m - n).norm() < 1e-9) {
                    planes.push((*n, n.dot(&sim.nodes.position[*node as usize])));
                }
            }
        }
        let impact_point = planes.iter().fold(com, |x, (n, offset)| x - n * (n.dot(&x) - offset));
        let radius = sim.bodies[projectile]
            .points
            .clone()
            .map(|p| {
                let r = sim.points.position[p] - impact_point;
                (r - axis * r.dot(&axis)).norm()
            })
            .fold(0.0, f64::max);
        // With `contact.reach`, the projectile's points reach the plate's nodes within reach
        // times their spacing.
        let reach = sim.settings.contact_reach.map(|reach| {
            reach * sim.bodies[projectile].points.clone().map(|p| sim.points.spacing[p].max()).fold(0.0, f64::max)
        });
        let contact_distance = 2.0 * reach.unwrap_or(sim.settings.contact_radius);
        Some(Self {
            projectile,
            plate,
            axis,
            impact_speed,
            impact_point,
            rear_face,
            symmetry_factor: 2f64.powi(planes.len() as i32),
            contact_distance,
            window: 4.0 * radius,
        })
    }
}

/// Connected pieces of a body's unfailed material points.
#[derive(Clone, Debug, PartialEq)]
pub struct Fragments {
    /// Per point of the body (in its range order): its piece, `None` for failed points.
    pub piece: Vec<Option<u32>>,
    /// Mass of each piece.
    pub mass: Vec<f64>,
    /// The heaviest piece (the plate itself, held by its supports).
    pub main: u32,
}

/// The pairs of points of a body that [`fragments`] may join: closer than
/// `LINK_FRACTION (|h_p|_inf + |h_q|_inf)` in the reference configuration, found once (the
/// reference configuration does not change; the search with the coarsest cell's reach is the
/// costly part).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceLinks {
    range: Range<usize>,
    /// Local indices `(i, j)`, `i < j`, and their reference distance.
    pairs: Vec<(u32, u32, f64)>,
}

impl ReferenceLinks {
    pub fn of(points: &MaterialPoints, range: Range<usize>) -> Self {
        let extent = |p: usize| points.spacing[p].max();
        let reference: Vec<Vector3<f64>> = range.clone().map(|p| points.reference_position[p]).collect();
        let finest = range.clone().map(extent).fold(f64::INFINITY, f64::min);
        let largest = range.clone().map(extent).fold(0.0, f64::max);
        let index = CellList::new(&reference, finest.max(1e-300));
        let mut pairs = Vec::new();
        let mut found = Vec::new();
        for (i, x) in reference.iter().enumerate() {
            let p = range.start + i;
            found.clear();
            index.within(x, LINK_FRACTION * (extent(p) + largest), &mut found);
            for &(j, d2) in &found {
                let reach = LINK_FRACTION * (extent(p) + extent(range.start + j as usize));
                if j as usize > i && d2 <= reach * reach {
                    pairs.push((i as u32, j, d2.sqrt()));
                }
            }
        }
        Self { range, pairs }
    }
}

/// Split the unfailed points of `range` into connected pieces: points are joined when closer
/// than `LINK_FRACTION (|h_p|_inf + |h_q|_inf)` in the reference configuration and not
/// stretched to more than `LINK_STRETCH` times that distance now; failed points join nothing.
pub fn fragments(points: &MaterialPoints, range: Range<usize>) -> Fragments {
    fragments_linked(points, &ReferenceLinks::of(points, range))
}

/// [`fragments`] on links found before.
pub fn fragments_linked(points: &MaterialPoints, links: &ReferenceLinks) -> Fragments {
    let range = links.range.clone();
    let n = range.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    for &(i, j, distance) in &links.pairs {
        let (p, q) = (range.start + i as usize, range.start + j as usize);
        if points.failed[p] || points.failed[q] {
            continue;
        }
        let now = (points.position[p] - points.position[q]).norm();
        if now > LINK_STRETCH * distance {
            continue;
        }
        let (a, b) = (root(&mut parent, i), root(&mut parent, j));
        if a != b {
            // The lower root wins: the labelling depends on the points alone.
            parent[a.max(b) as usize] = a.min(b);
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut piece = vec![None; n];
    let mut mass = Vec::new();
    for (i, slot) in piece.iter_mut().enumerate() {
        let p = range.start + i;
        if points.failed[p] {
            continue;
        }
        let r = root(&mut parent, i as u32) as usize;
        if label[r] == u32::MAX {
            label[r] = mass.len() as u32;
            mass.push(0.0);
        }
        *slot = Some(label[r]);
        mass[label[r] as usize] += points.mass[p];
    }
    let main =
        mass.iter().enumerate().fold((0, f64::NEG_INFINITY), |best, (k, m)| if *m > best.1 { (k, *m) } else { best }).0
            as u32;
    Fragments { piece, mass, main }
}

/// Mass of the detached plate material beyond the rear face: the pieces other than the main
/// one whose centre of mass lies beyond `rear_face` along `axis` (times the symmetry factor).
pub fn plug_mass(
    points: &MaterialPoints,
    range: Range<usize>,
    f: &Fragments,
    axis: &Vector3<f64>,
    rear_face: f64,
) -> f64 {
    let mut moment = vec![0.0; f.mass.len()];
    for (i, piece) in f.piece.iter().enumerate() {
        if let Some(k) = piece {
            let p = range.start + i;
            moment[*k as usize] += points.mass[p] * points.position[p].dot(axis);
        }
    }
    (0..f.mass.len())
        .filter(|&k| k as u32 != f.main && moment[k] / f.mass[k] > rear_face)
        .map(|k| f.mass[k])
        .sum::<f64>()
        + 0.0 // an empty sum is -0.0
}

/// The hole in the plate's main piece seen along the impact axis.
pub fn hole(points: &MaterialPoints, range: Range<usize>, f: &Fragments, g: &ImpactGeometry) -> HoleRaster {
    let in_main: Vec<bool> = f.piece.iter().map(|k| *k == Some(f.main)).collect();
    HoleRaster::of(points, range, &in_main, (&g.axis, &g.impact_point), g.window, g.symmetry_factor)
}

/// Velocity of a body's centre of mass along `axis`.
pub fn axial_velocity(points: &MaterialPoints, range: Range<usize>, axis: &Vector3<f64>) -> f64 {
    let (m, mv) =
        range.fold((0.0, 0.0), |(m, mv), p| (m + points.mass[p], mv + points.mass[p] * points.velocity[p].dot(axis)));
    mv / m
}

/// How the run stands.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Verdict {
    /// Still in contact with the plate and moving on.
    Undecided,
    /// The projectile stopped or turned back (time of that).
    Stopped(f64),
    /// The projectile left the plate behind (time of the exit); its velocity is settling.
    Exiting(f64),
    /// Left the plate and its velocity is steady (exit time).
    Perforated(f64),
}

/// Watches a ballistic run: peak temperature, exit, steady residual velocity.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BallisticMonitor {
    pub geometry: ImpactGeometry,
    pub verdict: Verdict,
    next_check: f64,
    /// Axial velocities at the checks since the exit.
    exit_velocities: Vec<(f64, f64)>,
    pub peak_temperature: f64,
    pub peak_temperature_position: Vector3<f64>,
    pub peak_temperature_time: f64,
    /// When the run switched to `run.mode_after_exit`, if it did.
    pub mode_switch_time: Option<f64>,
    /// `run.hole_settle_limit`: how long after the exit the run may wait for the hole to stop
    /// changing (0: the outcome is settled at the steady exit).
    pub hole_settle_limit: f64,
    /// Gauge-pin areas `(t, A)` at the hole checks since the steady exit.
    hole_areas: Vec<(f64, f64)>,
    /// When the hole was taken as settled, and whether it had stopped changing (`false`: the
    /// limit was reached first).
    pub hole_settled: Option<(f64, bool)>,
    /// The plate's reference links, for its fragments (found at the first look that needs
    /// them; not checkpointed).
    #[serde(skip)]
    links: std::sync::OnceLock<ReferenceLinks>,
}

impl BallisticMonitor {
    pub fn new(sim: &Simulation, hole_settle_limit: f64) -> Option<Self> {
        let geometry = ImpactGeometry::of(sim)?;
        let mut m = Self {
            geometry,
            verdict: Verdict::Undecided,
            next_check: sim.time,
            exit_velocities: Vec::new(),
            peak_temperature: f64::NEG_INFINITY,
            peak_temperature_position: Vector3::zeros(),
            peak_temperature_time: sim.time,
            mode_switch_time: None,
            hole_settle_limit,
            hole_areas: Vec::new(),
            hole_settled: None,
            links: std::sync::OnceLock::new(),
        };
        m.observe(sim);
        Some(m)
    }

    fn plate_links(&self, sim: &Simulation) -> &ReferenceLinks {
        self.links.get_or_init(|| ReferenceLinks::of(&sim.points, sim.bodies[self.geometry.plate].points.clone()))
    }

    /// Look at the state (every [`CHECK_INTERVAL`]); `true` once the outcome is settled.
    pub fn observe(&mut self, sim: &Simulation) -> bool {
        if sim.time < self.next_check * (1.0 - 1e-9) {
            return self.settled();
        }
        while self.next_check <= sim.time * (1.0 + 1e-9) {
            self.next_check += CHECK_INTERVAL;
        }
        let g = &self.geometry;
        let points = &sim.points;
        for p in sim.bodies[g.plate].points.clone() {
            if !points.failed[p] && points.internal[p].temperature > self.peak_temperature {
                self.peak_temperature = points.internal[p].temperature;
                self.peak_temperature_position = points.position[p];
                self.peak_temperature_time = sim.time;
            }
        }
        let projectile = sim.bodies[g.projectile].points.clone();
        let v = axial_velocity(points, projectile.clone(), &g.axis);
        match self.verdict {
            Verdict::Undecided => {
                if v <= 0.0 {
                    self.verdict = Verdict::Stopped(sim.time);
                } else if self.has_left_plate(sim) {
                    self.verdict = Verdict::Exiting(sim.time);
                    self.exit_velocities.push((sim.time, v));
                }
            }
            Verdict::Exiting(t_exit) => {
                self.exit_velocities.push((sim.time, v));
                let earlier =
                    self.exit_velocities.iter().rev().find(|(t, _)| *t <= sim.time - STEADY_WINDOW * (1.0 - 1e-9));
                if let Some((_, v_then)) = earlier {
                    if (v - v_then).abs() <= STEADY_TOLERANCE * g.impact_speed {
                        self.verdict = Verdict::Perforated(t_exit);
                    }
                }
            }
            Verdict::Perforated(t_exit) => self.watch_hole(sim, t_exit),
            Verdict::Stopped(_) => {}
        }
        self.settled()
    }

    /// The hole after a steady exit: its gauge-pin area every [`HOLE_CHECK_INTERVAL`] until it
    /// changes by less than [`HOLE_TOLERANCE`] over [`HOLE_WINDOW`], or the limit is reached.
    fn watch_hole(&mut self, sim: &Simulation, t_exit: f64) {
        if self.hole_settle_limit <= 0.0 || self.hole_settled.is_some() {
            return;
        }
        if let Some(&(last, _)) = self.hole_areas.last() {
            if sim.time < last + HOLE_CHECK_INTERVAL * (1.0 - 1e-9) {
                return;
            }
        }
        let area = self.hole_now(sim).gauge_pin_area();
        self.hole_areas.push((sim.time, area));
        let then = self.hole_areas.iter().rev().find(|(t, _)| *t <= sim.time - HOLE_WINDOW * (1.0 - 1e-9));
        if then.is_some_and(|(_, a)| (area - a).abs() <= HOLE_TOLERANCE * area) {
            self.hole_settled = Some((sim.time, true));
        } else if sim.time >= t_exit + self.hole_settle_limit * (1.0 - 1e-9) {
            self.hole_settled = Some((sim.time, false));
        }
    }

    /// The plate's hole now.
    fn hole_now(&self, sim: &Simulation) -> HoleRaster {
        let plate = sim.bodies[self.geometry.plate].points.clone();
        let f = fragments_linked(&sim.points, self.plate_links(sim));
        hole(&sim.points, plate, &f, &self.geometry)
    }

    /// The projectile has perforated and its velocity is steady.
    pub fn perforated(&self) -> bool {
        matches!(self.verdict, Verdict::Perforated(_))
    }

    /// The outcome is settled: the projectile stopped, or left with a steady velocity and (with
    /// a hole settle limit) the hole stopped changing or the limit was reached.
    pub fn settled(&self) -> bool {
        match self.verdict {
            Verdict::Stopped(_) => true,
            Verdict::Perforated(_) => self.hole_settle_limit <= 0.0 || self.hole_settled.is_some(),
            Verdict::Undecided | Verdict::Exiting(_) => false,
        }
    }

    /// The projectile's centre of mass is beyond the rear face and no point of the projectile
    /// is within the contact distance of the plate's main piece, counting only the main piece's
    /// points within one projectile diameter behind the rear face: debris seized onto the
    /// projectile and still linked to the plate by a strand of stretched points does not hold
    /// it, nor does a projectile node that no projectile point uses, left at the plate
    /// **(ours)**.
    fn has_left_plate(&self, sim: &Simulation) -> bool {
        let g = &self.geometry;
        let points = &sim.points;
        let (_, com, _, _) = sim.body_summary(g.projectile);
        if com.dot(&g.axis) <= g.rear_face {
            return false;
        }
        let plate = sim.bodies[g.plate].points.clone();
        let f = fragments_linked(points, self.plate_links(sim));
        // The window is four projectile radii: half of it is one diameter.
        let behind = g.rear_face + 0.5 * g.window;
        let main: Vec<Vector3<f64>> = f
            .piece
            .iter()
            .enumerate()
            .filter(|(_, k)| **k == Some(f.main))
            .map(|(i, _)| points.position[plate.start + i])
            .filter(|x| x.dot(&g.axis) <= behind)
            .collect();
        let index = CellList::new(&main, g.contact_distance);
        let mut found = Vec::new();
        let body = &sim.bodies[g.projectile];
        let projectile_points = body.points.clone().map(|p| points.position[p]);
        // A projectile node that no projectile point uses any more is not projectile material,
        // even if plate points near it give it mass through contact: one left at the plate had
        // held a Gc x 0.5 run "in contact" 50 mm past it.
        let mut used = vec![false; sim.nodes.len()];
        for p in body.points.clone() {
            for &a in sim.shape.neighbourhoods.nodes_of(p) {
                used[a as usize] = true;
            }
        }
        let projectile_nodes = body.nodes.clone().filter(|&a| used[a]).map(|a| sim.nodes.position[a]);
        projectile_points.chain(projectile_nodes).all(|x| {
            found.clear();
            index.within(&x, g.contact_distance, &mut found);
            found.is_empty()
        })
    }

    /// The `[ballistics]` table of summary.toml at the end of the run.
    pub fn summary(&self, sim: &Simulation) -> toml::Table {
        let g = &self.geometry;
        let points = &sim.points;
        let plate = sim.bodies[g.plate].points.clone();
        let f = fragments_linked(points, self.plate_links(sim));
        let v = axial_velocity(points, sim.bodies[g.projectile].points.clone(), &g.axis);
        let (perforated, outcome, time) = match self.verdict {
            Verdict::Perforated(t) => (true, "perforated", Some(t)),
            Verdict::Exiting(t) => (true, "perforated (velocity not yet steady)", Some(t)),
            Verdict::Stopped(t) => (false, "stopped", Some(t)),
            Verdict::Undecided => (false, "undecided at the end time", None),
        };
        let mut t = toml::Table::new();
        t.insert("impact_speed".into(), g.impact_speed.into());
        t.insert("residual_velocity".into(), (if perforated { v.max(0.0) } else { 0.0 }).into());
        t.insert("perforated".into(), perforated.into());
        t.insert("outcome".into(), outcome.into());
        t.insert("settled".into(), self.settled().into());
        if let Some(time) = time {
            t.insert(if perforated { "exit_time" } else { "stop_time" }.into(), time.into());
        }
        let hole = hole(points, plate.clone(), &f, g);
        t.insert("perforation_area".into(), hole.gauge_pin_area().into());
        t.insert("open_area".into(), hole.open_area().into());
        if let Some((time, stopped_changing)) = self.hole_settled {
            t.insert("hole_settle_time".into(), time.into());
            t.insert("hole_stopped_changing".into(), stopped_changing.into());
            // How much the measure still moves (the plate rings): its range over the last
            // window, relative to its final value.
            let recent = self.hole_areas.iter().filter(|(s, _)| *s >= time - HOLE_WINDOW * (1.0 + 1e-9));
            let (lo, hi) = recent.fold((f64::INFINITY, 0.0_f64), |(lo, hi), (_, a)| (lo.min(*a), hi.max(*a)));
            let last = self.hole_areas.last().map_or(0.0, |(_, a)| *a);
            if last > 0.0 {
                t.insert("perforation_area_variation".into(), ((hi - lo) / last).into());
            }
        }
        t.insert("plug_mass".into(), (g.symmetry_factor * plug_mass(points, plate, &f, &g.axis, g.rear_face)).into());
        t.insert("peak_temperature".into(), self.peak_temperature.into());
        let x = self.peak_temperature_position;
        t.insert("peak_temperature_position".into(), toml::Value::Array(vec![x.x.into(), x.y.into(), x.z.into()]));
        t.insert("peak_temperature_time".into(), self.peak_temperature_time.into());
        t.insert("projectile_axial_velocity".into(), v.into());
        t.insert("symmetry_factor".into(), g.symmetry_factor.into());
        // Where the pictures draw the axis, the gauge pin and the sphere's outline.
        let vector = |x: &Vector3<f64>| toml::Value::Array(vec![x.x.into(), x.y.into(), x.z.into()]);
        t.insert("impact_point".into(), vector(&g.impact_point));
        t.insert("impact_axis".into(), vector(&g.axis));
        // The radius of the sphere of the projectile's volume (the lattice sphere's is exact).
        let volume: f64 = sim.bodies[g.projectile].points.clone().map(|p| points.reference_volume[p]).sum::<f64>()
            * g.symmetry_factor;
        t.insert("projectile_radius".into(), (3.0 * volume / (4.0 * std::f64::consts::PI)).cbrt().into());
        if let Some(time) = self.mode_switch_time {
            t.insert("mode_switch_time".into(), time.into());
        }
        t
    }
}

/// The Taylor anvil measures of a body named `rod` that struck a wall normal to z at its lowest
/// face: final length (extent of its nodes along z) and mushroom diameter (twice the largest
/// distance from the rod's axis of the nodes within one spacing of the impact face), with
/// their ratios to the initial length and diameter.
pub fn taylor_summary(sim: &Simulation) -> Option<toml::Table> {
    let b = sim.bodies.iter().position(|b| b.name == "rod")?;
    let nodes = sim.bodies[b].nodes.clone();
    let points = sim.bodies[b].points.clone();
    let extent = |x: &[Vector3<f64>], r: Range<usize>| {
        r.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), a| (lo.min(x[a].z), hi.max(x[a].z)))
    };
    let (z0, z1) = extent(&sim.nodes.position, nodes.clone());
    let (r0, r1) = extent(&sim.nodes.reference_position, nodes.clone());
    let axis = nodes.clone().fold(Vector3::zeros(), |s, a| s + sim.nodes.reference_position[a]) / nodes.len() as f64;
    let radial = |x: &Vector3<f64>| ((x.x - axis.x).powi(2) + (x.y - axis.y).powi(2)).sqrt();
    let spacing = points.clone().map(|p| sim.points.spacing[p].min()).fold(f64::INFINITY, f64::min);
    let diameter = 2.0
        * nodes
            .clone()
            .filter(|&a| sim.nodes.position[a].z <= z0 + spacing)
            .map(|a| radial(&sim.nodes.position[a]))
            .fold(0.0, f64::max);
    let initial_diameter = 2.0 * nodes.clone().map(|a| radial(&sim.nodes.reference_position[a])).fold(0.0, f64::max);
    let mut t = toml::Table::new();
    t.insert("final_length".into(), (z1 - z0).into());
    t.insert("mushroom_diameter".into(), diameter.into());
    t.insert("initial_length".into(), (r1 - r0).into());
    t.insert("initial_diameter".into(), initial_diameter.into());
    t.insert("length_ratio".into(), ((z1 - z0) / (r1 - r0)).into());
    t.insert("diameter_ratio".into(), (diameter / initial_diameter).into());
    Some(t)
}
