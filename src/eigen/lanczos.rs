//! Block thick-restart Lanczos for the largest eigenvalues of a symmetric operator, with full
//! re-orthogonalisation.
//!
//! The basis `V` (orthonormal, `n x j`) grows a block at a time: the newest block `P` is
//! applied, `H[:, P] = V^T (Op P)` gives the projected matrix column by column (so
//! `H = V^T Op V` exactly, in every cycle), and the part of `Op P` outside `span V` (a local
//! pass against the blocks it couples to, one classical Gram–Schmidt pass over the basis and a
//! second only where that one cancelled, then modified Gram–Schmidt inside the block) becomes
//! the next block. When `V` is full, Rayleigh–Ritz on `H` gives Ritz pairs whose residual norms are
//! `||Z s_last||`, `Z` being that outside part; the best `keep` Ritz vectors and `Z`'s block
//! start the next cycle. The method is the one of Stathopoulos–Wu / TRLan, in block form.

use faer::linalg::matmul::matmul;
use faer::reborrow::*;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of [`largest`].
#[derive(Clone, Debug)]
pub struct LanczosParams {
    /// Number of wanted eigenpairs (largest eigenvalues).
    pub nev: usize,
    /// Block size.
    pub block: usize,
    /// Maximum basis size (columns of `V`), at least `nev + 2 * block`.
    pub basis: usize,
    /// Converged when `||Op y - theta y|| <= tol * |theta|`.
    pub tol: f64,
    /// Restart cycles before giving up.
    pub max_restarts: usize,
    /// Seed of the random start block.
    pub seed: u64,
    /// Parallelism of the dense products.
    pub par: Par,
}

/// Largest eigenpairs found by [`largest`].
pub struct LanczosOutput {
    /// Eigenvalues, descending.
    pub theta: Vec<f64>,
    /// Orthonormal eigenvectors as columns, in the order of `theta`.
    pub vectors: Mat<f64>,
    /// Residual norm estimates `||Op y - theta y||`.
    pub residuals: Vec<f64>,
    /// Restart cycles used.
    pub restarts: usize,
    /// Columns to which the operator was applied.
    pub applications: usize,
    /// Steps that needed a second pass over the whole basis (the DGKS test fired).
    pub second_passes: usize,
}

/// Why the iteration failed.
#[derive(Debug, thiserror::Error)]
pub enum LanczosError {
    /// Not all wanted pairs met the tolerance within the restart budget.
    #[error("Lanczos did not converge: {converged} of {wanted} pairs after {restarts} restarts (worst relative residual {worst:e})")]
    NotConverged {
        /// Pairs that met the tolerance.
        converged: usize,
        /// Pairs wanted.
        wanted: usize,
        /// Restarts used.
        restarts: usize,
        /// Worst relative residual among the wanted.
        worst: f64,
    },
    /// The dense projected eigenproblem failed.
    #[error("dense eigensolver failed on the projected matrix")]
    Dense,
}

/// `c = v^T z; z -= v c`, returning `c`.
fn project_out(v: MatRef<'_, f64>, mut z: MatMut<'_, f64>, par: Par) -> Mat<f64> {
    let mut c = Mat::<f64>::zeros(v.ncols(), z.ncols());
    if v.ncols() == 0 {
        return c;
    }
    matmul(c.as_mut(), Accum::Replace, v.transpose(), z.rb(), 1.0, par);
    matmul(z.rb_mut(), Accum::Add, v, c.as_ref(), -1.0, par);
    c
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
}

/// Makes the columns of `z` orthonormal and orthogonal to `v` and `locked` (both orthonormal).
/// With `z_is_outside_v`, `z` has already been projected out of `span v` twice (the Lanczos
/// step does it) and a third pass over the basis, the costliest part of a step, is skipped.
/// Columns that vanish (relative to `reference` norms) are replaced by random directions,
/// which are projected out of both.
fn orthonormalize(
    locked: MatRef<'_, f64>,
    v: MatRef<'_, f64>,
    z: &mut Mat<f64>,
    z_is_outside_v: bool,
    reference: &[f64],
    rng: &mut ChaCha8Rng,
    par: Par,
) {
    for _ in 0..2 {
        project_out(locked, z.as_mut(), par);
    }
    if !z_is_outside_v {
        project_out(v, z.as_mut(), par);
    }
    let b = z.ncols();
    for c in 0..b {
        let mut tries = 0;
        loop {
            for _pass in 0..2 {
                for p in 0..c {
                    let (prev, cur) = split_cols(z, p, c);
                    let a = dot(prev, cur);
                    axpy(-a, prev, cur);
                }
            }
            let nrm = dot(z.col_as_slice(c), z.col_as_slice(c)).sqrt();
            let floor = 1e-12
                * reference
                    .get(c)
                    .copied()
                    .unwrap_or(1.0)
                    .max(f64::MIN_POSITIVE);
            if nrm > floor && nrm.is_finite() {
                z.col_as_slice_mut(c).iter_mut().for_each(|x| *x /= nrm);
                break;
            }
            // Breakdown: an invariant subspace was found; continue with a random direction.
            tries += 1;
            assert!(
                tries < 10,
                "cannot extend an orthonormal basis of dimension {}",
                v.ncols()
            );
            for x in z.col_as_slice_mut(c) {
                *x = rng.gen::<f64>() - 0.5;
            }
            for _ in 0..2 {
                project_out(locked, z.as_mut().subcols_mut(c, 1), par);
                project_out(v, z.as_mut().subcols_mut(c, 1), par);
            }
        }
    }
}

