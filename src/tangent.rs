//! The sparse tangent of the discrete action (METHOD.md section 4), for the variational Newton
//! mode: `T = M/h + c K`, `K_{(a,i),(b,j)} = sum_p V_p0 g_{aJ} C_{p,iJjL} g_{bL}`, where
//! `g_a = F_{p,r}^T grad N_a(x_{p,r})` (the step mapping's `dF_p/dx_a`, the same as the force
//! gather uses) and `C_p = dP/dF` the material point's consistent tangent (material and
//! geometric parts together). Only the upper triangle is stored (faer's Cholesky reads one
//! side).
//!
//! The pattern follows the neighbourhoods: nodes `a` and `b` couple when a material point has
//! both. It is built at each reconnection, and the symbolic factorisation with it; the values
//! are refilled at every Newton iteration, column by column in parallel (each column a sum over
//! the material points of its node in a fixed order: deterministic for any thread count).

use crate::action::ShapeFunctions;
use crate::neighbourhoods::NodePairs;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::Side;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use variational::Tangent;

/// Sparsity pattern of the tangent (upper triangle, dof `3 a + i`) and its symbolic Cholesky.
pub struct TangentPattern {
    pub dofs: usize,
    /// Node `b`'s coupled nodes `a <= b`, increasing: `adjacency[offsets[b]..offsets[b + 1]]`.
    offsets: Vec<usize>,
    adjacency: Vec<u32>,
    /// The node -> pair transpose of the neighbourhoods the pattern was built from.
    node_pairs: NodePairs,
    symbolic: SymbolicSparseColMat<usize>,
    cholesky: SymbolicLlt<usize>,
}

