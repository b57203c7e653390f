//! Stage 3: the `k` smallest generalised eigenpairs `L phi = lambda B phi` (docs/spec.md §3).
//!
//! Shift-invert with a real sparse factorisation: with `D = B^{1/2}` (B is diagonal) and a
//! small shift `s > 0`, the operator `Op = D (L + s B)^{-1} D` is symmetric positive definite,
//! its largest eigenvalues `theta = 1 / (lambda + s)` are the wanted ones, and its
//! eigenvectors `y = D phi` are Euclidean-orthonormal exactly when the `phi` are
//! B-orthonormal. [`lanczos`] finds them; this module maps them back, takes Rayleigh
//! quotients, measures residuals `||L phi - lambda B phi||_{B^-1}`, and certifies with an
//! `LDL^T` inertia count of `L - sigma B` ([`factor`]) that no eigenvalue below the largest one
//! returned was missed. Meshes with at most `dense_below` vertices use a dense solver instead.

pub mod factor;
pub mod lanczos;

use crate::array::F64Array;
use crate::operators::{csc_matvec, Operators};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Parameters of the eigen stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EigenParams {
    /// Number of eigenpairs, zero modes included.
    pub k: usize,
    /// Lanczos block size.
    pub block: usize,
    /// Lanczos basis size as a multiple of `k`.
    pub basis_factor: f64,
    /// Relative convergence tolerance in the shift-inverted spectrum.
    pub tol: f64,
    /// Restart cycles before failing.
    pub max_restarts: usize,
    /// Shift `s`, as a multiple of `1 / area` (scale-invariant).
    pub shift: f64,
    /// Seed of the random start block.
    pub seed: u64,
    /// Meshes with at most this many vertices are solved densely.
    pub dense_below: usize,
    /// Fail when a relative residual exceeds this.
    pub max_residual: f64,
    /// Run the inertia certificate.
    pub certify: bool,
}

impl Default for EigenParams {
    fn default() -> Self {
        EigenParams {
            k: 100,
            block: 10,
            basis_factor: 2.5,
            tol: 1e-12,
            max_restarts: 100,
            shift: 1e-3,
            seed: 0,
            dense_below: 400,
            max_residual: 1e-8,
            certify: true,
        }
    }
}

/// The inertia certificate: `count` eigenvalues lie below `sigma`, as many as returned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// Where eigenvalues were counted (just below the largest returned).
    pub sigma: f64,
    /// Negative pivots of `LDL^T(L - sigma B)`.
    pub count: usize,
    /// Returned eigenvalues below `sigma`.
    pub returned: usize,
    /// Smallest over largest pivot magnitude.
    pub pivot_ratio: f64,
}

/// How the pairs were computed, for reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// `"lanczos"` or `"dense"`.
    pub method: String,
    /// Shift `s` used.
    pub shift: f64,
    /// Lanczos restarts.
    pub restarts: usize,
    /// Operator applications (columns).
    pub applications: usize,
    /// `max |phi^T B phi - I|`.
    pub orthogonality_error: f64,
}

/// `k` eigenpairs of `L phi = lambda B phi`, ascending, B-orthonormal.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Eigenbasis {
    /// Eigenvalues, ascending.
    pub eigenvalues: Vec<f64>,
    /// Vertex count `n`.
    pub n: usize,
    /// Eigenvectors, column-major `n x k` (column `i` belongs to `eigenvalues[i]`).
    pub vectors: F64Array,
    /// Relative residuals `||L phi - lambda B phi||_{B^-1} / max(lambda, lambda_first_nonzero)`.
    pub residuals: Vec<f64>,
    /// Eigenvalues treated as zero (below `1e-8 * lambda_max`): one per component.
    pub n_zero: usize,
    /// Inertia certificate (None for dense solves, which are exact by construction).
    pub certificate: Option<Certificate>,
    /// Solver statistics.
    pub stats: SolveStats,
}

impl Eigenbasis {
    /// Eigenvectors as an `n x k` matrix view.
    pub fn vectors(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.vectors, self.n, self.eigenvalues.len())
    }
    /// Largest relative residual.
    pub fn max_residual(&self) -> f64 {
        self.residuals.iter().cloned().fold(0.0, f64::max)
    }
}

