//! Fracture by material-point erosion (eigenerosion), METHOD.md section 6.
//!
//! The energy-release rate of failing material point `p` is the epsilon-ball average
//! `G_p = (C eps / m_eps) sum_{q in B_eps(x_p)} m_q w_q`, `m_eps = sum_{q in B_eps(x_p)} m_q`,
//! over the material points `q` of the same body within `eps` of `x_p`. `w_q` is the free
//! energy per unit reference volume, plus the dissipated work with
//! `energy = "free+dissipated"`, and zero at failed points: they have released their energy
//! but keep their mass, as the crack faces of the continuum carry no energy (the traction-free
//! flanks of a tip field). A point fails when `G_p >= Gc` of its material.
//!
//! At most one failure per epsilon-ball per step: of the points with `G_p >= Gc`, a point
//! fails only if no other such point of its body within `eps` has a larger `G/Gc`. This is a
//! selection of local maxima, so the result does not depend on the order of evaluation (nor
//! on the thread count). Points that tie (`G/Gc` equal to a relative `TIE_TOLERANCE`) fail
//! together: mirror-symmetric points of a symmetric body then fail in the same step, as they
//! do in its quarter model, instead of one of them by its index **(ours)**.
//!
//! Symmetry planes: a quarter or half model stands for the whole body, so the ball of a point
//! near a symmetry plane also holds the mirror images of the points across it (for two
//! parallel planes, the slab of a plane-strain model, the images of the periodic extension).
//! Without them the ball of a point within `eps` of a plane would be cut by it, and `G` would
//! differ from the whole body's; a plane-strain slab thinner than `eps` would average over a
//! disc instead of a ball. Planes normal to x, y or z are mirrored; others are not **(ours)**.
//!
//! Only points near a "hot" point can fail: `G_p <= C eps max_{q in B_eps} w_q`, so a point
//! fails only if some `q` within `eps` has `C eps w_q >= Gc`. The check therefore searches
//! only the neighbourhood of the hot points, and costs one pass over the points when nothing
//! is close to failing.

use crate::case::{Case, FractureEnergy, FractureModel};
use crate::kinematics::neighbourhoods::{CellList, NodeIndex};
use crate::state::MaterialPoints;
use nalgebra::Vector3;
use rayon::prelude::*;

/// Relative difference of G/Gc below which two points of a ball tie and fail together: far
/// above the round-off by which the images of a symmetric state drift apart over a run, far
/// below the differences of G between distinct points.
pub const TIE_TOLERANCE: f64 = 1e-6;

/// Above one hot point in this many, every point that can fail is evaluated.
const HOT_FRACTION_FOR_ALL: usize = 8;

/// Eigenerosion settings resolved from the case.
#[derive(Clone, Debug, PartialEq)]
pub struct Eigenerosion {
    /// Radius `eps` of the averaging ball (m).
    pub epsilon: f64,
    /// The normalising constant `C`.
    pub constant: f64,
    pub energy: FractureEnergy,
    /// `Gc` per material (J/m^2), `None`: the material does not fail.
    pub critical_energy_release_rate: Vec<Option<f64>>,
    /// Per body: the positions of its symmetry planes normal to each axis.
    pub symmetry_planes: Vec<[Vec<f64>; 3]>,
}

/// Coordinates along one axis of the mirror images of `q` (itself excluded) within `eps` of
/// `p`, given the positions of the symmetry planes normal to that axis.
fn mirror_coordinates(planes: &[f64], q: f64, p: f64, eps: f64, out: &mut Vec<f64>) {
    out.clear();
    match planes {
        [] => {}
        [c] => {
            let image = 2.0 * c - q;
            if (image - p).abs() < eps {
                out.push(image);
            }
        }
        [c1, c2, ..] => {
            // The slab between two planes: images q + k L and 2 c1 - q + k L, L = 2 |c2 - c1|.
            let period = 2.0 * (c2 - c1).abs();
            let reach = (eps / period).ceil() as i64 + 1;
            for k in -reach..=reach {
                for base in [q, 2.0 * c1 - q] {
                    let image = base + k as f64 * period;
                    if (image - p).abs() < eps && !(k == 0 && base == q) {
                        out.push(image);
                    }
                }
            }
        }
    }
}

/// What one failure check found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FailureCheck {
    /// The points that fail now, in increasing order.
    pub failed: Vec<usize>,
    /// Their energy-release rates `G_p` (J/m^2).
    pub energy_release_rate: Vec<f64>,
    /// Points whose `G_p` was evaluated.
    pub evaluated: usize,
}

