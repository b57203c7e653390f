//! Block thick-restart Lanczos for the largest eigenvalues of a symmetric operator, with full
//! re-orthogonalisation.
//!
//! The basis `V` (orthonormal, `n x j`) grows a block at a time: the newest block `P` is
//! applied, `H[:, P] = V^T (Op P)` gives the projected matrix column by column (so
//! `H = V^T Op V` exactly, in every cycle), and the part of `Op P` outside `span V` (a local
//! pass against the blocks it couples to, one classical Gram–Schmidt pass over the basis and a
//! second only where that one cancelled, then Cholesky–QR inside the block) becomes the next
//! block. When `V` is full, Rayleigh–Ritz on `H` gives Ritz pairs whose residual norms are
//! `||Z s_last||`, `Z` being that outside part; the best `keep` Ritz vectors and `Z`'s block
//! start the next cycle. The method is the one of Stathopoulos–Wu / TRLan, in block form.
//!
//! The pass over the whole basis is the costliest part of a step and memory-bound: `V^T Z` is
//! computed by row chunks (a chunk of `Z` stays in L1, `V` is read once at the machine's read
//! bandwidth, faer's product of a long transposed matrix reached two thirds of it). The locked
//! vectors are the first columns of the same basis array, so that pass projects them out too.
//! New blocks and thick restarts are written in place: a step allocates nothing of size `n`.

use faer::linalg::matmul::matmul;
use faer::reborrow::*;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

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
    /// A stop was asked for ([`crate::cancel`]).
    #[error("interrupted")]
    Interrupted,
}

/// Rows per task of the products with the basis: a chunk of `Z` (10 columns) stays in L1.
const ROWS: usize = 256;
/// Independent partial sums of `V^T Z` (a fixed count, so that results do not depend on the
/// number of threads).
const PARTS: usize = 8;

/// `v^T z`, reading `v` once, by row chunks summed in `PARTS` fixed groups.
fn inner(v: MatRef<'_, f64>, z: MatRef<'_, f64>) -> Mat<f64> {
    let (n, j, b) = (v.nrows(), v.ncols(), z.ncols());
    let chunks = n.div_ceil(ROWS);
    let parts: Vec<Mat<f64>> = (0..PARTS.min(chunks))
        .into_par_iter()
        .map(|p| {
            let mut acc = Mat::<f64>::zeros(j, b);
            let parts = PARTS.min(chunks);
            for ch in p * chunks / parts..(p + 1) * chunks / parts {
                let (r0, rows) = (ch * ROWS, ROWS.min(n - ch * ROWS));
                matmul(
                    acc.as_mut(),
                    Accum::Add,
                    v.subrows(r0, rows).transpose(),
                    z.subrows(r0, rows),
                    1.0,
                    Par::Seq,
                );
            }
            acc
        })
        .collect();
    let mut c = Mat::<f64>::zeros(j, b);
    for p in &parts {
        c += p;
    }
    c
}

/// `c = v^T z; z -= v c`, returning `c`.
fn project_out(v: MatRef<'_, f64>, mut z: MatMut<'_, f64>, par: Par) -> Mat<f64> {
    if v.ncols() == 0 {
        return Mat::<f64>::zeros(0, z.ncols());
    }
    let c = inner(v, z.rb());
    matmul(z.rb_mut(), Accum::Add, v, c.as_ref(), -1.0, par);
    c
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
}

fn norms(z: MatRef<'_, f64>) -> Vec<f64> {
    (0..z.ncols())
        .map(|c| z.col(c).squared_norm_l2().sqrt())
        .collect()
}

