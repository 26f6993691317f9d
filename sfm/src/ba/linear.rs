//! The reduced camera system: a symmetric block-sparse matrix (upper blocks stored) and its
//! solvers: dense Cholesky, sparse Cholesky with a symbolic factorisation computed once and
//! reused, and block-Jacobi preconditioned conjugate gradients.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, MatMut, Par, Side};
use nalgebra::DMatrix;

/// Symmetric block matrix with a fixed pattern; block `(i, j)`, `i <= j`, stored row-major.
#[derive(Debug, Clone)]
pub struct BlockMatrix {
    /// First scalar row of every block row.
    pub block_offset: Vec<usize>,
    /// Size of every block.
    pub block_size: Vec<usize>,
    /// Per block row: `(column block, storage offset)`, sorted by column, columns `>= row`.
    pub row_cols: Vec<Vec<(usize, usize)>>,
    /// The stored blocks' values.
    pub values: Vec<f64>,
    /// Scalar dimension (sum of the block sizes).
    pub dim: usize,
}

impl BlockMatrix {
    /// Builds the pattern from the set of coupled block pairs (any order, duplicates allowed).
    pub fn new(block_size: Vec<usize>, mut pairs: Vec<(usize, usize)>) -> Self {
        let n = block_size.len();
        let mut block_offset = Vec::with_capacity(n);
        let mut dim = 0;
        for &s in &block_size {
            block_offset.push(dim);
            dim += s;
        }
        for p in pairs.iter_mut() {
            if p.0 > p.1 {
                *p = (p.1, p.0);
            }
        }
        pairs.extend((0..n).map(|i| (i, i)));
        pairs.sort_unstable();
        pairs.dedup();
        let mut row_cols = vec![Vec::new(); n];
        let mut len = 0;
        for (i, j) in pairs {
            row_cols[i].push((j, len));
            len += block_size[i] * block_size[j];
        }
        Self {
            block_offset,
            block_size,
            row_cols,
            values: vec![0.0; len],
            dim,
        }
    }

    /// Storage offset of block `(i, j)` with `i <= j`.
    #[inline]
    pub fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let row = &self.row_cols[i];
        row.binary_search_by_key(&j, |&(c, _)| c)
            .ok()
            .map(|k| row[k].1)
    }

    /// Number of block rows (and columns).
    pub fn num_blocks(&self) -> usize {
        self.block_size.len()
    }

    /// `y = A x`.
    pub fn matvec(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for (i, row) in self.row_cols.iter().enumerate() {
            let (oi, si) = (self.block_offset[i], self.block_size[i]);
            for &(j, slot) in row {
                let (oj, sj) = (self.block_offset[j], self.block_size[j]);
                let block = &self.values[slot..slot + si * sj];
                for a in 0..si {
                    let mut acc = 0.0;
                    for b in 0..sj {
                        acc += block[a * sj + b] * x[oj + b];
                    }
                    y[oi + a] += acc;
                }
                if i != j {
                    for a in 0..si {
                        let xa = x[oi + a];
                        for b in 0..sj {
                            y[oj + b] += block[a * sj + b] * xa;
                        }
                    }
                }
            }
        }
    }

    /// Dense copy (both triangles).
    pub fn to_dense(&self) -> Mat<f64> {
        let mut m = Mat::<f64>::zeros(self.dim, self.dim);
        for (i, row) in self.row_cols.iter().enumerate() {
            let (oi, si) = (self.block_offset[i], self.block_size[i]);
            for &(j, slot) in row {
                let (oj, sj) = (self.block_offset[j], self.block_size[j]);
                for a in 0..si {
                    for b in 0..sj {
                        let v = self.values[slot + a * sj + b];
                        m[(oi + a, oj + b)] = v;
                        m[(oj + b, oi + a)] = v;
                    }
                }
            }
        }
        m
    }
}

/// Dense Cholesky solve in place.
pub fn solve_dense(matrix: &BlockMatrix, rhs: &mut [f64]) -> Result<(), String> {
    let dense = matrix.to_dense();
    let llt = dense
        .llt(Side::Lower)
        .map_err(|e| format!("dense Cholesky: {e:?}"))?;
    let n = rhs.len();
    llt.solve_in_place(MatMut::from_column_major_slice_mut(rhs, n, 1));
    if rhs.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err("dense Cholesky produced non-finite values".into())
    }
}

/// Sparse Cholesky of a block matrix: the scalar upper-triangular CSC pattern and its symbolic
/// factorisation are computed once; each solve only refactors the values.
pub struct SparseCholesky {
    pattern: SymbolicSparseColMat<usize>,
    /// For every CSC entry, its index in `BlockMatrix::values`.
    source: Vec<usize>,
    values: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    memory: MemBuffer,
}