impl Eigenerosion {
    /// `None` when the case has no fracture model.
    pub fn from_case(case: &Case) -> Option<Self> {
        let f = &case.fracture;
        if f.model != FractureModel::Eigenerosion {
            return None;
        }
        let critical_energy_release_rate =
            case.materials.iter().map(|m| f.critical_energy_release_rate.get(&m.name).copied()).collect();
        let symmetry_planes = case
            .bodies
            .iter()
            .map(|body| {
                let mut planes: [Vec<f64>; 3] = Default::default();
                for bc in case.boundary.iter().filter(|bc| bc.symmetry && bc.body == body.name) {
                    if let Some((point, normal)) = bc.region.plane() {
                        if let Some(axis) = (0..3).find(|&i| (normal[i].abs() - 1.0).abs() < 1e-12) {
                            planes[axis].push(point[axis]);
                        }
                    }
                }
                planes
            })
            .collect();
        Some(Self {
            epsilon: f.epsilon.expect("validated: eigenerosion has an epsilon"),
            constant: f.constant.unwrap_or(1.0),
            energy: f.energy,
            critical_energy_release_rate,
            symmetry_planes,
        })
    }

    /// Whether a mirror image of some point can lie within `eps` of `p`: only if a symmetry
    /// plane of the body does (an image is at least as far from `p` as the plane).
    fn near_a_symmetry_plane(&self, body: usize, p: &Vector3<f64>) -> bool {
        self.symmetry_planes
            .get(body)
            .is_some_and(|planes| (0..3).any(|i| planes[i].iter().any(|c| (p[i] - c).abs() < self.epsilon)))
    }

    /// How many mirror images of the point at `q` lie within `eps` of `p` (see the module
    /// notes); each counts `m_q` and `m_q w_q` once more in the ball.
    fn mirror_images_in_ball(
        &self,
        body: usize,
        q: &Vector3<f64>,
        p: &Vector3<f64>,
        buffers: &mut [Vec<f64>; 3],
    ) -> usize {
        let planes = &self.symmetry_planes[body];
        let eps2 = self.epsilon * self.epsilon;
        for i in 0..3 {
            mirror_coordinates(&planes[i], q[i], p[i], self.epsilon, &mut buffers[i]);
            // The image set along an axis includes the point's own coordinate.
            buffers[i].insert(0, q[i]);
        }
        let mut count = 0;
        for (a, x) in buffers[0].iter().enumerate() {
            for (b, y) in buffers[1].iter().enumerate() {
                for (c, z) in buffers[2].iter().enumerate() {
                    if a + b + c == 0 {
                        continue; // q itself
                    }
                    let d2 = (x - p.x).powi(2) + (y - p.y).powi(2) + (z - p.z).powi(2);
                    if d2 < eps2 {
                        count += 1;
                    }
                }
            }
        }
        count
    }

    /// `w_q`: the energy density that drives failure, per unit reference volume.
    pub fn energy_density(&self, points: &MaterialPoints, q: usize) -> f64 {
        if points.failed[q] {
            return 0.0;
        }
        match self.energy {
            FractureEnergy::Free => points.stored_energy[q],
            FractureEnergy::Tensile | FractureEnergy::Spectral => points.tensile_energy[q],
            FractureEnergy::FreePlusDissipated => points.stored_energy[q] + points.dissipated_energy[q],
        }
    }

    fn critical(&self, points: &MaterialPoints, p: usize) -> Option<f64> {
        self.critical_energy_release_rate.get(points.material[p] as usize).copied().flatten()
    }