/// Why eigenpairs could not be computed or certified.
#[derive(Debug, thiserror::Error)]
pub enum EigenError {
    /// Factorisation failed.
    #[error(transparent)]
    Factor(#[from] factor::FactorError),
    /// The Krylov iteration did not converge.
    #[error(transparent)]
    Lanczos(#[from] lanczos::LanczosError),
    /// A residual is above the accepted bound.
    #[error(
        "eigenpair {index} (lambda = {lambda:e}) has relative residual {residual:e} > {bound:e}"
    )]
    Residual {
        /// Pair index.
        index: usize,
        /// Its eigenvalue.
        lambda: f64,
        /// Its residual.
        residual: f64,
        /// The bound.
        bound: f64,
    },
    /// The inertia count disagrees with the returned eigenvalues.
    #[error("inertia certificate failed: {count} eigenvalues below {sigma:e}, but {returned} returned (an eigenvalue was missed)")]
    Missed {
        /// Shift counted at.
        sigma: f64,
        /// Inertia count.
        count: usize,
        /// Returned below sigma.
        returned: usize,
    },
    /// The dense solver failed.
    #[error("dense eigensolver failed")]
    Dense,
    /// Fewer than two vertices.
    #[error("a mesh with {0} vertices has no spectrum to speak of")]
    TooSmall(usize),
}

/// The smallest `k` eigenpairs of `(L, B)`.
///
/// The problem is solved for the area-normalised mass `B / area` (so every quantity the solver
/// sees is of order one, whatever the mesh's units: the dense eigensolvers underneath use
/// absolute thresholds, and at 1e-6 or 1e6 scale the iteration otherwise stalls), then mapped
/// back: `lambda = lambda' / area`, `phi = phi' / sqrt(area)`.
///
/// It runs on the current rayon pool: the caller decides the threads (the pipeline gives
/// small meshes one thread, see `pipeline::resolve`).
pub fn solve(ops: &Operators, params: &EigenParams) -> Result<Eigenbasis, EigenError> {
    let area = ops.area;
    let unit = Operators {
        stiffness: ops.stiffness.clone(),
        mass: ops.mass.iter().map(|m| m / area).collect(),
        area: 1.0,
        degenerate_triangles: ops.degenerate_triangles,
        components: ops.components.clone(),
        n_components: ops.n_components,
    };
    let mut basis = solve_here(&unit, params)?;
    basis.eigenvalues.iter_mut().for_each(|l| *l /= area);
    let inv = 1.0 / area.sqrt();
    basis.vectors.to_mut().iter_mut().for_each(|v| *v *= inv);
    if let Some(c) = &mut basis.certificate {
        c.sigma /= area;
    }
    basis.stats.shift /= area;
    Ok(basis)
}

