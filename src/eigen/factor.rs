//! Sparse factorisations of `L + alpha B` through faer: the Cholesky factor that shift-invert
//! applies, and the `LDL^T` whose negative pivots count eigenvalues (Sylvester's inertia).
//!
//! The triangular solves are our own, over faer's supernodal layout: the right-hand sides are
//! gathered into rows (`n x b`, row-major, `b <= 8`) so that every entry of the factor costs
//! one fused multiply-add per right-hand side with no call in between. faer's solve calls a
//! dense triangular solve and a matrix product per supernode; a 2-manifold's factor has
//! supernodes of about four columns (13.6k of them at 51k vertices), so those calls, not the
//! arithmetic, were its cost.

use crate::operators::Operators;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::reborrow::*;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLdltRef, CholeskySymbolicParams,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{MatMut, MatRef, Par, Side};
use std::sync::Arc;

/// Errors of the sparse factorisations.
#[derive(Debug, thiserror::Error)]
pub enum FactorError {
    /// faer could not allocate or analyse the pattern.
    #[error("sparse symbolic analysis failed: {0}")]
    Symbolic(String),
    /// `L + shift B` was not numerically positive definite.
    #[error("L + {shift:e} B is not positive definite (Cholesky failed): {msg}")]
    NotPositiveDefinite {
        /// The shift used.
        shift: f64,
        /// faer's message.
        msg: String,
    },
    /// An exactly zero pivot in `LDL^T` of `L - sigma B`.
    #[error("LDL^T of L - {sigma:e} B hit a zero pivot")]
    ZeroPivot {
        /// The shift used.
        sigma: f64,
    },
}

/// The lower triangle of `L + alpha diag(B)` as a faer matrix (same pattern for every alpha).
fn lower(ops: &Operators, alpha: f64) -> SparseColMat<usize, f64> {
    let l = &ops.stiffness;
    let n = l.rows();
    let indptr = l.indptr();
    let idx = l.indices();
    let data = l.data();
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(l.nnz() / 2 + n);
    let mut values = Vec::with_capacity(l.nnz() / 2 + n);
    col_ptr.push(0);
    for j in 0..n {
        let mut has_diag = false;
        for p in indptr.outer_inds_sz(j) {
            let i = idx[p];
            if i < j {
                continue;
            }
            let mut v = data[p];
            if i == j {
                v += alpha * ops.mass[j];
                has_diag = true;
            }
            row_idx.push(i);
            values.push(v);
        }
        if !has_diag {
            // Keep the diagonal in the pattern (sprs keeps explicit entries, this is a guard).
            let at = col_ptr[j];
            row_idx.insert(at, j);
            values.insert(at, alpha * ops.mass[j]);
        }
        col_ptr.push(row_idx.len());
    }
    let sym = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    SparseColMat::new(sym, values)
}

/// Symbolic analysis (AMD ordering) shared by every factorisation of one operator pair.
#[derive(Clone)]
pub struct Analysis {
    symbolic: Arc<SymbolicCholesky<usize>>,
}

impl Analysis {
    /// Analyses the pattern of `L + B` (supernodal storage, which [`Cholesky`]'s solves read).
    pub fn new(ops: &Operators) -> Result<Self, FactorError> {
        let a = lower(ops, 1.0);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(a.symbolic(), Side::Lower, SymmetricOrdering::Amd, params)
                .map_err(|e| FactorError::Symbolic(format!("{e:?}")))?;
        Ok(Analysis {
            symbolic: Arc::new(symbolic),
        })
    }

    /// Cholesky factor of `L + shift B` (`shift > 0` makes it positive definite).
    pub fn cholesky(&self, ops: &Operators, shift: f64) -> Result<Cholesky, FactorError> {
        let a = lower(ops, shift);
        let sym = &*self.symbolic;
        let mut values = vec![0.0f64; sym.len_val()];
        let par = Par::Seq;
        let mut mem =
            MemBuffer::new(sym.factorize_numeric_llt_scratch::<f64>(par, Default::default()));
        sym.factorize_numeric_llt(
            &mut values,
            a.as_ref(),
            Side::Lower,
            LltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|e| FactorError::NotPositiveDefinite {
            shift,
            msg: format!("{e:?}"),
        })?;
        Ok(Cholesky::new(&self.symbolic, values))
    }