/// Two distinct columns of `z`, `p < c`, the first shared and the second mutable.
fn split_cols(z: &mut Mat<f64>, p: usize, c: usize) -> (&[f64], &mut [f64]) {
    let n = z.nrows();
    let stride = z.col_stride() as usize;
    debug_assert!(p < c && stride >= n);
    let base = z.as_ptr_mut();
    // SAFETY: columns p and c of a column-major `Mat` are disjoint, each `n` long.
    unsafe {
        (
            std::slice::from_raw_parts(base.add(p * stride), n),
            std::slice::from_raw_parts_mut(base.add(c * stride), n),
        )
    }
}

/// The `nev` largest eigenpairs of the symmetric operator `apply` (`out = Op in`, blocks of
/// columns) on the orthogonal complement of `locked` (orthonormal columns spanning an
/// invariant subspace, e.g. known null vectors) in `R^n`.
pub fn largest<F>(
    n: usize,
    params: &LanczosParams,
    locked: MatRef<'_, f64>,
    mut apply: F,
) -> Result<LanczosOutput, LanczosError>
where
    F: FnMut(MatRef<'_, f64>, MatMut<'_, f64>),
{
    let b = params.block.max(1);
    let nev = params.nev;
    let m = params.basis.max(nev + 2 * b).min(n - locked.ncols());
    assert!(nev + b <= m, "basis too small for the wanted count");
    let par = params.par;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut v = Mat::<f64>::zeros(n, m);
    let mut h = Mat::<f64>::zeros(m, m);
    let mut start = Mat::<f64>::from_fn(n, b, |_, _| rng.gen::<f64>() - 0.5);
    orthonormalize(
        locked,
        v.as_ref().subcols(0, 0),
        &mut start,
        false,
        &vec![1.0; b],
        &mut rng,
        par,
    );
    v.as_mut().subcols_mut(0, b).copy_from(&start);
    let mut j = b;
    let mut w = Mat::<f64>::zeros(n, b);
    let mut restarts = 0;
    let mut applications = 0;
    let keep = (nev + (m - nev) / 3).min(m - b).max(nev);
    // Whether the newest block is the first of a (re)start, so coupled to the whole basis.
    let mut first_of_cycle = true;
    let mut second_passes = 0;
    loop {
        let bw = b.min(j);
        apply(v.as_ref().subcols(j - bw, bw), w.as_mut());
        applications += bw;
        let norms = |w: &Mat<f64>| -> Vec<f64> {
            (0..bw)
                .map(|c| dot(w.col_as_slice(c), w.col_as_slice(c)).sqrt())
                .collect()
        };
        let reference = norms(&w);
        // `Op P` has (in exact arithmetic) components only along the previous and newest
        // blocks, except after a restart, when the kept Ritz vectors couple to the first
        // block: project those out first (a cheap local pass), then once against the whole
        // basis (what rounding left, orders of magnitude smaller), and a third time only if
        // that pass cancelled more than 1/sqrt(2) of a column (Daniel–Gragg–Kaufman–Stewart).
        // Both passes' coefficients are entries of `H = V^T Op V`.
        let local = if first_of_cycle { 0 } else { j - 2 * bw };
        first_of_cycle = false;
        let c_local = project_out(v.as_ref().subcols(local, j - local), w.as_mut(), par);
        let before = norms(&w);
        let c_full = project_out(v.as_ref().subcols(0, j), w.as_mut(), par);
        for r in 0..j {
            for cc in 0..bw {
                let mut x = c_full[(r, cc)];
                if r >= local {
                    x += c_local[(r - local, cc)];
                }
                h[(r, j - bw + cc)] = x;
                h[(j - bw + cc, r)] = x;
            }
        }
        let after = norms(&w);
        if after
            .iter()
            .zip(&before)
            .any(|(a, b)| *a < std::f64::consts::FRAC_1_SQRT_2 * b)
        {
            project_out(v.as_ref().subcols(0, j), w.as_mut(), par);
            second_passes += 1;
        }
        if j + b <= m {
            let mut z = w.clone();
            orthonormalize(
                locked,
                v.as_ref().subcols(0, j),
                &mut z,
                true,
                &reference,
                &mut rng,
                par,
            );
            v.as_mut().subcols_mut(j, b).copy_from(&z);
            j += b;
            continue;
        }
        // Rayleigh–Ritz on the full basis.
        let mut hj = h.as_ref().subrows(0, j).subcols(0, j).to_owned();
        for r in 0..j {
            for cc in 0..r {
                let s = 0.5 * (hj[(r, cc)] + hj[(cc, r)]);
                hj[(r, cc)] = s;
                hj[(cc, r)] = s;
            }
        }
        let evd = hj
            .self_adjoint_eigen(Side::Lower)
            .map_err(|_| LanczosError::Dense)?;
        let vals: Vec<f64> = evd.S().column_vector().iter().copied().collect();
        let u = evd.U();
        let order: Vec<usize> = (0..j).rev().collect();
        let mut gram = Mat::<f64>::zeros(bw, bw);
        matmul(
            gram.as_mut(),
            Accum::Replace,
            w.as_ref().transpose(),
            w.as_ref(),
            1.0,
            par,
        );
        let residual = |col: usize| {
            let s: Vec<f64> = (0..bw).map(|r| u[(j - bw + r, col)]).collect();
            let mut acc = 0.0;
            for a in 0..bw {
                for c2 in 0..bw {
                    acc += s[a] * gram[(a, c2)] * s[c2];
                }
            }
            acc.max(0.0).sqrt()
        };
        let res: Vec<f64> = order[..nev].iter().map(|&i| residual(i)).collect();
        let rel: Vec<f64> = order[..nev]
            .iter()
            .zip(&res)
            .map(|(&i, r)| r / vals[i].abs().max(f64::MIN_POSITIVE))
            .collect();
        let converged = rel.iter().filter(|&&r| r <= params.tol).count();
        tracing::debug!(restarts, converged, wanted = nev, "lanczos cycle");
        if converged == nev || restarts >= params.max_restarts {
            if converged < nev {
                return Err(LanczosError::NotConverged {
                    converged,
                    wanted: nev,
                    restarts,
                    worst: rel.iter().cloned().fold(0.0, f64::max),
                });
            }
            let mut y = Mat::<f64>::zeros(j, nev);
            for (k, &i) in order[..nev].iter().enumerate() {
                for r in 0..j {
                    y[(r, k)] = u[(r, i)];
                }
            }
            let mut vectors = Mat::<f64>::zeros(n, nev);
            matmul(
                vectors.as_mut(),
                Accum::Replace,
                v.as_ref().subcols(0, j),
                y.as_ref(),
                1.0,
                par,
            );
            return Ok(LanczosOutput {
                theta: order[..nev].iter().map(|&i| vals[i]).collect(),
                vectors,
                residuals: res,
                restarts,
                applications,
                second_passes,
            });
        }
        // Thick restart: keep the best `keep` Ritz vectors, continue from the residual block.
        let mut y = Mat::<f64>::zeros(j, keep);
        for (k, &i) in order[..keep].iter().enumerate() {
            for r in 0..j {
                y[(r, k)] = u[(r, i)];
            }
        }
        let mut kept = Mat::<f64>::zeros(n, keep);
        matmul(
            kept.as_mut(),
            Accum::Replace,
            v.as_ref().subcols(0, j),
            y.as_ref(),
            1.0,
            par,
        );
        v.as_mut().subcols_mut(0, keep).copy_from(&kept);
        drop(kept);
        h.fill(0.0);
        for (k, &i) in order[..keep].iter().enumerate() {
            h[(k, k)] = vals[i];
        }
        let mut z = w.clone();
        // `z` is outside the old basis, so outside the kept Ritz vectors (in its span) too.
        orthonormalize(
            locked,
            v.as_ref().subcols(0, keep),
            &mut z,
            true,
            &reference,
            &mut rng,
            par,
        );
        v.as_mut().subcols_mut(keep, b).copy_from(&z);
        j = keep + b;
        restarts += 1;
        first_of_cycle = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_top_of_a_diagonal_operator_with_clusters() {
        // Eigenvalues 1/(1+i) with a 5-fold cluster at the top.
        let n = 400;
        let mut d: Vec<f64> = (0..n).map(|i| 1.0 / (1.0 + i as f64)).collect();
        for x in d.iter_mut().take(5) {
            *x = 2.0;
        }
        let params = LanczosParams {
            nev: 20,
            block: 4,
            basis: 60,
            tol: 1e-10,
            max_restarts: 200,
            seed: 7,
            par: Par::Seq,
        };
        let none = Mat::<f64>::zeros(n, 0);
        let out = largest(n, &params, none.as_ref(), |x, mut y| {
            for c in 0..x.ncols() {
                for r in 0..n {
                    y[(r, c)] = d[r] * x[(r, c)];
                }
            }
        })
        .unwrap();
        let mut want = d.clone();
        want.sort_by(|a, b| b.partial_cmp(a).unwrap());
        for (got, want) in out.theta.iter().zip(&want) {
            assert!((got - want).abs() < 1e-10 * want, "{got} vs {want}");
        }
        // Orthonormal vectors.
        let mut g = Mat::<f64>::zeros(20, 20);
        matmul(
            g.as_mut(),
            Accum::Replace,
            out.vectors.transpose(),
            out.vectors.as_ref(),
            1.0,
            Par::Seq,
        );
        for i in 0..20 {
            for k in 0..20 {
                let e = if i == k { 1.0 } else { 0.0 };
                assert!((g[(i, k)] - e).abs() < 1e-12);
            }
        }
    }
}
