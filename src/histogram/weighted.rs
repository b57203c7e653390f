//! Exact mode with area weights ([`PairWeights::Area`]): every unordered pair `p < q` once,
//! weighing `m_p m_q`, the product of the lumped masses.
//!
//! The bins span `[min, max]` of all pairs, which do not depend on the weights: they are the
//! portable vertex pass's (its counts are dropped). Then one `f64` pass over the same tiles
//! (faer's product per tile, then the portable build's own `squared_distances`, so the
//! distances are its bit for bit) adds each pair's weight to its bin. The
//! weights are `u_p u_q` with `u = m / mean(m)`; a tile sums them per bin in `f64` in a fixed
//! order, then rounds its totals to whole units of `2^-e` (`e` chosen so that the total of
//! all pairs, at most `(sum u)^2 / 2 = N^2 / 2`, fits in a `u64`), and the units add up in any
//! order: the result does not depend on the number of threads. The CDF at an edge is the
//! units up to it over all units ([`PairHistogram::cdf`]); the rounding moves it by at most
//! half a unit per tile and bin, about 1e-12 of the total at 200,000 vertices (1e-15 at
//! 10,000). Moments are weighted.
//!
//! Both passes are portable Rust (faer's product dispatches on the processor at run time), so
//! `histogram.kernel` changes nothing here (a build the processor lacks is still refused, by
//! the entry point); precision is always `f64`.
//! Area weights cost two portable passes where vertex weights cost one pass of the fastest
//! build.

use super::exact::{column, exact, Binning, Exact, FIXED};
use super::portable::{bin_near, squared_distances, CHUNK};
use super::{HistogramError, HistogramParams, Kernel, PairHistogram, PairMode, PairWeights};
use crate::embed::Embedding;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Checks one finite, non-negative mass per vertex, at least two of them positive (so that
/// some pair weighs something); returns the total.
pub(super) fn check_mass(mass: &[f64], n: usize) -> Result<f64, HistogramError> {
    let bad = |why: String| Err(HistogramError::BadParameter(format!("pair weights: {why}")));
    if mass.len() != n {
        return bad(format!("{} masses for {n} vertices", mass.len()));
    }
    if let Some(p) = mass.iter().position(|m| !(m.is_finite() && *m >= 0.0)) {
        return bad(format!("vertex {p} has mass {}", mass[p]));
    }
    let sum: f64 = mass.iter().sum();
    if !sum.is_finite() {
        return bad(format!("the masses add up to {sum}"));
    }
    if mass.iter().filter(|m| **m > 0.0).count() < 2 {
        return bad("fewer than two vertices have mass, so no pair weighs anything".into());
    }
    Ok(sum)
}

/// The exponent `e` of the fixed-point unit `2^-e` for `n` vertices: the total weight of all
/// pairs, at most `n^2 / 2` in units of the mean mass squared, stays below `2^62`.
pub(super) fn unit_exponent(n: usize) -> i32 {
    let most = (n as f64) * (n as f64) / 2.0 + 1.0;
    ((62.0 - most.log2()).floor() as i32).clamp(0, 40)
}

/// Per-tile sums: weight per bin, and the weighted sums of `d` and `d^2`.
struct Sums {
    bins: Vec<f64>,
    s: f64,
    s2: f64,
}

/// The exact histogram of pairs weighing `mass[p] * mass[q]`.
pub(super) fn exact_area(
    emb: &Embedding,
    mass: &[f64],
    params: &HistogramParams,
) -> Result<PairHistogram, HistogramError> {
    let n = emb.n;
    let total = check_mass(mass, n)?;
    // The bracket: the extremes of the portable vertex pass (its counts are not used), whose
    // distances are these bit for bit (the same tiles, products and recomputed pairs), so
    // that the closest pair is in bin 0 and the farthest in the top bin. A certified build's
    // extremes are of directly computed distances, which can differ in the last bits.
    let vertex = HistogramParams {
        weights: PairWeights::Vertex,
        pairs: PairMode::Exact,
        precision: super::Precision::F64,
        ..params.clone()
    };
    let (bracket, _) = exact(emb, &vertex, true, Kernel::Portable)?;
    let (min, max) = (bracket.stats.min, bracket.stats.max);
    let bins = params.bins;
    let bin = Binning::new(min, max, bins);
    let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
    let u: Vec<f64> = mass.iter().map(|m| m * n as f64 / total).collect();
    let unit = 2f64.powi(unit_exponent(n));

    let dim = emb.dim;
    let x = MatRef::from_row_major_slice(&emb.data, n, dim);
    let norms: Vec<f64> = (0..n)
        .map(|p| emb.row(p).iter().map(|v| v * v).sum())
        .collect();
    // The vertex pass's tiles (so that each product is the same).
    let t = params.tile.max(16).next_multiple_of(16);
    let nt = n.div_ceil(t);
    let tiles: Vec<(usize, usize)> = (0..nt)
        .flat_map(|i| (i..nt).map(move |j| (i * t, j * t)))
        .collect();
    let (units, s, s2) = tiles
        .par_iter()
        .fold(
            || (vec![0u64; bins + 1], 0u128, 0u128, None::<Mat<f64>>),
            |(mut units, mut s, mut s2, mut g), &(i0, j0)| {
                if crate::cancel::requested() {
                    return (units, s, s2, g);
                }
                let (ni, nj) = (t.min(n - i0), t.min(n - j0));
                let gm = g.get_or_insert_with(|| Mat::<f64>::zeros(t, t));
                let mut gv = gm.as_mut().submatrix_mut(0, 0, ni, nj);
                matmul(
                    gv.as_mut(),
                    Accum::Replace,
                    x.subrows(i0, ni),
                    x.subrows(j0, nj).transpose(),
                    1.0,
                    Par::Seq,
                );
                let ex = Exact {
                    data: &emb.data,
                    dim,
                    i0,
                    j0,
                };
                let sums = tile(
                    gv.as_ref(),
                    &norms[i0..i0 + ni],
                    &norms[j0..j0 + nj],
                    &u[i0..i0 + ni],
                    &u[j0..j0 + nj],
                    i0 == j0,
                    bin,
                    &ex,
                );
                for (a, w) in units.iter_mut().zip(&sums.bins) {
                    *a += (w * unit).round() as u64;
                }
                // Per-tile sums are deterministic; their fixed-point images add up in any order.
                s += (sums.s * scale * FIXED) as u128;
                s2 += (sums.s2 * scale * scale * FIXED) as u128;
                (units, s, s2, g)
            },
        )
        .map(|(units, s, s2, _)| (units, s, s2))
        .reduce(
            || (vec![0u64; bins + 1], 0, 0),
            |(mut a, s, s2), (b, t, t2)| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                (a, s + t, s2 + t2)
            },
        );
    if crate::cancel::requested() {
        return Err(HistogramError::Interrupted);
    }
    let w: f64 = units.iter().sum::<u64>() as f64 / unit;
    let (mean_u, var_u) = if w > 0.0 {
        let m = s as f64 / FIXED / w;
        (m, (s2 as f64 / FIXED / w - m * m).max(0.0))
    } else {
        (0.0, 0.0)
    };
    let mut h = bracket;
    h.counts = units;
    h.stats.mean = if scale > 0.0 { mean_u / scale } else { 0.0 };
    h.stats.std = if scale > 0.0 {
        var_u.sqrt() / scale
    } else {
        0.0
    };
    tracing::debug!(kernel = ?h.kernel, "exact area-weighted pair histogram");
    Ok(h)
}

