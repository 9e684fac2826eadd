//! Interpolation at one configuration: the neighbourhoods of every material point (with the
//! nodes of other bodies within the contact radius: seizing contact, METHOD.md section 5) and
//! their local max-ent functions and gradients, stored per point-node pair.

use crate::kinematics::neighbourhoods::{NeighbourQuery, Neighbourhoods, SearchBackend};
use crate::kinematics::shape_functions::{evaluate, scaled_neighbourhood_radius, LmeError, LmeScratch, LmeSettings};
use crate::kinematics::verlet_lists::VerletLists;
use nalgebra::Vector3;
use rayon::prelude::*;

/// LME shape functions of every material point at one configuration, on its neighbourhoods.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShapeFunctions {
    pub neighbourhoods: Neighbourhoods,
    /// `N_a(x_p)` per pair.
    pub value: Vec<f64>,
    /// `grad N_a(x_p)` per pair.
    pub gradient: Vec<Vector3<f64>>,
    /// `|grad N_a(x_p)|` per pair, cached at reconnection (not stored in checkpoints); see
    /// [`ShapeFunctions::gradient_norms`].
    #[serde(skip)]
    pub gradient_norm: Vec<f64>,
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
    /// Points of fracturing material without max-ent functions after every remedy, following
    /// their nearest node (`Connectivity::point_erodible`; the simulation erodes them).
    pub unsupported: Vec<usize>,
    /// Wall time of the range search and of the LME evaluations (s).
    pub search_seconds: f64,
    pub lme_seconds: f64,
}

/// Factor on a failed point's support, and how often it may be applied.
const SUPPORT_ENLARGEMENT: f64 = 1.5;
const MAX_SUPPORT_ENLARGEMENTS: usize = 2;

/// Material points per parallel task.
const CHUNK: usize = 128;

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
    /// When given, contact is the box of half-widths `reach h_{p,i}` (`contact.reach`) instead
    /// of the sphere of `contact_radius`.
    pub contact_reach: Option<f64>,
    pub lme_tolerance: f64,
    pub backend: SearchBackend,
    /// `--keep-going`: a point left without max-ent functions follows its nearest node.
    pub keep_going: bool,
    /// Failed material points: they carry no stress, so where they have no max-ent functions
    /// (a failed point among fragments, outside the hull of its few nodes) they simply follow
    /// their nearest node, with zero gradients **(ours)**, with or without `keep_going` (which
    /// used to send them through the support enlargements instead: a `--keep-going` run then
    /// differed from the plain run where no point was kept going).
    pub point_failed: &'a [bool],
    /// Whether a point is of fracturing material. One that no remedy encloses (in a strand
    /// thinner than its nodes' spacing: plastic strain 4.1 at melting, fine 1.27 mm at 44 us)
    /// has lost its material's support: it follows its nearest node and the simulation erodes
    /// it, as impact codes erode an inverted element, rather than stop the run **(ours)**.
    pub point_erodible: &'a (dyn Fn(usize) -> bool + Sync),
    /// The neighbourhoods of the last reconnection, when there was one: a point is a convex
    /// combination of those nodes (`x_p = sum_a N_a x_a`, `N_a > 0`), so they enclose it.
    pub previous: Option<&'a Neighbourhoods>,
}

/// Own-body nodes only: values, gradients, report and the local pair indices they belong to;
/// `None` when the neighbourhood has no other body's nodes or the own nodes do not enclose
/// the point either.
type OwnBody = (Vec<f64>, Vec<Vector3<f64>>, crate::kinematics::shape_functions::LmeReport, Vec<usize>);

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

/// `sum_a |grad N_a(x_p)|` times the smallest spacing above which a material point counts as
/// ill-conditioned (near the boundary of its nodes' hull). Measured on the default case
/// mid-perforation (25 us, unfailed points): median 2.9, 99th percentile 4.2, 99.9th 7.9, and
/// 115 for the point that cut the step to a tenth (3.2 with its support grown by a quarter).
pub const ILL_CONDITIONED_GRADIENT_SUM: f64 = 8.0;

/// `sum_a |grad N_a(x_p)|` of material point `p`.
pub(crate) fn gradient_sum(neighbourhoods: &Neighbourhoods, gradient: &[Vector3<f64>], p: usize) -> f64 {
    gradient[neighbourhoods.pairs(p)].iter().map(|g| g.norm()).sum()
}

