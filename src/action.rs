//! The discrete action of METHOD.md section 4 and everything a step computes from it.
//!
//! `S = sum_k L_k(x_k, x_{k+1}, h_k)`, `L_k = h [ 1/2 |x_{k+1} - x_k|^2_M / h^2 - U_q ]`, with
//! `U_q` a quadrature of the potential over the step. The discrete Euler-Lagrange equations
//! give the step: solve `p_k = -D1 L_k(x_k, y)` for `y = x_{k+1}`, then
//! `p_{k+1} = D2 L_k(x_k, x_{k+1})`. Within a step the shape functions are those of the last
//! reconnection `r`: `x_p = sum_a x_a N_a(x_{p,r})`,
//! `F_p = (sum_a x_a (x) grad N_a(x_{p,r})) F_{p,r}`, and the potential's gradient is
//! `dU/dx_a = sum_p V_p0 P_p F_{p,r}^T grad N_a(x_{p,r})` (for `r = k`, `V_p sigma_p grad N_a`).
//!
//! Nodal quantities are gathers over the node -> pair transpose, in a fixed order: results do
//! not depend on the thread count.

use crate::neighbourhoods::{NeighbourQuery, Neighbourhoods, SearchBackend};
use crate::shape_functions::{evaluate, scaled_neighbourhood_radius, LmeError, LmeScratch, LmeSettings};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Quadrature of the potential over a step: `U_q = sum_i w_i U((1 - theta_i) x_k + theta_i y)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Quadrature {
    /// `(U(x_k) + U(x_{k+1})) / 2`: explicit (velocity Verlet, central differences).
    Trapezoidal,
    /// `U((1 - alpha) x_k + alpha x_{k+1})`: implicit; `alpha = 1/2` is the midpoint rule.
    AlphaPoint(f64),
}

impl Quadrature {
    /// `(theta_i, w_i)` of the rule.
    pub fn points(&self) -> Vec<(f64, f64)> {
        match *self {
            Quadrature::Trapezoidal => vec![(0.0, 0.5), (1.0, 0.5)],
            Quadrature::AlphaPoint(alpha) => vec![(alpha, 1.0)],
        }
    }

    /// Explicit when `-D1 L_k` depends on `y` only through the kinetic term, i.e. every point
    /// that `D1` sees (weight `w (1 - theta)`) sits at `theta = 0`.
    pub fn is_explicit(&self) -> bool {
        self.points().iter().all(|&(theta, w)| w * (1.0 - theta) == 0.0 || theta == 0.0)
    }

    /// Weight of `dU/dx` at `theta = 0` in `-D1 L_k / h` (the part known at the start).
    pub fn start_weight(&self) -> f64 {
        self.points().iter().filter(|p| p.0 == 0.0).map(|&(theta, w)| w * (1.0 - theta)).sum()
    }

    /// Weight of `dU/dx` at `theta = 1` in `D2 L_k / h` (the part evaluated at the end).
    pub fn end_weight(&self) -> f64 {
        self.points().iter().filter(|p| p.0 == 1.0).map(|&(theta, w)| w * theta).sum()
    }
}

/// LME shape functions of every material point at one configuration, on its neighbourhoods.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapeFunctions {
    pub neighbourhoods: Neighbourhoods,
    /// `N_a(x_p)` per pair.
    pub value: Vec<f64>,
    /// `grad N_a(x_p)` per pair.
    pub gradient: Vec<Vector3<f64>>,
    /// Newton iterations summed over the material points.
    pub newton_iterations: usize,
    /// Material points whose joint (two-body) neighbourhood had no max-ent solution and
    /// that interpolate from their own body's nodes alone.
    pub contact_fallbacks: usize,
    /// Material points whose support had to grow to enclose them (see `reconnect`).
    pub enlarged_neighbourhoods: usize,
    /// `--keep-going`: points without max-ent functions, interpolating from their nearest
    /// node (the simulation fails them).
    pub orphans: Vec<usize>,
    /// Wall time of the range search and of the LME evaluations (s).
    pub search_seconds: f64,
    pub lme_seconds: f64,
}

/// A projection of nodal vectors onto the admissible ones (the boundary conditions).
pub type Constraint<'a> = dyn Fn(&mut [Vector3<f64>]) + Sync + 'a;

/// Factor on a failed point's support, and how often it may be applied.
const SUPPORT_ENLARGEMENT: f64 = 1.5;
const MAX_SUPPORT_ENLARGEMENTS: usize = 2;

/// Material points per parallel task.
const CHUNK: usize = 512;

/// Split `data` (aligned with the pairs) into the pair ranges of consecutive point chunks.
fn pair_chunks_mut<'a, T>(
    offsets: &[u32],
    mut data: &'a mut [T],
    chunk: usize,
) -> Vec<(std::ops::Range<usize>, &'a mut [T])> {
    let n_points = offsets.len() - 1;
    let mut out = Vec::with_capacity(n_points.div_ceil(chunk));
    let mut start = 0;
    while start < n_points {
        let end = (start + chunk).min(n_points);
        let len = (offsets[end] - offsets[start]) as usize;
        let (head, tail) = std::mem::take(&mut data).split_at_mut(len);
        out.push((start..end, head));
        data = tail;
        start = end;
    }
    out
}

/// Where the shape functions failed: the material point and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeFunctionFailure {
    pub point: usize,
    pub error: LmeError,
}

/// What the shape functions are built from.
pub struct Connectivity<'a> {
    pub node_position: &'a [Vector3<f64>],
    pub node_body: &'a [u32],
    pub point_position: &'a [Vector3<f64>],
    pub point_body: &'a [u32],
    pub point_spacing: &'a [Vector3<f64>],
    pub contact_radius: f64,
    pub lme_tolerance: f64,
    pub backend: SearchBackend,
    /// `--keep-going`: a point left without max-ent functions follows its nearest node.
    pub keep_going: bool,
    /// Failed material points: they carry no stress, so where they have no max-ent functions
    /// (a failed point among fragments, outside the hull of its few nodes) they simply follow
    /// their nearest node, with zero gradients **(ours)**. Under `keep_going` they take the
    /// located, counted orphan path instead (see `reconnect`).
    pub point_failed: &'a [bool],
}

/// Own-body nodes only: values, gradients, report and the local pair indices they belong to;
/// `None` when the neighbourhood has no other body's nodes or the own nodes do not enclose
/// the point either.
type OwnBody = (Vec<f64>, Vec<Vector3<f64>>, crate::shape_functions::LmeReport, Vec<usize>);

fn own_body_fallback(
    c: &Connectivity,
    neighbourhoods: &Neighbourhoods,
    p: usize,
    settings: &LmeSettings,
    multiplier: &mut Vector3<f64>,
) -> Option<OwnBody> {
    let body = c.point_body[p];
    let all = neighbourhoods.nodes_of(p);
    let own_pairs: Vec<usize> = (0..all.len()).filter(|&k| c.node_body[all[k] as usize] == body).collect();
    if own_pairs.len() == all.len() {
        return None;
    }
    let nodes: Vec<Vector3<f64>> = own_pairs.iter().map(|&k| c.node_position[all[k] as usize]).collect();
    let mut values = vec![0.0; nodes.len()];
    let mut gradients = vec![Vector3::zeros(); nodes.len()];
    *multiplier = Vector3::zeros();
    let report = evaluate(
        &c.point_position[p],
        &nodes,
        &c.point_spacing[p],
        settings,
        multiplier,
        &mut values,
        &mut gradients,
        &mut LmeScratch::default(),
    )
    .ok()?;
    // A degenerate own neighbourhood (one or two nodes) gives non-finite functions: no fallback.
    finite_functions(&values, &gradients).then_some((values, gradients, report, own_pairs))
}

/// Whether LME values and gradients are all finite (a neighbourhood of one or two nodes, or
/// of nodes on a line, has a singular dual Hessian and yields NaN without a Newton failure).
fn finite_functions(values: &[f64], gradients: &[Vector3<f64>]) -> bool {
    values.iter().all(|v| v.is_finite()) && gradients.iter().all(|g| g.iter().all(|x| x.is_finite()))
}

/// The position, within material point `p`'s neighbourhood, of its nearest node (`None` for an
/// empty neighbourhood): where a point without max-ent functions takes all its weight.
fn nearest_node(c: &Connectivity, neighbourhoods: &Neighbourhoods, p: usize) -> Option<usize> {
    let x = c.point_position[p];
    let nodes = neighbourhoods.nodes_of(p);
    (0..nodes.len()).min_by(|&a, &b| {
        let da = (c.node_position[nodes[a] as usize] - x).norm_squared();
        let db = (c.node_position[nodes[b] as usize] - x).norm_squared();
        da.total_cmp(&db)
    })
}

impl ShapeFunctions {
    /// Reconnect: neighbourhoods by range search, then LME values and gradients at every
    /// material point (warm-started from and updating `multiplier`).
    pub fn reconnect(
        c: &Connectivity,
        settings: &LmeSettings,
        multiplier: &mut [Vector3<f64>],
    ) -> Result<Self, ShapeFunctionFailure> {
        let radius = scaled_neighbourhood_radius(settings.gamma, c.lme_tolerance);
        let mut support: Vec<Vector3<f64>> = c.point_spacing.par_iter().map(|h| h * radius).collect();
        let (mut search_seconds, mut lme_seconds, mut enlarged) = (0.0, 0.0, 0);
        // A point of a distorted cell at a surface can fall outside the convex hull of the
        // nodes within its support (LME has no solution there): its support grows by half,
        // up to twice, before the failure is reported **(ours)**.
        for attempt in 0..=MAX_SUPPORT_ENLARGEMENTS {
            let query = NeighbourQuery {
                node_position: c.node_position,
                node_body: c.node_body,
                point_position: c.point_position,
                point_body: c.point_body,
                support: &support,
                contact_radius: c.contact_radius,
            };
            let search_start = std::time::Instant::now();
            let neighbourhoods = Neighbourhoods::build(&query, c.backend);
            search_seconds += search_start.elapsed().as_secs_f64();
            let lme_start = std::time::Instant::now();
            let (mut value, mut gradient, newton_iterations, contact_fallbacks, failures) =
                Self::evaluate_all(c, settings, &neighbourhoods, multiplier);
            lme_seconds += lme_start.elapsed().as_secs_f64();
            let last = attempt == MAX_SUPPORT_ENLARGEMENTS;
            let mut orphans = Vec::new();
            if last && c.keep_going && failures.iter().all(|f| !neighbourhoods.nodes_of(f.point).is_empty()) {
                for f in &failures {
                    let pairs = neighbourhoods.pairs(f.point);
                    let nearest = pairs.start + nearest_node(c, &neighbourhoods, f.point).expect("non-empty");
                    for k in pairs {
                        value[k] = if k == nearest { 1.0 } else { 0.0 };
                        gradient[k] = Vector3::zeros();
                    }
                    orphans.push(f.point);
                }
            }
            if failures.is_empty() || !orphans.is_empty() {
                return Ok(Self {
                    neighbourhoods,
                    value,
                    gradient,
                    newton_iterations,
                    contact_fallbacks,
                    enlarged_neighbourhoods: enlarged,
                    orphans,
                    search_seconds,
                    lme_seconds,
                });
            }
            if last {
                return Err(failures.into_iter().next().expect("non-empty"));
            }
            enlarged += failures.len();
            for f in &failures {
                support[f.point] *= SUPPORT_ENLARGEMENT;
            }
        }
        unreachable!("the last attempt returns")
    }

    /// LME values and gradients on given neighbourhoods; the points that failed (their values
    /// are left zero), in increasing order.
    #[allow(clippy::type_complexity)]
    fn evaluate_all(
        c: &Connectivity,
        settings: &LmeSettings,
        neighbourhoods: &Neighbourhoods,
        multiplier: &mut [Vector3<f64>],
    ) -> (Vec<f64>, Vec<Vector3<f64>>, usize, usize, Vec<ShapeFunctionFailure>) {
        let pairs = neighbourhoods.pair_count();
        let mut value = vec![0.0; pairs];
        let mut gradient = vec![Vector3::zeros(); pairs];
        let offsets = &neighbourhoods.point_offsets;
        let value_chunks = pair_chunks_mut(offsets, &mut value, CHUNK);
        let gradient_chunks = pair_chunks_mut(offsets, &mut gradient, CHUNK);
        let multiplier_chunks: Vec<&mut [Vector3<f64>]> = multiplier.chunks_mut(CHUNK).collect();
        let results: Vec<(usize, usize, Vec<ShapeFunctionFailure>)> = value_chunks
            .into_par_iter()
            .zip(gradient_chunks)
            .zip(multiplier_chunks)
            .map(|(((points, values), (_, gradients)), multipliers)| {
                let mut scratch = LmeScratch::default();
                let mut nodes = Vec::new();
                let (mut iterations, mut fallbacks, mut failures) = (0, 0, Vec::new());
                let base = offsets[points.start] as usize;
                for (local, p) in points.clone().enumerate() {
                    let range = offsets[p] as usize - base..offsets[p + 1] as usize - base;
                    nodes.clear();
                    nodes.extend(neighbourhoods.nodes_of(p).iter().map(|&a| c.node_position[a as usize]));
                    let first = evaluate(
                        &c.point_position[p],
                        &nodes,
                        &c.point_spacing[p],
                        settings,
                        &mut multipliers[local],
                        &mut values[range.clone()],
                        &mut gradients[range.clone()],
                        &mut scratch,
                    );
                    // Non-finite functions (a degenerate neighbourhood of one or two nodes)
                    // are a failure like any other.
                    let first = first.and_then(|report| {
                        if finite_functions(&values[range.clone()], &gradients[range.clone()]) {
                            Ok(report)
                        } else {
                            Err(LmeError::NotConverged { residual: f64::NAN, iterations: report.iterations })
                        }
                    });
                    match first {
                        Ok(report) => iterations += report.iterations,
                        Err(_) if c.point_failed[p] && !c.keep_going && !nodes.is_empty() => {
                            let nearest = nearest_node(c, neighbourhoods, p).expect("a neighbourhood has a node");
                            values[range.clone()].fill(0.0);
                            gradients[range.clone()].fill(Vector3::zeros());
                            values[range.start + nearest] = 1.0;
                        }
                        Err(error) => {
                            // Adding another body's nodes only enlarges the convex hull, so
                            // a joint neighbourhood fails where the own one would not only
                            // numerically (nodes of two bodies nearly on top of each other make
                            // the dual badly conditioned). Then the point interpolates from its
                            // own body's nodes this step, the contact nodes get zero weight, and
                            // it is counted; outside its own hull too, it is a failure **(ours)**.
                            values[range.clone()].fill(0.0);
                            gradients[range.clone()].fill(Vector3::zeros());
                            match own_body_fallback(c, neighbourhoods, p, settings, &mut multipliers[local]) {
                                Some((own_values, own_gradients, report, own_pairs)) => {
                                    for ((k, v), g) in own_pairs.iter().zip(own_values).zip(own_gradients) {
                                        values[range.start + k] = v;
                                        gradients[range.start + k] = g;
                                    }
                                    fallbacks += 1;
                                    iterations += report.iterations;
                                }
                                None => failures.push(ShapeFunctionFailure { point: p, error }),
                            }
                        }
                    }
                }
                (iterations, fallbacks, failures)
            })
            .collect();
        let (mut newton_iterations, mut contact_fallbacks, mut failures) = (0, 0, Vec::new());
        for (iterations, fallbacks, f) in results {
            newton_iterations += iterations;
            contact_fallbacks += fallbacks;
            failures.extend(f);
        }
        (value, gradient, newton_iterations, contact_fallbacks, failures)
    }

    /// Nodes in the neighbourhood of a material point of another body (contact nodes).
    pub fn shared_nodes(&self, point_body: &[u32], node_body: &[u32], n_nodes: usize) -> Vec<bool> {
        let h = &self.neighbourhoods;
        let mut shared = vec![false; n_nodes];
        for (p, body) in point_body.iter().enumerate().take(h.point_offsets.len() - 1) {
            for &a in h.nodes_of(p) {
                if node_body[a as usize] != *body {
                    shared[a as usize] = true;
                }
            }
        }
        shared
    }

    /// `sum_p sum_{pairs k of p} contribution(p, k)` at every node: a deterministic scatter
    /// over fixed point chunks, each into a buffer over its node range, combined in order.
    pub fn scatter<T>(&self, n_nodes: usize, contribution: impl Fn(usize, usize) -> T + Sync) -> Vec<T>
    where
        T: Copy + Send + Sync + std::ops::AddAssign + num_traits::Zero,
    {
        let h = &self.neighbourhoods;
        let partial: Vec<Vec<T>> = h
            .chunks
            .par_iter()
            .map(|chunk| {
                let mut buffer = vec![T::zero(); chunk.nodes.len()];
                for p in chunk.points.clone() {
                    for k in h.pairs(p) {
                        buffer[h.pair_node[k] as usize - chunk.nodes.start] += contribution(p, k);
                    }
                }
                buffer
            })
            .collect();
        // Combine in parallel over blocks of nodes; within a node, chunks are added in order.
        const BLOCK: usize = 4096;
        let mut out = vec![T::zero(); n_nodes];
        out.par_chunks_mut(BLOCK).enumerate().for_each(|(block, slice)| {
            let (start, end) = (block * BLOCK, block * BLOCK + slice.len());
            for (chunk, buffer) in h.chunks.iter().zip(&partial) {
                let (lo, hi) = (chunk.nodes.start.max(start), chunk.nodes.end.min(end));
                for a in lo..hi {
                    slice[a - start] += buffer[a - chunk.nodes.start];
                }
            }
        });
        out
    }

    /// `sum_p q_p N_a(x_p)` for every node.
    pub fn gather_scalar(&self, per_point: &[f64], n_nodes: usize) -> Vec<f64> {
        self.scatter(n_nodes, |p, k| per_point[p] * self.value[k])
    }

    /// `sum_p q_p N_a(x_p)` for vectors.
    pub fn gather_vector(&self, per_point: &[Vector3<f64>], n_nodes: usize) -> Vec<Vector3<f64>> {
        self.scatter(n_nodes, |p, k| per_point[p] * self.value[k])
    }

    /// `-sum_p T_p grad N_a(x_p)`: with `T_p = V_p0 P_p F_{p,r}^T` this is `-dU/dx_a`.
    pub fn internal_force(&self, force_stress: &[Matrix3<f64>], n_nodes: usize) -> Vec<Vector3<f64>> {
        self.scatter(n_nodes, |p, k| -mat_vec(&force_stress[p], &self.gradient[k]))
    }

    /// `sum_a v_a N_a(x_p)` at every material point.
    pub fn interpolate(&self, nodal: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let h = &self.neighbourhoods;
        (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .map(|p| h.pairs(p).map(|k| nodal[h.pair_node[k] as usize] * self.value[k]).sum())
            .collect()
    }

    /// The step mapping at nodal positions `x`: `(x_p, grad phi = sum_a x_a (x) grad N_a)`.
    pub fn map_points(&self, x: &[Vector3<f64>]) -> (Vec<Vector3<f64>>, Vec<Matrix3<f64>>) {
        let h = &self.neighbourhoods;
        (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .map(|p| {
                let mut position = Vector3::zeros();
                let mut gradient = Matrix3::zeros();
                for k in h.pairs(p) {
                    let xa = x[h.pair_node[k] as usize];
                    position += xa * self.value[k];
                    add_outer(&mut gradient, &xa, &self.gradient[k]);
                }
                (position, gradient)
            })
            .unzip()
    }
}

/// `m v`, written out: nalgebra's generic product does not inline in the gather loops.
#[inline(always)]
fn mat_vec(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let c = m.as_slice(); // column-major
    Vector3::new(
        c[0] * v.x + c[3] * v.y + c[6] * v.z,
        c[1] * v.x + c[4] * v.y + c[7] * v.z,
        c[2] * v.x + c[5] * v.y + c[8] * v.z,
    )
}

/// `m += a (x) b`, written out for the same reason.
#[inline(always)]
fn add_outer(m: &mut Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) {
    let c = m.as_mut_slice();
    for j in 0..3 {
        c[3 * j] += a.x * b[j];
        c[3 * j + 1] += a.y * b[j];
        c[3 * j + 2] += a.z * b[j];
    }
}

/// `sum_{i < n} f(i)` in parallel but deterministically: fixed chunks, each summed in order,
/// then the chunk sums in order, whatever the thread count.
pub fn deterministic_sum<T: Send + std::iter::Sum<T>>(n: usize, f: impl Fn(usize) -> T + Sync) -> T {
    const SUM_CHUNK: usize = 4096;
    let partial: Vec<T> = (0..n.div_ceil(SUM_CHUNK))
        .into_par_iter()
        .map(|c| (c * SUM_CHUNK..((c + 1) * SUM_CHUNK).min(n)).map(&f).sum())
        .collect();
    partial.into_iter().sum()
}

impl ShapeFunctions {
    /// `(M v)_a = sum_p m_p N_a(x_p) sum_b N_b(x_p) v_b`: the consistent mass matrix applied to
    /// a nodal field (interpolate to the material points, weight by mass, gather).
    pub fn consistent_mass_times(&self, point_mass: &[f64], v: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        let at_points = self.interpolate(v);
        self.scatter(v.len(), |p, k| at_points[p] * (point_mass[p] * self.value[k]))
    }

    /// L2 (consistent-mass) projection of material-point velocities onto the nodal basis:
    /// solve `M_c v = sum_p m_p v_p N_a(x_p)` by conjugate gradients preconditioned with the
    /// lumped mass, from the guess `v` (overwritten). Exact for every velocity field the shape
    /// functions reproduce (rigid motions, linear fields). The columns of `M_c` sum to the
    /// lumped masses, so the exact solution conserves linear momentum; since CG stops at a
    /// tolerance, a rigid-body correction (a uniform velocity and a rotation about the nodal
    /// centre of mass) then restores the given linear and angular momentum (the nodal ones
    /// before reconnection) to round-off. With nodal boundary conditions (`constrain`, the
    /// projection onto admissible velocities) the problem is posed on the admissible space
    /// (projected CG), exact for admissible fields, and momenta are not corrected (the
    /// supports change them physically). Returns the iterations taken.
    #[allow(clippy::too_many_arguments)]
    pub fn project(
        &self,
        point_mass: &[f64],
        node_position: &[Vector3<f64>],
        lumped_mass: &[f64],
        point_velocity: &[Vector3<f64>],
        (target_p, target_l): (Vector3<f64>, Vector3<f64>),
        v: &mut [Vector3<f64>],
        tolerance: f64,
        max_iterations: usize,
        constrain: Option<&Constraint<'_>>,
    ) -> usize {
        let iterations =
            self.conjugate_gradients(point_mass, lumped_mass, point_velocity, v, tolerance, max_iterations, constrain);
        if constrain.is_some() {
            return iterations;
        }
        correct_momenta(node_position, lumped_mass, (target_p, target_l), v, None);
        iterations
    }

    #[allow(clippy::too_many_arguments)]
    fn conjugate_gradients(
        &self,
        point_mass: &[f64],
        lumped_mass: &[f64],
        point_velocity: &[Vector3<f64>],
        v: &mut [Vector3<f64>],
        tolerance: f64,
        max_iterations: usize,
        constrain: Option<&Constraint<'_>>,
    ) -> usize {
        let n = v.len();
        let project = |x: &mut [Vector3<f64>]| {
            if let Some(c) = constrain {
                c(x)
            }
        };
        let momentum: Vec<Vector3<f64>> = point_velocity.iter().zip(point_mass).map(|(v, m)| v * *m).collect();
        let mut b = self.gather_vector(&momentum, n);
        // `v` comes in admissible (prescribed values included); the updates stay homogeneous.
        project(&mut b);
        let b_norm = deterministic_sum(n, |a| b[a].norm_squared()).sqrt();
        if b_norm == 0.0 {
            v.iter_mut().for_each(|x| *x = Vector3::zeros());
            return 0;
        }
        let inv_mass: Vec<f64> = lumped_mass.iter().map(|m| if *m > 0.0 { 1.0 / m } else { 0.0 }).collect();
        let mv = self.consistent_mass_times(point_mass, v);
        let mut r: Vec<Vector3<f64>> = (0..n).map(|a| b[a] - mv[a]).collect();
        project(&mut r);
        let mut z: Vec<Vector3<f64>> = (0..n).map(|a| r[a] * inv_mass[a]).collect();
        let mut p = z.clone();
        let mut rz = deterministic_sum(n, |a| r[a].dot(&z[a]));
        for iteration in 0..max_iterations {
            if deterministic_sum(n, |a| r[a].norm_squared()).sqrt() <= tolerance * b_norm {
                return iteration;
            }
            let ap = self.consistent_mass_times(point_mass, &p);
            let pap = deterministic_sum(n, |a| p[a].dot(&ap[a]));
            if !(pap > 0.0) {
                return iteration;
            }
            let alpha = rz / pap;
            v.par_iter_mut().zip(r.par_iter_mut()).enumerate().for_each(|(a, (va, ra))| {
                *va += p[a] * alpha;
                *ra -= ap[a] * alpha;
            });
            // Projected CG: the residual lives on the admissible space (P commutes with the
            // lumped mass, node by node).
            project(&mut r);
            z.par_iter_mut().zip(r.par_iter()).enumerate().for_each(|(a, (za, ra))| *za = ra * inv_mass[a]);
            let rz_next = deterministic_sum(n, |a| r[a].dot(&z[a]));
            let beta = rz_next / rz;
            rz = rz_next;
            p.par_iter_mut().zip(z.par_iter()).for_each(|(pa, za)| *pa = za + *pa * beta);
        }
        max_iterations
    }
}

/// Add the rigid velocity field `dv + dw x (x_a - c)` to the nodes (those `free`, or all) that
/// restores the lumped-mass momenta `(linear, angular about the origin)` to their targets
/// exactly: the nodal field's momenta are then those of the material points'.
pub fn correct_momenta(
    node_position: &[Vector3<f64>],
    lumped_mass: &[f64],
    (target_p, target_l): (Vector3<f64>, Vector3<f64>),
    v: &mut [Vector3<f64>],
    free: Option<&[bool]>,
) {
    let n = v.len();
    let is_free = |a: usize| free.is_none_or(|f| f[a]);
    let free_mass = |a: usize| if is_free(a) { lumped_mass[a] } else { 0.0 };
    let total_mass = deterministic_sum(n, free_mass);
    if total_mass <= 0.0 {
        return;
    }
    let centre = deterministic_sum(n, |a| node_position[a] * free_mass(a)) / total_mass;
    let dv = (target_p - deterministic_sum(n, |a| v[a] * lumped_mass[a])) / total_mass;
    for (a, x) in v.iter_mut().enumerate() {
        if is_free(a) {
            *x += dv;
        }
    }
    let l = deterministic_sum(n, |a| (node_position[a] - centre).cross(&(v[a] * lumped_mass[a])));
    let target_l_centre = target_l - centre.cross(&target_p);
    let inertia = deterministic_sum(n, |a| {
        let r = node_position[a] - centre;
        (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * free_mass(a)
    });
    if let Some(inv) = inertia.try_inverse() {
        let dw = inv * (target_l_centre - l);
        for (a, (x, xa)) in v.iter_mut().zip(node_position).enumerate() {
            if is_free(a) {
                *x += dw.cross(&(xa - centre));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point of body 0 on its single own node, with a node of body 1 nearby: the own-body
    /// fallback has a singular dual Hessian there (its functions would be NaN), so it must not
    /// be taken; a run that took it failed later on a non-finite nodal position.
    #[test]
    fn own_body_fallback_refuses_a_degenerate_neighbourhood() {
        let node_position = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1e-3, 0.0, 0.0)];
        let point_position = [Vector3::new(0.0, 0.0, 0.0)];
        let spacing = [Vector3::repeat(1e-3)];
        let c = Connectivity {
            node_position: &node_position,
            node_body: &[0, 1],
            point_position: &point_position,
            point_body: &[0],
            point_spacing: &spacing,
            contact_radius: 1e-3,
            lme_tolerance: 1e-6,
            backend: SearchBackend::CellList,
            keep_going: true,
            point_failed: &[false],
        };
        let neighbourhoods = Neighbourhoods { point_offsets: vec![0, 2], pair_node: vec![0, 1], chunks: Vec::new() };
        let mut multiplier = Vector3::zeros();
        assert!(own_body_fallback(&c, &neighbourhoods, 0, &LmeSettings::default(), &mut multiplier).is_none());
    }
}