/// One tile's weighted bins: rows `ni` (weights `ui`) against columns `nj` (weights `uj`),
/// the upper triangle only when `diagonal`. Distances from the Gram block `g`, recomputed
/// directly where they cancelled; bins by the truncation rule of every build. Each column goes
/// in chunks through buffers, one simple loop per step, with four interleaved copies of the
/// bins and four lanes of sums, so that steps vectorise and runs of pairs in one bin do not
/// wait on each other's additions (as in the portable vertex build).
#[allow(clippy::too_many_arguments)]
fn tile(
    g: MatRef<'_, f64>,
    ni: &[f64],
    nj: &[f64],
    ui: &[f64],
    uj: &[f64],
    diagonal: bool,
    bin: Binning,
    ex: &Exact<'_>,
) -> Sums {
    const L: usize = 4;
    let top = bin.bins as f64;
    let stride = bin.bins + 1;
    let mut lanes = vec![0.0f64; L * stride];
    let (mut s, mut s2) = ([0.0f64; L], [0.0f64; L]);
    let mut d = [0.0f64; CHUNK];
    let mut w = [0.0f64; CHUNK];
    let mut idx = [0u32; CHUNK];
    for (c, (&rq, &wq)) in nj.iter().zip(uj).enumerate() {
        let rows = if diagonal { c } else { ni.len() };
        let col = &column(g, c)[..rows];
        let chunks = ni[..rows].chunks(CHUNK).zip(col.chunks(CHUNK));
        for (k, (nr, gc)) in chunks.enumerate() {
            let m = nr.len();
            let (d, w, idx) = (&mut d[..m], &mut w[..m], &mut idx[..m]);
            squared_distances(d, nr, gc, rq, ex, k * CHUNK, ex.j0 + c);
            let wr = &ui[k * CHUNK..k * CHUNK + m];
            for ((v, wv), &wp) in d.iter_mut().zip(w.iter_mut()).zip(wr) {
                *v = (if *v > 0.0 { *v } else { 0.0 }).sqrt();
                *wv = wp * wq;
            }
            let mut groups = d.chunks_exact(L).zip(w.chunks_exact(L));
            for (dg, wg) in &mut groups {
                for j in 0..L {
                    s[j] += wg[j] * dg[j];
                    s2[j] += wg[j] * dg[j] * dg[j];
                }
            }
            let done = m - m % L;
            for (j, (&r, &wv)) in d[done..].iter().zip(&w[done..]).enumerate() {
                s[j] += wv * r;
                s2[j] += wv * r * r;
            }
            for (i, &r) in idx.iter_mut().zip(d.iter()) {
                *i = bin_near((r - bin.min) * bin.inv_delta, top, 0.0).0;
            }
            for (l, (&i, &wv)) in idx.iter().zip(w.iter()).enumerate() {
                lanes[(l & (L - 1)) * stride + i as usize] += wv;
            }
        }
    }
    // The copies in a fixed order, so that a tile's sums do not depend on anything else.
    Sums {
        bins: (0..stride)
            .map(|i| {
                (lanes[i] + lanes[stride + i]) + (lanes[2 * stride + i] + lanes[3 * stride + i])
            })
            .collect(),
        s: (s[0] + s[1]) + (s[2] + s[3]),
        s2: (s2[0] + s2[1]) + (s2[2] + s2[3]),
    }
}