/// The unfailed material points, other than `failing`, whose max-ent gradients are
/// ill-conditioned ([`ILL_CONDITIONED_GRADIENT_SUM`]), in increasing order.
fn ill_conditioned(
    c: &Connectivity,
    neighbourhoods: &Neighbourhoods,
    gradient: &[Vector3<f64>],
    failing: &[usize],
) -> Vec<usize> {
    (0..c.point_position.len())
        .into_par_iter()
        .filter(|&p| {
            !c.point_failed[p]
                && gradient_sum(neighbourhoods, gradient, p) * c.point_spacing[p].min() > ILL_CONDITIONED_GRADIENT_SUM
                && failing.binary_search(&p).is_err()
        })
        .collect()
}

/// Max-ent functions of some material points (`points`, increasing) on neighbourhoods of
/// their own (`neighbourhoods`, whose point `i` is `points[i]`).
struct Revision {
    neighbourhoods: Neighbourhoods,
    value: Vec<f64>,
    gradient: Vec<Vector3<f64>>,
    multiplier: Vec<Vector3<f64>>,
    newton_iterations: usize,
    contact_fallbacks: usize,
    /// By global point index, increasing.
    failures: Vec<ShapeFunctionFailure>,
}

impl Revision {
    fn evaluate(
        c: &Connectivity,
        settings: &LmeSettings,
        neighbourhoods: Neighbourhoods,
        points: &[usize],
        multiplier: &[Vector3<f64>],
    ) -> Self {
        let position: Vec<Vector3<f64>> = points.iter().map(|&p| c.point_position[p]).collect();
        let body: Vec<u32> = points.iter().map(|&p| c.point_body[p]).collect();
        let spacing: Vec<Vector3<f64>> = points.iter().map(|&p| c.point_spacing[p]).collect();
        let failed: Vec<bool> = points.iter().map(|&p| c.point_failed[p]).collect();
        let sub = Connectivity {
            point_position: &position,
            point_body: &body,
            point_spacing: &spacing,
            point_failed: &failed,
            point_erodible: &|_| false,
            previous: None,
            ..*c
        };
        let mut multiplier: Vec<Vector3<f64>> = points.iter().map(|&p| multiplier[p]).collect();
        let (value, gradient, newton_iterations, contact_fallbacks, mut failures) =
            ShapeFunctions::evaluate_all(&sub, settings, &neighbourhoods, &mut multiplier);
        for f in &mut failures {
            f.point = points[f.point];
        }
        Self { neighbourhoods, value, gradient, multiplier, newton_iterations, contact_fallbacks, failures }
    }

    fn failed(&self, p: usize) -> bool {
        self.failures.binary_search_by_key(&p, |f| f.point).is_ok()
    }

    fn gradient_sum(&self, i: usize) -> f64 {
        gradient_sum(&self.neighbourhoods, &self.gradient, i)
    }

    /// Replace this revision's functions of the `accepted` points (its own indices, increasing)
    /// by those of `newer` (whose point `i` is `points[i]`).
    fn replace(&mut self, newer: &Revision, points: &[usize], accepted: &[bool]) {
        (self.neighbourhoods, self.value, self.gradient) =
            newer.splice(&self.neighbourhoods, &self.value, &self.gradient, points, accepted);
    }