fn solve_here(ops: &Operators, params: &EigenParams) -> Result<Eigenbasis, EigenError> {
    let n = ops.mass.len();
    if n < 2 {
        return Err(EigenError::TooSmall(n));
    }
    let k = params.k.min(n);
    let d: Vec<f64> = ops.mass.iter().map(|m| m.sqrt()).collect();
    let b = params.block.max(1);
    let basis = ((params.basis_factor * k as f64 / b as f64).ceil() as usize * b).max(k + 2 * b);
    let nc = ops.n_components;
    if n <= params.dense_below || basis + b + nc > n || k <= nc {
        let (y, _) = dense_smallest(ops, &d, k)?;
        let stats = SolveStats {
            method: "dense".into(),
            shift: 0.0,
            restarts: 0,
            applications: 0,
            orthogonality_error: 0.0,
        };
        return assemble(ops, &d, y, Vec::new(), stats, params);
    }
    let shift = params.shift / ops.area;
    let clock = std::time::Instant::now();
    let analysis = factor::Analysis::new(ops)?;
    let chol = analysis.cholesky(ops, shift)?;
    tracing::debug!(
        seconds = clock.elapsed().as_secs_f64(),
        "eigen: ordering and Cholesky"
    );
    let threads = rayon::current_num_threads().max(1);
    let chunk = b.div_ceil(threads);
    let lp = lanczos::LanczosParams {
        nev: k,
        block: b,
        basis,
        tol: params.tol,
        max_restarts: params.max_restarts,
        seed: params.seed,
        par: Par::rayon(threads),
    };
    // The null space is known exactly (one constant per component); lock it so that its
    // huge shift-inverted eigenvalue 1/s neither dominates rounding nor the iteration.
    let mut area_c = vec![0.0; nc];
    for (i, &c) in ops.components.iter().enumerate() {
        area_c[c as usize] += ops.mass[i];
    }
    let mut locked = Mat::<f64>::zeros(n, nc);
    for (i, &c) in ops.components.iter().enumerate() {
        locked[(i, c as usize)] = d[i] / area_c[c as usize].sqrt();
    }
    let lp = lanczos::LanczosParams { nev: k - nc, ..lp };
    let op = |x: MatRef<'_, f64>, out: MatMut<'_, f64>| {
        out.par_col_chunks_mut(chunk)
            .enumerate()
            .for_each(|(i, cols)| {
                thread_local! {
                    static WORK: std::cell::RefCell<Vec<f64>> =
                        const { std::cell::RefCell::new(Vec::new()) };
                }
                let x = x.subcols(i * chunk, cols.ncols());
                WORK.with_borrow_mut(|work| chol.solve_into(x, cols, Some(&d), work));
            });
    };
    let clock = std::time::Instant::now();
    let out = lanczos::largest(n, &lp, locked.as_ref(), op)?;
    tracing::debug!(
        seconds = clock.elapsed().as_secs_f64(),
        applications = out.applications,
        second_passes = out.second_passes,
        "eigen: Lanczos"
    );
    // The inertia count needs only the shift: it runs beside the refinement and the final
    // measurements (sigma just below the largest eigenvalue, from its Ritz value; whatever
    // the final values, the count and the returned values are compared at the same sigma).
    let top = 1.0 / out.theta.last().copied().unwrap_or(f64::INFINITY) - shift;
    let sigma = top * (1.0 - 1e-7);
    let stats = SolveStats {
        method: "lanczos".into(),
        shift,
        restarts: out.restarts,
        applications: out.applications,
        orthogonality_error: 0.0,
    };
    let (basis, count) = rayon::join(
        || -> Result<Eigenbasis, EigenError> {
            let clock = std::time::Instant::now();
            // Refine while the residuals of the original problem are not well inside the bound:
            // Lanczos alone usually leaves them at 1e-11 (then nothing is done, saving an
            // application of the operator to all k vectors); slivers with huge cotangents may
            // need up to four steps.
            let mut refined = out.vectors;
            let mut pairs = rayleigh_residuals(ops, &d, refined.as_ref());
            for _ in 0..4 {
                let worst = pairs
                    .iter()
                    .map(|(l, r)| r / l.abs().max(f64::MIN_POSITIVE))
                    .fold(0.0, f64::max);
                if worst <= 0.1 * params.max_residual {
                    break;
                }
                refined = refine(ops, &d, locked.as_ref(), refined.as_ref(), op);
                pairs = rayleigh_residuals(ops, &d, refined.as_ref());
            }
            tracing::debug!(seconds = clock.elapsed().as_secs_f64(), "eigen: refinement");
            let mut y = Mat::<f64>::zeros(n, k);
            y.as_mut().subcols_mut(0, nc).copy_from(&locked);
            y.as_mut().subcols_mut(nc, k - nc).copy_from(&refined);
            assemble(ops, &d, y, pairs, stats, params)
        },
        || {
            let clock = std::time::Instant::now();
            let count = params.certify.then(|| analysis.count_below(ops, sigma));
            tracing::debug!(
                seconds = clock.elapsed().as_secs_f64(),
                "eigen: inertia count"
            );
            count
        },
    );
    let mut basis = basis?;
    if let Some(count) = count {
        basis.certificate = Some(certificate(sigma, count?, &basis.eigenvalues)?);
    }
    Ok(basis)
}