impl SparseCholesky {
    /// Computes the scalar pattern and the symbolic factorisation of `matrix`'s pattern.
    pub fn new(matrix: &BlockMatrix) -> Result<Self, String> {
        let n = matrix.dim;
        // Column blocks' row blocks (transpose of the pattern).
        let mut col_rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); matrix.num_blocks()];
        for (i, row) in matrix.row_cols.iter().enumerate() {
            for &(j, slot) in row {
                col_rows[j].push((i, slot));
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut source = Vec::new();
        col_ptr.push(0usize);
        for (j, rows) in col_rows.iter().enumerate() {
            let (oj, sj) = (matrix.block_offset[j], matrix.block_size[j]);
            for b in 0..sj {
                for &(i, slot) in rows {
                    let (oi, si) = (matrix.block_offset[i], matrix.block_size[i]);
                    for a in 0..si {
                        if i == j && a > b {
                            break;
                        }
                        row_idx.push(oi + a);
                        source.push(slot + a * sj + b);
                    }
                }
                let _ = oj;
                col_ptr.push(row_idx.len());
            }
        }
        let pattern = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Upper,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| format!("symbolic Cholesky: {e:?}"))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let memory = MemBuffer::try_new(req).map_err(|e| format!("scratch memory: {e:?}"))?;
        let l_values = vec![0.0; symbolic.len_val()];
        let values = vec![0.0; source.len()];
        Ok(Self {
            pattern,
            source,
            values,
            symbolic,
            l_values,
            memory,
        })
    }

    /// Factorises the current values and solves in place.
    pub fn solve(&mut self, matrix: &BlockMatrix, rhs: &mut [f64]) -> Result<(), String> {
        for (v, &s) in self.values.iter_mut().zip(&self.source) {
            *v = matrix.values[s];
        }
        let a = SparseColMatRef::new(self.pattern.as_ref(), &self.values);
        let stack = MemStack::new(&mut self.memory);
        let llt = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.l_values,
                a,
                Side::Upper,
                LltRegularization::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
            .map_err(|e| format!("sparse Cholesky: {e:?}"))?;
        let n = rhs.len();
        let stack = MemStack::new(&mut self.memory);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            stack,
        );
        if rhs.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err("sparse Cholesky produced non-finite values".into())
        }
    }

    /// Number of non-zeros of the factor (for reports).
    pub fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }
}

/// Block-Jacobi preconditioned conjugate gradients; `x` holds the solution. Returns the number
/// of iterations.
pub fn solve_pcg(
    matrix: &BlockMatrix,
    rhs: &[f64],
    x: &mut [f64],
    max_iterations: usize,
    tolerance: f64,
) -> Result<usize, String> {
    let n = matrix.dim;
    // Inverses of the diagonal blocks.
    let mut preconditioner = Vec::with_capacity(matrix.num_blocks());
    for i in 0..matrix.num_blocks() {
        let s = matrix.block_size[i];
        let slot = matrix
            .slot(i, i)
            .ok_or_else(|| "missing diagonal block".to_string())?;
        let block = DMatrix::from_row_slice(s, s, &matrix.values[slot..slot + s * s]);
        let inv = block
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| format!("diagonal block {i} is not positive definite"))?;
        preconditioner.push(inv);
    }
    let apply = |r: &[f64], z: &mut [f64]| {
        for (i, inv) in preconditioner.iter().enumerate() {
            let (o, s) = (matrix.block_offset[i], matrix.block_size[i]);
            for a in 0..s {
                let mut acc = 0.0;
                for b in 0..s {
                    acc += inv[(a, b)] * r[o + b];
                }
                z[o + a] = acc;
            }
        }
    };
    x.iter_mut().for_each(|v| *v = 0.0);
    let mut r = rhs.to_vec();
    let mut z = vec![0.0; n];
    apply(&r, &mut z);
    let mut p = z.clone();
    let mut ap = vec![0.0; n];
    let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
    let rhs_norm = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
    if rhs_norm == 0.0 {
        return Ok(0);
    }
    for iteration in 1..=max_iterations {
        matrix.matvec(&p, &mut ap);
        let pap: f64 = p.iter().zip(&ap).map(|(a, b)| a * b).sum();
        if pap <= 0.0 || !pap.is_finite() {
            return Err("conjugate gradients: matrix not positive definite".into());
        }
        let alpha = rz / pap;
        for k in 0..n {
            x[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        let r_norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        if r_norm <= tolerance * rhs_norm {
            return Ok(iteration);
        }
        apply(&r, &mut z);
        let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + beta * p[k];
        }
    }
    Ok(max_iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_spd() -> BlockMatrix {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let sizes = vec![6, 6, 4, 6, 3];
        let pairs = vec![(0, 1), (1, 3), (2, 4), (0, 4), (3, 2)];
        let mut m = BlockMatrix::new(sizes, pairs);
        for v in m.values.iter_mut() {
            *v = rng.random_range(-1.0..1.0);
        }
        // Diagonal dominance makes it positive definite.
        for i in 0..m.num_blocks() {
            let s = m.block_size[i];
            let slot = m.slot(i, i).unwrap();
            for a in 0..s {
                for b in 0..a {
                    m.values[slot + a * s + b] = m.values[slot + b * s + a];
                }
                m.values[slot + a * s + a] = 40.0;
            }
        }
        m
    }

    #[test]
    fn all_solvers_agree_with_dense_product() {
        let m = random_spd();
        let n = m.dim;
        let truth: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut rhs = vec![0.0; n];
        m.matvec(&truth, &mut rhs);
        // The block matvec agrees with the dense matrix.
        let dense = m.to_dense();
        for i in 0..n {
            let v: f64 = (0..n).map(|j| dense[(i, j)] * truth[j]).sum();
            assert!((v - rhs[i]).abs() < 1e-12);
        }
        let mut x = rhs.clone();
        solve_dense(&m, &mut x).unwrap();
        assert!(x.iter().zip(&truth).all(|(a, b)| (a - b).abs() < 1e-10));
        let mut sparse = SparseCholesky::new(&m).unwrap();
        for _ in 0..2 {
            let mut x = rhs.clone();
            sparse.solve(&m, &mut x).unwrap();
            assert!(x.iter().zip(&truth).all(|(a, b)| (a - b).abs() < 1e-10));
        }
        let mut x = vec![0.0; n];
        let iterations = solve_pcg(&m, &rhs, &mut x, 200, 1e-12).unwrap();
        assert!(iterations < 200);
        assert!(x.iter().zip(&truth).all(|(a, b)| (a - b).abs() < 1e-8));
    }
}