    /// The neighbourhoods, values and gradients with those of the `accepted` points replaced.
    #[allow(clippy::type_complexity)]
    fn splice(
        &self,
        neighbourhoods: &Neighbourhoods,
        value: &[f64],
        gradient: &[Vector3<f64>],
        points: &[usize],
        accepted: &[bool],
    ) -> (Neighbourhoods, Vec<f64>, Vec<Vector3<f64>>) {
        // Where each point's pairs come from (u32::MAX: the old arrays), the new offsets, then
        // the copy by chunks of points in parallel (every pair's data is copied once per step).
        let n_points = neighbourhoods.point_offsets.len() - 1;
        let mut revised = vec![u32::MAX; n_points];
        for (i, (&p, _)) in points.iter().zip(accepted).enumerate().filter(|(_, (_, a))| **a) {
            revised[p] = i as u32;
        }
        let source = |p: usize| match revised[p] {
            u32::MAX => (neighbourhoods, value, gradient, neighbourhoods.pairs(p)),
            i => (&self.neighbourhoods, &self.value[..], &self.gradient[..], self.neighbourhoods.pairs(i as usize)),
        };
        let mut point_offsets = Vec::with_capacity(n_points + 1);
        point_offsets.push(0u32);
        for p in 0..n_points {
            point_offsets.push(point_offsets[p] + source(p).3.len() as u32);
        }
        let spliced = Neighbourhoods { point_offsets, pair_node: Vec::new(), chunks: Vec::new() };
        let pairs = spliced.point_offsets[n_points] as usize;
        let (mut pair_node, mut new_value) = (vec![0u32; pairs], vec![0.0; pairs]);
        let mut new_gradient: Vec<Vector3<f64>> = (0..pairs).into_par_iter().map(|_| Vector3::zeros()).collect();
        let nodes = spliced.pair_chunks_mut(&mut pair_node, CHUNK);
        let values = spliced.pair_chunks_mut(&mut new_value, CHUNK);
        let gradients = spliced.pair_chunks_mut(&mut new_gradient, CHUNK);
        nodes.into_par_iter().zip(values).zip(gradients).for_each(|(((range, a), (_, v)), (_, g))| {
            let mut at = 0;
            for p in range {
                let (h, values, gradients, pairs) = source(p);
                let n = pairs.len();
                a[at..at + n].copy_from_slice(&h.pair_node[pairs.clone()]);
                v[at..at + n].copy_from_slice(&values[pairs.clone()]);
                g[at..at + n].copy_from_slice(&gradients[pairs]);
                at += n;
            }
        });
        (Neighbourhoods::from_pairs(spliced.point_offsets, pair_node), new_value, new_gradient)
    }
}

impl ShapeFunctions {
    /// Reconnect: neighbourhoods by range search, then LME values and gradients at every
    /// material point (warm-started from and updating `multiplier`).
    ///
    /// A point of a distorted cell at a surface can fall outside the convex hull of the nodes
    /// within its support (LME has no solution there), and a point whose cell has been
    /// stretched can sit just inside it, where the max-ent gradients blow up as the inverse
    /// distance to the hull's face (`sum_a |grad N_a| h > ILL_CONDITIONED_GRADIENT_SUM`): such
    /// a point is as stiff as a cell that thin, and it set the nodal stable step of its nodes
    /// a tenth of the `cfl` step in the default case. Either point's support grows by half, up
    /// to twice, and only its neighbourhood and functions are recomputed; an ill-conditioned
    /// point keeps its larger support only where that lowers its gradients **(ours)**.
    pub fn reconnect(
        c: &Connectivity,
        settings: &LmeSettings,
        multiplier: &mut [Vector3<f64>],
    ) -> Result<Self, ShapeFunctionFailure> {
        Self::reconnect_with(c, settings, multiplier, None)
    }