/// The eigenbasis from `y = D phi` (columns in any order): Rayleigh quotients and residuals
/// in the original problem (`known` already holds those of the last columns), sorted, with
/// the residual bound enforced.
fn assemble(
    ops: &Operators,
    d: &[f64],
    y: Mat<f64>,
    known: Vec<(f64, f64)>,
    mut stats: SolveStats,
    params: &EigenParams,
) -> Result<Eigenbasis, EigenError> {
    let (n, k) = (y.nrows(), y.ncols());
    // Rayleigh quotients and residuals in the original problem, phi = D^{-1} y.
    let mut pairs = rayleigh_residuals(ops, d, y.as_ref().subcols(0, k - known.len()));
    pairs.extend(known);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| pairs[a].0.total_cmp(&pairs[b].0));
    let eigenvalues: Vec<f64> = order.iter().map(|&i| pairs[i].0).collect();
    let lambda_max = eigenvalues
        .last()
        .copied()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    let zero_tol = 1e-8 * lambda_max;
    let n_zero = eigenvalues.iter().filter(|&&l| l < zero_tol).count();
    let first_nonzero = eigenvalues
        .iter()
        .copied()
        .find(|&l| l >= zero_tol)
        .unwrap_or(lambda_max);
    let residuals: Vec<f64> = order
        .iter()
        .map(|&i| pairs[i].1 / pairs[i].0.abs().max(first_nonzero))
        .collect();
    let mut vectors = vec![0.0; n * k];
    for (c, &i) in order.iter().enumerate() {
        let (col, yi) = (&mut vectors[c * n..(c + 1) * n], y.col(i));
        for r in 0..n {
            col[r] = yi[r] / d[r];
        }
    }
    let basis = Eigenbasis {
        eigenvalues,
        n,
        vectors: vectors.into(),
        residuals,
        n_zero,
        certificate: None,
        stats: stats.clone(),
    };
    stats.orthogonality_error = b_orthogonality_error(&basis, d);
    let basis = Eigenbasis { stats, ..basis };
    for (i, &r) in basis.residuals.iter().enumerate() {
        if !(r <= params.max_residual) {
            return Err(EigenError::Residual {
                index: i,
                lambda: basis.eigenvalues[i],
                residual: r,
                bound: params.max_residual,
            });
        }
    }
    Ok(basis)
}

/// Compares the inertia count at `sigma` (`count_below`'s count and pivot ratio) with the
/// returned eigenvalues below it: they differ exactly when an eigenvalue was missed.
fn certificate(
    sigma: f64,
    (count, pivot_ratio): (usize, f64),
    eigenvalues: &[f64],
) -> Result<Certificate, EigenError> {
    let returned = eigenvalues.iter().filter(|&&l| l < sigma).count();
    if count != returned {
        return Err(EigenError::Missed {
            sigma,
            count,
            returned,
        });
    }
    Ok(Certificate {
        sigma,
        count,
        returned,
        pivot_ratio,
    })
}

/// Per column of `y = D phi`: the Rayleigh quotient `lambda = phi^T L phi / phi^T B phi` and
/// the residual `||L phi - lambda B phi||_{B^-1} / ||phi||_B`.
fn rayleigh_residuals(ops: &Operators, d: &[f64], y: MatRef<'_, f64>) -> Vec<(f64, f64)> {
    let n = y.nrows();
    (0..y.ncols())
        .into_par_iter()
        .map_init(
            || (vec![0.0; n], vec![0.0; n]),
            |(x, lx), c| {
                let yc = y.col(c);
                x.iter_mut()
                    .enumerate()
                    .for_each(|(r, v)| *v = yc[r] / d[r]);
                csc_matvec(&ops.stiffness, x, lx);
                let bnorm: f64 = x.iter().zip(&ops.mass).map(|(v, m)| v * v * m).sum();
                let lambda = x.iter().zip(lx.iter()).map(|(a, b)| a * b).sum::<f64>() / bnorm;
                let r2: f64 = (0..n)
                    .map(|i| (lx[i] - lambda * ops.mass[i] * x[i]).powi(2) / ops.mass[i])
                    .sum();
                (lambda, (r2 / bnorm).sqrt())
            },
        )
        .collect()
}

