//! Scatters and gathers between material points and nodes over the pairs of the
//! neighbourhoods, in a fixed order (fixed point chunks combined in chunk order): results do
//! not depend on the thread count.

use super::interpolation::ShapeFunctions;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use std::borrow::Cow;

impl ShapeFunctions {
    /// `|grad N_a(x_p)|` per pair: the cache of the reconnection, or computed when there is
    /// none (shape functions restored from a checkpoint or built otherwise).
    pub fn gradient_norms(&self) -> Cow<'_, [f64]> {
        if self.gradient_norm.len() == self.gradient.len() {
            Cow::Borrowed(&self.gradient_norm)
        } else {
            Cow::Owned(self.gradient.par_iter().map(|g| g.norm()).collect())
        }
    }

    /// `sum_a |grad N_a(x_p)|` of every material point, from `norms` ([`Self::gradient_norms`]).
    pub fn gradient_sums(&self, norms: &[f64]) -> Vec<f64> {
        let h = &self.neighbourhoods;
        (0..h.point_offsets.len() - 1).into_par_iter().map(|p| norms[h.pairs(p)].iter().sum()).collect()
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

    /// Nodes in the neighbourhood of a material point of another body (contact nodes).
    pub fn shared_nodes(&self, point_body: &[u32], node_body: &[u32], n_nodes: usize) -> Vec<bool> {
        let h = &self.neighbourhoods;
        let contact: Vec<u32> = (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .flat_map_iter(|p| h.nodes_of(p).iter().copied().filter(move |&a| node_body[a as usize] != point_body[p]))
            .collect();
        let mut shared = vec![false; n_nodes];
        for a in contact {
            shared[a as usize] = true;
        }
        shared
    }

    /// `sum_a v_a (x) grad N_a` at every material point (the gradient of a nodal field).
    pub fn nodal_gradients(&self, nodal: &[Vector3<f64>]) -> Vec<Matrix3<f64>> {
        let h = &self.neighbourhoods;
        (0..h.point_offsets.len() - 1)
            .into_par_iter()
            .map(|p| {
                let mut gradient = Matrix3::zeros();
                for k in h.pairs(p) {
                    add_outer(&mut gradient, &nodal[h.pair_node[k] as usize], &self.gradient[k]);
                }
                gradient
            })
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
pub(crate) fn mat_vec(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let c = m.as_slice(); // column-major
    Vector3::new(
        c[0] * v.x + c[3] * v.y + c[6] * v.z,
        c[1] * v.x + c[4] * v.y + c[7] * v.z,
        c[2] * v.x + c[5] * v.y + c[8] * v.z,
    )
}

/// `m += a (x) b`, written out for the same reason.
#[inline(always)]
pub(crate) fn add_outer(m: &mut Matrix3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) {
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