    /// [`Self::reconnect`], with the first search answered by Verlet lists when given (the
    /// same neighbourhoods, found faster while the motion stays within their skin).
    pub fn reconnect_with(
        c: &Connectivity,
        settings: &LmeSettings,
        multiplier: &mut [Vector3<f64>],
        lists: Option<&mut VerletLists>,
    ) -> Result<Self, ShapeFunctionFailure> {
        let radius = scaled_neighbourhood_radius(settings.gamma, c.lme_tolerance);
        let mut support: Vec<Vector3<f64>> = c.point_spacing.par_iter().map(|h| h * radius).collect();
        let contact_axes: Option<Vec<Vector3<f64>>> =
            c.contact_reach.map(|reach| c.point_spacing.par_iter().map(|h| h * reach).collect());
        let search_start = std::time::Instant::now();
        let query = NeighbourQuery {
            node_position: c.node_position,
            node_body: c.node_body,
            point_position: c.point_position,
            point_body: c.point_body,
            support: &support,
            contact_radius: c.contact_radius,
            contact_axes: contact_axes.as_deref(),
        };
        let mut neighbourhoods = match lists {
            Some(lists) => lists.neighbourhoods(&query, c.backend),
            None => Neighbourhoods::build(&query, c.backend).sorted_by_node(),
        };
        let mut search_seconds = search_start.elapsed().as_secs_f64();
        let lme_start = std::time::Instant::now();
        let (mut value, mut gradient, mut newton_iterations, mut contact_fallbacks, mut failures) =
            Self::evaluate_all(c, settings, &neighbourhoods, multiplier);
        let mut lme_seconds = lme_start.elapsed().as_secs_f64();
        let (mut enlarged, mut cells) = (0, None);
        let failing: Vec<usize> = failures.iter().map(|f| f.point).collect();
        let mut candidates: Vec<usize> =
            failing.iter().chain(&ill_conditioned(c, &neighbourhoods, &gradient, &failing)).copied().collect();
        candidates.sort_unstable();
        if !candidates.is_empty() {
            // Only the candidates' functions change below (a point that is neither failing
            // nor ill-conditioned now is not after its neighbours' revision either): they are
            // revised on a working set of their own and spliced into the whole once.
            let lme_start = std::time::Instant::now();
            let mut work = Revision {
                neighbourhoods: neighbourhoods.restricted_to(&candidates),
                value: candidates.iter().flat_map(|&p| &value[neighbourhoods.pairs(p)]).copied().collect(),
                gradient: candidates.iter().flat_map(|&p| &gradient[neighbourhoods.pairs(p)]).copied().collect(),
                multiplier: Vec::new(),
                newton_iterations: 0,
                contact_fallbacks: 0,
                failures: std::mem::take(&mut failures),
            };
            let local = |p: usize| candidates.binary_search(&p).expect("a candidate");
            lme_seconds += lme_start.elapsed().as_secs_f64();
            for _ in 0..MAX_SUPPORT_ENLARGEMENTS {
                let failing: Vec<usize> = work.failures.iter().map(|f| f.point).collect();
                let points: Vec<usize> = candidates
                    .iter()
                    .enumerate()
                    .filter(|&(i, &p)| {
                        failing.binary_search(&p).is_ok()
                            || (!c.point_failed[p]
                                && work.gradient_sum(i) * c.point_spacing[p].min() > ILL_CONDITIONED_GRADIENT_SUM)
                    })
                    .map(|(_, &p)| p)
                    .collect();
                if points.is_empty() {
                    break;
                }
                enlarged += points.len();
                let search_start = std::time::Instant::now();
                let grown: Vec<Vector3<f64>> = points.iter().map(|&p| support[p] * SUPPORT_ENLARGEMENT).collect();
                let contact: Option<Vec<Vector3<f64>>> =
                    contact_axes.as_ref().map(|axes| points.iter().map(|&p| axes[p]).collect());
                let position: Vec<Vector3<f64>> = points.iter().map(|&p| c.point_position[p]).collect();
                let body: Vec<u32> = points.iter().map(|&p| c.point_body[p]).collect();
                let sub_query = NeighbourQuery {
                    point_position: &position,
                    point_body: &body,
                    support: &grown,
                    contact_axes: contact.as_deref(),
                    node_position: c.node_position,
                    node_body: c.node_body,
                    contact_radius: c.contact_radius,
                };
                let sub = Neighbourhoods::build_reusing(&sub_query, c.backend, &mut cells).sorted_by_node();
                search_seconds += search_start.elapsed().as_secs_f64();
                let lme_start = std::time::Instant::now();
                let revision = Revision::evaluate(c, settings, sub, &points, multiplier);
                // A failing point takes its larger support whatever it gives; an ill-conditioned
                // one only where it converged to smaller gradients.
                let accepted: Vec<bool> = points
                    .iter()
                    .enumerate()
                    .map(|(i, &p)| {
                        failing.binary_search(&p).is_ok()
                            || (!revision.failed(p) && revision.gradient_sum(i) < work.gradient_sum(local(p)))
                    })
                    .collect();
                for (i, &p) in points.iter().enumerate() {
                    if accepted[i] {
                        support[p] = grown[i];
                        multiplier[p] = revision.multiplier[i];
                    }
                }
                newton_iterations += revision.newton_iterations;
                contact_fallbacks += revision.contact_fallbacks;
                work.failures.retain(|f| points.binary_search(&f.point).is_err());
                work.failures
                    .extend(revision.failures.iter().filter(|f| failing.binary_search(&f.point).is_ok()).cloned());
                work.failures.sort_unstable_by_key(|f| f.point);
                let local_points: Vec<usize> = points.iter().map(|&p| local(p)).collect();
                work.replace(&revision, &local_points, &accepted);
                lme_seconds += lme_start.elapsed().as_secs_f64();
            }
            if !work.failures.is_empty() {
                // Nodes that moved apart (a stretched fragment, a crack's lip) can leave a point
                // outside the hull of every node within its grown support; its previous nodes
                // still enclose it, so they join its neighbourhood **(ours)**.
                if let Some(previous) =
                    c.previous.filter(|n| n.point_offsets.len() == neighbourhoods.point_offsets.len())
                {
                    let lme_start = std::time::Instant::now();
                    let points: Vec<usize> = work.failures.iter().map(|f| f.point).collect();
                    let local_points: Vec<usize> = points.iter().map(|&p| local(p)).collect();
                    let sub = work
                        .neighbourhoods
                        .with_nodes_of(&previous.restricted_to(&candidates), &local_points)
                        .restricted_to(&local_points);
                    let revision = Revision::evaluate(c, settings, sub, &points, multiplier);
                    for (i, &p) in points.iter().enumerate() {
                        multiplier[p] = revision.multiplier[i];
                    }
                    newton_iterations += revision.newton_iterations;
                    contact_fallbacks += revision.contact_fallbacks;
                    work.failures.clone_from(&revision.failures);
                    work.replace(&revision, &local_points, &vec![true; points.len()]);
                    lme_seconds += lme_start.elapsed().as_secs_f64();
                }
            }
            let lme_start = std::time::Instant::now();
            failures = std::mem::take(&mut work.failures);
            (neighbourhoods, value, gradient) =
                work.splice(&neighbourhoods, &value, &gradient, &candidates, &vec![true; candidates.len()]);
            lme_seconds += lme_start.elapsed().as_secs_f64();
        }
        let (unsupported, mut failures): (Vec<_>, Vec<_>) = failures
            .into_iter()
            .partition(|f| (c.point_erodible)(f.point) && !neighbourhoods.nodes_of(f.point).is_empty());
        let unsupported: Vec<usize> = unsupported.into_iter().map(|f| f.point).collect();
        let mut orphans = Vec::new();
        if c.keep_going && failures.iter().all(|f| !neighbourhoods.nodes_of(f.point).is_empty()) {
            orphans = failures.iter().map(|f| f.point).collect();
        }
        for &p in unsupported.iter().chain(&orphans) {
            let pairs = neighbourhoods.pairs(p);
            let nearest = pairs.start + nearest_node(c, &neighbourhoods, p).expect("non-empty");
            for k in pairs {
                value[k] = if k == nearest { 1.0 } else { 0.0 };
                gradient[k] = Vector3::zeros();
            }
        }
        if !failures.is_empty() && orphans.is_empty() {
            // Under keep_going the run stops only for a point with no node at all: name it.
            let stopping = failures.iter().position(|f| c.keep_going && neighbourhoods.nodes_of(f.point).is_empty());
            return Err(failures.swap_remove(stopping.unwrap_or(0)));
        }
        Ok(Self {
            gradient_norm: gradient.par_iter().map(|g| g.norm()).collect(),
            neighbourhoods,
            value,
            gradient,
            newton_iterations,
            contact_fallbacks,
            enlarged_neighbourhoods: enlarged,
            orphans,
            unsupported,
            search_seconds,
            lme_seconds,
        })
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
        let mut gradient: Vec<Vector3<f64>> = (0..pairs).into_par_iter().map(|_| Vector3::zeros()).collect();
        let offsets = &neighbourhoods.point_offsets;
        let value_chunks = neighbourhoods.pair_chunks_mut(&mut value, CHUNK);
        let gradient_chunks = neighbourhoods.pair_chunks_mut(&mut gradient, CHUNK);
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
                        Err(_) if c.point_failed[p] && !nodes.is_empty() => {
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
            contact_reach: None,
            lme_tolerance: 1e-6,
            backend: SearchBackend::CellList,
            keep_going: true,
            point_failed: &[false],
            point_erodible: &|_| false,
            previous: None,
        };
        let neighbourhoods = Neighbourhoods { point_offsets: vec![0, 2], pair_node: vec![0, 1], chunks: Vec::new() };
        let mut multiplier = Vector3::zeros();
        assert!(own_body_fallback(&c, &neighbourhoods, 0, &LmeSettings::default(), &mut multiplier).is_none());
    }
}