/// One Cholesky–QR step: `Z <- Z R^-1`, `Z^T Z = R^T R`, returning the smallest ratio of a
/// column's norm outside the previous columns to its norm (`R_cc / ||z_c||`). Declines
/// (leaving `z` as it was) when a column loses more than `1e5` of its norm: the product's
/// rounding grows with the square of that ratio, beyond what a second step repairs.
fn cholqr(z: MatMut<'_, f64>, floor: f64) -> Option<f64> {
    let b = z.ncols();
    let g = inner(z.rb(), z.rb());
    if (0..b).any(|c| !(g[(c, c)].sqrt() > floor)) {
        return None;
    }
    // G = L L^T, column by column.
    let mut l = Mat::<f64>::zeros(b, b);
    let mut ratio = 1.0f64;
    for c in 0..b {
        let mut d = g[(c, c)];
        for k in 0..c {
            d -= l[(c, k)] * l[(c, k)];
        }
        if !(d > 1e-10 * g[(c, c)]) || !d.is_finite() {
            return None;
        }
        ratio = ratio.min((d / g[(c, c)]).sqrt());
        let d = d.sqrt();
        l[(c, c)] = d;
        for r in c + 1..b {
            let mut x = g[(r, c)];
            for k in 0..c {
                x -= l[(r, k)] * l[(c, k)];
            }
            l[(r, c)] = x / d;
        }
    }
    // R^-1 = L^-T, upper triangular: L^T X = I column by column.
    let mut rinv = Mat::<f64>::zeros(b, b);
    for c in 0..b {
        for r in (0..=c).rev() {
            let mut x = if r == c { 1.0 } else { 0.0 };
            for k in r + 1..=c {
                x -= l[(k, r)] * rinv[(k, c)];
            }
            rinv[(r, c)] = x / l[(r, r)];
        }
    }
    times_in_place(z, rinv.as_ref());
    Some(ratio)
}

/// Makes the columns of `z` orthonormal and orthogonal to `v` and `locked` (both orthonormal).
/// With `z_is_outside_v`, `z` has already been projected out of `span [locked v]` (the
/// Lanczos step does it) and only the block itself is left: two Cholesky–QR steps (each one
/// read of `z` for its Gram matrix, one in-place product), or, when the block is close to
/// rank-deficient, modified Gram–Schmidt column by column. Columns that end below `floor`
/// (numerically zero: an invariant subspace was found) are replaced by random directions,
/// which are projected out of both.
/// Returns the smallest ratio of a column's norm after the in-block pass to its norm before
/// (1 for a replaced column): what components left along the basis were magnified by.
fn orthonormalize(
    locked: MatRef<'_, f64>,
    v: MatRef<'_, f64>,
    mut z: MatMut<'_, f64>,
    z_is_outside_v: bool,
    floor: f64,
    rng: &mut ChaCha8Rng,
    par: Par,
) -> f64 {
    if !z_is_outside_v {
        for _ in 0..2 {
            project_out(locked, z.rb_mut(), par);
        }
        project_out(v, z.rb_mut(), par);
    }
    if let Some(ratio) = cholqr(z.rb_mut(), floor) {
        if cholqr(z.rb_mut(), 0.5).is_some() {
            return ratio;
        }
    }
    let b = z.ncols();
    let mut ratio = 1.0f64;
    for c in 0..b {
        let start = norms(z.rb().subcols(c, 1))[0];
        let mut tries = 0;
        loop {
            for _pass in 0..2 {
                for p in 0..c {
                    let (prev, cur) = split_cols(z.rb_mut(), p, c);
                    let a = dot(prev, cur);
                    axpy(-a, prev, cur);
                }
            }
            let nrm = norms(z.rb().subcols(c, 1))[0];
            if nrm > floor && nrm.is_finite() {
                if tries == 0 {
                    ratio = ratio.min(nrm / start);
                }
                z.rb_mut().col_mut(c).iter_mut().for_each(|x| *x /= nrm);
                break;
            }
            // Breakdown: an invariant subspace was found; continue with a random direction.
            tries += 1;
            assert!(
                tries < 10,
                "cannot extend an orthonormal basis of dimension {}",
                v.ncols()
            );
            for x in z.rb_mut().col_mut(c).iter_mut() {
                *x = rng.gen::<f64>() - 0.5;
            }
            for _ in 0..2 {
                project_out(locked, z.rb_mut().subcols_mut(c, 1), par);
                project_out(v, z.rb_mut().subcols_mut(c, 1), par);
            }
        }
    }
    ratio
}