/// One more application of the shift-inverted operator, then Rayleigh–Ritz for
/// `C = D^-1 L D^-1` in the span of `Op Y`. Each application damps the part of a Ritz vector
/// along eigenvalue `lambda_j` by `(lambda + s) / (lambda_j + s)`, which is what the residual
/// of the original problem weighs most (`||r|| ~ lambda_j |c_j|`), so this polishes the
/// residuals of `L phi = lambda B phi` by orders of magnitude for a tenth of the solve's cost.
fn refine<F>(
    ops: &Operators,
    d: &[f64],
    locked: MatRef<'_, f64>,
    y: MatRef<'_, f64>,
    op: F,
) -> Mat<f64>
where
    F: Fn(MatRef<'_, f64>, MatMut<'_, f64>),
{
    let (n, m) = (y.nrows(), y.ncols());
    let mut z = Mat::<f64>::zeros(n, m);
    op(y, z.as_mut());
    for _ in 0..2 {
        let mut c = Mat::<f64>::zeros(locked.ncols(), m);
        matmul(
            c.as_mut(),
            Accum::Replace,
            locked.transpose(),
            z.as_ref(),
            1.0,
            Par::rayon(0),
        );
        matmul(
            z.as_mut(),
            Accum::Add,
            locked,
            c.as_ref(),
            -1.0,
            Par::rayon(0),
        );
    }
    let q = z.qr().compute_thin_Q();
    let mut cq = Mat::<f64>::zeros(n, m);
    cq.as_mut()
        .par_col_chunks_mut(1)
        .enumerate()
        .for_each(|(c, mut col)| {
            let t: Vec<f64> = (0..n).map(|r| q[(r, c)] / d[r]).collect();
            let mut lt = vec![0.0; n];
            csc_matvec(&ops.stiffness, &t, &mut lt);
            for r in 0..n {
                col[(r, 0)] = lt[r] / d[r];
            }
        });
    let mut g = Mat::<f64>::zeros(m, m);
    matmul(
        g.as_mut(),
        Accum::Replace,
        q.transpose(),
        cq.as_ref(),
        1.0,
        Par::rayon(0),
    );
    for r in 0..m {
        for c in 0..r {
            let s = 0.5 * (g[(r, c)] + g[(c, r)]);
            g[(r, c)] = s;
            g[(c, r)] = s;
        }
    }
    match g.self_adjoint_eigen(Side::Lower) {
        Ok(evd) => {
            let mut out = Mat::<f64>::zeros(n, m);
            matmul(
                out.as_mut(),
                Accum::Replace,
                q.as_ref(),
                evd.U(),
                1.0,
                Par::rayon(0),
            );
            out
        }
        // Keep the Lanczos vectors if the small dense problem fails (it does not in practice).
        Err(_) => y.to_owned(),
    }
}

/// `max |Phi^T B Phi - I|`, as `Y^T Y` with `Y = D Phi`.
fn b_orthogonality_error(basis: &Eigenbasis, d: &[f64]) -> f64 {
    let phi = basis.vectors();
    let (n, k) = (phi.nrows(), phi.ncols());
    let mut y = Mat::<f64>::zeros(n, k);
    y.par_col_chunks_mut(1).enumerate().for_each(|(c, col)| {
        let src = phi.col(c);
        for (r, x) in col.col_mut(0).iter_mut().enumerate() {
            *x = d[r] * src[r];
        }
    });
    let mut g = Mat::<f64>::zeros(k, k);
    matmul(
        g.as_mut(),
        Accum::Replace,
        y.transpose(),
        y.as_ref(),
        1.0,
        Par::rayon(0),
    );
    let mut worst = 0.0f64;
    for i in 0..k {
        for j in 0..k {
            let e = if i == j { 1.0 } else { 0.0 };
            worst = worst.max((g[(i, j)] - e).abs());
        }
    }
    worst
}

/// Dense fallback for small meshes: the `k` smallest eigenvectors of `D^-1 L D^-1`.
fn dense_smallest(
    ops: &Operators,
    d: &[f64],
    k: usize,
) -> Result<(Mat<f64>, Vec<f64>), EigenError> {
    let n = d.len();
    let mut c = Mat::<f64>::zeros(n, n);
    let l = &ops.stiffness;
    for j in 0..n {
        for p in l.indptr().outer_inds_sz(j) {
            let i = l.indices()[p];
            c[(i, j)] = l.data()[p] / (d[i] * d[j]);
        }
    }
    let evd = c
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| EigenError::Dense)?;
    let vals: Vec<f64> = evd.S().column_vector().iter().take(k).copied().collect();
    let y = evd.U().subcols(0, k).to_owned();
    Ok((y, vals))
}