    /// The points that fail in the current state (nothing is modified).
    pub fn check(&self, points: &MaterialPoints) -> FailureCheck {
        let n = points.len();
        let eps = self.epsilon;
        let can_fail = |p: usize| !points.failed[p] && self.critical(points, p).is_some();
        // Hot points: C eps w_q >= Gc (an upper bound of any G they contribute to).
        let hot: Vec<usize> = (0..n)
            .into_par_iter()
            .filter(|&q| {
                can_fail(q) && self.constant * eps * self.energy_density(points, q) >= self.critical(points, q).unwrap()
            })
            .collect();
        if hot.is_empty() {
            return FailureCheck::default();
        }
        let candidates: Vec<usize> = if hot.len() * HOT_FRACTION_FOR_ALL > n {
            // Hot almost everywhere: the bound would spare little and cost a search.
            (0..n).into_par_iter().filter(|&p| can_fail(p)).collect()
        } else {
            let hot_index = CellList::new(&hot.iter().map(|&q| points.position[q]).collect::<Vec<_>>(), eps);
            let near_hot = |p: usize, buffer: &mut Vec<(u32, f64)>| {
                buffer.clear();
                hot_index.within(&points.position[p], eps, buffer);
                buffer.iter().any(|&(k, _)| points.body[hot[k as usize]] == points.body[p])
            };
            (0..n)
                .into_par_iter()
                .filter(|&p| can_fail(p))
                .map_init(Vec::new, |buffer, p| near_hot(p, buffer).then_some(p))
                .flatten()
                .collect()
        };
        // Every point within eps of a candidate, indexed once.
        let (lo, hi) = candidates
            .iter()
            .fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), &p| {
                (lo.inf(&points.position[p]), hi.sup(&points.position[p]))
            });
        let (lo, hi) = (lo.add_scalar(-eps), hi.add_scalar(eps));
        let region: Vec<usize> = (0..n)
            .into_par_iter()
            .filter(|&q| {
                let x = &points.position[q];
                (0..3).all(|i| x[i] >= lo[i] && x[i] <= hi[i])
            })
            .collect();
        // Cells of eps/2: a ball query scans 125 small cells instead of 27 large ones, about
        // half the distance tests.
        let region_index = CellList::new(&region.iter().map(|&q| points.position[q]).collect::<Vec<_>>(), 0.5 * eps);
        let ratios: Vec<(f64, f64)> = candidates
            .par_iter()
            .map_init(
                || (Vec::new(), <[Vec<f64>; 3]>::default()),
                |(buffer, images), &p| {
                    buffer.clear();
                    // The traversal order is a function of the positions alone: the sum is
                    // deterministic without sorting. Mirror images of the ball's points are the
                    // only ones that can be within eps of x_p (a reflection group's chamber holds
                    // the orbit point nearest any point of it).
                    region_index.within(&points.position[p], eps, buffer);
                    let body = points.body[p];
                    let mirrored = self.near_a_symmetry_plane(body as usize, &points.position[p]);
                    let (mut mass, mut energy) = (0.0, 0.0);
                    for &(k, _) in buffer.iter() {
                        let q = region[k as usize];
                        if points.body[q] == body {
                            let copies = if mirrored {
                                1 + self.mirror_images_in_ball(
                                    body as usize,
                                    &points.position[q],
                                    &points.position[p],
                                    images,
                                )
                            } else {
                                1
                            };
                            mass += copies as f64 * points.mass[q];
                            energy += copies as f64 * points.mass[q] * self.energy_density(points, q);
                        }
                    }
                    let g = self.constant * eps * energy / mass;
                    (g, g / self.critical(points, p).unwrap())
                },
            )
            .collect();
        // Local maxima of G/Gc among the points at or above Gc.
        let failing: Vec<usize> = (0..candidates.len()).filter(|&i| ratios[i].1 >= 1.0).collect();
        let failing_index =
            CellList::new(&failing.iter().map(|&i| points.position[candidates[i]]).collect::<Vec<_>>(), eps);
        let winners: Vec<usize> = failing
            .par_iter()
            .map_init(Vec::new, |buffer, &i| {
                let p = candidates[i];
                buffer.clear();
                failing_index.within(&points.position[p], eps, buffer);
                let beaten = buffer.iter().any(|&(k, _)| {
                    let j = failing[k as usize];
                    let q = candidates[j];
                    q != p && points.body[q] == points.body[p] && ratios[j].1 > ratios[i].1 * (1.0 + TIE_TOLERANCE)
                });
                (!beaten).then_some(i)
            })
            .flatten()
            .collect();
        FailureCheck {
            failed: winners.iter().map(|&i| candidates[i]).collect(),
            energy_release_rate: winners.iter().map(|&i| ratios[i].0).collect(),
            evaluated: candidates.len(),
        }
    }
}

/// Fail material points: they keep mass, momentum and position, carry no stress from now on,
/// and their stored energy is released into the dissipated account (the work of fracture), so
/// that the energy balance stays closed.
pub fn fail_points(points: &mut MaterialPoints, failed: &[usize]) {
    for &p in failed {
        points.failed[p] = true;
        points.eroded_energy[p] += points.stored_energy[p];
        points.dissipation_potential[p] += points.stored_energy[p];
        points.stored_energy[p] = 0.0;
        points.tensile_energy[p] = 0.0;
        points.cauchy_stress[p] = nalgebra::Matrix3::zeros();
        points.first_piola_stress[p] = nalgebra::Matrix3::zeros();
    }
}
