//! Sparse factorisations of `L + alpha B` through faer: the Cholesky factor that shift-invert
//! applies, and the `LDL^T` whose negative pivots count eigenvalues (Sylvester's inertia).

use crate::operators::Operators;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLdltRef, CholeskySymbolicParams, LltRef,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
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
    /// Analyses the pattern of `L + B`.
    pub fn new(ops: &Operators) -> Result<Self, FactorError> {
        Self::with_threshold(ops, SupernodalThreshold::AUTO)
    }

    /// As [`Analysis::new`], choosing simplicial or supernodal storage explicitly.
    pub fn with_threshold(
        ops: &Operators,
        threshold: SupernodalThreshold,
    ) -> Result<Self, FactorError> {
        let a = lower(ops, 1.0);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: threshold,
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
        Ok(Cholesky {
            symbolic: self.symbolic.clone(),
            values,
        })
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

/// A numeric Cholesky factor `L + shift B = C C^T`.
pub struct Cholesky {
    symbolic: Arc<SymbolicCholesky<usize>>,
    values: Vec<f64>,
}

impl Cholesky {
    /// Scratch buffer sized for solving `ncols` right-hand sides sequentially.
    pub fn scratch(&self, ncols: usize) -> MemBuffer {
        MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(ncols, Par::Seq))
    }

    /// Overwrites `rhs` with `(L + shift B)^{-1} rhs`, single-threaded (callers parallelise
    /// over column blocks: faer's threaded triangular solve is slower here).
    pub fn solve_in_place(&self, rhs: MatMut<'_, f64>, buf: &mut MemBuffer) {
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            Par::Seq,
            MemStack::new(buf),
        );
    }
}
