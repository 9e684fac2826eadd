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
//!
//! Two linear solvers (`solver.linear_solver`): the direct sparse Cholesky (LU when the
//! tangent is indefinite) on the assembled upper triangle, and preconditioned conjugate
//! gradients on the tangent applied without assembling it ([`MatrixFreeTangent`]), whose
//! cost grows like the number of unknowns where the factorisation's grows like its square,
//! and which needs neither the pattern nor an assembly.

use super::interpolation::ShapeFunctions;
use super::scatter::deterministic_sum;
use crate::kinematics::neighbourhoods::NodePairs;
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

/// The finest relative residual `|T x - b| / |b|` conjugate gradients are asked for (the
/// Newton step asks for less while it is far from converged: its forcing term).
pub const CG_TOLERANCE: f64 = 1e-10;
/// Conjugate-gradient iterations before the Newton step is reported as failed (and cut).
pub const CG_MAX_ITERATIONS: usize = 2000;

/// What a linear solve did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinearSolve {
    /// The direct solver fell back to LU (the tangent was not positive definite).
    pub lu: bool,
    /// Conjugate-gradient iterations (0 for the direct solver).
    pub iterations: usize,
}

impl TangentPattern {
    /// The pattern of the current neighbourhoods over `n_nodes` nodes, and its symbolic
    /// Cholesky factorisation.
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
        point_stiffness: &[Matrix3<f64>],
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
                        // A penalty at the point (a rigid indenter's): N_a N_b K_p.
                        let penalty = point_stiffness.get(p).filter(|k| k.iter().any(|v| *v != 0.0));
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
                            if let Some(kp) = penalty {
                                *block += kp * (shape.value[k] * shape.value[k2]);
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

    /// `T x` from the stored upper triangle (serial: for checks, not for the solve).
    pub fn multiply(&self, values: &[f64], x: &[f64]) -> Vec<f64> {
        let (col_ptr, row_idx) = (self.symbolic.col_ptr(), self.symbolic.row_idx());
        let mut y = vec![0.0; self.dofs];
        for column in 0..self.dofs {
            for k in col_ptr[column]..col_ptr[column + 1] {
                let row = row_idx[k];
                y[row] += values[k] * x[column];
                if row != column {
                    y[column] += values[k] * x[row];
                }
            }
        }
        y
    }

    /// Factorise `values` (Cholesky with the stored symbolic analysis) and solve `T x = rhs`
    /// in place; when `T` is not positive definite (a material softening, a buckling mode),
    /// sparse LU with partial pivoting on the full matrix.
    pub fn solve(&self, values: &[f64], rhs: &mut [f64]) -> Result<LinearSolve, String> {
        use faer::prelude::Solve;
        let matrix = SparseColMatRef::new(self.symbolic.as_ref(), values);
        let mut b = faer::MatMut::from_column_major_slice_mut(rhs, self.dofs, 1);
        if let Ok(llt) = Llt::try_new_with_symbolic(self.cholesky.clone(), matrix, Side::Upper) {
            llt.solve_in_place(b.as_mut());
            return Ok(LinearSolve { lu: false, iterations: 0 });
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
        Ok(LinearSolve { lu: true, iterations: 0 })
    }
}

/// The tangent `T = M/h + c K` as an operator, never assembled: `K d` is, per material point,
/// `dF_p = (sum_a d_a (x) grad N_a) F_{p,r}`, `dP_p = C_p : dF_p`, then the force gather of
/// `V_p0 dP_p F_{p,r}^T` (the step mapping and the force gather of the explicit step applied
/// to the increment). Held dofs (`fixed[3 a + i]`) act as rows and columns of the identity
/// times `m_a / h`, as in the assembled tangent. Both passes are in a fixed order: the product
/// does not depend on the thread count.
pub struct MatrixFreeTangent<'a> {
    pub shape: &'a ShapeFunctions,
    pub deformation_at_reconnection: &'a [Matrix3<f64>],
    pub reference_volume: &'a [f64],
    pub material_tangent: &'a [Tangent],
    pub mass_over_h: &'a [f64],
    /// Stiffness `K_p` of a penalty at each material point (the rigid indenters'), added to
    /// `K` as `sum_p N_a N_b K_p`; empty for none.
    pub point_stiffness: &'a [Matrix3<f64>],
    pub c: f64,
    pub fixed: &'a [bool],
}

impl MatrixFreeTangent<'_> {
    /// `T x` for `x` in dof order (`3 a + i`).
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let n = self.mass_over_h.len();
        let free: Vec<Vector3<f64>> = (0..n)
            .into_par_iter()
            .map(|a| Vector3::from_fn(|i, _| if self.fixed[3 * a + i] { 0.0 } else { x[3 * a + i] }))
            .collect();
        let gradients = self.shape.nodal_gradients(&free);
        let stress: Vec<Matrix3<f64>> = gradients
            .par_iter()
            .enumerate()
            .map(|(p, g)| {
                let fr = &self.deformation_at_reconnection[p];
                let df = g * fr;
                let dp = self.material_tangent[p] * nalgebra::SVector::<f64, 9>::from_column_slice(df.as_slice());
                Matrix3::from_column_slice(dp.as_slice()) * fr.transpose() * self.reference_volume[p]
            })
            .collect();
        // internal_force is -sum_p T_p grad N_a: minus K d.
        let mut minus_kd = self.shape.internal_force(&stress, n);
        if !self.point_stiffness.is_empty() {
            let at_points = self.shape.interpolate(&free);
            let penalty: Vec<Vector3<f64>> = at_points.iter().zip(self.point_stiffness).map(|(x, k)| k * x).collect();
            for (f, g) in minus_kd.iter_mut().zip(self.shape.gather_vector(&penalty, n)) {
                *f -= g;
            }
        }
        (0..3 * n)
            .into_par_iter()
            .map(|d| {
                let m = self.mass_over_h[d / 3];
                if self.fixed[d] {
                    m.max(f64::MIN_POSITIVE) * x[d]
                } else {
                    m * x[d] - self.c * minus_kd[d / 3][d % 3]
                }
            })
            .collect()
    }

    /// The nodes' 3x3 diagonal blocks of `T`, inverted (the block-Jacobi preconditioner; a
    /// singular block, a node no point holds, is inverted on its diagonal's non-zeros).
    pub fn inverse_diagonal_blocks(&self) -> Vec<Matrix3<f64>> {
        let shape = self.shape;
        let blocks = shape.scatter(self.mass_over_h.len(), |p, k| {
            let g = self.deformation_at_reconnection[p].transpose() * shape.gradient[k];
            let cp = &self.material_tangent[p];
            Matrix3::from_fn(|i, j| {
                let mut s = 0.0;
                for jj in 0..3 {
                    for l in 0..3 {
                        s += g[jj] * cp[(i + 3 * jj, j + 3 * l)] * g[l];
                    }
                }
                s * self.reference_volume[p]
            }) + self.point_stiffness.get(p).map_or_else(Matrix3::zeros, |kp| kp * shape.value[k].powi(2))
        });
        blocks
            .par_iter()
            .enumerate()
            .map(|(a, k)| {
                let block = Matrix3::from_fn(|i, j| {
                    let (row, column) = (3 * a + i, 3 * a + j);
                    match (self.fixed[row] || self.fixed[column], i == j) {
                        (true, true) => self.mass_over_h[a].max(f64::MIN_POSITIVE),
                        (true, false) => 0.0,
                        (false, diagonal) => self.c * k[(i, j)] + if diagonal { self.mass_over_h[a] } else { 0.0 },
                    }
                });
                block.try_inverse().unwrap_or_else(|| {
                    Matrix3::from_diagonal(&block.diagonal().map(|d| if d != 0.0 { 1.0 / d } else { 0.0 }))
                })
            })
            .collect()
    }

    /// Solve `T x = rhs` in place by conjugate gradients from zero, preconditioned by the
    /// nodes' diagonal blocks, to the relative residual `tolerance` (at least
    /// [`CG_TOLERANCE`]). Returns the iterations; fails on a direction of non-positive
    /// curvature (the tangent is not positive definite) or without convergence. Every iterate
    /// from zero is a descent direction of the quadratic model, so an early stop (an inexact
    /// Newton step) still gives the line search a descent direction.
    pub fn solve(&self, rhs: &mut [f64], tolerance: f64) -> Result<LinearSolve, String> {
        let tolerance = tolerance.max(CG_TOLERANCE);
        let n = rhs.len();
        let preconditioner = self.inverse_diagonal_blocks();
        let precondition = |r: &[f64], z: &mut [f64]| {
            z.par_chunks_mut(3).zip(r.par_chunks(3)).zip(&preconditioner).for_each(|((z, r), m)| {
                let v = m * Vector3::new(r[0], r[1], r[2]);
                z.copy_from_slice(v.as_slice());
            });
        };
        let dot = |a: &[f64], b: &[f64]| deterministic_sum(n, |i| a[i] * b[i]);
        let b_norm = dot(rhs, rhs).sqrt();
        let mut x = vec![0.0; n];
        if b_norm == 0.0 {
            return Ok(LinearSolve { lu: false, iterations: 0 });
        }
        let mut r = rhs.to_vec();
        let mut z = vec![0.0; n];
        precondition(&r, &mut z);
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        for iteration in 1..=CG_MAX_ITERATIONS {
            let tp = self.apply(&p);
            let curvature = dot(&p, &tp);
            if !(curvature > 0.0) {
                return Err(format!(
                    "conjugate gradients met a direction of non-positive curvature at iteration {iteration}: the tangent is not positive definite"
                ));
            }
            let step = rz / curvature;
            x.par_iter_mut().zip(&p).for_each(|(x, p)| *x += step * p);
            r.par_iter_mut().zip(&tp).for_each(|(r, tp)| *r -= step * tp);
            if dot(&r, &r).sqrt() <= tolerance * b_norm {
                rhs.copy_from_slice(&x);
                return Ok(LinearSolve { lu: false, iterations: iteration });
            }
            precondition(&r, &mut z);
            let rz_next = dot(&r, &z);
            let beta = rz_next / rz;
            rz = rz_next;
            p.par_iter_mut().zip(&z).for_each(|(p, z)| *p = z + beta * *p);
        }
        Err(format!(
            "conjugate gradients did not reach a relative residual of {tolerance:e} in {CG_MAX_ITERATIONS} iterations"
        ))
    }
}