    /// Number of eigenvalues of `L phi = lambda B phi` strictly below `sigma`: the negative
    /// pivots of an `LDL^T` factorisation of `L - sigma B` (Sylvester's law of inertia).
    /// Also returns the smallest pivot magnitude relative to the largest, a conditioning hint.
    pub fn count_below(&self, ops: &Operators, sigma: f64) -> Result<(usize, f64), FactorError> {
        let a = lower(ops, -sigma);
        let sym = &*self.symbolic;
        let mut values = vec![0.0f64; sym.len_val()];
        let par = Par::Seq;
        let mut mem =
            MemBuffer::new(sym.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()));
        sym.factorize_numeric_ldlt(
            &mut values,
            a.as_ref(),
            Side::Lower,
            LdltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|_| FactorError::ZeroPivot { sigma })?;
        let mut pivots: Vec<f64> = Vec::with_capacity(sym.nrows());
        match sym.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let cp = s.col_ptr();
                for j in 0..sym.nrows() {
                    pivots.push(values[cp[j]]);
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let f = SupernodalLdltRef::new(s, &values);
                for k in 0..s.n_supernodes() {
                    let node = f.supernode(k);
                    let v = node.val();
                    for j in 0..v.ncols() {
                        pivots.push(v[(j, j)]);
                    }
                }
            }
        }
        let neg = pivots.iter().filter(|&&d| d < 0.0).count();
        let (lo, hi) = pivots.iter().fold((f64::MAX, 0.0f64), |(lo, hi), d| {
            (lo.min(d.abs()), hi.max(d.abs()))
        });
        if pivots.iter().any(|&d| d == 0.0 || !d.is_finite()) {
            return Err(FactorError::ZeroPivot { sigma });
        }
        Ok((neg, lo / hi))
    }
}

/// One supernode of the factor: columns `start..start + width`, its rows below the diagonal
/// block at `pattern[pat..pat + below]`, its values (column-major, `width + below` rows) at
/// `values[val..]`.
#[derive(Clone, Copy)]
struct Node {
    start: usize,
    width: usize,
    pat: usize,
    below: usize,
    val: usize,
}

/// A numeric Cholesky factor `P (L + shift B) P^T = C C^T`.
pub struct Cholesky {
    nodes: Vec<Node>,
    pattern: Vec<u32>,
    values: Vec<f64>,
    /// `fwd[i]`: the original row of permuted row `i`.
    fwd: Vec<u32>,
}

/// Right-hand sides solved together by one call of the kernel.
const CHUNK: usize = 8;

impl Cholesky {
    fn new(symbolic: &SymbolicCholesky<usize>, values: Vec<f64>) -> Self {
        let n = symbolic.nrows();
        assert!(
            n < u32::MAX as usize,
            "mesh too large for 32-bit row indices"
        );
        let SymbolicCholeskyRaw::Supernodal(sn) = symbolic.raw() else {
            unreachable!("Analysis::new asks for supernodal storage")
        };
        let mut nodes = Vec::with_capacity(sn.n_supernodes());
        let mut pattern = Vec::with_capacity(sn.row_idx().len());
        for s in 0..sn.n_supernodes() {
            let node = sn.supernode(s);
            let start = node.start();
            let pat = pattern.len();
            pattern.extend(node.pattern().iter().map(|&r| r as u32));
            nodes.push(Node {
                start,
                width: sn.supernode_end()[s] - start,
                pat,
                below: pattern.len() - pat,
                val: sn.col_ptr_for_val()[s],
            });
        }
        for nd in &nodes {
            check(nd, &pattern, &values, n);
        }
        let fwd = match symbolic.perm() {
            Some(p) => p.arrays().0.iter().map(|&i| i as u32).collect(),
            None => (0..n as u32).collect(),
        };
        Cholesky {
            nodes,
            pattern,
            values,
            fwd,
        }
    }

    /// `out = S (L + shift B)^{-1} S x`, `S = diag(scale)` (the identity without one),
    /// single-threaded: callers parallelise over column blocks (the solve is a chain of
    /// dependent small steps). `work` is scratch, grown as needed, so that a caller that keeps
    /// it allocates once.
    pub fn solve_into(
        &self,
        x: MatRef<'_, f64>,
        mut out: MatMut<'_, f64>,
        scale: Option<&[f64]>,
        work: &mut Vec<f64>,
    ) {
        let n = self.fwd.len();
        assert!(x.nrows() == n && out.nrows() == n && x.ncols() == out.ncols());
        assert!(scale.is_none_or(|s| s.len() == n));
        let mut c0 = 0;
        while c0 < x.ncols() {
            let b = (x.ncols() - c0).min(CHUNK);
            let (x, out) = (x.subcols(c0, b), out.rb_mut().subcols_mut(c0, b));
            match b {
                1 => self.solve_rows::<1>(x, out, scale, work),
                2 => self.solve_rows::<2>(x, out, scale, work),
                3 => self.solve_rows::<3>(x, out, scale, work),
                4 => self.solve_rows::<4>(x, out, scale, work),
                5 => self.solve_rows::<5>(x, out, scale, work),
                6 => self.solve_rows::<6>(x, out, scale, work),
                7 => self.solve_rows::<7>(x, out, scale, work),
                _ => self.solve_rows::<8>(x, out, scale, work),
            }
            c0 += b;
        }
    }