/// Two distinct columns of `z`, `p < c`, the first shared and the second mutable.
fn split_cols<'a>(z: MatMut<'a, f64>, p: usize, c: usize) -> (&'a [f64], &'a mut [f64]) {
    let n = z.nrows();
    let stride = z.col_stride() as usize;
    assert!(p < c && c < z.ncols() && z.row_stride() == 1 && stride >= n);
    let base = z.as_ptr_mut();
    // SAFETY: columns p and c of a column-major view are disjoint, each `n` long.
    unsafe {
        (
            std::slice::from_raw_parts(base.add(p * stride), n),
            std::slice::from_raw_parts_mut(base.add(c * stride), n),
        )
    }
}

/// Seconds spent in each phase of [`largest`], logged at debug level.
#[derive(Default)]
struct Phases {
    apply: f64,
    local: f64,
    full: f64,
    orthonormalize: f64,
    rayleigh_ritz: f64,
    restart: f64,
    clock: Option<std::time::Instant>,
}

impl Phases {
    /// Adds the time since the previous lap to `slot`.
    fn lap(&mut self, slot: fn(&mut Self) -> &mut f64) {
        let now = std::time::Instant::now();
        let last = self.clock.replace(now).unwrap_or(now);
        *slot(self) += (now - last).as_secs_f64();
    }
}

