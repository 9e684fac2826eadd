//! Nodal boundary conditions (CASE_FORMAT `[[boundary]]`): fixed velocity components
//! ("clamped", "simply supported") and symmetry planes (zero normal velocity). They are exact
//! on the convex hull of the nodes thanks to the Kronecker-delta property of LME there.
//! A condition is a projection of the nodal velocity, applied after every velocity update.

use crate::case::{CaseError, Component, LoadedCase};
use crate::kinematics::discretisation::Discretisation;
use nalgebra::Vector3;

/// What a condition does to a node's velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Constraint {
    /// Hold the selected Cartesian components at the given velocity (zero: clamped).
    Fixed([bool; 3], Vector3<f64>),
    /// Remove the component along the unit normal.
    Symmetry(Vector3<f64>),
}

/// A rigid, fixed, frictionless wall: the plane through `point` with unit `normal` pointing
/// into the body, which none of the body's `nodes` may cross; a node within `tolerance` of
/// it is on it.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidWall {
    pub point: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub nodes: std::ops::Range<usize>,
    pub tolerance: f64,
}

/// Every constrained node with its constraint (a node may appear more than once), and the
/// rigid walls.
#[derive(Clone, Debug, Default)]
pub struct Constraints {
    pub node: Vec<u32>,
    pub constraint: Vec<Constraint>,
    pub walls: Vec<RigidWall>,
    pub indenters: Vec<super::indenter::Indenter>,
}

/// The axis a symmetry plane is normal to, if it is normal to x, y or z.
fn symmetry_axis(c: &Constraint) -> Option<usize> {
    match c {
        Constraint::Symmetry(n) => (0..3).find(|&i| (n[i].abs() - 1.0).abs() < 1e-12),
        Constraint::Fixed(..) => None,
    }
}