impl TangentPattern {
    /// The pattern of the current neighbourhoods over `n_nodes` nodes.
    pub fn new(shape: &ShapeFunctions, n_nodes: usize) -> Result<Self, String> {
        // Sequential factorisation: faer's parallel supernodal kernels split work by the thread
        // count (results must not depend on it), and Seq was also the faster here
        // (shared/CRATES.md).
        faer::set_global_parallelism(faer::Par::Seq);
        let h = &shape.neighbourhoods;
        let node_pairs = h.node_pairs(n_nodes);
        let lists: Vec<Vec<u32>> = (0..n_nodes)
            .into_par_iter()
            .map(|b| {
                let mut list: Vec<u32> = node_pairs
                    .of(b)
                    .iter()
                    .flat_map(|&k| h.nodes_of(h.point_of_pair(k as usize)).iter().copied())
                    .filter(|&a| a as usize <= b)
                    .collect();
                list.sort_unstable();
                list.dedup();
                if list.last() != Some(&(b as u32)) {
                    list.push(b as u32); // a node without points still has its diagonal
                }
                list
            })
            .collect();
        let mut offsets = Vec::with_capacity(n_nodes + 1);
        offsets.push(0);
        for l in &lists {
            offsets.push(offsets.last().unwrap() + l.len());
        }
        let adjacency: Vec<u32> = lists.into_iter().flatten().collect();
        let dofs = 3 * n_nodes;
        let mut col_ptr = Vec::with_capacity(dofs + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for b in 0..n_nodes {
            let adjacent = &adjacency[offsets[b]..offsets[b + 1]];
            for j in 0..3 {
                for &a in adjacent {
                    let a = a as usize;
                    let rows = if a == b { 0..=j } else { 0..=2 };
                    row_idx.extend(rows.map(|i| 3 * a + i));
                }
                col_ptr.push(row_idx.len());
            }
        }
        let symbolic = SymbolicSparseColMat::new_checked(dofs, dofs, col_ptr, None, row_idx);
        let cholesky = SymbolicLlt::try_new(symbolic.as_ref(), Side::Upper).map_err(|e| format!("{e:?}"))?;
        Ok(Self { dofs, offsets, adjacency, node_pairs, symbolic, cholesky })
    }

    /// Stored entries (upper triangle).
    pub fn nonzeros(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    /// Values of `T = M/h + c K` in the pattern's order. `fixed[d]`: a held dof, whose row and
    /// column become those of the identity times `mass_over_h` of its node (the Newton
    /// increment there is zero).
    #[allow(clippy::too_many_arguments)]
    pub fn assemble(
        &self,
        shape: &ShapeFunctions,
        deformation_at_reconnection: &[Matrix3<f64>],
        reference_volume: &[f64],
        material_tangent: &[Tangent],
        mass_over_h: &[f64],
        c: f64,
        fixed: &[bool],
    ) -> Vec<f64> {
        let h = &shape.neighbourhoods;
        let (n_nodes, node_pairs) = (self.offsets.len() - 1, &self.node_pairs);
        let columns: Vec<Vec<f64>> = (0..n_nodes)
            .into_par_iter()
            .map_init(
                || vec![u32::MAX; n_nodes],
                |slot, b| {
                    let adjacent = &self.adjacency[self.offsets[b]..self.offsets[b + 1]];
                    for (i, &a) in adjacent.iter().enumerate() {
                        slot[a as usize] = i as u32;
                    }
                    let mut blocks = vec![Matrix3::<f64>::zeros(); adjacent.len()];
                    for &k in node_pairs.of(b) {
                        let k = k as usize;
                        let p = h.point_of_pair(k);
                        let fr_t = deformation_at_reconnection[p].transpose();
                        let g_b: Vector3<f64> = fr_t * shape.gradient[k];
                        let cp = &material_tangent[p];
                        // cg[(i, J)][j] = sum_L C[i + 3J, j + 3L] g_bL
                        let mut cg = [[0.0f64; 3]; 9];
                        for (row, out) in cg.iter_mut().enumerate() {
                            for (j, o) in out.iter_mut().enumerate() {
                                *o = (0..3).map(|l| cp[(row, j + 3 * l)] * g_b[l]).sum();
                            }
                        }
                        let v0 = reference_volume[p];
                        for k2 in h.pairs(p) {
                            let a = h.pair_node[k2] as usize;
                            if a > b {
                                continue;
                            }
                            let g_a: Vector3<f64> = fr_t * shape.gradient[k2];
                            let block = &mut blocks[slot[a] as usize];
                            for i in 0..3 {
                                for j in 0..3 {
                                    let mut s = 0.0;
                                    for jj in 0..3 {
                                        s += g_a[jj] * cg[i + 3 * jj][j];
                                    }
                                    block[(i, j)] += v0 * s;
                                }
                            }
                        }
                    }
                    for &a in adjacent {
                        slot[a as usize] = u32::MAX;
                    }
                    let mut values = Vec::with_capacity(3 * (3 * adjacent.len()));
                    for j in 0..3 {
                        let column = 3 * b + j;
                        for (&a, block) in adjacent.iter().zip(&blocks) {
                            let a = a as usize;
                            let rows = if a == b { 0..=j } else { 0..=2 };
                            for i in rows {
                                let row = 3 * a + i;
                                let diagonal = row == column;
                                values.push(if fixed[row] || fixed[column] {
                                    if diagonal {
                                        mass_over_h[b].max(f64::MIN_POSITIVE)
                                    } else {
                                        0.0
                                    }
                                } else {
                                    c * block[(i, j)] + if diagonal { mass_over_h[b] } else { 0.0 }
                                });
                            }
                        }
                    }
                    values
                },
            )
            .collect();
        columns.into_iter().flatten().collect()
    }

    /// Factorise `values` (Cholesky with the stored symbolic analysis) and solve `T x = rhs`
    /// in place; when `T` is not positive definite (a material softening, a buckling mode),
    /// sparse LU with partial pivoting on the full matrix. Returns whether LU was needed.
    pub fn solve(&self, values: &[f64], rhs: &mut [f64]) -> Result<bool, String> {
        use faer::prelude::Solve;
        let matrix = SparseColMatRef::new(self.symbolic.as_ref(), values);
        let mut b = faer::MatMut::from_column_major_slice_mut(rhs, self.dofs, 1);
        if let Ok(llt) = Llt::try_new_with_symbolic(self.cholesky.clone(), matrix, Side::Upper) {
            llt.solve_in_place(b.as_mut());
            return Ok(false);
        }
        let (col_ptr, row_idx) = (self.symbolic.col_ptr(), self.symbolic.row_idx());
        let mut entries = Vec::with_capacity(2 * values.len());
        for column in 0..self.dofs {
            for k in col_ptr[column]..col_ptr[column + 1] {
                let row = row_idx[k];
                entries.push(faer::sparse::Triplet { row, col: column, val: values[k] });
                if row != column {
                    entries.push(faer::sparse::Triplet { row: column, col: row, val: values[k] });
                }
            }
        }
        let full = faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(self.dofs, self.dofs, &entries)
            .map_err(|e| format!("assembling the full tangent: {e:?}"))?;
        let lu = full.sp_lu().map_err(|e| format!("the tangent is singular ({e:?})"))?;
        lu.solve_in_place(b.as_mut());
        Ok(true)
    }
}