/// `v[:, 0..keep] = v y` in place (`y` is `v.ncols() x keep`), by row chunks.
fn times_in_place(v: MatMut<'_, f64>, y: MatRef<'_, f64>) {
    let keep = y.ncols();
    v.par_row_chunks_mut(ROWS).for_each_init(
        || Mat::<f64>::zeros(ROWS, keep),
        |t, chunk| {
            let rows = chunk.nrows();
            let mut t = t.as_mut().subrows_mut(0, rows);
            matmul(t.rb_mut(), Accum::Replace, chunk.rb(), y, 1.0, Par::Seq);
            chunk.subcols_mut(0, keep).copy_from(t.rb());
        },
    );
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
    let nc = locked.ncols();
    let m = params.basis.max(nev + 2 * b).min(n - nc);
    assert!(nev + b <= m, "basis too small for the wanted count");
    let par = params.par;
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    // `[locked | V]`: the pass over the basis projects the locked vectors out with the rest.
    let mut basis = Mat::<f64>::zeros(n, nc + m);
    basis.as_mut().subcols_mut(0, nc).copy_from(locked);
    let mut h = Mat::<f64>::zeros(m, m);
    {
        let (left, right) = basis.as_mut().split_at_col_mut(nc);
        let mut start = right.subcols_mut(0, b);
        for x in start.rb_mut().col_iter_mut().flat_map(|c| c.iter_mut()) {
            *x = rng.gen::<f64>() - 0.5;
        }
        let none = left.rb().subcols(0, 0);
        orthonormalize(left.rb(), none, start, false, 1e-12, &mut rng, par);
    }
    let mut j = b;
    let mut w = Mat::<f64>::zeros(n, b);
    let mut restarts = 0;
    let mut applications = 0;
    let keep = (nev + (m - nev) / 3).min(m - b).max(nev);
    // Whether the newest block is the first of a (re)start, so coupled to the whole basis.
    let mut first_of_cycle = true;
    let mut second_passes = 0;
    let mut tm = Phases::default();
    let mut scale = 0.0f64;
    loop {
        if crate::cancel::requested() {
            return Err(LanczosError::Interrupted);
        }
        tm.lap(|t| &mut t.restart);
        apply(basis.as_ref().subcols(nc + j - b, b), w.as_mut());
        applications += b;
        tm.lap(|t| &mut t.apply);
        // The largest `||Op p||` seen, a lower bound of `||Op||`: outside parts below 1e-12 of
        // it are rounding.
        scale = norms(w.as_ref()).into_iter().fold(scale, f64::max);
        // `Op P` has (in exact arithmetic) components only along the previous and newest
        // blocks, except after a restart, when the kept Ritz vectors couple to the first
        // block: project those out first (a cheap local pass), then once against the whole
        // basis (what rounding left, orders of magnitude smaller), and a third time only if
        // that pass cancelled more than 1/sqrt(2) of a column (Daniel–Gragg–Kaufman–Stewart).
        // Both passes' coefficients are entries of `H = V^T Op V`.
        let local = if first_of_cycle { 0 } else { j - 2 * b };
        first_of_cycle = false;
        let c_local = project_out(
            basis.as_ref().subcols(nc + local, j - local),
            w.as_mut(),
            par,
        );
        let before = norms(w.as_ref());
        tm.lap(|t| &mut t.local);
        let all = basis.as_ref().subcols(0, nc + j);
        let c_full = project_out(all, w.as_mut(), par);
        for r in 0..j {
            for cc in 0..b {
                let mut x = c_full[(nc + r, cc)];
                if r >= local {
                    x += c_local[(r - local, cc)];
                }
                h[(r, j - b + cc)] = x;
                h[(j - b + cc, r)] = x;
            }
        }
        let after = norms(w.as_ref());
        if after
            .iter()
            .zip(&before)
            .any(|(a, b)| *a < std::f64::consts::FRAC_1_SQRT_2 * b)
        {
            project_out(all, w.as_mut(), par);
            second_passes += 1;
        }
        tm.lap(|t| &mut t.full);
        if j + b <= m {
            if next_block(&mut basis, nc, j, &w, 1e-12 * scale, &mut rng, par) {
                second_passes += 1;
            }
            j += b;
            tm.lap(|t| &mut t.orthonormalize);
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
        tm.lap(|t| &mut t.rayleigh_ritz);
        let vals: Vec<f64> = evd.S().column_vector().iter().copied().collect();
        let u = evd.U();
        let order: Vec<usize> = (0..j).rev().collect();
        let mut gram = Mat::<f64>::zeros(b, b);
        matmul(
            gram.as_mut(),
            Accum::Replace,
            w.as_ref().transpose(),
            w.as_ref(),
            1.0,
            par,
        );
        let residual = |col: usize| {
            let s: Vec<f64> = (0..b).map(|r| u[(j - b + r, col)]).collect();
            let mut acc = 0.0;
            for a in 0..b {
                for c2 in 0..b {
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
            let y = Mat::<f64>::from_fn(j, nev, |r, k| u[(r, order[k])]);
            let mut vectors = Mat::<f64>::zeros(n, nev);
            matmul(
                vectors.as_mut(),
                Accum::Replace,
                basis.as_ref().subcols(nc, j),
                y.as_ref(),
                1.0,
                par,
            );
            tm.lap(|t| &mut t.restart);
            tracing::debug!(
                apply = tm.apply,
                local = tm.local,
                full = tm.full,
                orthonormalize = tm.orthonormalize,
                rayleigh_ritz = tm.rayleigh_ritz,
                restart = tm.restart,
                "lanczos: seconds by phase"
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
        let y = Mat::<f64>::from_fn(j, keep, |r, k| u[(r, order[k])]);
        times_in_place(basis.as_mut().subcols_mut(nc, j), y.as_ref());
        h.fill(0.0);
        for (k, &i) in order[..keep].iter().enumerate() {
            h[(k, k)] = vals[i];
        }
        // `w` is outside the old basis, so outside the kept Ritz vectors (in its span) too.
        if next_block(&mut basis, nc, keep, &w, 1e-12 * scale, &mut rng, par) {
            second_passes += 1;
        }
        j = keep + b;
        restarts += 1;
        first_of_cycle = true;
    }
}

/// Puts the block `w` (already projected out of the basis' first `nc + pos` columns) at column
/// `nc + pos`, orthonormal; columns below `floor` are numerically zero. When the in-block
/// pass cancelled more than `1e3` of a column, the rounding it kept along the basis was
/// magnified as much: the normalised block is projected out of the basis once more (block
/// Gram–Schmidt twice), columns that lose half their norm in that pass are numerically inside
/// the basis and are replaced by random directions, and the block is orthonormalised again.
/// Returns whether that happened.
fn next_block(
    basis: &mut Mat<f64>,
    nc: usize,
    pos: usize,
    w: &Mat<f64>,
    floor: f64,
    rng: &mut ChaCha8Rng,
    par: Par,
) -> bool {
    let b = w.ncols();
    let (left, right) = basis.as_mut().split_at_col_mut(nc + pos);
    let (locked, v) = left.rb().split_at_col(nc);
    let mut z = right.subcols_mut(0, b);
    z.copy_from(w);
    if orthonormalize(locked, v, z.rb_mut(), true, floor, rng, par) >= 1e-3 {
        return false;
    }
    project_out(left.rb(), z.rb_mut(), par);
    for (c, nrm) in norms(z.rb()).into_iter().enumerate() {
        if nrm < 0.5 {
            z.rb_mut().col_mut(c).fill(0.0);
        }
    }
    orthonormalize(locked, v, z, true, 1e-12, rng, par);
    true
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

    /// Runs [`largest`] on `diag(d)` restricted to the complement of `locked` and checks the
    /// eigenvalues against the sorted diagonal and the vectors' orthonormality (to each other
    /// and to `locked`).
    fn check_diagonal(d: &[f64], locked: MatRef<'_, f64>, want: &[f64], params: &LanczosParams) {
        let n = d.len();
        let out = largest(n, params, locked, |x, mut y| {
            for c in 0..x.ncols() {
                for r in 0..n {
                    y[(r, c)] = d[r] * x[(r, c)];
                }
            }
        })
        .unwrap();
        for (got, want) in out.theta.iter().zip(want) {
            assert!((got - want).abs() < 1e-10 * want, "{got} vs {want}");
        }
        let all = faer::concat![[locked, out.vectors.as_ref()]];
        let mut g = Mat::<f64>::zeros(all.ncols(), all.ncols());
        matmul(
            g.as_mut(),
            Accum::Replace,
            all.transpose(),
            all.as_ref(),
            1.0,
            Par::Seq,
        );
        for i in 0..all.ncols() {
            for k in 0..all.ncols() {
                let e = if i == k { 1.0 } else { 0.0 };
                assert!((g[(i, k)] - e).abs() < 1e-12, "({i}, {k}): {}", g[(i, k)]);
            }
        }
    }

    #[test]
    fn an_exhausted_krylov_space_and_a_cluster_wider_than_the_block() {
        // Rank 30 out of 300: Op's range is exhausted after a few blocks, so the outside
        // part vanishes (breakdown) and must be replaced by random directions; the top
        // eigenvalue has multiplicity 9 with blocks of 4, so the blocks are also close to
        // rank-deficient (the Cholesky-QR declines, Gram-Schmidt takes over).
        let n = 300;
        let mut d = vec![0.0; n];
        for (i, x) in d.iter_mut().enumerate().take(30) {
            *x = if i < 9 { 3.0 } else { 1.0 / (1.0 + i as f64) };
        }
        let mut want: Vec<f64> = d.clone();
        want.sort_by(|a, b| b.total_cmp(a));
        let params = LanczosParams {
            nev: 20,
            block: 4,
            basis: 48,
            tol: 1e-11,
            max_restarts: 300,
            seed: 3,
            par: Par::Seq,
        };
        let none = Mat::<f64>::zeros(n, 0);
        check_diagonal(&d, none.as_ref(), &want, &params);
    }

    #[test]
    fn locked_vectors_stay_out_of_the_basis() {
        // The largest eigenvalue's eigenvectors (e_0, e_1; a huge eigenvalue, as the null
        // space is after shift-invert) are locked: the next 12 are found, orthogonal to them.
        let n = 500;
        let d: Vec<f64> = (0..n)
            .map(|i| if i < 2 { 1e6 } else { 1.0 / (1.0 + i as f64) })
            .collect();
        let mut locked = Mat::<f64>::zeros(n, 2);
        locked[(0, 0)] = 1.0;
        locked[(1, 1)] = 1.0;
        let want: Vec<f64> = (2..n).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let params = LanczosParams {
            nev: 12,
            block: 3,
            basis: 36,
            tol: 1e-11,
            max_restarts: 300,
            seed: 5,
            par: Par::rayon(2),
        };
        check_diagonal(&d, locked.as_ref(), &want, &params);
    }
}