    /// [`Cholesky::solve_into`] for `B` columns at once, the permuted system's unknowns stored
    /// by rows.
    fn solve_rows<const B: usize>(
        &self,
        x: MatRef<'_, f64>,
        mut out: MatMut<'_, f64>,
        scale: Option<&[f64]>,
        work: &mut Vec<f64>,
    ) {
        let n = self.fwd.len();
        work.resize(n * B, 0.0);
        // SAFETY: `[f64; B]` has the size of `B` f64 and their alignment; `work` holds n * B.
        let y: &mut [[f64; B]] =
            unsafe { std::slice::from_raw_parts_mut(work.as_mut_ptr().cast(), n) };
        let s = |f: usize| scale.map_or(1.0, |s| s[f]);
        for (i, &f) in self.fwd.iter().enumerate() {
            let (f, sf) = (f as usize, s(f as usize));
            for c in 0..B {
                y[i][c] = sf * x[(f, c)];
            }
        }
        #[cfg(target_arch = "x86_64")]
        if solve_kernel() == "avx2" {
            // SAFETY: the features were just detected; `new` checked the nodes against the
            // pattern, the values and `n = y.len()`.
            unsafe { sweeps_avx2(&self.nodes, &self.pattern, &self.values, y) };
        } else {
            // SAFETY: as above.
            unsafe { sweeps(&self.nodes, &self.pattern, &self.values, y) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        // SAFETY: `new` checked the nodes against the pattern, the values and `n = y.len()`.
        unsafe {
            sweeps(&self.nodes, &self.pattern, &self.values, y)
        };
        for (i, &f) in self.fwd.iter().enumerate() {
            let (f, sf) = (f as usize, s(f as usize));
            for c in 0..B {
                out[(f, c)] = sf * y[i][c];
            }
        }
    }
}

/// The build of the triangular solves this processor runs: `"avx2"` (AVX2 and FMA detected)
/// or `"portable"`.
pub fn solve_kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        return "avx2";
    }
    "portable"
}

/// [`sweeps`] compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU has AVX2 and FMA, and `sweeps`' precondition holds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sweeps_avx2<const B: usize>(
    nodes: &[Node],
    pattern: &[u32],
    values: &[f64],
    y: &mut [[f64; B]],
) {
    // SAFETY: the caller's precondition is `sweeps`'.
    unsafe { sweeps(nodes, pattern, values, y) }
}