impl Constraints {
    /// Select the nodes of each condition on its plane within its tolerance
    /// (default: 1e-6 of the body's bounding-box diagonal).
    pub fn from_case(loaded: &LoadedCase, d: &Discretisation) -> Result<Self, CaseError> {
        let mut c = Self::default();
        for (i, bc) in loaded.case.boundary.iter().enumerate() {
            let body = d.bodies.iter().find(|b| b.name == bc.body).expect("validated");
            let nodes = &d.node_position[body.nodes.clone()];
            let (lo, hi) = nodes
                .iter()
                .fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), x| {
                    (lo.inf(x), hi.sup(x))
                });
            let tolerance = bc.region.tolerance.unwrap_or(1e-6 * (hi - lo).norm());
            if bc.wall {
                let (point, normal) = bc.region.plane().expect("validated: a wall's selector is a plane");
                let (point, normal) = (Vector3::from(point), Vector3::from(normal));
                // The normal points into the body: towards its nodes' centroid.
                let centroid = nodes.iter().sum::<Vector3<f64>>() / nodes.len() as f64;
                let normal = if (centroid - point).dot(&normal) >= 0.0 { normal } else { -normal };
                if let Some(k) = nodes.iter().position(|x| (x - point).dot(&normal) < -tolerance) {
                    return Err(loaded.error_at(
                        &format!("boundary[{i}].where"),
                        format!(
                            "body `{}` crosses its rigid wall at the start (node {} is {:.3e} m beyond the plane)",
                            bc.body,
                            k,
                            -(nodes[k] - point).dot(&normal)
                        ),
                    ));
                }
                c.walls.push(RigidWall { point, normal, nodes: body.nodes.clone(), tolerance });
                continue;
            }
            let constraint = if bc.symmetry {
                let (_, normal) = bc.region.plane().expect("validated: a symmetry condition's selector is a plane");
                Constraint::Symmetry(Vector3::from(normal))
            } else {
                let mut mask = [false; 3];
                for comp in &bc.fix {
                    mask[match comp {
                        Component::X => 0,
                        Component::Y => 1,
                        Component::Z => 2,
                    }] = true;
                }
                Constraint::Fixed(mask, Vector3::from(bc.velocity.unwrap_or_default()))
            };
            let before = c.node.len();
            for (k, x) in nodes.iter().enumerate() {
                if bc.region.selects(&(*x).into(), tolerance) {
                    c.node.push((body.nodes.start + k) as u32);
                    c.constraint.push(constraint);
                }
            }
            if c.node.len() == before {
                return Err(loaded.error_at(
                    &format!("boundary[{i}].where"),
                    format!("selects no node of body `{}` (tolerance {tolerance:.3e} m)", bc.body),
                ));
            }
        }
        for card in &loaded.case.indenters {
            let body = d.bodies.iter().find(|b| b.name == card.body).expect("validated");
            let body_card = loaded.case.bodies.iter().find(|b| b.name == card.body).expect("validated");
            let material = loaded.case.materials.iter().find(|m| m.name == body_card.material).expect("validated");
            c.indenters.push(super::indenter::Indenter {
                center: Vector3::from(card.center),
                velocity: Vector3::from(card.velocity),
                radius: card.radius,
                stiffness: card.penalty * material.youngs_modulus * body_card.spacing,
                points: body.points.clone(),
            });
        }
        Ok(c)
    }

    /// Project nodal velocities onto the admissible set (prescribed values included).
    pub fn apply(&self, v: &mut [Vector3<f64>]) {
        self.project(v, true);
    }

    /// Project nodal increments (search directions, residuals) onto the admissible ones: the
    /// same conditions with every prescribed velocity zero.
    pub fn apply_homogeneous(&self, v: &mut [Vector3<f64>]) {
        self.project(v, false);
    }

    /// Per node, the components its fixed and prescribed-velocity conditions hold (symmetry
    /// planes not included).
    pub fn fixed_components(&self, n_nodes: usize) -> Vec<[bool; 3]> {
        let mut held = vec![[false; 3]; n_nodes];
        for (&a, c) in self.node.iter().zip(&self.constraint) {
            if let Constraint::Fixed(mask, _) = c {
                for i in 0..3 {
                    held[a as usize][i] |= mask[i];
                }
            }
        }
        held
    }

    /// Per node, the components its conditions hold: the fixed and prescribed ones, and the
    /// normal of an axis-aligned symmetry plane (a skew plane holds no single component; see
    /// [`Self::has_skew_symmetry`]).
    pub fn held_components(&self, n_nodes: usize) -> Vec<[bool; 3]> {
        let mut held = self.fixed_components(n_nodes);
        for (&a, c) in self.node.iter().zip(&self.constraint) {
            if let Some(i) = symmetry_axis(c) {
                held[a as usize][i] = true;
            }
        }
        held
    }

    /// Whether a symmetry plane is normal to none of x, y and z.
    pub fn has_skew_symmetry(&self) -> bool {
        self.constraint.iter().any(|c| matches!(c, Constraint::Symmetry(_)) && symmetry_axis(c).is_none())
    }

    /// Whether any condition prescribes a non-zero velocity.
    pub fn has_prescribed_velocity(&self) -> bool {
        self.constraint.iter().any(|c| matches!(c, Constraint::Fixed(m, v) if (0..3).any(|i| m[i] && v[i] != 0.0)))
    }

    fn project(&self, v: &mut [Vector3<f64>], prescribed: bool) {
        for (&a, c) in self.node.iter().zip(&self.constraint) {
            let va = &mut v[a as usize];
            match c {
                Constraint::Fixed(mask, value) => {
                    for (i, fixed) in mask.iter().enumerate() {
                        if *fixed {
                            va[i] = if prescribed { value[i] } else { 0.0 };
                        }
                    }
                }
                Constraint::Symmetry(n) => *va -= n * n.dot(va),
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.node.is_empty()
    }

    /// The rigid walls on the step's mid velocities `v` (mass `m`) from positions `x`: a
    /// node whose step `x + h v` would cross its wall gets the normal velocity that lands it
    /// on the plane, `v_n = -(x - p).n / h`. For a node arriving from off the wall this is a
    /// perfectly inelastic, frictionless impact, whose loss `m (|v|^2 - |v'|^2) / 2` is returned
    /// (the work of the wall's impulses: first order in the spacing, the nodal mass of the
    /// layer that arrives). A node already on the wall is merely held there by a force that
    /// does no work (RATTLE's position projection), and nothing is booked for it.
    pub fn apply_walls_to_step(&self, x: &[Vector3<f64>], h: f64, m: &[f64], v: &mut [Vector3<f64>]) -> f64 {
        let mut impact_loss = 0.0;
        for wall in &self.walls {
            for a in wall.nodes.clone() {
                let gap = (x[a] - wall.point).dot(&wall.normal);
                let normal_velocity = v[a].dot(&wall.normal);
                if gap + h * normal_velocity < 0.0 {
                    let before = v[a].norm_squared();
                    v[a] += wall.normal * (-gap / h - normal_velocity);
                    if gap > wall.tolerance {
                        impact_loss += 0.5 * m[a] * (before - v[a].norm_squared());
                    }
                }
            }
        }
        impact_loss
    }

    /// The rigid walls on end-of-step velocities `v` at positions `x`: a node on its wall
    /// keeps no velocity into it (RATTLE's velocity projection: the holding force does no
    /// work, nothing is booked).
    pub fn apply_walls_at(&self, x: &[Vector3<f64>], v: &mut [Vector3<f64>]) {
        for wall in &self.walls {
            for a in wall.nodes.clone() {
                let normal_velocity = v[a].dot(&wall.normal);
                if normal_velocity < 0.0 && (x[a] - wall.point).dot(&wall.normal) <= wall.tolerance {
                    v[a] -= wall.normal * normal_velocity;
                }
            }
        }
    }
}