/// `y <- C^-T C^-1 y`: forward then backward substitution, one supernode (a dense trapezoid:
/// a lower-triangular block over `below` rows) at a time.
///
/// # Safety
/// Every node passed [`check`] against `pattern`, `values` and `y.len()`.
#[inline(always)]
unsafe fn sweeps<const B: usize>(
    nodes: &[Node],
    pattern: &[u32],
    values: &[f64],
    y: &mut [[f64; B]],
) {
    let yp = y.as_mut_ptr();
    // SAFETY (both loops): the caller's checks put every node's columns, values and pattern
    // rows in range; rows are read and written through `yp` one statement at a time.
    unsafe {
        let row = |r: usize| &mut *yp.add(r);
        for nd in nodes {
            let ld = nd.width + nd.below;
            let val = values.as_ptr().add(nd.val);
            let pat = pattern.as_ptr().add(nd.pat);
            for j in 0..nd.width {
                let col = val.add(j * ld);
                let d = 1.0 / *col.add(j);
                let yj = row(nd.start + j);
                yj.iter_mut().for_each(|x| *x *= d);
                let yj = *yj;
                for i in j + 1..nd.width {
                    let l = *col.add(i);
                    let yi = row(nd.start + i);
                    for c in 0..B {
                        yi[c] = (-l).mul_add(yj[c], yi[c]);
                    }
                }
            }
            for t in 0..nd.below {
                let mut acc = [0.0; B];
                for j in 0..nd.width {
                    let l = *val.add(j * ld + nd.width + t);
                    let yj = row(nd.start + j);
                    for c in 0..B {
                        acc[c] = l.mul_add(yj[c], acc[c]);
                    }
                }
                let yr = row(*pat.add(t) as usize);
                for c in 0..B {
                    yr[c] -= acc[c];
                }
            }
        }
        for nd in nodes.iter().rev() {
            let ld = nd.width + nd.below;
            let val = values.as_ptr().add(nd.val);
            let pat = pattern.as_ptr().add(nd.pat);
            for j in (0..nd.width).rev() {
                let col = val.add(j * ld);
                // Two accumulators over the rows below: the chain of dependent additions, not
                // the loads, bounds this loop otherwise.
                let mut a0 = *row(nd.start + j);
                let mut a1 = [0.0; B];
                let below = col.add(nd.width);
                let mut t = 0;
                while t + 2 <= nd.below {
                    let (l0, l1) = (*below.add(t), *below.add(t + 1));
                    let y0 = row(*pat.add(t) as usize);
                    for c in 0..B {
                        a0[c] = (-l0).mul_add(y0[c], a0[c]);
                    }
                    let y1 = row(*pat.add(t + 1) as usize);
                    for c in 0..B {
                        a1[c] = (-l1).mul_add(y1[c], a1[c]);
                    }
                    t += 2;
                }
                if t < nd.below {
                    let l0 = *below.add(t);
                    let y0 = row(*pat.add(t) as usize);
                    for c in 0..B {
                        a0[c] = (-l0).mul_add(y0[c], a0[c]);
                    }
                }
                for i in j + 1..nd.width {
                    let l = *col.add(i);
                    let yi = row(nd.start + i);
                    for c in 0..B {
                        a0[c] = (-l).mul_add(yi[c], a0[c]);
                    }
                }
                let d = 1.0 / *col.add(j);
                let yj = row(nd.start + j);
                for c in 0..B {
                    yj[c] = (a0[c] + a1[c]) * d;
                }
            }
        }
    }
}

/// Panics unless a node's columns, values and pattern rows lie inside the arrays (`n` rows):
/// what the unchecked sweeps rely on, checked once per factor.
fn check(nd: &Node, pattern: &[u32], values: &[f64], n: usize) {
    assert!(nd.start + nd.width <= n && nd.pat + nd.below <= pattern.len());
    assert!(nd.val + (nd.width + nd.below) * nd.width <= values.len());
    assert!(pattern[nd.pat..nd.pat + nd.below]
        .iter()
        .all(|&r| (r as usize) < n));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::synth;
    use crate::operators::{build, csc_matvec};
    use faer::Mat;

    /// `||A x - S b||_inf / ||S b||_inf` for `x = S A^{-1} S b` checked as `A (S^-1 x) = S b`.
    #[test]
    fn solves_every_column_count_with_and_without_scaling() {
        let mesh = synth::jitter(&synth::torus(2.0, 0.7, 40, 25), 0.01, 3);
        let ops = build(&mesh, &Default::default()).unwrap();
        let n = ops.mass.len();
        let shift = 0.05;
        let chol = Analysis::new(&ops).unwrap().cholesky(&ops, shift).unwrap();
        let scale: Vec<f64> = ops.mass.iter().map(|m| m.sqrt()).collect();
        let mut work = Vec::new();
        for ncols in [1, 2, 5, 8, 9, 13, 17] {
            let b = Mat::<f64>::from_fn(n, ncols, |r, c| ((r * 31 + c * 17) % 23) as f64 - 11.0);
            for s in [None, Some(&scale[..])] {
                let mut x = Mat::<f64>::zeros(n, ncols);
                chol.solve_into(b.as_ref(), x.as_mut(), s, &mut work);
                for c in 0..ncols {
                    let sc = |i: usize| s.map_or(1.0, |s| s[i]);
                    let u: Vec<f64> = (0..n).map(|i| x[(i, c)] / sc(i)).collect();
                    let mut au = vec![0.0; n];
                    csc_matvec(&ops.stiffness, &u, &mut au);
                    let (mut err, mut size) = (0.0f64, 0.0f64);
                    for i in 0..n {
                        let want = sc(i) * b[(i, c)];
                        err = err.max((au[i] + shift * ops.mass[i] * u[i] - want).abs());
                        size = size.max(want.abs());
                    }
                    assert!(
                        err <= 1e-9 * size,
                        "{ncols} columns, col {c}: {err:e} of {size:e}"
                    );
                }
            }
        }
    }
}
